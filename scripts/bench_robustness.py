"""Benchmark robustness: the closed-loop policy against open-loop replays under disturbances.

    KGRL_MENAGERIE_PATH=... MUJOCO_GL=egl python scripts/bench_robustness.py [--policy RUN] [--trials 10] [--json FILE]

Without ``--policy`` a quick guided flower run is trained first. Runs ``kgrl robustness`` with
every disturbance (push, start, slip, lift) and prints its table. Targets: under push and
start the closed loop keeps >= 0.9 of its undisturbed ink score on average and beats every
open-loop controller; IK + physics >= 20x real time in closed loop (median trial); no joint-limit violation.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", type=Path, default=None)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--cmaes", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_robustness_"))
    kgrl = [sys.executable, "-m", "kgrl.cli"]
    run = args.policy
    if run is None:
        run = out / "run"
        subprocess.run(kgrl + ["train", "--quick", "--out", str(run), "--no-progress"], check=True)
    t0 = time.perf_counter()
    cmd = (
        kgrl
        + [
            "robustness",
            "--policy",
            str(run),
            "--out",
            str(out / "robustness"),
            "--trials",
            str(args.trials),
            "--no-progress",
        ]
        + (["--cmaes", str(args.cmaes)] if args.cmaes else [])
    )
    subprocess.run(cmd, check=True)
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
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
