"""The shape sweep: every suite stroke × demonstration profile, guided vs knowledge only
(and naive with ``--naive``), paper scale; prints the cross-shape table and the wall time.

    python scripts/bench_shapes.py [--seeds 0 1 2] [--profiles online offline] [--naive]
                                   [--phase] [--shapes NAME ...] [--out DIR]

Target: the guided BC policy covers >= 0.97 of every stroke from its learned pen-down point
and closes every closed one, with one set of defaults. ``--phase`` adds the memory state
(``guided_phase``) beside the paper's position state, an ablation on the same seeds and
demonstrators.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from kgrl.experiments.report import shape_table
from kgrl.experiments.suite import run_suite


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--profiles", nargs="+", default=["online", "offline"])
    ap.add_argument("--naive", action="store_true", help="also run naive sampled RL")
    ap.add_argument("--phase", action="store_true", help="also run guided RL with the phase state")
    ap.add_argument("--shapes", nargs="+", default=["all"], help="suite shapes (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_shapes_"))
    methods = (["guided", "knowledge"] + (["naive"] if args.naive else [])
               + (["guided_phase"] if args.phase else []))
    res = run_suite(out, seeds=args.seeds, methods=methods, shapes=tuple(args.shapes), preset="paper",
                    workers=args.workers, log=lambda *a: None, profiles=tuple(args.profiles))
    print("\n".join(shape_table(res["summary"])))
    print(f"{len(res['runs'])} runs in {res['meta']['wall_time_s']:.0f} s; report: {out}/report.md")
    return res


if __name__ == "__main__":
    main()
