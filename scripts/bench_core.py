"""Benchmark the batch core: pen-steps per second for 15,000 pens x 50 steps.

    python scripts/bench_core.py [--pens 15000] [--steps 50] [--repeats 5]

Random actions of ~3 units (normal, sd 3 per axis, clipped to 4) from uniform starts, the
one-time memory of every pen live. Prints the best and median of the repeats (one core: the
core is single-threaded numpy).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from kgrl.task import Task
from kgrl.task.core import BatchCore


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pens", type=int, default=15000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    task = Task()
    rng = np.random.default_rng(0)
    core = BatchCore(task, args.pens)
    actions = rng.normal(0.0, 3.0, (args.steps, args.pens, 2))
    rates = []
    for r in range(args.repeats + 1):
        core.reset(rng.uniform([0, 0], [task.config.width, task.config.height], (args.pens, 2)))
        t0 = time.perf_counter()
        for k in range(args.steps):
            core.step(actions[k])
        dt = time.perf_counter() - t0
        if r:  # the first repeat warms up (page faults of the memory array)
            rates.append(args.pens * args.steps / dt)
    out = {"pens": args.pens, "steps": args.steps,
           "best_pen_steps_per_s": max(rates), "median_pen_steps_per_s": float(np.median(rates))}
    print(f"{args.pens} pens x {args.steps} steps: best {max(rates) / 1e6:.2f} M pen-steps/s, "
          f"median {np.median(rates) / 1e6:.2f} M pen-steps/s")
    return out


if __name__ == "__main__":
    main()
