"""Benchmark the arm: draw the whole flower and report the issue's targets.

    KGRL_MENAGERIE_PATH=... MUJOCO_GL=egl python scripts/bench_draw.py [--policy RUN] [--out DIR] [--json FILE] [--smoke]

Draws the standard trajectory traced at the 4-unit step (or a run's BC policy) twice: once
without video/Rerun (the real-time factor of IK + physics alone) and once with Rerun
logging (its cost reported separately), and once with its video. ``--smoke``: the first
40 points of the path (160 units), its video at 2 frames per second. Targets: ink score >= 95 % of the commanded path's
canvas score, >= 99 % of the path inked, RMS error <= 0.5 mm, >= 20x real time.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import _smoke

from kgrl.task import Task
from robot.jobs.draw import DrawConfig, draw

KEYS = (
    "canvas_score",
    "ink_score",
    "ink_ratio",
    "inked_fraction",
    "rms_error_mm",
    "max_error_mm",
    "force_mean_n",
    "force_max_n",
    "realtime_factor",
    "sim_time_s",
    "ik_physics_wall_s",
)
"""The bare drawing's figures the benchmark prints."""


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", type=Path, default=None, help="a kgrl train run folder")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="write the three drawings' scores to this JSON file")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.outputs(args, "bench_draw")
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_draw_"))
    task, path, desc = _stroke(args.policy, args.smoke)
    cfg = DrawConfig(fps=2) if args.smoke else DrawConfig()
    bare = draw(task, path, out / "bare", replace(cfg, video=False, rerun=False), progress=False, source=desc)
    logged = draw(task, path, out / "rerun", replace(cfg, video=False), progress=False, source=desc)
    video = draw(task, path, out / "video", replace(cfg, rerun=False), progress=False, source=desc)
    _print_figures(desc, bare, logged, video)
    ok = (
        bare["ink_ratio"] >= 0.95
        and bare["inked_fraction"] >= 0.99
        and bare["rms_error_mm"] <= 0.5
        and bare["realtime_factor"] >= 20
    )
    print(f"targets {'met' if ok else 'NOT met'}; outputs in {out}")
    res = {"bare": bare, "rerun": logged, "video": video}
    _smoke.write(args.json, res)
    return res


def _stroke(policy: Path | None, smoke: bool):
    """``(task, canvas path, description)``: the run's BC policy path, or the standard
    trajectory at its 4-unit step; ``smoke``: its first 40 points."""
    if policy:
        from robot.online.policy import load_policy, policy_path

        lp = load_policy(policy)
        task, desc = lp.task, lp.description
        path, _ = policy_path(lp)
    else:
        task = Task()
        path, desc = task.standard.resample(task.config.max_step), "standard trajectory at step 4"
    if smoke:
        path, desc = path[:40], f"{desc}, its first 40 points (--smoke)"
    return task, path, desc


def _print_figures(desc: str, bare: dict, logged: dict, video: dict) -> None:
    """The bare drawing's :data:`KEYS` and limits, Rerun's cost, the video's rendering."""
    print(f"{desc}:")
    for k in KEYS:
        print(f"  {k:>22}: {bare[k]:.4g}")
    print(f"  {'rerun_log_s':>22}: {logged['rerun_log_s']:.3g}")
    print(f"  {'rt_factor_with_rerun':>22}: {logged['realtime_factor_with_rerun']:.3g}")
    print(
        f"  {'joint limits':>22}: {'OK' if bare['joint_limits_ok'] else 'VIOLATED'}, worst margin per joint "
        + ", ".join(f"{m:.2f}" for m in bare["joint_limits"]["worst_margin_per_joint"])
    )
    r = video["render"]
    print(
        f"  {'video':>22}: {r['frames']} frames in {video['render_s']:.1f} s with {r['processes']} "
        f"processes ({video['sim_time_s'] / video['render_s']:.2f}x the drawing's simulated time)"
    )


if __name__ == "__main__":
    main()
