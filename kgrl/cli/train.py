"""``kgrl train``: one run of guided / naive sampled RL or the knowledge policy alone."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from kgrl.cli.common import nonneg_int, out_folder, positive_int
from kgrl.config import PREFIXES, add_dataclass_args, dataclass_from_args, option_name, wrong_type
from kgrl.errors import ConfigError
from kgrl.experiments.presets import QUICK_EPOCHS, QUICK_ITERATIONS
from kgrl.learn.bc_config import REPAIR_FIELDS


def run_config_from_args(args, base=None, method: str | None = None):
    """A :class:`kgrl.experiments.run.RunConfig` from the options of ``kgrl train``/``kgrl demo``.

    Options the user did not give keep ``base``'s values (a resumed run's config), or the
    defaults for a new run.
    """
    from kgrl.experiments.run import RunConfig
    from kgrl.knowledge import ConeConfig, SamplingConfig
    from kgrl.learn.bc_config import BCConfig
    from kgrl.learn.register import RegisterConfig
    from kgrl.learn.rl_config import RLConfig
    from kgrl.task import DemoConfig, EvalConfig, TaskConfig

    resumed, base = base is not None, base or RunConfig()
    method = method or getattr(args, "method", None) or base.method
    seed = base.seed if args.seed is None else args.seed
    rl = dataclass_from_args(
        RLConfig,
        args,
        prefix=PREFIXES["rl"],
        base=base.rl,
        method="naive" if method == "naive" else "guided",
        seed=base.rl.seed if args.seed is None else args.seed,
    )
    bc = dataclass_from_args(BCConfig, args, prefix=PREFIXES["bc"], base=base.bc)
    if args.quick:
        from kgrl.experiments.presets import quick

        rl, bc = quick(rl, bc)
    if args.record_at:
        record = tuple(args.record_at)
    elif resumed and args.rl_iterations is None and not args.quick:
        record = base.record_at
    else:
        record = tuple(sorted({min(i, rl.iterations) for i in RunConfig().record_at}))
    from kgrl.cli.knowledge import generated_only

    generated_only(args, str(args.demos) if getattr(args, "demos", None) else base.demos_path)
    if method in ("knowledge", "naive"):
        _refuse_unread(args, method)
    try:
        cfg = RunConfig(
            method=method,
            seed=seed,
            record_at=record,
            bc_styles=tuple(args.bc_styles) if args.bc_styles else base.bc_styles,
            demos_path=str(args.demos) if args.demos else base.demos_path,
            standard_path=_standard(args, base),
            standard_closed=(
                base.standard_closed if getattr(args, "closed", None) is None else "yes" if args.closed else "no"
            ),
            task=dataclass_from_args(TaskConfig, args, prefix=PREFIXES["task"], base=base.task),
            demo=dataclass_from_args(DemoConfig, args, prefix=PREFIXES["demo"], base=base.demo),
            register=dataclass_from_args(RegisterConfig, args, prefix=PREFIXES["register"], base=base.register),
            knowledge=_knowledge(args, base.knowledge),
            sampling=dataclass_from_args(SamplingConfig, args, prefix=PREFIXES["sampling"], base=base.sampling),
            rl=rl,
            cone=dataclass_from_args(ConeConfig, args, prefix=PREFIXES["cone"], base=base.cone),
            bc=bc,
            eval=dataclass_from_args(EvalConfig, args, prefix=PREFIXES["eval"], base=base.eval),
        )
        if getattr(args, "preset", None):
            from kgrl.experiments import presets

            if args.preset == "paper":
                _refuse_pinned(args, presets.PAPER_PINS)
            given = tuple(k for k in presets.PAPER_SIZES if _given(args, k))
            try:
                cfg = presets.apply(cfg, args.preset, keep=given)
                if args.quick:  # the quick size still bounds the preset's
                    cfg = replace(cfg, **dict(zip(("rl", "bc"), presets.quick(cfg.rl, cfg.bc))))
            except ConfigError as exc:  # a knowledge option the paper's target does not read
                if exc.field and getattr(args, PREFIXES["knowledge"] + exc.field, None) is not None:
                    raise ConfigError(
                        f"{option_name(PREFIXES['knowledge'], exc.field)} with --preset paper: the "
                        f"paper's target ('stage') does not read it",
                        field=exc.field,
                    ) from None
                if exc.field in REPAIR_FIELDS and getattr(args, PREFIXES["bc"] + exc.field, None) is not None:
                    raise ConfigError(
                        f"{option_name(PREFIXES['bc'], exc.field)} with --preset paper: the paper's "
                        "behaviour cloning fits once (repair_rounds 0), so nothing reads it; "
                        "drop it",
                        field=exc.field,
                    ) from None
                raise
        return cfg
    except ConfigError as exc:
        if exc.field in ("record_at", "bc_styles", "seed"):  # RunConfig's own fields
            msg = str(exc).removeprefix(exc.field).lstrip(": ")
            raise ConfigError(f"{option_name('', exc.field)} {msg}", field=exc.field) from None
        for sec in ("bc", "register"):  # a field RunConfig checks
            sub, prefix = sec + ".", PREFIXES[sec]
            if exc.field and exc.field.startswith(sub):
                msg = str(exc).removeprefix(exc.field).lstrip(": ")
                raise ConfigError(f"{option_name(prefix, exc.field[len(sub) :])} {msg}", field=exc.field) from None
        raise


def _refuse_pinned(args, pins: dict) -> None:
    """``--preset paper`` sets ``pins``; an option of one given on the command line would be
    overwritten unread, so it is refused."""
    for key, value in pins.items():
        if _given(args, key):
            sec, name = key.split(".")
            shown = str(value).lower() if isinstance(value, bool) else value
            raise ConfigError(
                f"{option_name(PREFIXES[sec], name)} with --preset paper: the paper's "
                f"setting sets it ({shown}); drop one of them",
                field=PREFIXES[sec] + name,
            )


def _refuse_unread(args, method: str) -> None:
    """An option the method does not read is refused, not ignored. ``--method knowledge``
    draws the knowledge policy and clones it: it runs no RL, so an RL learner's option, a
    cone's or ``--record-at`` is refused. ``--method naive`` has no stages, no
    demonstrations' start and no knowledge action: the guided-only options, the phase
    state's (:func:`kgrl.learn.rl_config.unread_by`) and the cone's angle are refused."""
    from dataclasses import fields

    from kgrl.knowledge import ConeConfig
    from kgrl.learn.rl_config import unread_by

    keys = [f"rl.{n}" for n in unread_by(method)]
    if method == "knowledge":
        keys += [f"cone.{f.name}" for f in fields(ConeConfig)]
        why = "the knowledge policy alone runs no RL"
    else:
        keys += ["cone.theta_guide"]
        why = "naive RL has no stages, no demonstrations' start and no knowledge action"
    given = [k.split(".") for k in keys if _given(args, k)]
    if given:
        names = ", ".join(option_name(PREFIXES[sec], name) for sec, name in given)
        them = "them" if len(given) > 1 else "it"
        raise ConfigError(
            f"{names} with --method {method}: {why}, so nothing reads {them}; drop {them}",
            field=PREFIXES[given[0][0]] + given[0][1],
        )
    if method == "knowledge" and args.record_at:
        raise ConfigError(
            "--record-at with --method knowledge: it records RL iterations, and "
            "the knowledge policy alone has none; drop it",
            field="record_at",
        )


def _given(args, key: str) -> bool:
    """Whether the command line gave the option of ``key`` (``"section.field"``)."""
    sec, name = key.split(".")
    return getattr(args, PREFIXES[sec] + name, None) is not None


def _standard(args, base) -> str:
    if args.standard is None:
        return base.standard_path
    if not str(args.standard).strip():
        raise ConfigError("--standard '': name a suite shape or a CSV/NPZ file (omit it for the flower)")
    return str(args.standard)


def _knowledge(args, base):
    """The knowledge options; a stroke declared closed or open (``--closed``/``--no-closed``)
    is learned as one, unless ``--k-closed`` says otherwise."""
    from kgrl.knowledge import KnowledgeConfig

    extra = {}
    if getattr(args, "closed", None) is not None and getattr(args, "k_closed", None) is None:
        extra["closed"] = "yes" if args.closed else "no"
    return dataclass_from_args(KnowledgeConfig, args, prefix=PREFIXES["knowledge"], base=base, **extra)


def config_for(args, out: Path, resume: bool):
    """The run config for ``out``: on resume, the options given on top of the run's own."""
    from kgrl.experiments.run import RunConfig
    from kgrl.io import read_json

    f = Path(out) / "config.json"
    base = RunConfig.from_dict(read_json(f), str(f)) if resume and f.exists() else None
    if getattr(args, "config", None) is not None:
        if base is not None:
            raise ConfigError("--config with --resume: a resumed run keeps its own config.json")
        base = read_config_file(args.config)
    return run_config_from_args(args, base)


