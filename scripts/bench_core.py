"""Benchmark the batch core: pen-steps per second for 15,000 pens x 50 steps, both backends.

    python scripts/bench_core.py [--pens 15000] [--steps 50] [--repeats 5] [--json FILE] [--smoke]

Random actions of ~3 units (normal, sd 3 per axis, clipped to 4) from uniform starts, the
one-time memory of every pen live. Both backends — the compiled numba kernel (default) and
the numpy reference — run the same starts and actions in this process; the rewards of every
step are checked to be bit-identical. One core (both are single-threaded).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import _smoke
import numpy as np

from kgrl.task import Task
from kgrl.task.core import BatchCore


def rate(task, backend, starts, actions, repeats) -> tuple[list[float], list[np.ndarray]]:
    pens, steps = starts.shape[0], actions.shape[0]
    core = BatchCore(task, pens, backend=backend)
    rates, rewards = [], []
    for r in range(repeats + 1):
        core.reset(starts)
        out = []
        t0 = time.perf_counter()
        for k in range(steps):
            out.append(core.step(actions[k]))
        dt = time.perf_counter() - t0
        if r:  # the first repeat warms up (page faults of the memory array, JIT load)
            rates.append(pens * steps / dt)
        rewards = out
    return rates, rewards


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pens", type=int, default=None, help="pens (default 15000; --smoke 500)")
    ap.add_argument("--steps", type=int, default=None, help="steps (default 50; --smoke 5)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats (default 5; --smoke 1)")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.sizes(args, pens=(15000, 500), steps=(50, 5), repeats=(5, 1))
    _smoke.outputs(args, "bench_core")
    task = Task()
    rng = np.random.default_rng(0)
    starts = rng.uniform([0, 0], [task.config.width, task.config.height], (args.pens, 2))
    actions = rng.normal(0.0, 3.0, (args.steps, args.pens, 2))
    out = {"pens": args.pens, "steps": args.steps}
    rewards = {}
    for backend in ("numba", "numpy"):
        rates, rewards[backend] = rate(task, backend, starts, actions, args.repeats)
        out[backend] = {"best_pen_steps_per_s": max(rates), "median_pen_steps_per_s": float(np.median(rates))}
        print(
            f"{backend:>6}: {args.pens} pens x {args.steps} steps: best {max(rates) / 1e6:.2f} M "
            f"pen-steps/s, median {np.median(rates) / 1e6:.2f} M"
        )
    out["bit_identical"] = all(np.array_equal(a, b) for a, b in zip(rewards["numba"], rewards["numpy"]))
    out["speedup_median"] = out["numba"]["median_pen_steps_per_s"] / out["numpy"]["median_pen_steps_per_s"]
    print(f"numba / numpy: {out['speedup_median']:.1f}x (median); rewards bit-identical: {out['bit_identical']}")
    _smoke.write(args.json, out)
    return out


if __name__ == "__main__":
    main()
