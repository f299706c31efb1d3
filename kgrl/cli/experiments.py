"""``kgrl experiments``: all five experiments (+ CMA-ES) over seeds, a report and a table."""

from __future__ import annotations

from kgrl.cli.common import out_folder, positive_int, seed_int


def cmd_experiments(args) -> int:
    from kgrl.errors import ConfigError
    from kgrl.experiments.suite import Backend, Sweep, run_suite

    if args.smoke and args.quick:
        raise ConfigError("--smoke and --quick are two settings: give one")
    if args.address and args.backend != "ray":
        raise ConfigError("--address is a Ray cluster's: give it with --backend ray")
    preset = "smoke" if args.smoke else ("quick" if args.quick else "paper")
    sweep = Sweep(
        methods=args.methods,
        seeds=args.seeds,
        shapes=tuple(args.shapes) if args.shapes else ("",),
        preset=preset,
        profiles=tuple(args.demo_profiles),
    )
    res = run_suite(
        args.out, sweep, Backend(args.backend, args.address or "", args.workers), progress=not args.no_progress
    )
    n_fail = sum(r["status"] != "ok" for r in res["runs"])
    print(
        f"wrote {args.out}/report.md and metrics.json ({res['meta']['wall_time_s']:.0f} s"
        + (f"; {n_fail} run(s) failed, see the report" if n_fail else "")
        + ")"
    )
    return 1 if n_fail else 0


def register(sub, task_parent) -> None:
    from kgrl.experiments.suite import METHODS, PAPER_METHODS

    p = sub.add_parser("experiments", help="experiments 1-5 + CMA-ES over seeds: report.md, metrics.json")
    p.add_argument("--out", type=out_folder, required=True, help="output folder")
    p.add_argument("--seeds", type=seed_int, nargs="+", default=[0, 1, 2], help="seeds")
    p.add_argument(
        "--methods",
        nargs="+",
        default=list(PAPER_METHODS),
        choices=METHODS,
        help=f"methods (default: {' '.join(PAPER_METHODS)}; guided_phase: guided with the memory state)",
    )
    p.add_argument(
        "--shapes",
        nargs="*",
        default=None,
        help="strokes to sweep instead of the flower: suite shape names (`kgrl shapes`), "
        "'all' for the whole suite, or CSV/NPZ files",
    )
    p.add_argument(
        "--demo-profiles",
        nargs="+",
        default=["paper"],
        choices=["paper", "online", "offline"],
        help="demonstration profiles to sweep (kgrl.task.demos); 'paper' runs in the paper's "
        "setting (sampling by density alone, drawn from the demos' start), the others with "
        "the package defaults",
    )
    p.add_argument("--quick", action="store_true", help="a few minutes on 2 cores (tests, CI)")
    p.add_argument("--smoke", action="store_true", help="tiny budgets: checks the plumbing only")
    p.add_argument(
        "--backend", choices=["local", "ray"], default="local", help="local processes, or Ray (pip install 'kgrl[ray]')"
    )
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local one)")
    p.add_argument(
        "--workers", type=positive_int, default=2, help="parallel runs (local backend / local Ray; default %(default)s)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar over the runs")
    p.set_defaults(func=cmd_experiments)
