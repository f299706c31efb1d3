"""Sampled-state RL's hyperparameters (:class:`RLConfig`) and the rule that picks the policy's
state: one dataclass, without the learner (:mod:`kgrl.learn.sampled_rl`), so that parsing
options and run configs does not import its kernels."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

import numpy as np

from kgrl.config import defaults, require
from kgrl.errors import ConfigError
from kgrl.knowledge.phase import closest_return

if TYPE_CHECKING:
    from kgrl.knowledge.extract import Knowledge


STATES = ("auto", "position", "phase")
"""The policy's state (:attr:`RLConfig.state`)."""

AUTO_FIELDS = ("auto_distance",)
"""Read by the ``'auto'`` state's rule only."""

PHASE_FIELDS = (
    "phase_radius",
    "phase_band",
    "phase_ahead",
    "phase_heading",
    "phase_back",
    "phase_travel",
    "history",
    "history_lag",
    "phase_gamma1",
    "tip_gamma1",
    "loop_distance",
    "auto_arc",
    "skip_delay",
    "rescue",
)
"""The :class:`RLConfig` fields only the phase state reads (``auto_arc``: and the ``'auto'``
state's rule, :func:`kgrl.knowledge.phase.closest_return`'s arc)."""


KNOWLEDGE_FIELDS = (
    "method",
    "state",
    "auto_distance",
    "auto_arc",
    "phase_radius",
    "phase_band",
    "phase_ahead",
    "phase_heading",
    "phase_back",
    "phase_travel",
    "policy_k",
    "action_length",
    "seed",
)
"""The :class:`RLConfig` fields the knowledge policy alone (experiment 5) reads: its state,
the reading between its states and its actions' length. It runs no RL, so no other field."""


NAIVE_UNREAD = ("curriculum_iters", "refinements", "refine_spacing", "stage_window", "resample_knowledge")
"""The :class:`RLConfig` fields naive sampled RL (experiment 2) does not read: it has no
stages, no demonstrations' start to grow from or draw from, and no knowledge action."""


