"""A run's options (``kgrl train``, ``kgrl demo``): the :class:`RunConfig` tree as command-line
options, and back.

Every section of the config is one prefix (:data:`kgrl.config.PREFIXES`); within it every
field path is an option (``rl.phase.radius`` → ``--rl-phase-radius``). Building a config from
the options is four steps: each section from its options on top of the base config
(:func:`kgrl.config.dataclass_from_args`), the run's own fields, the preset and the quick size,
and the one rule for what nothing reads (:func:`kgrl.config.check_given`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kgrl.cli.common import a_path, positive_int, seed_int
from kgrl.config import (
    PREFIXES,
    add_dataclass_args,
    check_methods,
    dataclass_from_args,
    get_path,
    option_name,
    refuse_unread,
    run_option,
    unread_given,
)
from kgrl.errors import ConfigError
from kgrl.experiments.presets import QUICK_EPOCHS, QUICK_ITERATIONS

RENAMED = {
    "--rl-history": "--rl-phase-history",
    "--rl-history-lag": "--rl-phase-history-lag",
    "--rl-skip-delay": "--rl-phase-skip-delay",
    "--rl-rescue": "--rl-phase-rescue",
    "--rl-tip-gamma1": "--rl-phase-tip",
    "--rl-loop-distance": "--rl-phase-tip-loop-distance",
    "--bc-hidden": "--bc-mlp-hidden",
    "--bc-n-freq": "--bc-fourier-n-freq",
    "--bc-n-centres": "--bc-rbf-n-centres",
    "--bc-n-phase": "--bc-phase-n-freq",
    "--bc-n-anchor": "--bc-phase-n-anchor",
    "--reg-enabled": "--reg",
}
"""Options of config version 1 and their names since version 2 (:mod:`kgrl.migrations`)."""


def renamed(argv: list[str]) -> None:
    """Refuse an option of :data:`RENAMED` by its new name (``--no-x`` too)."""
    for a in argv:
        name = a.split("=")[0]
        neg = name.startswith("--no-")
        old = "--" + name[5:] if neg else name
        if old in RENAMED:
            new = RENAMED[old]
            raise ConfigError(
                f"{name} is now {'--no-' + new[2:] if neg else new} (the options follow the config's tree)"
            )


def section_classes() -> dict:
    """``{section: config class}`` of a run's config, in its order."""
    from kgrl.knowledge import ConeConfig, KnowledgeConfig, SamplingConfig
    from kgrl.learn.bc_config import BCConfig
    from kgrl.learn.register import RegisterConfig
    from kgrl.learn.rl_config import RLConfig
    from kgrl.task import DemoConfig, EvalConfig, TaskConfig

    return {
        "task": TaskConfig,
        "demo": DemoConfig,
        "register": RegisterConfig,
        "knowledge": KnowledgeConfig,
        "sampling": SamplingConfig,
        "rl": RLConfig,
        "cone": ConeConfig,
        "bc": BCConfig,
        "eval": EvalConfig,
    }


def as_run_option(exc: ConfigError) -> ConfigError:
    """A :class:`RunConfig` error with its leading field path written as its option."""
    if exc.field is None or str(exc).startswith("--"):  # none, or already written as its option
        return exc
    msg, opt = str(exc), run_option(exc.field)
    text = opt + msg[len(exc.field) :] if msg.startswith(exc.field) else f"{opt}: {msg}"
    return ConfigError(text, field=exc.field)


def given_paths(args) -> set[str]:
    """The dotted config paths the command line gave (a section's options)."""
    from kgrl.config import walk

    out = set()
    for name, cls in section_classes().items():
        for dest, path, _, _ in walk(cls, PREFIXES[name]):
            if getattr(args, dest, None) is not None:
                out.add(f"{name}.{path}")
    if getattr(args, "reg", None) is not None:
        out.add("register")
    return out


def _sections(args, base, method: str) -> dict:
    """Each section of the config from its options on top of ``base``'s."""
    out = {}
    for name, cls in section_classes().items():
        have = getattr(base, name)
        if name == "register":
            out[name] = _register(args, have)
            continue
        extra = {}
        if name == "rl":
            extra = {"method": "naive" if method == "naive" else "guided"}
            if args.seed is not None:
                extra["seed"] = args.seed
        if name == "knowledge" and getattr(args, "closed", None) is not None and args.k_closed is None:
            extra["closed"] = "yes" if args.closed else "no"  # --closed/--no-closed: learned as one
        out[name] = dataclass_from_args(cls, args, PREFIXES[name], have, **extra)
    return out


def _register(args, have):
    """The registration: off with ``--no-reg``; from its options on top of ``have``."""
    from kgrl.learn.register import RegisterConfig

    given = [option_name("", d) for d in sorted(vars(args)) if d.startswith("reg_") and getattr(args, d) is not None]
    if args.reg is False:
        if given:
            raise ConfigError(f"{given[0]} is read only by guided RL's registration, and --no-reg turns it off")
        return None
    if have is None and (args.reg or given):
        have = RegisterConfig()
    return None if have is None else dataclass_from_args(RegisterConfig, args, PREFIXES["register"], have)


def _record_at(args, base, resumed: bool, iterations: int) -> tuple[int, ...]:
    from kgrl.experiments.run import RunConfig

    if args.record_at:
        return tuple(args.record_at)
    if resumed and args.rl_iterations is None and not args.quick:
        return base.record_at
    return tuple(sorted({min(i, iterations) for i in RunConfig().record_at}))


