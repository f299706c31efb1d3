"""``kgrl train``: one run of guided / naive sampled RL or the knowledge policy alone."""

from __future__ import annotations

from pathlib import Path

from kgrl.cli.common import out_folder, positive_int
from kgrl.cli.run_options import add_run_options, config_for, run_config_from_args
from kgrl.config import add_dataclass_args, dataclass_from_args, option_name
from kgrl.errors import ConfigError


def print_summary(m: dict, out) -> None:
    f, b = m["final"], m["bc"]
    print(f"{m['method']} run in {out} ({m.get('state', 'position')} state): {m['wall_time_s']:.1f} s")

    def drawn(e: dict) -> str:  # the drawing from its pen-down point (EvalConfig.start_radius)
        off = e.get("start_offset", 0.0)
        where = f"pen down {off:.0f} units from the demos' start" if off > 0.5 else "from the demos' start"
        out = f"{where}: return {e['start_return']:.0f}, coverage {e['coverage']:.3f}, closed {e['closed']}"
        d = e.get("from_demos_start")
        if d and off > 0.5:
            out += f" (from the demos' start: coverage {d['coverage']:.3f}, closed {d['closed']})"
        return out

    def line(e: dict) -> str:  # what the arm draws: to the learned stop, smoothed
        d = e.get("drawn")
        if not d:
            return ""
        hand = m["demos"].get("wobble")
        return (
            f"\n    drawn to its learned stop (step {d['steps']}): coverage {d['coverage']:.3f}, precision "
            f"{d['precision']:.3f}, stray {d['stray_length']:.0f} units, {d['length_ratio']:.2f}x the stroke's "
            f"length, wobble {d['wobble']:.2f}" + (f" (the demonstrations' {hand:.2f})" if hand is not None else "")
        )

    print(f"  sampled policy: mean return {f['mean_return']:.0f}; {drawn(f)}{line(f)}")
    print(f"  BC ({b['style']}): mean return {b['mean_return']:.0f}; {drawn(b)}{line(b)}")
    print(
        f"  reference (tracing the standard trajectory) {m['reference_score']:.0f}; "
        f"demonstrations {m['demos']['mean_return']:.0f}; knowledge only "
        f"{m['knowledge_only']['mean_return']:.0f}"
    )


def cmd_train(args) -> int:
    from kgrl.experiments.training import train

    if args.drawing is not None:
        return cmd_train_drawing(args)
    if args.resume and (Path(args.out) / "drawing.json").is_file():
        raise ConfigError(f"--resume --out {args.out}: a drawing run; resume it with `{drawing_resume(args)}`")
    from kgrl.task.drawing import DrawingConfig

    given = [o for o in ("workers", "backend", "address") if getattr(args, o) is not None]
    given += [
        option_name("drawing_", f)
        for f in DrawingConfig.__dataclass_fields__
        if getattr(args, "drawing_" + f, None) is not None
    ]
    if given:
        raise ConfigError(
            f"{', '.join(o if o.startswith('--') else '--' + o for o in given)}: "
            "for the strokes of a --drawing; give --drawing FILE"
        )
    cfg = config_for(args, args.out, args.resume)
    m = train(args.out, cfg, resume=args.resume, progress=not args.no_progress)
    print_summary(m, args.out)
    return 0