@dataclass(frozen=True)
class RLConfig:
    """Hyperparameters of sampled-state RL (§4.2, §5.2)."""

    method: str = "guided"
    """'guided' (experiment 1) or 'naive' (experiment 2)."""
    iterations: int = 100
    """Complete iterations over all sample points (paper: 100)."""
    n_cone: int = 10
    """Constrained random explorations per sample point and iteration (paper: 10)."""
    n_local: int = 5
    """Minor local explorations per sample point and iteration (paper: 5)."""
    max_steps: int = 50
    """Longest exploration rollout, steps (paper: 50)."""
    gamma1: float = 0.97
    """Discount of rewards within a rollout (eq. 10's γ1; with ``bootstrap`` 'elapsed' also of
    the later stage's Q, by γ1^τ) — of the position state (the phase state's is
    ``phase_gamma1`` on a stroke that crosses itself, see ``tip_gamma1``; :attr:`discount`).
    The paper gives no value. A detour of k steps costs
    γ1^k of all that follows, so it decides whether a sharp tip is drawn: going into a tip
    and out again takes ~3 steps more than cutting it, 27 % of what follows at 0.9 (the
    value ``--preset paper`` keeps) and 9 % at 0.97 (README, "Sharp tips: the credit
    horizon", measured)."""
    gamma2: float = 0.9
    """Discount of the later stage's Q (eq. 10's γ2)."""
    bootstrap: str = "elapsed"
    """'elapsed': γ2·γ1^τ·Q_s' (default, see module doc); 'paper': γ2·Q_s'."""
    r_punish: float = 1000.0
    """Return of a rollout that never reaches a later stage (eq. 10's R_punish)."""
    alpha_a: float = 0.5
    """Policy update coefficient α_a (eq. 11)."""
    alpha_l: float = 0.5
    """Library update coefficient α_L (eq. 12)."""
    alpha_q: float = 0.5
    """Q update coefficient."""
    q_target: str = "best"
    """What Q moves towards: 'best' (default) — the best candidate's return, i.e. the value of
    the action eq. 11 moves the policy towards (optimistic, as a max over noisy returns is,
    but bounded by the elapsed-time bootstrap; the prototype found no difference to
    'current'); 'current' — the return of the current action's rollout (an on-policy
    estimate, like SARSA)."""
    library_size: int = 8
    """N_max^L, entries per sample point's experience-strategy library."""
    local_angle: float = 0.15
    """Standard deviation of a local exploration's rotation, radians."""
    local_length: float = 0.3
    """Standard deviation of a local exploration's length change, units."""
    stage_window: int = 3
    """A rollout succeeds on reaching a stage 1..stage_window ahead (cyclic when closed)."""
    policy_k: int = 4
    """Sample points averaged when reading the policy between them (1 = nearest)."""
    action_length: float = 4.0
    """Policy actions are renormalised to this length after each update (0 = keep the
    blended length); the step bound 4 draws the ~600-unit flower in ~150 of 200 steps."""
    curriculum_iters: int = 10
    """Iterations over which the active set grows from the demonstrations outwards (0 = all
    active at once; the naive method ignores it)."""
    refinements: int = 4
    """How many times sample points are added along the current drawing (:meth:`SampledRL.refine`),
    evenly over the run: before iterations ⌊i · iterations / (refinements + 1)⌋, i = 1..
    refinements (100 iterations: 20, 40, 60, 80). Guided only; 0 = never, the paper's fixed
    sampled states. Measured in the README ("Refinement")."""
    refine_spacing: float = 2.0
    """A position of the drawing becomes a sample point unless one lies within this many
    units; at most one per refine_spacing × refine_spacing square (one reward cell)."""
    state: str = "auto"
    """The policy's state: 'position' (the paper: the pen position alone), 'phase' (position
    and the knowledge's time stage, tracked along the drawing; :mod:`kgrl.knowledge.phase`):
    sample states, Q, libraries, the reading between states and refinement then carry the
    phase, so a stroke that passes one place twice is drawn on both passes — guided and
    knowledge-only runs, the naive learner has no stages; or 'auto' (default): 'phase' where
    the stroke comes back to itself or turns sharply — the knowledge's mean comes within
    ``auto_distance`` units of itself between points more than ``auto_arc`` units apart
    along it (:func:`kgrl.knowledge.phase.closest_return`) — else 'position' (and always for
    the naive learner). Why this default: on the suite the phase state meets every cell the
    position state meets and ten more, and where 'auto' leaves the position state (smooth
    strokes) both meet the target and the position state costs a third less time (README,
    "The two states side by side"). :meth:`resolved` applies the rule; a run records the
    state it chose (``metrics.json``, ``policy.npz``)."""
    auto_distance: float = 24.0
    """'auto': the closest return (units) below which a stroke gets the phase state; 0 = the
    phase state on every stroke. A crossing returns to ~0, a corner of interior angle θ to
    about ``auto_arc·sin(θ/2)``, a smooth stroke to about ``auto_arc``; so 24 takes every
    loop, cusp and corner sharper than ~105° and leaves smooth strokes to the position state
    (the suite's values and why: README, "The two states side by side")."""
    auto_arc: float = 30.0
    """'auto': how far apart along the mean (units) two points must be to count as a return
    rather than neighbours — longer than a sharp tip's two legs within ``auto_distance``."""
    phase_radius: float = 15.0
    """Phase state: a lookup cell holds a tracker entry for every stage whose part of the
    ProMP mean passes within this many units (past the ±3 reward line and the ~15-unit spread
    of copied demonstrations)."""
    phase_band: int = 1
    """Phase state: the reading at stage j averages the states of stages j ± phase_band, and
    a point gets a state of its own for every other pass more than phase_band stages away."""
    phase_ahead: int = 2
    """Phase state: the tracker moves on at most this many stages at a step."""
    phase_heading: float = 0.0
    """Phase state: how many units farther the tracker counts a pass of the mean that runs
    against the pen's last move (:mod:`kgrl.knowledge.phase`); 0 (default) = by position
    alone. Why 0: README, "Cursive"."""
    phase_back: int = 1
    """Phase state: the tracker may step back this many stages (a pen pushed back)."""
    phase_travel: float = 0.0
    """Phase state: the tracker moves past a stage only once the pen has drawn this share of
    the stage's length of the mean since its phase last changed (:mod:`kgrl.knowledge.phase`);
    0 = no such rule."""
    phase_gamma1: float = 0.9
    """Phase state: its γ1 on a stroke that crosses itself (with ``tip_gamma1``; on every
    stroke without). Lower than ``gamma1``: at 0.97 the cursive words lost cells while the
    star and the heart gained (README, "Sharp tips: the credit horizon", measured)."""
    tip_gamma1: bool = True
    """Phase state: a stroke that does not cross itself — its knowledge's mean never comes
    within ``loop_distance`` units of itself (:func:`kgrl.knowledge.phase.closest_return`):
    tips and cusps, not loops — learns with ``gamma1``, the longer credit horizon a detour
    into a tip needs; ``phase_gamma1`` stays for the strokes that cross themselves. Decided
    from the knowledge alone, before the learning (:meth:`resolved`). False:
    ``phase_gamma1`` on every stroke (what a run folder from before this option repeats)."""
    loop_distance: float = 3.0
    """Phase state with ``tip_gamma1``: the closest return (units) below which a stroke
    crosses itself. A crossing comes back to ~0, a tip of interior angle θ to about
    ``auto_arc·sin(θ/2)`` (the suite's values: README, "Tips with the longer horizon")."""
    history: bool = False
    """Phase state: an exploration from a state of stage k starts on the canvas the current
    drawing had painted before it reached stage k - history_lag, not on a fresh one
    (:mod:`kgrl.learn.history`); False (default): the paper's fresh canvas. Why off:
    README, "Cursive"."""
    history_lag: int = 1
    """Phase state: stages behind a state whose cells still pay in its explorations."""
    skip_delay: bool = True
    """Phase state: eq. 10 delays the later stage's Q by max(τ, P/ℓ) steps, P the units of
    the knowledge's mean between the rollout's start state and the state it reached, ℓ the
    action length — a rollout that cut across part of the stroke (a retraced spike's way up
    and down) delays what follows as much as drawing it would; False: by τ alone (eq. 10 as
    the paper writes it). Why this default: without it the cut pays, so the learner keeps
    skipping spikes and narrow loop tops; with it the suite and words outside it drew more
    (README, "A cut pays for what it skipped", measured)."""
    rescue: bool = True
    """Phase state: a state none of whose explorations reached a later stage this iteration
    (all punished) takes its knowledge action again, instead of keeping its own. Why: the
    learned actions of neighbouring states can come to turn the pen in a circle (seen at a
    b's spike, where the knowledge's mean turns below the tip); every exploration there is
    one action and then the current policy, falls back into the circle and is punished, and
    eq. 11 keeps the circle for the rest of the run — the drawing stands still there (README,
    "Cursive", measured). False: eq. 11 alone (what a run folder from before this option
    repeats)."""
    resample_knowledge: bool = True
    """Redraw a_know's random target time (eq. 6) every iteration for the cone anchors."""
    seed: int = 0
    """Seed of every random draw of the run."""

    def __post_init__(self) -> None:
        if self.method not in ("guided", "naive"):
            raise ConfigError(f"method must be 'guided' or 'naive', got {self.method!r}")
        if self.q_target not in ("current", "best"):
            raise ConfigError(f"q_target must be 'current' or 'best', got {self.q_target!r}")
        if self.state not in STATES:
            raise ConfigError(f"state must be one of {STATES}, got {self.state!r}", field="state")
        if self.state == "phase" and self.method == "naive":
            raise ConfigError(
                "state 'phase' needs the knowledge's stages; the naive learner has none (use state 'position')",
                field="state",
            )
        require(self, "positive", "phase_radius", "loop_distance")
        require(self, "non_negative", "phase_heading", "phase_travel", "history_lag")
        for names, needs, only in (
            (PHASE_FIELDS, ("phase", "auto"), "the phase state"),
            (AUTO_FIELDS, ("auto",), "the 'auto' state's rule"),
        ):
            changed = [f for f, d in defaults(RLConfig, names).items() if getattr(self, f) != d]
            if changed and self.state not in needs:
                raise ConfigError(
                    f"{changed[0]} is read by {only} only, and the state is {self.state!r}", field=changed[0]
                )
        require(self, "positive", "auto_arc")
        require(self, "non_negative", "auto_distance")
        require(self, "non_negative", "phase_band", "phase_back")
        require(self, "at_least_one", "phase_ahead")
        if self.bootstrap not in ("elapsed", "paper"):
            raise ConfigError(f"bootstrap must be 'elapsed' or 'paper', got {self.bootstrap!r}")
        require(self, "at_least_one", "iterations", "max_steps", "library_size", "stage_window", "policy_k")
        require(
            self,
            "non_negative",
            "n_cone",
            "n_local",
            "r_punish",
            "local_angle",
            "local_length",
            "action_length",
            "curriculum_iters",
            "refinements",
            "seed",
        )
        require(self, "positive", "refine_spacing")
        require(self, "fraction", "alpha_a", "alpha_l", "alpha_q", "gamma1", "gamma2", "phase_gamma1")
        if self.state == "phase" and not self.tip_gamma1 and self.gamma1 != defaults(RLConfig, ("gamma1",))["gamma1"]:
            raise ConfigError(
                "gamma1 is read by the position state and, with tip_gamma1, by "
                "the phase state on a stroke that does not cross itself; the "
                "state is 'phase' without tip_gamma1 (its γ1 is phase_gamma1)",
                field="gamma1",
            )

    @property
    def guided(self) -> bool:
        return self.method == "guided"

    def state_choice(self, know: Knowledge) -> dict:
        """What the ``state`` rule picks for ``know``: ``{"given", "state", "gamma1"}`` (the
        γ1 the run learns with), for 'auto' the measured ``closest_return`` (units; None if
        the mean never comes back) and the ``auto_distance`` it was held against, for the
        phase state with ``tip_gamma1`` the ``closest_return`` and ``loop_distance``. A run
        records it (``metrics.json``)."""
        back = None  # measured only where a rule reads it (~0.1 s on a word)
        if (self.state == "auto" and self.auto_distance > 0) or (self.state != "position" and self.tip_gamma1):
            back = closest_return(know.stages.mean_traj, know.stages.cyclic, self.auto_arc)
        choice = {"given": self.state, "state": self.state}
        if self.state == "auto":
            phase = self.guided and (self.auto_distance == 0 or back < self.auto_distance)
            choice.update(state="phase" if phase else "position", auto_distance=self.auto_distance)
            if not self.guided:
                choice["naive"] = True  # no stages: the position state whatever the stroke
        if back is not None:
            choice["closest_return"] = float(back) if np.isfinite(back) else None
        if choice["state"] == "position":
            choice["gamma1"] = self.gamma1
        elif self.tip_gamma1:
            choice.update(
                loop_distance=self.loop_distance, gamma1=self.phase_gamma1 if back < self.loop_distance else self.gamma1
            )
        else:
            choice["gamma1"] = self.phase_gamma1
        return choice

    def resolved(self, know: Knowledge, choice: dict | None = None) -> RLConfig:
        """This config with an ``'auto'`` state replaced by the one its rule picks for
        ``know`` (``choice``, from :meth:`state_choice`, when already made), and the options
        the picked state does not read (the rule's, and the phase's for 'position') back at
        their defaults; for the phase state with ``tip_gamma1``, ``phase_gamma1`` becomes the
        γ1 it learns with (``gamma1`` on a stroke that does not cross itself) and
        ``tip_gamma1`` is off, so resolving again changes nothing. A position-state config is
        returned as it is."""
        if self.state == "position":
            return self
        choice = choice or self.state_choice(know)
        cfg = self
        if self.state == "auto":
            unread = AUTO_FIELDS + (() if choice["state"] == "phase" else PHASE_FIELDS)
            cfg = replace(self, state=choice["state"], **defaults(RLConfig, unread))
        if cfg.state == "phase" and cfg.tip_gamma1:  # decided: γ1 is phase_gamma1 from here on
            cfg = replace(cfg, phase_gamma1=choice["gamma1"], tip_gamma1=False, **defaults(RLConfig, ("gamma1",)))
        return cfg

    @property
    def discount(self) -> float:
        """γ1 of this config's state: ``phase_gamma1`` for 'phase', else ``gamma1`` (an 'auto'
        state, and the phase's γ1 by ``tip_gamma1``, are resolved first: :meth:`resolved`)."""
        return self.phase_gamma1 if self.state == "phase" else self.gamma1

    @property
    def refine_at(self) -> frozenset[int]:
        """Iterations before which :meth:`SampledRL.refine` runs (see ``refinements``)."""
        if not self.guided:  # the naive pen has no demonstrations' start to draw from
            return frozenset()
        k = self.refinements + 1
        return frozenset(i for i in (j * self.iterations // k for j in range(1, k)) if 1 <= i < self.iterations)


def unread_by(method: str) -> tuple[str, ...]:
    """The :class:`RLConfig` fields a run of ``method`` never reads, in field order: for
    'knowledge' (experiment 5: no RL) all but :data:`KNOWLEDGE_FIELDS`; for 'naive' the
    guided-only ones (:data:`NAIVE_UNREAD`) and, since its state is always 'position', the
    phase state's and the 'auto' rule's; for 'guided' none. ``kgrl train`` refuses them when
    given; a sweep (:mod:`kgrl.experiments.suite`) passes a run only the others."""
    if method == "knowledge":
        return tuple(f.name for f in fields(RLConfig) if f.name not in KNOWLEDGE_FIELDS)
    if method == "naive":
        return tuple(f.name for f in fields(RLConfig) if f.name in NAIVE_UNREAD + PHASE_FIELDS + AUTO_FIELDS)
    return ()


__all__ = ["KNOWLEDGE_FIELDS", "NAIVE_UNREAD", "RLConfig", "STATES", "PHASE_FIELDS", "AUTO_FIELDS", "unread_by"]