def run_config_from_args(args, base=None, method: str | None = None):
    """A :class:`kgrl.experiments.run.RunConfig` from the options of ``kgrl train``/``kgrl demo``.

    Options the user did not give keep ``base``'s values (a resumed run's config), or the
    defaults for a new run. A value out of range, or an option nothing in the final config
    reads, is refused naming the option."""
    from kgrl.cli.knowledge import generated_only
    from kgrl.experiments import presets
    from kgrl.experiments.run import RunConfig

    resumed, base = base is not None, base or RunConfig()
    method = method or getattr(args, "method", None) or base.method
    generated_only(args, str(args.demos) if getattr(args, "demos", None) else base.demos_path)
    if method == "knowledge" and args.record_at:
        raise ConfigError(
            "--record-at with --method knowledge: it records RL iterations, and the knowledge policy alone has "
            "none; drop it",
            field="record_at",
        )
    given = given_paths(args)
    preset = getattr(args, "preset", None)
    try:
        sections = _sections(args, base, method)
        if args.quick:
            sections = presets.quick(sections, keep=tuple(given))
        if preset == "paper":
            refuse_pinned(given)
        cfg = RunConfig(
            method=method,
            seed=base.seed if args.seed is None else args.seed,
            record_at=_record_at(args, base, resumed, get_path(sections["rl"], "iterations")),
            bc_styles=tuple(args.bc_styles) if args.bc_styles else base.bc_styles,
            demos_path=str(args.demos) if args.demos else base.demos_path,
            standard_path=_standard(args, base),
            standard_closed=(
                base.standard_closed if getattr(args, "closed", None) is None else "yes" if args.closed else "no"
            ),
            **sections,
        )
        if preset:
            cfg = presets.apply(cfg, preset, keep=tuple(given))
        unread = []
        for name in section_classes():
            section = getattr(cfg, name)
            if section is not None:
                unread += unread_given(section, args, PREFIXES[name], f"{name}.", method)
        refuse_unread(unread)
        if getattr(args, "reg", None) and cfg.register is None:
            raise ConfigError(f"--reg: the registration is read by guided RL only, and the method is {method!r}")
        return cfg
    except ConfigError as exc:
        raise as_run_option(exc) from None


def refuse_pinned(given: set[str]) -> None:
    """``--preset paper`` sets :data:`PAPER_PINS`; an option of one (or of a sub-config it
    turns off) given on the command line would be overwritten unread, so it is refused."""
    from kgrl.experiments.presets import PAPER_PINS

    for path, value in PAPER_PINS.items():
        hit = sorted(g for g in given if g == path or g.startswith(path + "."))
        if hit:
            shown = "off" if value is None else str(value).lower() if isinstance(value, bool) else value
            raise ConfigError(
                f"{run_option(hit[0])} with --preset paper: the paper's setting sets {path} ({shown}); "
                "drop one of them",
                field=hit[0],
            )


def _standard(args, base) -> str:
    if args.standard is None:
        return base.standard_path
    if not str(args.standard).strip():
        raise ConfigError("--standard '': name a suite shape or a CSV/NPZ file (omit it for the flower)")
    return str(args.standard)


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

    from kgrl.config import wrong_type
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
    cfg = RunConfig.from_dict(data, str(path))
    try:  # a field the file sets that its method never reads (a run folder's config sets none)
        check_methods(cfg.rl, cfg.method, "rl.")
        check_methods(cfg.cone, cfg.method, "cone.")
    except ConfigError as exc:
        raise ConfigError(f"--config {path}: {exc}", field=exc.field) from None
    return cfg


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Every option of a run: its own, then one group per config section."""
    from kgrl.cli.knowledge import add_demo_source
    from kgrl.experiments.run import RunConfig

    d = RunConfig()
    p.add_argument(
        "--seed", type=seed_int, default=None, help=f"seed of every random draw of RL and BC (default {d.seed})"
    )
    p.add_argument(
        "--config",
        type=a_path,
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
        help=f"a quick setting: at most {QUICK_ITERATIONS} iterations, {QUICK_EPOCHS} BC epochs "
        "(sizes given on the command line are kept)",
    )
    p.add_argument(
        "--record-at",
        type=positive_int,
        nargs="+",
        default=None,
        help=f"iterations with a full evaluation (default {' '.join(map(str, d.record_at))}, capped at the run's iterations)",
    )
    p.add_argument(
        "--bc-styles",
        nargs="+",
        default=None,
        help=f"network styles to clone into; the first is the run's 'bc' result (default: {' '.join(d.bc_styles)})",
    )
    add_demo_source(p)
    classes = section_classes()
    p.add_argument(
        "--reg",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="guided RL learns where the demonstrations lie before the knowledge (default: on)"
        if _show("reg")
        else argparse.SUPPRESS,
    )
    skip = {"rl": ("method", "seed"), "bc": ("style", "seed")}
    for name, cls in classes.items():
        if name not in ("task", "demo"):  # the task's options come with every subcommand's parent
            add_dataclass_args(p, cls, prefix=PREFIXES[name], skip=skip.get(name, ()))


def _show(dest: str) -> bool:
    from kgrl import config

    return config.SHOW_ALL or dest in config.COMMON


__all__ = ["add_run_options", "config_for", "read_config_file", "renamed", "run_config_from_args", "run_option"]
