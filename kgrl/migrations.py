"""The run config's versions and the migrations between them: a ``config.json`` of any version
becomes one of today's (:data:`VERSION`), one small function per step, so an old run folder
resumes, draws and deploys as it ran.

======= ==================================================================================
version layout
======= ==================================================================================
0       no ``version`` key: every ``config.json`` written before versioning (to c6e2570).
        Its eras are told apart by the fields each lacks — the only evidence such a file
        carries — and :func:`v0_to_v1` fills what each era ran with.
1       the complete flat layout of c6e2570 (``rl.phase_radius``, ``bc.repair_rounds``,
        ``register.enabled``, ...).
2       the tree (:mod:`kgrl.config`): ``rl.phase``, ``rl.auto``, ``rl.phase.tip``,
        ``rl.phase.history``, ``bc.repair``, ``bc.mlp`` / ``fourier`` / ``rbf`` / ``phase``,
        ``register`` (null = off), ``eval.line`` (the stop and the smoothing of a drawing).
        Written with ``"version": 2``.
======= ==================================================================================

A partial file without a version (a TOML of a few fields) is read in today's layout; a whole
config.json without one is version 0. A version newer than this kgrl knows is refused.
"""

from __future__ import annotations

from kgrl.errors import ConfigError

VERSION = 2
"""The version :meth:`kgrl.experiments.run.RunConfig.to_dict` writes."""

SECTIONS = ("task", "demo", "knowledge", "sampling", "rl", "cone", "bc", "eval")
"""The sections every whole config.json has had (``register`` came later)."""


def version_of(d: dict, source: str) -> int:
    """The version of config dict ``d`` (see the module docstring)."""
    v = d.get("version")
    if v is None:
        whole = "method" in d and all(isinstance(d.get(s), dict) for s in SECTIONS)
        return 0 if whole else VERSION
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ConfigError(f"{source}: version must be a whole number >= 0, got {v!r}")
    if v > VERSION:
        raise ConfigError(
            f"{source}: config version {v} is newer than this kgrl reads (up to {VERSION}): "
            "it was written by a later kgrl; upgrade kgrl to use it"
        )
    return v


def migrate(d: dict, source: str = "config.json") -> dict:
    """Config dict ``d`` of any version in today's layout (without its ``version`` key)."""
    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected an object, got {type(d).__name__}")
    v = version_of(d, source)
    d = {k: x for k, x in d.items() if k != "version"}
    for step in STEPS[v:]:
        d = step(d)
    return d


# ---------------------------------------------------------------- version 0 → 1: the eras


def _sub(d: dict, name: str) -> dict:
    return d[name] if isinstance(d.get(name), dict) else {}


def _gamma1(d: dict) -> float:
    return _sub(d, "rl").get("gamma1", 0.9)


def _keep(d: dict) -> str:
    # the keep rule came after the start rule: before it, the fit whose worse drawing follows
    return "worse" if _sub(d, "bc").get("repair_start", True) else "mean"


ADDED = {
    "rl.state": "position",
    "rl.phase_gamma1": _gamma1,
    "rl.tip_gamma1": False,
    "rl.skip_delay": False,
    "rl.rescue": False,
    "knowledge.target": "stage",
    "knowledge.basis_spacing": 0.0,
    "demo.offset_room": lambda d: OLD_OFFSET_ROOM if _sub(d, "demo").get("profile", "paper") == "paper" else 0.5,
    "bc.repair_rounds": 0,
    "bc.repair_start": False,
    "bc.repair_keep": _keep,
    "bc.repair_gap": 0.0,
}
"""Fields added after the first run folders whose default changed what a run does: a whole
config.json without one was written before it, and ran with this value (a callable reads it
from the file: before ``phase_gamma1`` the phase state discounted by ``gamma1``; before the
eased offset the paper profile's offset was plain). Listed oldest first where one reads
another. A field added without changing what runs did (``knowledge.turn_back`` 0, the paper's
rule) takes its default and needs no entry."""

REMOVED = {"rl.detour_cost": 1.0}
"""Fields since dropped, with the value under which today's code runs as they did
(``detour_cost`` 1 is ``skip_delay``'s max(τ, P/ℓ)); another value is refused."""

OLD_OFFSET_ROOM = 1e9
"""``demo.offset_room`` of a config.json written before the paper profile's offset eased where
room is short: so large it never binds, so the config repeats the demonstrations it ran with."""


def v0_to_v1(d: dict) -> dict:
    """An unversioned whole config.json: each field added since it was written filled with
    what the run ran with (:data:`ADDED`), each dropped one removed (:data:`REMOVED`);
    a file without ``register`` did not register."""
    d = {k: dict(v) if isinstance(v, dict) else v for k, v in d.items()}
    for path, value in REMOVED.items():
        section, name = path.split(".")
        have = _sub(d, section).pop(name, value)
        if have != value:
            raise ConfigError(f"config: {path} {have!r}: a rule since removed from kgrl (only {value!r} still runs)")
    for path, value in ADDED.items():
        section, name = path.split(".")
        if isinstance(d.get(section), dict) and name not in d[section]:
            d[section][name] = value(d) if callable(value) else value
    if "register" not in d:
        d["register"] = {"enabled": False}
    return d


