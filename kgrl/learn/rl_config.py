"""Sampled-state RL's hyperparameters (:class:`RLConfig`) and the rule that picks the policy's
state (:func:`choose_state`), without the learner (:mod:`kgrl.learn.sampled_rl`), so that
parsing options and run configs does not import its kernels.

The config is a tree (:mod:`kgrl.config`): the phase state's options live in
:class:`PhaseConfig`, present only where a run may take that state (``state`` 'phase' or
'auto', guided RL and the knowledge policy); the 'auto' rule's in :class:`AutoRule`; the tip
rule (:class:`TipRule`) and the painted history (:class:`HistoryConfig`) are toggles inside
the phase. What a run chose for its stroke is not written back into the config: it is a
:class:`StateChoice`, recorded beside it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from kgrl.config import at_most, choice, read_by, require, settle, sub
from kgrl.errors import ConfigError
from kgrl.knowledge.phase import closest_return

if TYPE_CHECKING:
    from kgrl.knowledge.extract import Knowledge


STATES = ("auto", "position", "phase")
"""The policy's state (:attr:`RLConfig.state`)."""
LEARNERS = ("guided", "naive")
"""Run methods that run RL (the knowledge policy alone, method 'knowledge', does not)."""
MAX_EXPLORATIONS = 10_000
"""At most this many explorations (cone + local) per sample point and iteration: each is a
rollout of up to ``max_steps`` steps for every sample point at once."""


@dataclass(frozen=True)
class TipRule:
    """The phase state's tip rule: a stroke that does not cross itself — tips and cusps, not
    loops — learns with the longer horizon ``RLConfig.gamma1``, the one a detour into a tip
    needs; a stroke that crosses itself keeps ``PhaseConfig.gamma1``. Decided from the
    knowledge alone, before the learning (:func:`choose_state`)."""

    loop_distance: float = read_by(3.0, *LEARNERS, why="by the RL learners")
    """The closest return (units, :func:`kgrl.knowledge.phase.closest_return`) below which a
    stroke crosses itself: a crossing comes back to ~0, a tip of interior angle θ to about
    ``arc·sin(θ/2)``, so 3 separates them (the suite's crossings 0–0.5, its tips 7.8 and up)."""
    arc: float = read_by(30.0, *LEARNERS, why="by the RL learners")
    """How far apart along the mean (units) two points must be to count as a return rather
    than neighbours."""

    def __post_init__(self) -> None:
        require(self, "positive", "loop_distance", "arc")


@dataclass(frozen=True)
class HistoryConfig:
    """Explorations start on the canvas the current drawing had painted before their state's
    stage (:mod:`kgrl.learn.history`), not on a fresh one. Off by default: it drew no better
    than the paper's fresh canvas."""

    lag: int = read_by(1, *LEARNERS, why="by the RL learners")
    """Stages behind a state whose cells still pay in its explorations."""

    def __post_init__(self) -> None:
        require(self, "non_negative", "lag")


