"""Config dataclasses ↔ command-line options and files (CleanRL style: ``--help`` is always true).

A config is a tree of frozen dataclasses. A field whose value is another config dataclass is a
*sub-config*; one declared with :func:`sub` may be absent (``None``):

* a **toggle** (``sub(Cls, why=...)``): present unless switched off — ``--bc-repair`` /
  ``--no-bc-repair``, ``"repair": null`` in a file;
* a **part** (``sub(Cls, when=rule, why=...)``): present exactly when ``rule(parent)`` holds,
  decided by a switch of its parent (the phase state's options exist when ``rl.state`` is
  'phase' or 'auto'). :func:`settle` fills or drops it in the parent's ``__post_init__``.

So "an option given where nothing reads it" follows from the tree: its sub-config is absent
(:func:`check_given`). A leaf field may also name the methods that read it
(:func:`read_by`). Options are the field paths, ``_`` joined, under their section's prefix
(:data:`PREFIXES`): ``rl.phase.radius`` is ``--rl-phase-radius``. Each field's help text is
the docstring written under it.

Why our own layer and not tyro, draccus or jsonargparse: they map the same tree, but their
options are dotted (``--rl.phase.radius``), their errors are multi-line usage dumps rather
than one line naming the option, and none of them refuses an option whose sub-config the
final config drops (the rule above) — the three things the CLI promises. What is left here is
~300 lines of tree walking.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import math
import textwrap
import types
import typing

from kgrl.errors import ConfigError


def require(obj, rule: str, *names: str) -> None:
    """Check fields of a config dataclass in ``__post_init__``; raise a :class:`ConfigError`
    naming the field, the rule and the value.

    Rules: ``"positive"`` (> 0), ``"non_negative"`` (>= 0), ``"at_least_one"`` (>= 1),
    ``"fraction"`` (in [0, 1]). NaN and ±inf fail every rule (no size, count or weight of the
    method is infinite).
    """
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


def at_most(obj, limit: float, *names: str, why: str = "") -> None:
    """Refuse a size above ``limit`` (work this machine cannot do): ``names`` must be <= it."""
    for n in names:
        v = getattr(obj, n)
        if isinstance(v, int | float) and not isinstance(v, bool) and v > limit:
            shown = f"{limit:,}" if float(limit).is_integer() else f"{limit:g}"
            raise ConfigError(f"{n} must be <= {shown}{why}, got {v!r}", field=n)


def choice(obj, name: str, valid: tuple) -> None:
    """Refuse a value of field ``name`` outside ``valid``."""
    v = getattr(obj, name)
    if v not in valid:
        raise ConfigError(f"{name} must be one of {', '.join(map(repr, valid))}, got {v!r}", field=name)


# ------------------------------------------------------------------ the tree


def sub(cls, *, why: str, when=None, on: bool = True, methods: tuple[str, ...] = ()):
    """A sub-config field of config class ``cls``.

    Args:
        why: when it is read, in words ("by the refits", "with the phase state"): the message
            of an option given where it is absent.
        when: ``rule(parent) -> bool``: a *part*, present exactly when the rule holds
            (:func:`settle`); a string: a part whose presence the config that holds the
            parent decides (it names who, e.g. "the run's bc_styles"); None: a *toggle*,
            present unless switched off.
        on: a toggle's default (present).
        methods: the run methods that read it (:func:`read_by`); () = every one.
    """
    meta = {"sub": cls, "when": when, "why": why, "methods": methods}
    if when is None and on:
        return dataclasses.field(default_factory=cls, metadata=meta)
    return dataclasses.field(default=None, metadata=meta)


def read_by(default, *methods: str, why: str = ""):
    """A leaf field read only by runs of ``methods`` (e.g. guided RL only): given for
    another method it is refused (:func:`check_given`, :func:`check_methods`)."""
    return dataclasses.field(default=default, metadata={"methods": methods, "why": why})


def sub_class(f: dataclasses.Field):
    """The config class of a sub-config field, or None for a leaf."""
    if "sub" in f.metadata:
        return f.metadata["sub"]
    t = f.type if not isinstance(f.type, str) else None
    return t if t is not None and dataclasses.is_dataclass(t) else None


@functools.cache
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _subs(cls) -> dict:
    """``{name: (field, config class)}`` of ``cls``'s sub-config fields."""
    out = {}
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        c = f.metadata.get("sub")
        if c is None:
            t = hints[f.name]
            c = t if dataclasses.is_dataclass(t) else None
        if c is not None:
            out[f.name] = (f, c)
    return out


