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
        ``register`` (null = off). Written with ``"version": 2``.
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

V1_RL = [
    "method",
    "iterations",
    "n_cone",
    "n_local",
    "max_steps",
    "gamma1",
    "gamma2",
    "bootstrap",
    "r_punish",
    "alpha_a",
    "alpha_l",
    "alpha_q",
    "q_target",
    "library_size",
    "local_angle",
    "local_length",
    "stage_window",
    "policy_k",
    "action_length",
    "curriculum_iters",
    "refinements",
    "refine_spacing",
    "state",
    "auto_distance",
    "auto_arc",
    "phase_radius",
    "phase_band",
    "phase_ahead",
    "phase_heading",
    "phase_back",
    "phase_travel",
    "phase_gamma1",
    "tip_gamma1",
    "loop_distance",
    "history",
    "history_lag",
    "skip_delay",
    "rescue",
    "resample_knowledge",
    "seed",
]
"""Version 1's RL fields."""
V1_BC = [
    "style",
    "hidden",
    "fourier_hidden",
    "phase_hidden",
    "n_phase",
    "n_anchor",
    "n_freq",
    "n_centres",
    "optimizer",
    "epochs",
    "mlp_epochs",
    "lr",
    "weight_decay",
    "augment",
    "jitter",
    "threads",
    "seed",
    "repair_rounds",
    "repair_follow",
    "repair_gap",
    "repair_radius",
    "repair_start",
    "repair_keep",
    "repair_iterations",
]
"""Version 1's BC fields."""
V1_KNOWLEDGE = [
    "n_points",
    "n_basis",
    "basis_spacing",
    "ridge",
    "cov_reg",
    "sigma_y",
    "l_thre",
    "t_thre",
    "stage_cov_reg",
    "turn_back",
    "stage_rule",
    "target",
    "lookahead",
    "target_spread",
    "ahead_min",
    "ahead_max",
    "closed",
]
"""Version 1's knowledge fields."""
V1_DEMO = [
    "profile",
    "n_demos",
    "min_points",
    "max_points",
    "offset",
    "deviation",
    "speed_variation",
    "tremor",
    "shift",
    "scale",
    "rotate_deg",
    "end_offset",
    "offset_room",
    "offset_slope",
    "seed",
]
"""Version 1's demonstration fields."""
OLD_OFFSET_ROOM = 1e9
"""``demo.offset_room`` of a config.json written before the paper profile's offset eased where
room is short: so large it never binds, so the config repeats the demonstrations it ran with."""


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


def _missing(section: dict, fields) -> set:
    return set(fields) - set(section)


def before_state(d: dict) -> dict:
    """Before the phase state (rl.state): the position state."""
    rl = _sub(d, "rl")
    return d if "state" in rl else {**d, "rl": {**rl, "state": "position"}}


def before_target(d: dict) -> dict:
    """Before eq. 6's 'ahead' target (knowledge.target, ahead_min, ahead_max): the paper's."""
    k = _sub(d, "knowledge")
    missing = _missing(k, V1_KNOWLEDGE)
    if "target" in missing and missing - {"basis_spacing"} == {"target", "ahead_min", "ahead_max"}:
        return {**d, "knowledge": {**k, "target": "stage"}}
    return d


def before_basis_spacing(d: dict) -> dict:
    """Before the basis per length (knowledge.basis_spacing): n_basis fixed."""
    k = _sub(d, "knowledge")
    missing = _missing(k, V1_KNOWLEDGE)
    if "basis_spacing" in missing and missing <= {"basis_spacing", "target", "ahead_min", "ahead_max"}:
        return {**d, "knowledge": {**k, "basis_spacing": 0.0}}
    return d


def before_registration(d: dict) -> dict:
    """Before the registration (register): none."""
    return d if "register" in d else {**d, "register": {"enabled": False}}


def before_eased_offset(d: dict) -> dict:
    """Before the paper profile's eased offset (demo.offset_room, offset_slope): a plain
    offset (:data:`OLD_OFFSET_ROOM`)."""
    dm = _sub(d, "demo")
    if dm.get("profile") == "paper" and _missing(dm, V1_DEMO) == {"offset_room", "offset_slope"}:
        return {**d, "demo": {**dm, "offset_room": OLD_OFFSET_ROOM}}
    return d


LATER_RL = ("skip_delay", "rescue")
"""RL fields added after the tip rule (2026-12-21)."""


def before_tip_rule(d: dict) -> dict:
    """Before the tip rule (rl.tip_gamma1, loop_distance): phase_gamma1 on every stroke."""
    rl = _sub(d, "rl")
    missing = _missing(rl, V1_RL)
    if rl.get("state") != "position" and missing - set(LATER_RL) == {"tip_gamma1", "loop_distance"}:
        return {**d, "rl": {**rl, "tip_gamma1": False}}
    return d


def before_rescue_and_skip_delay(d: dict) -> dict:
    """Before the rescue and skip_delay (phase state): off, as those runs ran."""
    rl = dict(_sub(d, "rl"))
    missing = _missing(rl, V1_RL)
    if rl.get("state") != "position" and missing <= {"tip_gamma1", "loop_distance", *LATER_RL}:
        for name in LATER_RL:
            if name in missing:
                rl[name] = False
        return {**d, "rl": rl}
    return d


def before_repair_rules(d: dict) -> dict:
    """Before the refit's gap, start and keep rules: the share alone, the pen-down drawing
    alone, or the worse drawing's share — what each era ran."""
    b = dict(_sub(d, "bc"))
    missing = _missing(b, V1_BC)
    if not missing or not missing <= {"repair_start", "repair_keep", "repair_gap"}:
        return d
    if "repair_gap" in missing:
        b["repair_gap"] = 0.0
    if "repair_start" in missing:
        b["repair_start"] = False
    elif "repair_keep" in missing:
        b["repair_keep"] = "worse"
    return {**d, "bc": b}


V0_ERAS = (
    before_state,
    before_target,
    before_basis_spacing,
    before_registration,
    before_eased_offset,
    before_tip_rule,
    before_rescue_and_skip_delay,
    before_repair_rules,
)
"""Each era's fill, oldest rule first."""


def v0_to_v1(d: dict) -> dict:
    """An unversioned whole config.json: every era's missing fields filled as it ran."""
    for era in V0_ERAS:
        d = era(d)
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
    keep = set(styles) | {bc.get("style", "mlp")}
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
    """Version 1's flat sections as the tree (rl, bc, register)."""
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
    reg = d.get("register")
    if isinstance(reg, dict):
        reg = dict(reg)
        d["register"] = reg if reg.pop("enabled", True) else None
    return d


STEPS = (v0_to_v1, v1_to_v2)
"""``STEPS[v]`` takes a config of version ``v`` to ``v + 1``."""

assert len(STEPS) == VERSION

__all__ = ["VERSION", "migrate", "version_of", "v0_to_v1", "v1_to_v2", "bc_v1_to_v2", "rl_v1_to_v2"]