def cmd_train_drawing(args) -> int:
    """``kgrl train --drawing FILE``: every stroke a run (kgrl.experiments.drawing)."""
    from kgrl.experiments.drawing import DrawingFile, learn_drawing
    from kgrl.experiments.scheduler import Backend
    from kgrl.task.drawing import DrawingConfig, read_drawing

    if args.standard is not None or getattr(args, "closed", None) is not None:
        raise ConfigError("--standard/--closed: a --drawing gives every stroke's standard trajectory")
    if args.backend not in (None, "local", "ray"):
        raise ConfigError(f"--backend {args.backend}: choose local or ray")
    if args.address and args.backend != "ray":
        raise ConfigError("--address: the Ray cluster's address, only with --backend ray")
    from kgrl.record.drawing import recording_demos

    if args.demos is None:  # a folder recorded by `kgrl record --drawing` is its own --demos
        args.demos = recording_demos(args.drawing)
    f = Path(args.out) / "drawing.json"
    args.resume_hint = lambda: _drawing_hint(args)  # what kgrl.cli prints on Ctrl-C / SIGTERM
    if args.resume and f.is_file() and args.config is not None:
        raise ConfigError("--config with --resume: a resumed drawing keeps its own config (drawing.json)")
    base = config_for(args, Path(args.out) / "_base", False)
    fit = dataclass_from_args(DrawingConfig, args, prefix="drawing_")
    if args.resume and f.is_file():  # the drawing's own configs, the options given on top
        from kgrl.config import dataclass_from_dict
        from kgrl.experiments.run import RunConfig
        from kgrl.io import read_json

        d = read_json(f, dict)
        base = run_config_from_args(args, RunConfig.from_dict(d.get("config", {}), str(f)))
        fit = dataclass_from_args(
            DrawingConfig,
            args,
            prefix="drawing_",
            base=dataclass_from_dict(DrawingConfig, d.get("drawing", {}), str(f)),
        )
    strokes = read_drawing(args.drawing, base.task, fit)
    from kgrl.task.drawing import drawing_path

    rec = learn_drawing(
        args.out,
        strokes,
        base,
        DrawingFile(drawing_path(args.drawing), fit),
        demos=args.demos,
        resume=args.resume,
        progress=not args.no_progress,
        backend=Backend(args.backend or "local", args.address or "", 2 if args.workers is None else args.workers),
    )
    print(f"drawing run in {args.out}: {len(strokes)} strokes, order {rec['order']}")
    for s, r in zip(rec["strokes"], rec["results"]):
        print(
            f"  {s['folder']}: {s['length']:.0f} units, {'closed' if s['closed'] else 'open'}; "
            f"{r.get('state', 'position')} state; BC coverage {r.get('bc_coverage', float('nan')):.3f}"
        )
    print(f"draw it: kgrl draw --policy {args.out} --out DRAW_DIR")
    return 0


def _drawing_hint(args) -> str:
    """How to pick an interrupted ``kgrl train --drawing`` up again."""
    if not (Path(args.out) / "drawing.json").is_file():
        return "no stroke had begun: run the same command again"
    return f"finished strokes are kept, the others resume from their last completed iteration: `{drawing_resume(args)}`"


def drawing_resume(args) -> str:
    """The command that resumes the drawing run of ``args`` (its drawing read from the file
    ``drawing.json`` names when ``args`` gives none); the drawing's options are in its
    drawing.json, the demonstrations folder and the scheduler's are repeated."""
    import shlex

    spec = args.drawing
    if spec is None:
        from kgrl.io import read_json

        spec = read_json(Path(args.out) / "drawing.json", dict).get("source", "DRAWING")
    cmd = ["kgrl", "train", "--drawing", str(spec), "--resume", "--out", str(args.out)]
    if getattr(args, "demos", None):
        cmd += ["--demos", str(args.demos)]
    for opt in ("workers", "backend", "address"):
        if getattr(args, opt, None) is not None:
            cmd += [f"--{opt}", str(getattr(args, opt))]
    return shlex.join(cmd)


def register(sub, task_parent) -> None:
    p = sub.add_parser(
        "train", parents=[task_parent], help="sampled-state RL (guided | naive) or knowledge only, then BC"
    )
    p.add_argument(
        "--method",
        choices=["guided", "naive", "knowledge"],
        default=None,
        help="experiment 1 (guided, the default), 2 (naive) or 5 (knowledge only)",
    )
    p.add_argument("--out", type=out_folder, required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from kgrl.task.drawing import examples

    p.add_argument(
        "--drawing",
        default=None,
        metavar="FILE",
        help="learn a drawing of several strokes: an SVG file, a shipped drawing's name "
        f"({', '.join(examples())}), or a folder with one "
        "standard CSV per stroke; each stroke is a run of its own in --out (with "
        "--demos: a demonstrations folder per stroke, named like the stroke)",
    )
    p.add_argument(
        "--workers", type=positive_int, default=None, help="strokes of a --drawing learned at a time (default 2)"
    )
    p.add_argument(
        "--backend", choices=["local", "ray"], default=None, help="where a --drawing's strokes run (default local)"
    )
    p.add_argument("--address", default=None, help="Ray cluster address (--backend ray)")
    from kgrl.task.drawing import DrawingConfig

    add_dataclass_args(p, DrawingConfig, prefix="drawing_")
    add_run_options(p)
    p.set_defaults(func=cmd_train)
