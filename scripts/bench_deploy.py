"""Benchmark deployment: the flower's drawing executed through libfranka on franky-sim.

    KGRL_MENAGERIE_PATH=... MUJOCO_GL=egl python scripts/bench_deploy.py [--draw DIR] [--speed S] [--json FILE] [--smoke]

Without ``--draw``, a quick guided run is trained and its BC policy drawn in simulation first
(``kgrl train --quick``, ``kgrl draw --policy``). The drawing is then deployed with
``kgrl deploy --approach --yes`` (no terminal to confirm on) to a franky-sim FR3 started for
the occasion on the first free loopback address (it starts at franky-sim's own home, so the
approach move is part of the run) and measured from the robot's reported joint states.
Targets: RMS pen-tip deviation from the planned path <= 1 mm, ink ratio >= 0.95.
``--smoke``: a 2-iteration run (``_smoke.TINY_RUN``) whose policy draws 30 steps with quick
moves (``QUICK_DRAW``), deployed to a simulator standing at the drawing's home (no approach).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _smoke

QUICK_DRAW = ("--steps", "30", *_smoke.QUICK_MOVES)
"""``kgrl draw`` options of the smoke run: 30 policy steps, with quick moves to and from the paper."""


def _run(cmd: list[str]) -> float:
    """Wall time of ``cmd``; a failure ends the benchmark with the command and its exit code."""
    t0 = time.perf_counter()
    rc = subprocess.run(cmd).returncode
    if rc != 0:
        raise SystemExit(f"{' '.join(cmd[2:])}: exit {rc}")
    return time.perf_counter() - t0


KEYS = (
    "robot_model",
    "speed",
    "planned_duration_s",
    "robot_s",
    "approach_s",
    "total_s",
    "sample_rate_hz",
    "tip_error_mm_rms",
    "tip_error_mm_max",
    "tip_error_mm_rms_drawing",
    "tip_error_mm_max_drawing",
    "joint_error_rad_max",
    "ink_score",
    "canvas_score",
    "ink_ratio",
    "inked_fraction",
    "ink_rms_error_mm",
)
"""``deploy.json``'s figures the benchmark prints and returns."""


def main(argv=None) -> dict:
    args = _parse(argv)
    _smoke.outputs(args, "bench_deploy")
    from robot.arm.connection import SimulatedFranka

    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_deploy_"))
    kgrl = [sys.executable, "-m", "kgrl.cli"]
    times = {}
    draw_dir = args.draw if args.draw is not None else _make_drawing(kgrl, out, args.smoke, times)
    from robot.scene.build import HOME

    with SimulatedFranka(initial_q=HOME if args.smoke else None) as host:
        _deploy(kgrl, host, draw_dir, out, args, times)
    if args.closed_loop:
        c = json.loads((out / "closed" / "deploy.json").read_text())
        print(
            f"closed loop on franky-sim: pen-tip RMS {c['tip_error_mm_rms']:.3f} mm, ink score {c['ink_score']:.0f} "
            f"(ratio {c['ink_ratio']:.3f} of its commanded path), {c['robot_s']:.1f} s of robot time"
        )
    r = json.loads((out / "deploy" / "deploy.json").read_text())
    _print_deploy(r, draw_dir)
    ok = r["tip_error_mm_rms"] <= 1.0 and r["ink_ratio"] >= 0.95 and not r["errors"]
    print(f"targets {'met' if ok else 'NOT met'}; outputs in {out}")
    res = {"deploy": {k: r[k] for k in KEYS}, "simulated": r["simulated"], "times_s": times, "targets_met": ok}
    _smoke.write(args.json, res)
    return res


def _parse(argv) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draw", type=Path, default=None, help="a `kgrl draw` folder (default: make one)")
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--closed-loop", type=Path, default=None, metavar="RUN", help="also deploy this run's policy in closed loop"
    )
    _smoke.add_smoke(ap)
    return ap.parse_args(argv)


def _make_drawing(kgrl: list[str], out: Path, smoke: bool, times: dict) -> Path:
    """Train a run in ``out/run`` and draw its policy into ``out/draw``; their wall times (s)
    into ``times``; returns the drawing's folder."""
    size = list(_smoke.TINY_RUN) if smoke else ["--quick"]
    times["train_s"] = _run(kgrl + ["train", *size, "--out", str(out / "run"), "--no-progress"])
    draw_dir = out / "draw"
    draw = ["draw", "--policy", str(out / "run"), "--out", str(draw_dir), "--no-video", "--no-rerun", "--no-progress"]
    times["draw_s"] = _run(kgrl + draw + (list(QUICK_DRAW) if smoke else []))
    return draw_dir


def _deploy(kgrl: list[str], host: str, draw_dir: Path, out: Path, args, times: dict) -> None:
    """``kgrl deploy`` the drawing to ``host`` into ``out/deploy`` and, with ``--closed-loop``,
    the run's policy in closed loop into ``out/closed``; their wall times (s) into ``times``."""
    deploy = ["deploy", str(draw_dir), "--host", host, "--approach", "--yes", "--speed", str(args.speed)]
    times["deploy_s"] = _run(kgrl + deploy + ["--out", str(out / "deploy")] + (["--no-progress"] if args.smoke else []))
    if args.closed_loop:
        closed = ["deploy", "--policy", str(args.closed_loop), "--closed-loop", "--host", host, "--approach", "--yes"]
        times["closed_loop_s"] = _run(kgrl + closed + ["--out", str(out / "closed")])


def _print_deploy(r: dict, draw_dir: Path) -> None:
    """The deployment's :data:`KEYS` and the simulated drawing's ink figures."""
    print(f"deployment of {draw_dir} to franky-sim:")
    for k in KEYS:
        v = r[k]
        print(f"  {k:>26}: {v:.4g}" if isinstance(v, float) else f"  {k:>26}: {v}")
    print(
        f"  {'simulated drawing':>26}: ink ratio {r['simulated']['ink_ratio']:.4g}, ink RMS "
        f"{r['simulated']['rms_error_mm']:.3g} mm"
    )


if __name__ == "__main__":
    main()