# ---------------------------------------------------------------- version 1 → 2: the tree


def _take(section: dict, names: dict) -> dict:
    """``{new: section.pop(old)}`` for each ``old → new`` present."""
    return {new: section.pop(old) for old, new in names.items() if old in section}


def rl_v1_to_v2(rl: dict) -> dict:
    """Version 1's flat RL fields as the tree: ``rl.phase`` (with ``tip`` and ``history``),
    ``rl.auto``; a part its state does not read is dropped (it held its defaults)."""
    rl = dict(rl)
    auto = _take(rl, {"auto_distance": "distance"})
    arc = rl.pop("auto_arc", None)
    if arc is not None:
        auto["arc"] = arc
    phase = _take(
        rl,
        {
            "phase_radius": "radius",
            "phase_band": "band",
            "phase_ahead": "ahead",
            "phase_heading": "heading",
            "phase_back": "back",
            "phase_travel": "travel",
            "phase_gamma1": "gamma1",
            "skip_delay": "skip_delay",
            "rescue": "rescue",
        },
    )
    tip_on, loop = rl.pop("tip_gamma1", True), rl.pop("loop_distance", None)
    tip = {} if loop is None else {"loop_distance": loop}
    if arc is not None:
        tip["arc"] = arc
    phase["tip"] = tip if tip_on else None
    history_on, lag = rl.pop("history", False), rl.pop("history_lag", None)
    phase["history"] = ({} if lag is None else {"lag": lag}) if history_on else None
    guided = rl.get("method", "guided") == "guided"
    state = rl.get("state", "auto")
    rl["phase"] = phase if guided and state != "position" else None
    auto["circle_cap"] = False  # the rule before it
    rl["auto"] = auto if guided and state == "auto" else None
    return rl


def bc_v1_to_v2(bc: dict, styles: tuple = ()) -> dict:
    """Version 1's flat BC fields as the tree: each style's sizes, the phase network's and
    the refits (``repair`` null where ``repair_rounds`` was 0). ``styles``: the run's
    ``bc_styles`` (a network's own .json: its ``style`` alone)."""
    bc = dict(bc)
    nets = {
        "mlp": _take(bc, {"hidden": "hidden", "mlp_epochs": "epochs"}),
        "fourier": _take(bc, {"fourier_hidden": "hidden", "n_freq": "n_freq"}),
        "rbf": _take(bc, {"n_centres": "n_centres"}),
    }
    phase = _take(bc, {"phase_hidden": "hidden", "n_phase": "n_freq", "n_anchor": "n_anchor"})
    keep = set(styles) or {bc.get("style", "mlp")}  # a run's styles; a network's own
    bc.update({name: net if name in keep else None for name, net in nets.items()})
    bc["phase"] = phase
    repair = _take(
        bc,
        {
            "repair_rounds": "rounds",
            "repair_follow": "follow",
            "repair_gap": "gap",
            "repair_radius": "radius",
            "repair_start": "start",
            "repair_keep": "keep",
            "repair_iterations": "iterations",
        },
    )
    bc["repair"] = None if repair.get("rounds", 2) == 0 else repair
    return bc


def v1_to_v2(d: dict) -> dict:
    """Version 1's flat sections as the tree (rl, bc, register), and the drawing's rules
    (``eval.line``) as they were: the stop read from rewards, no smoothing."""
    d = dict(d)
    if isinstance(d.get("rl"), dict):
        d["rl"] = rl_v1_to_v2(d["rl"])
    if isinstance(d.get("bc"), dict):
        styles = tuple(d.get("bc_styles") or ("fourier",))
        d["bc"] = bc_v1_to_v2(d["bc"], styles)
        d["bc"]["style"] = styles[0]
        rl = d.get("rl") or {}
        if rl.get("phase") is None:
            d["bc"]["phase"] = None
    ev = d.get("eval")
    if isinstance(ev, dict):  # the drawing as it was: the reward stop, the policy's steps unsmoothed
        ev = dict(ev)
        ev["line"] = {
            "stop": "reward",
            "reward": {"tolerance": ev.pop("stop_tolerance", 0.01)},
            "overlap": 4,  # the closed loop's overlap_steps then
            "smooth": None,
            "trim": False,
        }
        ev["curve_every"] = 1  # its curve had a point every iteration
        d["eval"] = ev
    reg = d.get("register")
    if isinstance(reg, dict):
        reg = dict(reg)
        d["register"] = reg if reg.pop("enabled", True) else None
    return d


STEPS = (v0_to_v1, v1_to_v2)
"""``STEPS[v]`` takes a config of version ``v`` to ``v + 1``."""

assert len(STEPS) == VERSION

__all__ = ["ADDED", "REMOVED", "VERSION", "migrate", "version_of", "v0_to_v1", "v1_to_v2", "bc_v1_to_v2", "rl_v1_to_v2"]