def settle(obj) -> None:
    """Fill or drop ``obj``'s parts (:func:`sub` with ``when``), in its ``__post_init__``:
    a part its rule needs and that is None gets its defaults; one the rule does not need is
    dropped when it holds its defaults, and refused (naming its first changed field) when it
    does not — nothing would read it. A part's ``why`` may name the parent's fields
    (``"with the phase state (here {state!r})"``)."""
    for name, (f, cls) in _subs(type(obj)).items():
        when = f.metadata.get("when")
        if callable(when):
            why = f.metadata["why"].format(**{g.name: getattr(obj, g.name) for g in dataclasses.fields(obj)})
            object.__setattr__(obj, name, present(getattr(obj, name), cls, when(obj), name, why))


def present(value, cls, needed: bool, name: str, why: str):
    """``value`` of sub-config ``name`` as a part that is ``needed`` or not (see :func:`settle`):
    filled with its defaults, dropped, or refused with ``why`` (when it is read)."""
    if needed:
        return cls() if value is None else value
    if value is None or value == cls():
        return None
    changed = first_change(value, cls())
    raise ConfigError(f"{name}.{changed} is read only {why}", field=f"{name}.{changed}")


def first_change(value, default) -> str:
    """The dotted path of the first field of config ``value`` that differs from ``default``."""
    for f in dataclasses.fields(value):
        a, b = getattr(value, f.name), getattr(default, f.name)
        if a != b:
            if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
                return f"{f.name}.{first_change(a, b)}"
            return f.name
    return ""


def defaults(cls, names) -> dict:
    """``{name: default}`` of the named fields of config dataclass ``cls``."""
    out = {}
    for n in names:
        f = cls.__dataclass_fields__[n]
        out[n] = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    return out


def get_path(cfg, path: str):
    """The value at dotted ``path`` of config ``cfg`` (None where a sub-config is absent)."""
    for part in path.split("."):
        if cfg is None:
            return None
        cfg = getattr(cfg, part)
    return cfg


def set_path(cfg, path: str, value):
    """``cfg`` with the field at dotted ``path`` replaced (the configs are frozen)."""
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(cfg, **{head: value})
    inner = getattr(cfg, head)
    if inner is None:
        inner = _subs(type(cfg))[head][1]()
    return dataclasses.replace(cfg, **{head: set_path(inner, rest, value)})


def absent_ancestor(cfg, path: str) -> tuple[str, str] | None:
    """``(dotted path, why)`` of the first sub-config on ``path`` that ``cfg`` lacks, or None."""
    parts = path.split(".")
    obj = cfg
    for i, part in enumerate(parts[:-1]):
        f, _ = _subs(type(obj))[part]
        inner = getattr(obj, part)
        if inner is None:
            why = f.metadata.get("why", "").format(**{g.name: getattr(obj, g.name) for g in dataclasses.fields(obj)})
            return ".".join(parts[: i + 1]), why
        obj = inner
    return None


def leaf_field(cls, path: str) -> dataclasses.Field:
    """The dataclass field at dotted ``path`` of config class ``cls`` (ConfigError if none)."""
    parts = path.split(".")
    try:
        for part in parts[:-1]:
            cls = _subs(cls)[part][1]
        return cls.__dataclass_fields__[parts[-1]]
    except KeyError:
        raise ConfigError(f"{path}: no such field of {cls.__name__}", field=path) from None


