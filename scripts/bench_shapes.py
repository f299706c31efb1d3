"""The shape sweep: every suite stroke × demonstration profile, guided vs knowledge only
(and naive with ``--naive``), paper scale; prints the cross-shape table and the wall time.

    python scripts/bench_shapes.py [--seeds 0 1 2] [--profiles online offline] [--naive]
                                   [--phase] [--shapes NAME ...] [--out DIR]
                                   [--rl-state auto] [--rl-phase-skip-delay] [--rl-FIELD VALUE ...]
                                   [--json FILE] [--smoke]

Target: the guided BC policy covers >= 0.97 of every stroke from its learned pen-down point
and closes every closed one, with one set of defaults. ``--phase`` adds the memory state
(``guided_phase``) beside the paper's position state, an ablation on the same seeds and
demonstrators. ``--rl-*`` (any :class:`kgrl.learn.rl_config.RLConfig` field, spelled as
``kgrl train``'s ``--help-all`` lists it) sets that option in every run: ``--rl-state auto``
runs the guided method with the package's default state, as ``kgrl train`` does.
``--smoke``: the suite's smoke sizes (3 iterations, 30 BC epochs) on the short ``tick``,
seed 0, the online demonstrator.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import _smoke

from kgrl.config import PREFIXES, add_dataclass_args, walk
from kgrl.errors import KgrlError
from kgrl.experiments.report import line_table, run_facts, shape_table
from kgrl.experiments.suite import Backend, Sweep, run_suite
from kgrl.learn.rl_config import RLConfig


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=None, help="default 0 1 2; --smoke 0")
    ap.add_argument("--profiles", nargs="+", default=None, help="default online offline; --smoke online")
    ap.add_argument("--naive", action="store_true", help="also run naive sampled RL")
    ap.add_argument("--phase", action="store_true", help="also run guided RL with the phase state")
    ap.add_argument(
        "--methods",
        nargs="+",
        default=None,
        help="the methods to run, instead of guided + knowledge (+ --naive, --phase)",
    )
    ap.add_argument("--shapes", nargs="+", default=None, help="suite shapes (default: all; --smoke tick)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="write the suite's summary to this JSON file")
    _smoke.add_smoke(ap)
    add_dataclass_args(ap, RLConfig, prefix=PREFIXES["rl"], skip=("method", "seed"))
    args = ap.parse_args(argv)
    _smoke.sizes(args, seeds=([0, 1, 2], [0]), profiles=(["online", "offline"], ["online"]), shapes=(["all"], ["tick"]))
    _smoke.outputs(args, "bench_shapes")
    rl = {  # the sweep's RL options by their config path (rl.phase.skip_delay: "phase.skip_delay")
        path: tuple(v) if isinstance(v, list) else v
        for dest, path, _, _ in walk(RLConfig, PREFIXES["rl"])
        if (v := getattr(args, dest, None)) is not None
    }
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_shapes_"))
    methods = args.methods or (
        ["guided", "knowledge"] + (["naive"] if args.naive else []) + (["guided_phase"] if args.phase else [])
    )
    try:
        sweep = Sweep(
            methods=methods,
            seeds=args.seeds,
            shapes=tuple(args.shapes),
            preset="smoke" if args.smoke else "paper",
            profiles=tuple(args.profiles),
            rl=rl,
        )
        res = run_suite(out, sweep, Backend(workers=args.workers))
    except KgrlError as exc:  # a bad option or shape file: its message, not a traceback
        ap.error(str(exc))
    facts = run_facts(out, res["runs"])
    print("\n".join(shape_table(res["summary"], facts) + line_table(res["summary"], facts)))
    print(f"{len(res['runs'])} runs in {res['meta']['wall_time_s']:.0f} s; report: {out}/report.md")
    _smoke.write(args.json, {"summary": res["summary"], "meta": res["meta"], "runs": res["runs"]})
    return res


if __name__ == "__main__":
    main()