@dataclass(frozen=True)
class PhaseConfig:
    """The phase (memory) state: the pen position and the knowledge's time stage, tracked
    along the drawing (:mod:`kgrl.knowledge.phase`)."""

    radius: float = 15.0
    """A lookup cell holds a tracker entry for every stage whose part of the ProMP mean passes
    within this many units (past the ±3 reward line and the ~15-unit spread of copied
    demonstrations)."""
    band: int = 1
    """The reading at stage j averages the states of stages j ± band, and a point gets a state
    of its own for every other pass more than band stages away."""
    ahead: int = 2
    """The tracker moves on at most this many stages at a step."""
    heading: float = 0.0
    """How many units farther the tracker counts a pass of the mean that runs against the
    pen's last move; 0 = by position alone (a heading term drew no better)."""
    back: int = 1
    """The tracker may step back this many stages (a pen pushed back)."""
    travel: float = 0.0
    """The tracker moves past a stage only once the pen has drawn this share of the stage's
    length of the mean since its phase last changed; 0 = no such rule."""
    gamma1: float = read_by(0.9, *LEARNERS, why="by the RL learners")
    """γ1 on a stroke that crosses itself (on every stroke without the tip rule). Lower than
    ``RLConfig.gamma1``: at 0.97 the cursive words lost cells while the star and the heart
    gained."""
    tip: TipRule | None = sub(TipRule, why="by the RL learners' tip rule (--rl-phase-tip)", methods=LEARNERS)
    """The tip rule (:class:`TipRule`); off: ``gamma1`` on every stroke."""
    history: HistoryConfig | None = sub(
        HistoryConfig,
        why="by the RL learners with the painted history (--rl-phase-history)",
        on=False,
        methods=LEARNERS,
    )
    """The painted history (:class:`HistoryConfig`); off (default): the paper's fresh canvas."""
    skip_delay: bool = read_by(True, *LEARNERS, why="by the RL learners")
    """Eq. 10 delays the later stage's Q by max(τ, P/ℓ) steps, P the units of the knowledge's
    mean between the rollout's start state and the state it reached, ℓ the action length: a
    rollout that cut across part of the stroke (a retraced spike's way up and down) delays
    what follows as much as drawing it would. Off: by τ alone, as the paper writes it —
    then the cut pays, and the learner keeps skipping spikes and narrow loop tops."""
    rescue: bool = read_by(True, *LEARNERS, why="by the RL learners")
    """A state none of whose explorations reached a later stage this iteration (all punished)
    takes its knowledge action again instead of keeping its own: the learned actions of
    neighbouring states can come to turn the pen in a circle (seen at a b's spike), every
    exploration there falls back into it and is punished, and eq. 11 alone keeps the circle
    for the rest of the run."""

    def __post_init__(self) -> None:
        require(self, "positive", "radius")
        require(self, "non_negative", "heading", "travel", "band", "back")
        require(self, "at_least_one", "ahead")
        require(self, "fraction", "gamma1")


@dataclass(frozen=True)
class AutoRule:
    """The 'auto' state's rule: the phase state where the stroke comes back to itself or turns
    sharply — the knowledge's mean comes within ``distance`` units of itself between points
    more than ``arc`` units apart along it (:func:`kgrl.knowledge.phase.closest_return`) —
    else the position state."""

    distance: float = 24.0
    """The closest return (units) below which a stroke gets the phase state; 0 = the phase
    state on every stroke. A crossing returns to ~0, a corner of interior angle θ to about
    ``arc·sin(θ/2)``, a smooth stroke to about ``arc``; so 24 takes every loop, cusp and
    corner sharper than ~105° and leaves smooth strokes to the position state."""
    arc: float = 30.0
    """How far apart along the mean (units) two points must be to count as a return rather
    than neighbours — longer than a sharp tip's two legs within ``distance``."""
    circle_cap: bool = True
    """For a closed stroke, ``distance`` is at most the radius of the circle as long as the
    stroke (L / 2π): a small closed curve — a dot, an o — comes back within its own diameter
    without crossing or turning sharply, and took the phase state for nothing (a signature's
    73-unit dot, ~twice the position state's RL time). Loops, cusps and tips still return
    well below it. False: ``distance`` on every stroke (the rule before)."""

    def __post_init__(self) -> None:
        require(self, "positive", "arc")
        require(self, "non_negative", "distance")


def _phase_possible(rl: RLConfig) -> bool:
    return rl.state != "position" and rl.method == "guided"


_GUIDED = "by guided RL"
_LEARNER = "by the RL learners"