def typed(cls, path: str, value, source: str = "config"):
    """``value`` for the field at dotted ``path`` of config class ``cls``, checked by type as
    a file's values are (:func:`wrong_type`; a toggle sub-config takes true or false)."""
    f = leaf_field(cls, path)
    typ = bool if "sub" in f.metadata else _leaf_type(_hints(_owner(cls, path))[f.name])
    value = tuple(value) if isinstance(value, list) else value
    wrong = wrong_type(typ, value)
    if wrong:
        raise ConfigError(f"{source}: {path} must be {wrong}, got {value!r}", field=path)
    return _as_typed(typ, value)


# ------------------------------------------------------------------ options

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
    """The command-line option of a dataclass field: ``("bc_", "epochs")`` → ``--bc-epochs``;
    a dotted path (``"repair.follow"``) joins with ``-``."""
    return "--" + (prefix + field).replace("_", "-").replace(".", "-")


TOP_OPTIONS = {
    "seed": "--seed",
    "record_at": "--record-at",
    "bc_styles": "--bc-styles",
    "demos_path": "--demos",
    "standard_path": "--standard",
    "standard_closed": "--closed",
    "method": "--method",
}
""":class:`RunConfig`'s own fields and their options."""


def run_option(path: str) -> str:
    """The option of a dotted config path: ``bc.repair.follow`` → ``--bc-repair-follow``."""
    head, _, rest = path.partition(".")
    if head in PREFIXES and rest:
        return option_name(PREFIXES[head], rest)
    if head == "register":
        return "--reg"
    return TOP_OPTIONS.get(path, option_name("", path))


