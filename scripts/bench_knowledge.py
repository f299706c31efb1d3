"""Benchmark knowledge extraction from the default demonstrations.

    python scripts/bench_knowledge.py [--repeats 3] [--json FILE] [--smoke]

Times :func:`kgrl.knowledge.extract.extract_knowledge` (DTW medoid + alignment, ProMP fit, stages,
sampling) and one knowledge-policy evaluation at every sample point.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import _smoke
import numpy as np

from kgrl.knowledge.extract import extract_knowledge
from kgrl.task import Task
from kgrl.task.demos import generate_demos


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats (default 3; --smoke 1)")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.sizes(args, repeats=(3, 1))
    _smoke.outputs(args, "bench_knowledge")
    task = Task()
    demos = generate_demos(task.standard)
    ext, pol = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        know = extract_knowledge(demos)
        t1 = time.perf_counter()
        know.knowledge_action(know.points, np.random.default_rng(0), know.point_stage)
        t2 = time.perf_counter()
        ext.append(t1 - t0)
        pol.append(t2 - t1)
    print(
        f"extract_knowledge: best {min(ext):.3f} s, median {np.median(ext):.3f} s "
        f"({len(demos)} demos, {len(know.points)} sample points, {know.stages.n} stages)"
    )
    print(f"knowledge_action at all sample points: best {min(pol) * 1e3:.1f} ms")
    res = {"extract_s": min(ext), "policy_s": min(pol)}
    _smoke.write(args.json, res)
    return res


if __name__ == "__main__":
    main()
