"""Benchmark robustness: the closed-loop policy against open-loop replays under disturbances.

    KGRL_MENAGERIE_PATH=... MUJOCO_GL=egl python scripts/bench_robustness.py [--policy RUN] [--trials 10] [--json FILE] [--smoke]

Without ``--policy`` a quick guided flower run is trained first. Runs ``kgrl robustness`` with
every disturbance (push, start, slip, lift) and prints its table. Targets: under push and
start the closed loop keeps >= 0.9 of its undisturbed ink score on average and beats every
open-loop controller; IK + physics >= 20x real time in closed loop (median trial); no joint-limit violation.
``--smoke``: a 2-iteration run (``_smoke.TINY_RUN``), one trial, the push alone.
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


def _run(cmd: list[str]) -> None:
    """Run ``cmd``; a failure ends the benchmark with the command and its exit code."""
    rc = subprocess.run(cmd).returncode
    if rc != 0:
        raise SystemExit(f"{' '.join(cmd[2:])}: exit {rc}")


def main(argv=None) -> dict:
    args = _parse(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_robustness_"))
    kgrl = [sys.executable, "-m", "kgrl.cli"]
    run = args.policy
    if run is None:
        run = out / "run"
        size = list(_smoke.TINY_RUN) if args.smoke else ["--quick"]
        _run(kgrl + ["train", *size, "--out", str(run), "--no-progress"])
    t0 = time.perf_counter()
    _run(kgrl + _robustness_words(run, out / "robustness", args))
    wall = time.perf_counter() - t0
    r = json.loads((out / "robustness" / "robustness.json").read_text())
    print((out / "robustness" / "robustness.md").read_text())
    limits_ok = all(
        v["joint_limits_ok"] and v["setpoint_limits_ok"] for by in r["summary"].values() for v in by.values()
    )
    ok = (
        all(v["verdict"] == "met" for v in r["verdicts"])
        and r["realtime_factor_closed_loop_median"] >= 20
        and limits_ok
    )
    print(
        f"wall time {wall:.0f} s; closed-loop real-time factor median {r['realtime_factor_closed_loop_median']:.1f} "
        f"(slowest trial {r['realtime_factor_closed_loop_min']:.1f}, both cores busy); "
        f"joint limits {'ok' if limits_ok else 'VIOLATED'}; targets {'met' if ok else 'NOT met'}"
    )
    res = {
        "summary": r["summary"],
        "verdicts": r["verdicts"],
        "wall_s": wall,
        "limits_ok": limits_ok,
        "realtime_factor_closed_loop_min": r["realtime_factor_closed_loop_min"],
        "realtime_factor_closed_loop_median": r["realtime_factor_closed_loop_median"],
        "targets_met": ok,
    }
    _smoke.write(args.json, res)
    return res


def _parse(argv) -> argparse.Namespace:
    """The options, the sizes and outputs ``--smoke`` leaves to fill in filled."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", type=Path, default=None)
    ap.add_argument("--trials", type=int, default=None, help="seeded trials per cell (default 10; --smoke 1)")
    ap.add_argument("--cmaes", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.sizes(args, trials=(10, 1))
    _smoke.outputs(args, "bench_robustness")
    return args


def _robustness_words(run: Path, out: Path, args) -> list[str]:
    """``kgrl robustness``'s words for ``run`` into ``out`` (``--smoke``: the push alone)."""
    return (
        ["robustness", "--policy", str(run), "--out", str(out), "--trials", str(args.trials), "--no-progress"]
        + (["--cmaes", str(args.cmaes)] if args.cmaes else [])
        + (["--disturb", "push"] if args.smoke else [])
    )


if __name__ == "__main__":
    main()
