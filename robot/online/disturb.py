"""Disturbances of a drawing, seeded: what a real arm meets that a replayed path cannot see.

Kinds (``DisturbConfig.kind``):

* ``none``;
* ``push`` — a horizontal force pulse of ``push_force`` N for ``push_duration`` s on the
  hand (link7), in a random direction, at a random moment of the trace;
* ``start`` — the pen is set down ``start_min_mm``–``start_max_mm`` from the intended start
  in a random direction (kept on the sheet). An open-loop program replays its stroke from
  where it was set down: it does not know where the pen is on the paper;
* ``slip`` — the sheet slides ``slip_mm`` in a random horizontal direction, with a
  minimum-jerk profile over ``slip_duration`` s from a random moment of the trace. The
  closed loop reads the pen in the sheet's frame (as a camera or marker would), and ink is
  scored in the sheet's frame;
* ``lift`` — the pen loses contact with the paper for ``lift_duration`` s from a random
  moment (a skipping, sticking pen): a force of ``lift_force`` N pulls the sprung pen up into
  its holder, so the tip leaves the paper, then lets it go.

Forces rise and fall with a minimum-jerk ramp of ``RAMP`` s, as a hand's or a pen's would.

"A random moment" is ``t_trace_start + U(window) · trace_duration`` of the expected trace;
every draw comes from ``numpy.random.default_rng(seed)``, so a disturbance is a function of
its config and seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError
from robot.control.motion import min_jerk

KINDS = ("none", "push", "start", "slip", "lift")

RAMP = 0.02
"""Rise and fall time of the push and lift forces, s."""

RANGES = {
    "push_force": (0.0, 100.0),
    "lift_force": (0.0, 20.0),
    "push_duration": (0.01, 1.0),
    "start_min_mm": (0.0, 60.0),
    "start_max_mm": (0.0, 60.0),
    "slip_mm": (0.0, 20.0),
    "slip_duration": (0.05, 2.0),
    "lift_duration": (0.02, 1.0),
}
"""Accepted range of each magnitude (inclusive)."""


@dataclass(frozen=True)
class DisturbConfig:
    """One disturbance and its magnitudes."""

    kind: str = "none"
    """none, push, start, slip or lift."""
    seed: int = 0
    """Seed of the disturbance's random draws (moment, direction, distance)."""
    push_force: float = 30.0
    """Force of the push on the hand, N."""
    push_duration: float = 0.15
    """Duration of the push, s."""
    start_min_mm: float = 10.0
    """Smallest distance of the displaced start, mm."""
    start_max_mm: float = 40.0
    """Largest distance of the displaced start, mm."""
    slip_mm: float = 5.0
    """How far the sheet slides, mm."""
    slip_duration: float = 0.5
    """Duration of the slide, s."""
    lift_duration: float = 0.3
    """How long the pen loses contact, s."""
    lift_force: float = 5.0
    """Upward force on the pen that lifts its tip, N (the spring gives 0.5 N + 300 N/m)."""
    window: tuple[float, float] = (0.2, 0.8)
    """Fractions of the trace between which the event starts."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"unknown disturbance {self.kind!r}; choose from {', '.join(KINDS)}", field="kind")
        require(self, "non_negative", "seed")
        for name, (lo, hi) in RANGES.items():
            v = getattr(self, name)
            if not (isinstance(v, int | float) and lo <= v <= hi):
                raise ConfigError(f"{name} must be in [{lo:g}, {hi:g}], got {v!r}", field=name)
        if self.start_min_mm > self.start_max_mm:
            raise ConfigError(
                f"start_min_mm ({self.start_min_mm}) must be <= start_max_mm ({self.start_max_mm})",
                field="start_min_mm",
            )
        w = self.window
        if len(w) != 2 or not 0 <= w[0] <= w[1] <= 1:
            raise ConfigError(f"window must be two fractions 0 <= a <= b <= 1, got {w}", field="window")


@dataclass(frozen=True)
class Disturbance:
    """A drawn disturbance: what happens, when (s of simulated time) and which way."""

    kind: str
    t0: float = 0.0
    duration: float = 0.0
    direction: tuple[float, float] = (1.0, 0.0)
    magnitude: float = 0.0  # N (push, lift), m (start offset, slip)

    def active(self, t: float) -> bool:
        return self.kind in ("push", "lift") and self.t0 <= t < self.t0 + self.duration

    def envelope(self, t: float) -> float:
        """0..1: the force's minimum-jerk rise and fall around ``[t0, t0 + duration]``."""
        if not self.active(t):
            return 0.0
        a, b = (t - self.t0) / RAMP, (self.t0 + self.duration - t) / RAMP
        return float(min(min_jerk(np.array([a]))[0], min_jerk(np.array([b]))[0]))

    def force(self, t: float) -> np.ndarray:
        """Force at time ``t``, ``(3,)`` N: on the hand (push) or the pen (lift, upwards)."""
        e = self.envelope(t)
        if e == 0.0:
            return np.zeros(3)
        if self.kind == "lift":
            return np.array([0.0, 0.0, e * self.magnitude])
        return e * np.array([*np.multiply(self.direction, self.magnitude), 0.0])

    def sheet_offset(self, t) -> np.ndarray:
        """Displacement of the sheet at time(s) ``t``, ``(..., 2)`` m."""
        t = np.asarray(t, dtype=np.float64)
        if self.kind != "slip":
            return np.zeros(t.shape + (2,))
        s = min_jerk((t - self.t0) / self.duration)
        return s[..., None] * (self.magnitude * np.asarray(self.direction))

    def start_offset(self) -> np.ndarray:
        """Displacement of the start, ``(2,)`` m."""
        if self.kind != "start":
            return np.zeros(2)
        return self.magnitude * np.asarray(self.direction)

    def event(self) -> dict:
        """For reports and the Rerun timeline."""
        return {
            "kind": self.kind,
            "t0": self.t0,
            "duration": self.duration,
            "direction": list(self.direction),
            "magnitude": self.magnitude,
        }


def draw_disturbance(config: DisturbConfig, t_trace: float, trace_duration: float) -> Disturbance:
    """The seeded disturbance of ``config`` for a trace starting at ``t_trace`` (s) that is
    expected to last ``trace_duration`` s."""
    rng = np.random.default_rng(config.seed)
    angle = rng.uniform(0.0, 2 * np.pi)
    direction = (float(np.cos(angle)), float(np.sin(angle)))
    t0 = float(t_trace + rng.uniform(*config.window) * trace_duration)
    k = config.kind
    if k == "push":
        return Disturbance(k, t0, config.push_duration, direction, config.push_force)
    if k == "slip":
        return Disturbance(k, t0, config.slip_duration, direction, config.slip_mm * 1e-3)
    if k == "lift":
        return Disturbance(k, t0, config.lift_duration, direction, config.lift_force)
    if k == "start":
        d = rng.uniform(config.start_min_mm, config.start_max_mm) * 1e-3
        return Disturbance(k, 0.0, 0.0, direction, float(d))
    return Disturbance("none")


__all__ = ["DisturbConfig", "Disturbance", "draw_disturbance", "KINDS", "RANGES"]
