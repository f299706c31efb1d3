"""Benchmark the whole experiment suite (experiments 1-5 + CMA-ES) for one seed.

    python scripts/bench_suite.py [--preset paper|quick] [--seed 0] [--workers 2] [--out DIR]
                                  [--methods M ...] [--json FILE] [--smoke]

Prints the wall time of the suite and of every experiment. ``--smoke``: the suite's smoke
sizes, guided RL and CMA-ES only.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import _smoke

from kgrl.experiments.suite import PAPER_METHODS, Backend, Sweep, run_suite


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default=None, choices=["paper", "quick", "smoke"], help="default paper; --smoke smoke")
    ap.add_argument("--methods", nargs="+", default=None, help="default: all; --smoke guided cmaes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="write the runs' times to this JSON file")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.sizes(args, preset=("paper", "smoke"), methods=(list(PAPER_METHODS), ["guided", "cmaes"]))
    _smoke.outputs(args, "bench_suite")
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_suite_"))
    res = run_suite(
        out, Sweep(methods=args.methods, seeds=[args.seed], preset=args.preset), Backend(workers=args.workers)
    )
    print(
        f"suite ({args.preset}, seed {args.seed}, {args.workers} workers): {res['meta']['wall_time_s']:.0f} s wall time"
    )
    for r in res["runs"]:
        print(f"  {r['method']:>12}: {r['job_time_s']:6.1f} s  ({r['status']})")
    print(f"report: {out}/report.md")
    _smoke.write(args.json, {"meta": res["meta"], "runs": res["runs"]})
    return res


if __name__ == "__main__":
    main()
