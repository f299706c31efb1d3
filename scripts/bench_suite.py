"""Benchmark the whole experiment suite (experiments 1-5 + CMA-ES) for one seed.

    python scripts/bench_suite.py [--preset paper|quick] [--seed 0] [--workers 2] [--out DIR]

Prints the wall time of the suite and of every experiment.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from kgrl.experiments.suite import run_suite


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper", choices=["paper", "quick", "smoke"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_suite_"))
    res = run_suite(out, seeds=[args.seed], preset=args.preset, workers=args.workers, log=lambda *a: None)
    print(
        f"suite ({args.preset}, seed {args.seed}, {args.workers} workers): {res['meta']['wall_time_s']:.0f} s wall time"
    )
    for r in res["runs"]:
        print(f"  {r['method']:>12}: {r['job_time_s']:6.1f} s  ({r['status']})")
    print(f"report: {out}/report.md")
    return res


if __name__ == "__main__":
    main()
