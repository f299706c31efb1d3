"""Config dataclasses ↔ command-line options (CleanRL style: ``--help`` is always true).

Each field's help text is the docstring written under it in the dataclass source.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import textwrap
import typing

from kgrl.errors import ConfigError


def require(obj, rule: str, *names: str) -> None:
    """Check fields of a config dataclass in ``__post_init__``; raise a :class:`ConfigError`
    naming the field, the rule and the value.

    Rules: ``"positive"`` (> 0), ``"non_negative"`` (>= 0), ``"at_least_one"`` (>= 1),
    ``"fraction"`` (in [0, 1]). NaN and ±inf fail every rule (no size, count or weight of the
    method is infinite).
    """
    import math

    tests = {
        "positive": (lambda v: v > 0, "> 0"),
        "non_negative": (lambda v: v >= 0, ">= 0"),
        "at_least_one": (lambda v: v >= 1, ">= 1"),
        "fraction": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    }
    ok, text = tests[rule]
    for n in names:
        v = getattr(obj, n)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not ok(v):
            raise ConfigError(f"{n} must be {text} and finite, got {v!r}", field=n)


def defaults(cls, names) -> dict:
    """``{name: default}`` of the named fields of config dataclass ``cls``."""
    return {n: cls.__dataclass_fields__[n].default for n in names}


PREFIXES = {
    "task": "task_",
    "demo": "demo_",
    "register": "reg_",
    "knowledge": "k_",
    "sampling": "s_",
    "rl": "rl_",
    "cone": "cone_",
    "bc": "bc_",
    "eval": "eval_",
}
"""The command-line prefix of each section of a run's config (``--rl-iterations`` is
``rl.iterations``): the one table the commands build their options from."""


def option_name(prefix: str, field: str) -> str:
    """The command-line option of a dataclass field: ``("bc_", "epochs")`` → ``--bc-epochs``."""
    return "--" + (prefix + field).replace("_", "-")


def options_given(args, prefix: str, skip: tuple[str, ...] = ()) -> list[str]:
    """The options of the parsed ``args`` whose destination starts with ``prefix`` (but is not
    in ``skip``) that the command line set — their default is None — as spelled there."""
    return [
        option_name("", k)
        for k, v in sorted(vars(args).items())
        if k.startswith(prefix) and k not in skip and v is not None
    ]


@functools.cache
def field_docs(cls) -> dict[str, str]:
    """``{field: docstring}`` read from the class source (attribute docstrings)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


COMMON = frozenset(
    {
        "rl_iterations",
        "rl_state",
        "demo_profile",
        "demo_n_demos",
        "eval_start_radius",
        "task_episode_steps",
        "bc_epochs",
        "paper_center",
        "paper_width",
        "paper_yaw",
        "motion_draw_speed",
        "pen_length",
        "speed",
        "approach",
        "max_tracking_error",
        "disturb_seed",
        "loop_gate_mm",
    }
)
"""The dataclass options ``--help`` lists (the ones a user changes); ``--help-all`` lists all."""
SHOW_ALL = False
"""Set by ``kgrl ... --help-all``: every dataclass option in the help."""