@dataclass(frozen=True)
class RLConfig:
    """Hyperparameters of sampled-state RL (§4.2, §5.2)."""

    method: str = "guided"
    """'guided' (experiment 1) or 'naive' (experiment 2); the run's method sets it."""
    iterations: int = read_by(100, *LEARNERS, why=_LEARNER)
    """Complete iterations over all sample points (paper: 100)."""
    n_cone: int = read_by(10, *LEARNERS, why=_LEARNER)
    """Constrained random explorations per sample point and iteration (paper: 10)."""
    n_local: int = read_by(5, *LEARNERS, why=_LEARNER)
    """Minor local explorations per sample point and iteration (paper: 5)."""
    max_steps: int = read_by(50, *LEARNERS, why=_LEARNER)
    """Longest exploration rollout, steps (paper: 50)."""
    gamma1: float = read_by(0.97, *LEARNERS, why=_LEARNER)
    """Discount of rewards within a rollout (eq. 10's γ1; with ``bootstrap`` 'elapsed' also of
    the later stage's Q, by γ1^τ) of the position state, and of the phase state on a stroke
    that does not cross itself (the tip rule). The paper gives no value. A detour of k steps
    costs γ1^k of all that follows, so it decides whether a sharp tip is drawn: going into a
    tip and out again takes ~3 steps more than cutting it, 27 % of what follows at 0.9 (the
    value ``--preset paper`` keeps) and 9 % at 0.97."""
    gamma2: float = read_by(0.9, *LEARNERS, why=_LEARNER)
    """Discount of the later stage's Q (eq. 10's γ2)."""
    bootstrap: str = read_by("elapsed", *LEARNERS, why=_LEARNER)
    """'elapsed': γ2·γ1^τ·Q_s' (default, see :mod:`kgrl.learn.sampled_rl`); 'paper': γ2·Q_s'."""
    r_punish: float = read_by(1000.0, *LEARNERS, why=_LEARNER)
    """Return of a rollout that never reaches a later stage (eq. 10's R_punish)."""
    alpha_a: float = read_by(0.5, *LEARNERS, why=_LEARNER)
    """Policy update coefficient α_a (eq. 11)."""
    alpha_l: float = read_by(0.5, *LEARNERS, why=_LEARNER)
    """Library update coefficient α_L (eq. 12)."""
    alpha_q: float = read_by(0.5, *LEARNERS, why=_LEARNER)
    """Q update coefficient."""
    q_target: str = read_by("best", *LEARNERS, why=_LEARNER)
    """What Q moves towards: 'best' (default) — the best candidate's return, the value of the
    action eq. 11 moves the policy towards (optimistic, as a max over noisy returns is, but
    bounded by the elapsed-time bootstrap); 'current' — the return of the current action's
    rollout (an on-policy estimate, like SARSA)."""
    library_size: int = read_by(8, *LEARNERS, why=_LEARNER)
    """N_max^L, entries per sample point's experience-strategy library."""
    local_angle: float = read_by(0.15, *LEARNERS, why=_LEARNER)
    """Standard deviation of a local exploration's rotation, radians."""
    local_length: float = read_by(0.3, *LEARNERS, why=_LEARNER)
    """Standard deviation of a local exploration's length change, units."""
    stage_window: int = read_by(3, "guided", why=_GUIDED)
    """A rollout succeeds on reaching a stage 1..stage_window ahead (cyclic when closed)."""
    policy_k: int = 4
    """Sample points averaged when reading the policy between them (1 = nearest)."""
    action_length: float = 4.0
    """Policy actions are renormalised to this length after each update (0 = keep the
    blended length); the step bound 4 draws the ~600-unit flower in ~150 of 200 steps."""
    curriculum_iters: int = read_by(10, "guided", why=_GUIDED)
    """Iterations over which the active set grows from the demonstrations outwards (0 = all
    active at once)."""
    refinements: int = read_by(4, "guided", why=_GUIDED)
    """How many times sample points are added along the current drawing
    (:meth:`kgrl.learn.sampled_rl.SampledRL.refine`), evenly over the run: before iterations
    ⌊i · iterations / (refinements + 1)⌋, i = 1..refinements (100 iterations: 20, 40, 60,
    80); 0 = never, the paper's fixed sampled states."""
    refine_spacing: float = read_by(2.0, "guided", why=_GUIDED)
    """A position of the drawing becomes a sample point unless one lies within this many
    units; at most one per refine_spacing × refine_spacing square (one reward cell)."""
    state: str = "auto"
    """The policy's state: 'position' (the paper: the pen position alone), 'phase' (position
    and the knowledge's time stage, tracked along the drawing, :class:`PhaseConfig`), so a
    stroke that passes one place twice is drawn on both passes — guided and knowledge-only
    runs, the naive learner has no stages; or 'auto' (default): the phase state where the
    stroke comes back to itself or turns sharply (:class:`AutoRule`), else the position
    state (always for the naive learner). Why this default: the phase state meets every
    suite stroke the position state meets and ten more, and where 'auto' leaves the position
    state (smooth strokes) both draw them and the position state costs a third less time.
    A run records what it chose (:func:`choose_state`)."""
    phase: PhaseConfig | None = sub(
        PhaseConfig,
        when=_phase_possible,
        why="with the phase state of guided RL or the knowledge policy (rl.state 'phase' or "
        "'auto'; here state {state!r}, method {method!r})",
    )
    """The phase state's options; present when ``state`` is 'phase' or 'auto' (guided)."""
    auto: AutoRule | None = sub(
        AutoRule,
        when=lambda rl: rl.state == "auto" and rl.method == "guided",
        why="by the 'auto' state's rule (rl.state 'auto'; here {state!r}, method {method!r})",
    )
    """The 'auto' rule's options; present when ``state`` is 'auto' (guided)."""
    resample_knowledge: bool = read_by(True, "guided", why=_GUIDED)
    """Redraw a_know's random target time (eq. 6) every iteration for the cone anchors."""
    seed: int = 0
    """Seed of every random draw of the run."""

    def __post_init__(self) -> None:
        choice(self, "method", LEARNERS)
        choice(self, "q_target", ("current", "best"))
        choice(self, "state", STATES)
        choice(self, "bootstrap", ("elapsed", "paper"))
        if self.state == "phase" and self.method == "naive":
            raise ConfigError(
                "state 'phase' needs the knowledge's stages; the naive learner has none (use state 'position')",
                field="state",
            )
        settle(self)
        require(self, "at_least_one", "iterations", "max_steps", "library_size", "stage_window", "policy_k")
        require(self, "non_negative", "n_cone", "n_local", "r_punish", "local_angle", "local_length")
        require(self, "non_negative", "action_length", "curriculum_iters", "refinements", "seed")
        require(self, "positive", "refine_spacing")
        require(self, "fraction", "alpha_a", "alpha_l", "alpha_q", "gamma1", "gamma2")
        at_most(self, 1_000_000, "iterations", "refinements", "curriculum_iters", why=" iterations")
        at_most(self, MAX_EXPLORATIONS, "n_cone", "n_local", why=" explorations a sample point")
        at_most(self, 10_000, "max_steps", "library_size", "policy_k", "stage_window")
        at_most(self, 2**32 - 1, "seed")  # numpy's legacy seeding (SB3) takes 32 bits
        self._check_gamma1()

    def _check_gamma1(self) -> None:
        """``gamma1`` is read by the position state and, with the tip rule, by the phase
        state; a phase-state config without the tip rule does not read it."""
        default = type(self).__dataclass_fields__["gamma1"].default
        if self.state == "phase" and self.phase is not None and self.phase.tip is None and self.gamma1 != default:
            raise ConfigError(
                "gamma1 is read by the position state and, with the tip rule, by the phase state on a stroke "
                "that does not cross itself; this config is the phase state without the tip rule (its γ1 is "
                "phase.gamma1)",
                field="gamma1",
            )

    @property
    def guided(self) -> bool:
        return self.method == "guided"

    @property
    def refine_at(self) -> frozenset[int]:
        """Iterations before which :meth:`SampledRL.refine` runs (see ``refinements``)."""
        if not self.guided:  # the naive pen has no demonstrations' start to draw from
            return frozenset()
        k = self.refinements + 1
        return frozenset(i for i in (j * self.iterations // k for j in range(1, k)) if 1 <= i < self.iterations)


@dataclass(frozen=True)
class StateChoice:
    """What the state rule chose for one stroke's knowledge (:func:`choose_state`): recorded
    beside the config (``state_choice.json``, ``metrics.json``), never written into it.

    Attributes:
        given: the config's ``state`` ('auto', 'position' or 'phase').
        state: the state the run learns and draws with ('position' or 'phase').
        gamma1: the γ1 it learns with.
        closest_return: units, where a rule measured it (None: not measured, or the mean
            never comes back).
        auto_distance: the 'auto' rule's threshold, when it decided.
        loop_distance: the tip rule's threshold, when it decided γ1.
        naive: 'auto' for the naive learner (no stages: the position state).
    """

    given: str
    state: str
    gamma1: float
    closest_return: float | None = None
    auto_distance: float | None = None
    loop_distance: float | None = None
    naive: bool = False

    @property
    def phase(self) -> bool:
        return self.state == "phase"

    def to_dict(self) -> dict:
        """The record (the fields that apply: a rule that did not decide leaves no key)."""
        d = {k: v for k, v in asdict(self).items() if v is not None}
        if not self.naive:
            del d["naive"]
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "state_choice") -> StateChoice:
        try:
            out = cls(**d)
        except TypeError as exc:
            raise ConfigError(f"{source}: not a state choice ({exc})") from None
        if out.state not in ("position", "phase") or out.given not in STATES:
            raise ConfigError(f"{source}: state {out.state!r} (given {out.given!r}) is not a policy state")
        return out


def auto_limit(auto: AutoRule, mean: np.ndarray, cyclic: bool) -> float:
    """The 'auto' rule's threshold (units) for a stroke whose ProMP mean is ``mean``:
    ``distance``, for a closed stroke at most L / 2π with ``circle_cap`` (:class:`AutoRule`)."""
    if not (cyclic and auto.circle_cap) or auto.distance == 0:
        return auto.distance
    closed = np.vstack([mean, mean[:1]])
    return float(min(auto.distance, np.linalg.norm(np.diff(closed, axis=0), axis=1).sum() / (2 * np.pi)))


def choose_state(rl: RLConfig, know: Knowledge) -> StateChoice:
    """The state and γ1 ``rl`` gives the stroke of ``know``, from the knowledge alone: the
    'auto' rule (:class:`AutoRule`) and the tip rule (:class:`TipRule`) read the ProMP mean's
    closest return to itself (~0.1 s on a word; measured only where a rule reads it)."""
    mean, cyclic = know.stages.mean_traj, know.stages.cyclic
    measured: dict[float, float] = {}

    def back(arc: float) -> float:
        if arc not in measured:
            measured[arc] = closest_return(mean, cyclic, arc)
        return measured[arc]

    state, extra = rl.state, {}
    if rl.state == "auto" and not rl.guided:
        state, extra = "position", {"naive": True}
    elif rl.state == "auto":
        limit = auto_limit(rl.auto, mean, cyclic)
        near = limit == 0 or back(rl.auto.arc) < limit
        state, extra = ("phase" if near else "position"), {"auto_distance": limit}
    tip = rl.phase.tip if rl.phase is not None else None
    if state == "position":
        gamma1 = rl.gamma1
    elif tip is not None:
        gamma1 = rl.phase.gamma1 if back(tip.arc) < tip.loop_distance else rl.gamma1
        extra["loop_distance"] = tip.loop_distance
    else:
        gamma1 = rl.phase.gamma1
    if measured:  # the first rule's measurement (both arcs are 30 unless set apart)
        r = next(iter(measured.values()))
        extra["closest_return"] = float(r) if np.isfinite(r) else None
    return StateChoice(given=rl.state, state=state, gamma1=gamma1, **extra)


__all__ = [
    "AutoRule",
    "HistoryConfig",
    "LEARNERS",
    "PhaseConfig",
    "RLConfig",
    "STATES",
    "StateChoice",
    "TipRule",
    "auto_limit",
    "choose_state",
]