def read_config_file(path: Path):
    """A :class:`RunConfig` from ``--config FILE``: a run folder's ``config.json`` (or the
    folder itself), or the same fields in TOML — any field left out keeps its default."""
    import tomllib

    from kgrl.errors import RunFolderError
    from kgrl.experiments.run import RunConfig
    from kgrl.io import read_json

    path = Path(path)
    if path.is_dir():
        path = path / "config.json"
    if not path.is_file():
        raise RunFolderError(f"--config {path}: no such file")
    if path.suffix.lower() == ".toml":
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise RunFolderError(f"--config {path}: not valid TOML ({exc})") from None
    elif path.suffix.lower() == ".json":
        data = read_json(path)
    else:
        raise RunFolderError(f"--config {path}: expected a .toml or .json file (a run's config.json)")
    if isinstance(data, dict) and "record_at" not in data:  # capped at the run's iterations
        it = (data.get("rl") or {}).get("iterations") if isinstance(data.get("rl"), dict) else None
        if wrong_type(int, it) is None and it > 0:
            data = {**data, "record_at": sorted({min(i, int(it)) for i in RunConfig().record_at})}
    return RunConfig.from_dict(data, str(path))


def add_run_options(p: argparse.ArgumentParser) -> None:
    from kgrl.cli.knowledge import add_demo_source
    from kgrl.experiments.run import RunConfig
    from kgrl.knowledge.cones import ConeConfig
    from kgrl.knowledge.extract import KnowledgeConfig
    from kgrl.knowledge.sampling import SamplingConfig
    from kgrl.learn.bc_config import BCConfig
    from kgrl.learn.register import RegisterConfig
    from kgrl.learn.rl_config import RLConfig
    from kgrl.task.evaluate import EvalConfig

    d = RunConfig()
    p.add_argument(
        "--seed", type=nonneg_int, default=None, help=f"seed of every random draw of RL and BC (default {d.seed})"
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="start from a config: a run folder's config.json (or the folder) to repeat "
        "that run, or the same fields in TOML; options given here apply on top",
    )
    p.add_argument(
        "--preset",
        choices=["default", "paper"],
        default=None,
        help="paper: exactly the paper's setting (sampling by density alone, fixed "
        "sample states, the drawing from the demos' start, the position state, no "
        "registration, eq. 6's target over the next stage); an option it sets is "
        "refused with it; default: the package's defaults",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"a quick setting: at most {QUICK_ITERATIONS} iterations, {QUICK_EPOCHS} BC epochs",
    )
    p.add_argument(
        "--record-at",
        type=positive_int,
        nargs="+",
        default=None,
        help="iterations with a full evaluation (default "
        f"{' '.join(map(str, d.record_at))}, capped at the run's iterations)",
    )
    p.add_argument(
        "--bc-styles",
        nargs="+",
        default=None,
        help=f"network styles to clone into; the first is the run's 'bc' result (default: {' '.join(d.bc_styles)})",
    )
    add_demo_source(p)
    add_dataclass_args(p, RegisterConfig, prefix=PREFIXES["register"])
    add_dataclass_args(p, RLConfig, prefix=PREFIXES["rl"], skip=("method", "seed"))
    add_dataclass_args(p, ConeConfig, prefix=PREFIXES["cone"])
    add_dataclass_args(p, KnowledgeConfig, prefix=PREFIXES["knowledge"])
    add_dataclass_args(p, SamplingConfig, prefix=PREFIXES["sampling"])
    add_dataclass_args(p, BCConfig, prefix=PREFIXES["bc"], skip=("style", "seed"))
    add_dataclass_args(p, EvalConfig, prefix=PREFIXES["eval"])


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

    print(f"  sampled policy: mean return {f['mean_return']:.0f}; {drawn(f)}")
    print(f"  BC ({b['style']}): mean return {b['mean_return']:.0f}; {drawn(b)}")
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
    from kgrl.experiments.drawing import learn_drawing
    from kgrl.task.drawing import DrawingConfig, read_drawing

    if args.standard is not None or getattr(args, "closed", None) is not None:
        raise ConfigError("--standard/--closed: a --drawing gives every stroke's standard trajectory")
    if args.backend not in (None, "local", "ray"):
        raise ConfigError(f"--backend {args.backend}: choose local or ray")
    if args.address and args.backend != "ray":
        raise ConfigError("--address: the Ray cluster's address, only with --backend ray")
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
        drawing_path(args.drawing),
        fit,
        demos=args.demos,
        resume=args.resume,
        backend=args.backend or "local",
        address=args.address or "",
        workers=2 if args.workers is None else args.workers,
        progress=not args.no_progress,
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