def add_dataclass_args(parser: argparse.ArgumentParser, cls, prefix: str = "", skip: tuple[str, ...] = ()) -> None:
    """Add one ``--{prefix}{field}`` option per field of ``cls`` (defaults from the class).
    Only the :data:`COMMON` ones are listed by ``--help`` (all by ``--help-all``); every one
    is accepted."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    group = parser.add_argument_group(f"{cls.__name__} ({cls.__module__})")
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        typ = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        flag = option_name(prefix, f.name)
        help_ = f"{docs.get(f.name, '')} (default: {default})".replace("%", "%%")  # argparse formats %
        if not SHOW_ALL and prefix + f.name not in COMMON:
            help_ = argparse.SUPPRESS
        if typ is bool:
            group.add_argument(
                flag, dest=prefix + f.name, default=None, action=argparse.BooleanOptionalAction, help=help_
            )
        elif typ in (int, float, str):
            group.add_argument(flag, dest=prefix + f.name, type=typ, default=None, help=help_)
        elif typing.get_origin(typ) is tuple:
            group.add_argument(flag, dest=prefix + f.name, type=float, nargs="+", default=None, help=help_)


def dataclass_from_args(cls, args: argparse.Namespace, prefix: str = "", base=None, **overrides):
    """Build ``cls`` from parsed options; unset options keep ``base``'s values (default: the
    class defaults)."""
    kwargs = dataclasses.asdict(base) if base is not None else {}
    for f in dataclasses.fields(cls):
        v = getattr(args, prefix + f.name, None)
        if v is not None:
            kwargs[f.name] = tuple(v) if isinstance(v, list) else v
    kwargs.update(overrides)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if exc.field is None or getattr(args, prefix + exc.field, None) is None:
            raise
        msg = str(exc).removeprefix(exc.field + " ").removeprefix(exc.field + ": ")
        raise ConfigError(f"{option_name(prefix, exc.field)} {msg}", field=exc.field) from None


def wrong_type(typ, v) -> str | None:
    """What a config file's value ``v`` for a field of type ``typ`` should have been, or None
    when it fits (a file is not parsed by type as the command line is: ``history = "no"``
    would otherwise switch a bool field on). Types other than bool, int, float and str are
    left to the dataclass's own checks."""
    if typ is bool:
        return None if isinstance(v, bool) else "true or false"
    number = isinstance(v, int | float) and not isinstance(v, bool)
    if typ is int:
        return None if number and float(v).is_integer() else "a whole number"
    if typ is float:
        return None if number else "a number"
    if typ is str:
        return None if isinstance(v, str) else "a string"
    if typing.get_origin(typ) is tuple:
        each = _item_types(typ, v)
        if not isinstance(v, tuple) or len(each) != len(v):
            fixed = Ellipsis not in typing.get_args(typ)
            return "a list" + (f" of {len(each)}" if fixed else "")
        for t, x in zip(each, v):
            wrong = wrong_type(t, x)
            if wrong:
                return f"a list of {_PLURAL.get(wrong, wrong)}"
    return None


_PLURAL = {
    "true or false": "true or false values",
    "a whole number": "whole numbers",
    "a number": "numbers",
    "a string": "strings",
}


def _as_typed(typ, v):
    """``v`` (it passed :func:`wrong_type`) with whole floats of int fields as ints."""
    if typ is int and isinstance(v, float):
        return int(v)
    if typing.get_origin(typ) is tuple and isinstance(v, tuple):
        return tuple(_as_typed(t, x) for t, x in zip(_item_types(typ, v), v))
    return v


def _item_types(typ, v) -> tuple:
    """The element types of a ``tuple[...]`` field for a value ``v`` of its length:
    ``tuple[int, ...]`` repeats ``int``; ``tuple[float, float]`` is its own args."""
    args = typing.get_args(typ)
    n = len(v) if isinstance(v, tuple) else 0
    return args[:1] * n if len(args) == 2 and args[1] is Ellipsis else args


def dataclass_from_dict(cls, data: dict, source: str = "config"):
    """Build ``cls`` from a dict (e.g. a run folder's config.json), rejecting unknown keys."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected an object for {cls.__name__}, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"{source}: unknown {cls.__name__} field(s) {sorted(unknown)}; valid: {sorted(names)}")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    hints = typing.get_type_hints(cls)
    for k, v in kwargs.items():
        wrong = wrong_type(hints[k], v)
        if wrong:
            shown = list(data[k]) if isinstance(data[k], tuple) else data[k]  # as a file writes it
            raise ConfigError(f"{source}: {k} must be {wrong}, got {shown!r}", field=k)
        kwargs[k] = _as_typed(hints[k], v)  # 100.0 for 100
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except ConfigError as exc:  # a value out of range: say in which file and table
        if str(exc).startswith(source):
            raise
        raise ConfigError(f"{source}: {exc}", field=exc.field) from None


__all__ = [
    "wrong_type",
    "field_docs",
    "add_dataclass_args",
    "dataclass_from_args",
    "dataclass_from_dict",
    "require",
    "option_name",
]
