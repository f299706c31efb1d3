"""Benchmark paper-scale experiment 1: 100 iterations of guided sampled RL.

    python scripts/bench_guided.py [--iterations 100] [--profile] [--json FILE] [--smoke]

10 cone + 5 local explorations (+ the current action) per sample point, at most 50 steps
each, all sample points and explorations vectorised. Times the RL iterations alone (no
evaluation, no BC) and, with ``--profile``, where the time goes.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from pathlib import Path

import _smoke

from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn.sampled_rl import RLConfig, SampledRL
from kgrl.task import Task
from kgrl.task.demos import generate_demos


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=None, help="RL iterations (default 100; --smoke 2)")
    ap.add_argument("--method", default="guided", choices=["guided", "naive"])
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.sizes(args, iterations=(100, 2))
    _smoke.outputs(args, "bench_guided")
    task = Task()
    know = extract_knowledge(generate_demos(task.standard))
    rl = SampledRL(task, know, RLConfig(method=args.method, iterations=args.iterations))
    prof = cProfile.Profile() if args.profile else None
    steps = rollouts = 0
    t0 = time.perf_counter()
    if prof:
        prof.enable()
    for _ in range(args.iterations):
        st = rl.step()
        steps += st["pen_steps"]
        rollouts += st["rollouts"]
    if prof:
        prof.disable()
    dt = time.perf_counter() - t0
    print(
        f"{args.method}: {args.iterations} iterations in {dt:.2f} s ({dt / args.iterations * 1e3:.0f} ms/it), "
        f"{len(rl.points)} sample points, {rollouts} rollouts, {steps / 1e6:.1f} M pen-steps "
        f"({steps / dt / 1e6:.2f} M pen-steps/s)"
    )
    if prof:
        pstats.Stats(prof).sort_stats("tottime").print_stats(12)
    res = {"seconds": dt, "pen_steps": steps, "rollouts": rollouts}
    _smoke.write(args.json, res)
    return res


if __name__ == "__main__":
    main()