def walk(cls, prefix: str = "", path: str = ""):
    """Every option of config class ``cls``: ``(dest, dotted path, field, toggle)`` —
    leaves, and the toggle switch of each toggle sub-config (``toggle`` True)."""
    subs = _subs(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        p = path + f.name
        if f.name in subs:
            if f.metadata.get("when") is None and "sub" in f.metadata:
                yield prefix + f.name, p, f, True
            yield from walk(subs[f.name][1], prefix + f.name + "_", p + ".")
        else:
            yield prefix + f.name, p, f, False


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


def _owner(cls, path: str):
    parts = path.split(".")
    for part in parts[:-1]:
        cls = _subs(cls)[part][1]
    return cls


def add_dataclass_args(parser: argparse.ArgumentParser, cls, prefix: str = "", skip: tuple[str, ...] = ()) -> None:
    """Add one ``--{prefix}{path}`` option per leaf of config class ``cls`` (and a
    ``--x/--no-x`` switch per toggle sub-config). Only the :data:`COMMON` ones are listed by
    ``--help`` (all by ``--help-all``); every one is accepted."""
    group = parser.add_argument_group(f"{cls.__name__} ({cls.__module__})")
    for dest, path, f, toggle in walk(cls, prefix):
        if path.split(".")[0] in skip:
            continue
        owner = _owner(cls, path)
        typ = _hints(owner)[f.name]
        default = _default(f)
        doc = field_docs(owner).get(f.name, "") if not toggle else f.metadata.get("why", "")
        if toggle:
            doc = f"{field_docs(owner).get(f.name, '')} (read {doc})".strip()
        shown = "on" if toggle and default is not None else "off" if toggle else default
        help_ = f"{doc} (default: {shown})".replace("%", "%%")  # argparse formats %
        if not SHOW_ALL and dest not in COMMON:
            help_ = argparse.SUPPRESS
        flag = option_name("", dest)
        if toggle or typ is bool:
            group.add_argument(flag, dest=dest, default=None, action=argparse.BooleanOptionalAction, help=help_)
        elif typ in (int, float, str):
            group.add_argument(flag, dest=dest, type=_number(typ), default=None, help=help_)
        elif typing.get_origin(typ) is tuple:
            group.add_argument(flag, dest=dest, type=float, nargs="+", default=None, help=help_)


def _number(typ):
    """argparse type of an int/float/str field; an int option also takes ``1e3`` written whole."""
    if typ is not int:
        return typ

    def whole(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            v = float(text)  # ValueError: argparse says "invalid integer value"
            if not v.is_integer():
                raise
            return int(v)

    whole.__name__ = "integer"
    return whole


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else None


def _given_under(args, prefix: str, cls) -> bool:
    """Whether the command line gave any option of sub-config class ``cls`` at ``prefix``."""
    return any(getattr(args, dest, None) is not None for dest, *_ in walk(cls, prefix))


def dataclass_from_args(cls, args: argparse.Namespace, prefix: str = "", base=None, **overrides):
    """Build config class ``cls`` from parsed options; unset options keep ``base``'s values
    (default: the class defaults). A toggle is None when switched off, or off in ``base`` and
    not switched on (its options are then refused by :func:`check_given`); a part ``base``
    lacks is built from its defaults when one of its options is given (the parent's rules
    then keep or refuse it). A value out of range is refused naming its option."""
    try:
        return _from_args(cls, args, prefix, base, overrides)
    except ConfigError as exc:
        raise as_option(exc, prefix) from None


def _from_args(cls, args, prefix, base, overrides):
    subs = _subs(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        have = getattr(base, f.name) if base is not None else _default(f)
        if f.name in subs:
            kwargs[f.name] = _sub_from_args(f, subs[f.name][1], args, prefix + f.name + "_", have)
            continue
        v = getattr(args, prefix + f.name, None)
        kwargs[f.name] = (tuple(v) if isinstance(v, list) else v) if v is not None else have
    kwargs.update(overrides)
    return cls(**kwargs)


def _sub_from_args(f, cls, args, prefix: str, have):
    toggle = f.metadata.get("when") is None and "sub" in f.metadata
    switch = getattr(args, prefix[:-1], None) if toggle else None
    if switch is False:
        return None
    if have is None and (switch if toggle else _given_under(args, prefix, cls)):
        have = cls()  # a toggle switched on; a part whose options are given (its parent decides)
    if have is None:
        return None
    try:
        return _from_args(cls, args, prefix, have, {})
    except ConfigError as exc:
        raise within(f.name, exc) from None


def within(name: str, exc: ConfigError) -> ConfigError:
    """``exc`` of a sub-config, re-raised by its parent: its field path gains ``name.``."""
    if exc.field is None:
        return ConfigError(f"{name}: {exc}")
    msg = str(exc)
    path = f"{name}.{exc.field}"
    msg = path + msg[len(exc.field) :] if msg.startswith(exc.field) else f"{path}: {msg}"
    return ConfigError(msg, field=path)


def as_option(exc: ConfigError, prefix: str) -> ConfigError:
    """``exc`` with its leading field path written as the command-line option."""
    if exc.field is None:
        return exc
    msg, opt = str(exc), option_name(prefix, exc.field)
    text = opt + msg[len(exc.field) :] if msg.startswith(exc.field) else f"{opt}: {msg}"
    return ConfigError(text, field=exc.field)


def unread_given(cfg, args, prefix: str, section: str = "", method: str | None = None) -> list[tuple[str, str]]:
    """The options of section config ``cfg`` the command line gave where nothing reads them,
    as ``(option, why)``: one under a sub-config ``cfg`` lacks (a toggle off, or a part its
    switch drops), or one the run's ``method`` does not read (:func:`read_by`)."""
    out = []
    for dest, path, f, toggle in walk(type(cfg), prefix):
        value = getattr(args, dest, None)
        if value is None:
            continue
        methods = f.metadata.get("methods")
        if method is not None and methods and method not in methods:
            out.append((option_name("", dest), f"{f.metadata.get('why', '')}, and the method is {method!r}"))
            continue
        if value is False and toggle:
            continue
        gone = absent_ancestor(cfg, path + ".x" if toggle else path)
        if gone is not None:
            where, why = gone
            out.append((option_name("", dest), f"{why}, and this run's {section}{where} is off"))
    return out


def refuse_unread(unread: list[tuple[str, str]]) -> None:
    """One line for the options of :func:`unread_given` (those with the first one's reason)."""
    if not unread:
        return
    why = unread[0][1]
    names = [o for o, w in unread if w == why]
    verb = "is" if len(names) == 1 else "are"
    raise ConfigError(f"{', '.join(names)} {verb} read only {why}; drop {'it' if len(names) == 1 else 'them'}")


def check_given(cfg, args, prefix: str, section: str = "", method: str | None = None) -> None:
    """Refuse the options :func:`unread_given` finds."""
    refuse_unread(unread_given(cfg, args, prefix, section, method))


def check_methods(cfg, method: str, section: str = "") -> None:
    """Refuse a field of config ``cfg`` (a section of a run's config) that runs of ``method``
    never read (:func:`read_by`) holding a value other than its default."""
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        methods = f.metadata.get("methods")
        if methods and method not in methods and v != _default(f):
            raise ConfigError(
                f"{section}{f.name} is read only {f.metadata.get('why', '')}, and the method is {method!r}",
                field=section + f.name,
            )
        if dataclasses.is_dataclass(v):
            check_methods(v, method, f"{section}{f.name}.")


# ------------------------------------------------------------------ files


def wrong_type(typ, v) -> str | None:
    """What a config file's value ``v`` for a field of type ``typ`` should have been, or None
    when it fits (a file is not parsed by type as the command line is: ``history = "no"``
    would otherwise switch a bool field on). Types other than bool, int, float and str are
    left to the dataclass's own checks."""
    if typ is bool:
        return None if isinstance(v, bool) else "true or false"
    number = isinstance(v, int | float) and not isinstance(v, bool)
    if typ is int:
        return None if number and math.isfinite(v) and float(v).is_integer() else "a whole number"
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


def _leaf_type(typ):
    """``X`` of ``X | None`` (a sub-config's annotation); other types as they are."""
    if isinstance(typ, types.UnionType) or typing.get_origin(typ) is typing.Union:
        rest = [a for a in typing.get_args(typ) if a is not type(None)]
        return rest[0] if len(rest) == 1 else typ
    return typ


def dataclass_from_dict(cls, data: dict, source: str = "config"):
    """Build config class ``cls`` from a dict (a run folder's config.json, a TOML file),
    sub-configs from nested dicts (``null`` = absent), rejecting unknown keys and values of
    the wrong type by file and field."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected an object for {cls.__name__}, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"{source}: unknown {cls.__name__} field(s) {sorted(unknown)}; valid: {sorted(names)}")
    subs, hints = _subs(cls), _hints(cls)
    kwargs = {}
    for k, v in data.items():
        if k in subs:
            kwargs[k] = None if v is None else dataclass_from_dict(subs[k][1], v, f"{source}:{k}")
            continue
        v = tuple(v) if isinstance(v, list) else v
        typ = _leaf_type(hints[k])
        wrong = wrong_type(typ, v)
        if wrong:
            shown = list(v) if isinstance(v, tuple) else v  # as a file writes it
            raise ConfigError(f"{source}: {k} must be {wrong}, got {shown!r}", field=k)
        kwargs[k] = _as_typed(typ, v)  # 100.0 for 100
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except ConfigError as exc:  # a value out of range: say in which file and table
        if str(exc).startswith(source):
            raise
        raise ConfigError(f"{source}: {exc}", field=exc.field) from None


__all__ = [
    "add_dataclass_args",
    "at_most",
    "check_given",
    "check_methods",
    "refuse_unread",
    "unread_given",
    "choice",
    "dataclass_from_args",
    "dataclass_from_dict",
    "defaults",
    "field_docs",
    "get_path",
    "option_name",
    "read_by",
    "require",
    "run_option",
    "set_path",
    "settle",
    "sub",
    "walk",
    "wrong_type",
]
