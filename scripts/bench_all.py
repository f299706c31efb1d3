"""Every benchmark in one run, one JSON: where the project stands on this machine.

    KGRL_MENAGERIE_PATH=... MUJOCO_GL=egl python scripts/bench_all.py [--json FILE]
        [--suite] [--skip-robot] [--out DIR] [--smoke]

| figure | what | reference measured in the same run |
|---|---|---|
| ``core`` | batch core, 15,000 pens x 50 steps | the numpy core: ratio, rewards bit-identical |
| ``knowledge`` | extraction from the default demos; the medoid's 45 DTW costs | our own DTW for the costs: ratio, bit-equal |
| ``rl_loop`` | experiment 1's 100 iterations (RL only) | — |
| ``bc`` | cloning the seed-0 guided policy (fourier) | the old BC (Adam, 2000 full-batch steps): ratio, fit, coverage |
| ``train_guided``, ``train_knowledge`` | ``kgrl train`` paper scale, whole command | — |
| ``draw`` | IK + physics real-time factor; video render time | — |
| ``demo`` | ``kgrl demo`` end to end | — |
| ``suite`` (``--suite``) | ``kgrl experiments --seeds 0 1 2`` paper scale (minutes) | — |

Whole commands run as subprocesses (what a user waits for); targets are printed beside the
figures but never asserted. ``--smoke``: every benchmark in its own smoke size, each ``kgrl
train`` once at ``_smoke.TINY_RUN``, the BC comparison at 20 steps, a 40-step ``kgrl demo``.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import _smoke  # noqa: E402  (beside this script: the path above)

TRAIN_REPEATS = 3
"""Each ``kgrl train`` figure is the median of this many whole commands."""


def timed(cmd: list[str], cwd: Path) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return time.perf_counter() - t0


def bench_dtw() -> dict:
    from kgrl.knowledge.dtw import cost_matrix, dtw
    from kgrl.task import StandardTrajectory, generate_demos

    demos = generate_demos(StandardTrajectory.flower())
    t0 = time.perf_counter()
    fast = cost_matrix(demos)
    t1 = time.perf_counter()
    ref = np.zeros_like(fast)
    for i in range(len(demos)):
        for j in range(i + 1, len(demos)):
            ref[i, j] = ref[j, i] = dtw(demos[i], demos[j])[0]
    t2 = time.perf_counter()
    return {
        "medoid_costs_s": t1 - t0,
        "reference_s": t2 - t1,
        "speedup": (t2 - t1) / (t1 - t0),
        "bit_equal": bool(np.array_equal(fast, ref)),
    }


def bench_bc(run_dir: Path, epochs: int | None = None) -> dict:
    """The default BC against the old one (Adam, 2000 steps), on the same sampled policy;
    ``epochs``: both at this many steps instead (a smoke run)."""
    from kgrl.io import load_npz
    from kgrl.knowledge import Knowledge
    from kgrl.learn.bc import BCConfig, as_policy, train_bc
    from kgrl.learn.reader import PolicyReader
    from kgrl.task import Task, evaluate_policy

    task = Task()
    know = Knowledge.load(run_dir / "knowledge")
    pol = load_npz(run_dir / "policy.npz")
    reader = PolicyReader(pol["points"], task.config, k=4)
    out = {}
    for name, cfg in (
        ("default", BCConfig(style="fourier", **({"epochs": epochs} if epochs else {}))),
        ("reference_adam2000", BCConfig(style="fourier", optimizer="adam", epochs=epochs or 2000)),
    ):
        t0 = time.perf_counter()
        net, fit = train_bc(pol["points"], pol["actions"], reader, cfg, task.config)
        dt = time.perf_counter() - t0
        ev = evaluate_policy(task, as_policy(net, task.config, 4.0), know.start)
        out[name] = {
            "seconds": dt,
            "mean_angle_error_deg": fit["mean_angle_error_deg"],
            "mean_return": ev["mean_return"],
            "coverage": ev["coverage"],
            "closed": ev["closed"],
        }
    out["speedup"] = out["reference_adam2000"]["seconds"] / out["default"]["seconds"]
    return out


def _tiny(method: str) -> list[str]:
    """``kgrl train`` options of a smoke run of ``method`` (knowledge only reads no RL option)."""
    opts, out = list(_smoke.TINY_RUN), []
    for k in range(0, len(opts), 2):
        if method != "knowledge" or not opts[k].startswith("--rl-"):
            out += opts[k : k + 2]
    return out


def bench_learning(res: dict, tmp: Path, smoke: bool) -> None:
    """The batch core, knowledge, the RL loop, ``kgrl train`` and BC, into ``res``."""
    import bench_core
    import bench_guided
    import bench_knowledge

    sub = lambda name: ["--smoke", "--json", str(tmp / f"{name}.json")] if smoke else []
    print("== batch core (target >= 20 M pen-steps/s)")
    res["core"] = bench_core.main(sub("core"))
    print("== knowledge extraction")
    res["knowledge"] = {**bench_knowledge.main(sub("knowledge")), "dtw": bench_dtw()}
    print(
        f"medoid DTW costs: {res['knowledge']['dtw']['medoid_costs_s'] * 1e3:.0f} ms "
        f"({res['knowledge']['dtw']['speedup']:.0f}x our DTW, bit-equal "
        f"{res['knowledge']['dtw']['bit_equal']})"
    )
    print("== RL loop, experiment 1, 100 iterations (target <= 4 s)")
    res["rl_loop"] = bench_guided.main(sub("rl_loop"))
    print("== kgrl train, paper scale, whole command (targets: guided <= 10 s, knowledge <= 5 s)")
    kgrl = [sys.executable, "-m", "kgrl"]
    runs = {"guided": [], "knowledge": []}
    for k in range(1 if smoke else TRAIN_REPEATS):  # interleaved: this VM's speed drifts by ~10 % over minutes
        for method in runs:
            out = tmp / (method[0] if k == 0 else f"{method[0]}{k}")
            size = _tiny(method) if smoke else []
            cmd = kgrl + ["train", "--method", method, *size, "--out", str(out), "--no-progress"]
            runs[method].append(timed(cmd, tmp))
    for method, times in runs.items():
        res[f"train_{method}_s"] = float(np.median(times))
        res[f"train_{method}_runs_s"] = times
    print(
        f"guided {res['train_guided_s']:.1f} s, knowledge only {res['train_knowledge_s']:.1f} s "
        f"(median of {len(runs['guided'])}; runs {', '.join(f'{t:.1f}' for t in runs['guided'])} / "
        f"{', '.join(f'{t:.1f}' for t in runs['knowledge'])})"
    )
    print("== behaviour cloning vs the old Adam-2000 BC (same policy)")
    res["bc"] = bench_bc(tmp / "g", epochs=20 if smoke else None)
    d, r = res["bc"]["default"], res["bc"]["reference_adam2000"]
    print(
        f"L-BFGS-B {d['seconds']:.1f} s, {d['mean_angle_error_deg']:.2f} deg, coverage {d['coverage']:.3f}; "
        f"Adam {r['seconds']:.1f} s, {r['mean_angle_error_deg']:.2f} deg, coverage {r['coverage']:.3f} "
        f"({res['bc']['speedup']:.1f}x)"
    )


def bench_robot(res: dict, tmp: Path, smoke: bool) -> None:
    """The arm draws, ``kgrl demo``, robustness and the deploy to franky-sim, into ``res``."""
    import bench_draw
    import bench_robustness

    kgrl = [sys.executable, "-m", "kgrl"]
    sub = lambda name: ["--smoke", "--json", str(tmp / f"{name}.json")] if smoke else []
    print("== the arm draws the flower (targets: >= 20x real time; video <= simulated time)")
    dr = bench_draw.main(["--out", str(tmp / "draw"), *sub("draw")])
    res["draw"] = {
        "realtime_factor": dr["bare"]["realtime_factor"],
        "sim_time_s": dr["bare"]["sim_time_s"],
        "ink_ratio": dr["bare"]["ink_ratio"],
        "rms_error_mm": dr["bare"]["rms_error_mm"],
        "video_render_s": dr["video"]["render_s"],
        "video_frames": dr["video"]["render"]["frames"],
        "video_processes": dr["video"]["render"]["processes"],
    }
    print("== kgrl demo end to end (target <= 30 s)")
    size = [*_tiny("guided"), *_smoke.QUICK_MOVES, "--no-video", "--steps", "40"] if smoke else []
    res["demo_s"] = timed(kgrl + ["demo", *size, "--out", str(tmp / "demo"), "--no-progress"], tmp)
    print(f"kgrl demo: {res['demo_s']:.1f} s")
    print("== closed loop under disturbances (bench_robustness: keeps >= 0.9, beats open loop, >= 20x)")
    trials = sub("robustness") or ["--trials", "10"]
    rb = bench_robustness.main(["--policy", str(tmp / "demo" / "run"), *trials, "--out", str(tmp / "robustness")])
    res["robustness"] = {
        k: rb[k]
        for k in (
            "verdicts",
            "realtime_factor_closed_loop_median",
            "realtime_factor_closed_loop_min",
            "limits_ok",
            "targets_met",
        )
    }
    try:
        import franky_sim  # noqa: F401
    except ImportError:
        print("== deployment skipped: pip install -e '.[franka]'")
        return
    import bench_deploy

    print("== deployment to franky-sim (targets: pen-tip RMS <= 1 mm, ink ratio >= 0.95)")
    bd = bench_deploy.main(["--draw", str(tmp / "demo" / "draw"), "--out", str(tmp / "deploy"), *sub("deploy")])
    res["deploy"] = {**bd["deploy"], "targets_met": bd["targets_met"]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, default=None, help="write every figure to this file")
    ap.add_argument("--out", type=Path, default=None, help="the benchmarks' folder (default: a temporary one)")
    ap.add_argument("--suite", action="store_true", help="also time the 3-seed paper-scale suite")
    ap.add_argument("--skip-robot", action="store_true", help="no arm benchmarks (no Panda model)")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.outputs(args, "bench_all")
    tmp = (args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_all_"))).resolve()  # the commands run in it
    tmp.mkdir(parents=True, exist_ok=True)
    res: dict = {
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": __import__("os").cpu_count(),
        }
    }
    from kgrl.provenance import provenance

    res["provenance"] = provenance()
    bench_learning(res, tmp, args.smoke)
    if not args.skip_robot:
        bench_robot(res, tmp, args.smoke)
    if args.suite:
        print("== kgrl experiments --seeds 0 1 2, paper scale (target <= 240 s)")
        suite = ["--smoke", "--seeds", "0"] if args.smoke else ["--seeds", "0", "1", "2"]
        res["suite_s"] = timed([sys.executable, "-m", "kgrl", "experiments", "--out", str(tmp / "suite"), *suite], tmp)
        print(f"suite: {res['suite_s']:.0f} s")
    if args.json:
        _smoke.write(args.json, res)
        print(f"wrote {args.json}")
    return res


if __name__ == "__main__":
    main()
