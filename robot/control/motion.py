r"""The commanded pen-tip trajectory: approach, pen down, trace, pen up, return home.

Sampled at the control rate as world positions of the rigid ``pen_site`` (where the tip is
at rest on its stop). While drawing, the site is commanded ``press_depth`` below the paper
surface, so the sprung pen is compressed by about that much (≈ preload + k·depth newtons).

Timing (every segment a minimum-jerk blend, :math:`s(\tau) = 10\tau^3 - 15\tau^4 + 6\tau^5`,
so velocity and acceleration start and end at zero):

1. **approach** from the home tip position to ``lift`` above the first point at
   ``travel_speed``;
2. **pen down** to the paper in ``down_time``, then ``settle_time`` still;
3. **trace** the path at ``draw_speed`` (m/s) — its arc length is traversed with a
   minimum-jerk profile when shorter than ``2·ramp_time``, else with ``ramp_time`` speed-up and
   slow-down blends around a constant-speed middle;
4. **pen up** by ``lift`` in ``down_time``, then ``lift_wait`` still: the spring's
   pre-compression keeps the tip in contact for a while as it unloads, and travelling before
   contact ends would smear ink;
5. **return** to the home tip position at ``travel_speed``.

The canvas path is first smoothed by ``chaikin`` rounds of Chaikin corner cutting (each
moves corners by at most a quarter of a segment: < 1 canvas unit for 4-unit steps), so the
arm never meets an instantaneous change of direction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError, RobotError
from robot.scene.mapping import PAPER_TOP, PaperLayout


@dataclass(frozen=True)
class MotionConfig:
    """Timing and geometry of the drawing motion."""

    draw_speed: float = 0.05
    """Pen speed while tracing, m/s."""
    travel_speed: float = 0.25
    """Pen speed of the approach and return moves, m/s."""
    lift: float = 0.03
    """Pen-up height above the paper, m."""
    press_depth: float = 0.002
    """How far below the paper surface the rigid pen site is commanded while drawing, m."""
    down_time: float = 0.6
    """Duration of pen down and of pen up, s."""
    settle_time: float = 0.2
    """Pause after the pen touches down, s."""
    lift_wait: float = 0.4
    """Pause after lifting, before travelling, s."""
    ramp_time: float = 0.3
    """Speed-up and slow-down time of the trace, s."""
    chaikin: int = 2
    """Rounds of Chaikin corner cutting applied to the canvas path."""
    control_dt: float = 0.01
    """Control period, s (100 Hz)."""
    slowdown: tuple[float, ...] = (0.7, 0.5, 0.35, 0.25)
    """``kgrl draw``: when the executed joints break a Franka limit, the stroke is planned and
    drawn again at these fractions of ``draw_speed`` in turn, until one keeps every limit (the
    heart's cusp broke joint 4's acceleration limit at 0.05 m/s, not at 0.035); () = never."""

    def __post_init__(self) -> None:
        require(self, "positive", "draw_speed", "travel_speed", "lift", "down_time", "ramp_time", "control_dt")
        require(self, "non_negative", "press_depth", "settle_time", "lift_wait", "chaikin")
        if any(not 0 < f < 1 for f in self.slowdown) or list(self.slowdown) != sorted(self.slowdown, reverse=True):
            raise ConfigError(f"slowdown must be decreasing fractions in (0, 1), got {self.slowdown}", field="slowdown")


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """:math:`10\\tau^3 - 15\\tau^4 + 6\\tau^5` on ``[0, 1]``."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t**2)


def bspline(s, dt: float) -> np.ndarray:
    r"""Uniform cubic B-spline basis at fractions ``s`` (scalar or ``(n,)``) of a control tick of
    ``dt`` s, and its time derivative: ``(2, 4, ...)`` weighting the last four knots (the
    tick's IK results), oldest first.

    How the online drawing turns 100 Hz IK results into 1 kHz joint set-points. The curve is
    :math:`C^2`: its jerk over a tick is the knots' third difference over :math:`dt^3`, the
    jerk of the motion itself (an interpolant through the knots with finite-difference
    velocities is only :math:`C^1`: its acceleration steps at every knot; docs/design.md,
    "The closed loop"). The price is lag: at the end of a tick the set-point is
    :math:`(q_{k-2} + 4 q_{k-1} + q_k)/6`, about one tick (10 ms) behind the newest IK result,
    within :math:`dt^2 |\ddot q| / 6` of the knot before it."""
    s = np.asarray(s, dtype=np.float64)
    b = np.array([(1 - s) ** 3, 3 * s**3 - 6 * s**2 + 4, -3 * s**3 + 3 * s**2 + 3 * s + 1, s**3]) / 6
    db = np.array([-3 * (1 - s) ** 2, 9 * s**2 - 12 * s, -9 * s**2 + 6 * s + 3, 3 * s**2]) / (6 * dt)
    return np.stack([b, db])


def chaikin(points: np.ndarray, rounds: int, closed: bool = False) -> np.ndarray:
    """Chaikin corner cutting of a polyline ``(n, 2)``; open ends are kept."""
    p = np.asarray(points, dtype=np.float64)
    for _ in range(rounds):
        if len(p) < 3:
            break
        q = 0.75 * p[:-1] + 0.25 * p[1:]
        r = 0.25 * p[:-1] + 0.75 * p[1:]
        mid = np.empty((2 * len(q), 2))
        mid[0::2], mid[1::2] = q, r
        p = np.vstack([p[:1], mid[1:-1], p[-1:]]) if not closed else mid
    return p


MIN_JERK_PEAK = 15 / 8
"""Peak over mean speed of a minimum-jerk move: one of length L and duration T peaks at
1.875 L/T, so a move planned as ``1.875 L / v`` long never exceeds the speed v."""


def _line(a: np.ndarray, b: np.ndarray, duration: float, dt: float) -> np.ndarray:
    n = max(int(np.ceil(duration / dt)), 1)
    s = min_jerk(np.arange(1, n + 1) / n)
    return a + s[:, None] * (b - a)


class Segment(NamedTuple):
    """Pen-site targets ``(k, 3)`` (world, m) at ``control_dt``, all of one :attr:`Plan.PHASES` phase."""

    phase: str
    targets: np.ndarray


def travel(a: np.ndarray, b: np.ndarray, config: MotionConfig) -> np.ndarray:
    """A minimum-jerk move in the air from ``a`` to ``b`` whose peak speed is
    ``travel_speed`` (at least 1 s long)."""
    duration = max(np.linalg.norm(b - a) / config.travel_speed * MIN_JERK_PEAK, 1.0)
    return _line(a, b, duration, config.control_dt)


def above(w: np.ndarray, config: MotionConfig) -> np.ndarray:
    """The point ``lift`` above the paper over the pen-down target ``w`` (which is
    ``press_depth`` below the surface)."""
    return np.asarray(w, dtype=np.float64) + [0, 0, config.lift + config.press_depth]


def pen_down(a: np.ndarray, w: np.ndarray, config: MotionConfig, phase: str = "approach") -> list[Segment]:
    """From ``a`` in the air to above ``w``, down onto the paper in ``down_time`` and a
    ``settle_time`` dwell there, so the pen's spring is compressed before the trace."""
    dt = config.control_dt
    top = above(w, config)
    return [
        Segment(phase, travel(a, top, config)),
        Segment("down", _line(top, w, config.down_time, dt)),
        Segment("down", np.repeat(np.asarray(w, float)[None], max(int(config.settle_time / dt), 1), axis=0)),
    ]


def pen_up(w: np.ndarray, b: np.ndarray | None, config: MotionConfig, phase: str = "return") -> list[Segment]:
    """Up from ``w`` in ``down_time``, a ``lift_wait`` dwell above it, then (unless ``b`` is
    None) the travel to ``b``."""
    dt = config.control_dt
    top = above(w, config)
    segs = [
        Segment("up", _line(np.asarray(w, float), top, config.down_time, dt)),
        Segment("up", np.repeat(top[None], max(int(config.lift_wait / dt), 1), axis=0)),
    ]
    if b is not None:
        segs.append(Segment(phase, travel(top, np.asarray(b, float), config)))
    return segs


def _along(path: np.ndarray, speed: float, ramp: float, dt: float) -> np.ndarray:
    """Samples of a polyline ``(m, 3)`` traversed at ``speed`` with smooth start and stop."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    L = s_knots[-1]
    if L <= 0:
        return path[:1]
    T_const = L / speed
    if T_const <= 2 * ramp:  # short stroke: one minimum-jerk move (peak speed 1.875 L/T)
        T = max(MIN_JERK_PEAK * L / speed, dt)
        s = L * min_jerk(np.arange(1, int(np.ceil(T / dt)) + 1) * dt / T)
    else:
        # speed profile v(t) = speed * min_jerk ramp up / down; integrate numerically
        T = T_const + ramp  # the two half-speed ramps add ramp/2 each
        t = np.arange(1, int(np.ceil(T / dt)) + 1) * dt
        v = speed * np.minimum(min_jerk(t / ramp), min_jerk((T - t) / ramp))
        s = np.cumsum(v) * dt
        s *= L / s[-1]
    return np.stack([np.interp(s, s_knots, path[:, k]) for k in range(3)], axis=1)


@dataclass
class Plan:
    """Targets ``(K, 3)`` (world, m) of the pen site at ``control_dt``, a phase label per
    sample, and the smoothed commanded canvas path (units)."""

    targets: np.ndarray
    phase: np.ndarray
    canvas_path: np.ndarray
    dt: float

    PHASES = ("approach", "down", "trace", "up", "return", "travel")
    stroke: np.ndarray | None = None
    """Per sample, the stroke it belongs to from that stroke's pen-down to its pen-up (-1 on
    the way there, between strokes and back); None for a single stroke."""
    paths: list | None = None
    """A drawing's commanded canvas paths, one per stroke (``canvas_path`` is the first)."""

    @property
    def duration(self) -> float:
        return len(self.targets) * self.dt

    @classmethod
    def of(cls, segments: list[Segment], canvas_path: np.ndarray, dt: float) -> Plan:
        """The plan that runs ``segments`` one after another."""
        targets = np.concatenate([s.targets for s in segments])
        phase = np.concatenate([np.full(len(s.targets), cls.PHASES.index(s.phase)) for s in segments])
        return cls(targets, phase, canvas_path, dt)


def plan_strokes(
    canvas_paths: list[np.ndarray], layout: PaperLayout, home_tip: np.ndarray, config: MotionConfig = MotionConfig()
) -> Plan:
    """The whole motion for a drawing of several strokes, drawn in the order given: down onto
    the first, trace it, lift the pen (``pen_up``), travel in the air at ``travel_speed`` to
    above the next stroke's start, set the pen down there, ... and return home after the last.
    Each path is smoothed like a single stroke's (``chaikin``)."""
    dt = config.control_dt
    z_draw = PAPER_TOP - config.press_depth
    home_tip = np.asarray(home_tip, dtype=np.float64)
    smoothed, segs, owner = [], [], []
    at = home_tip
    for k, cp in enumerate(canvas_paths):
        p = np.asarray(cp, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
            raise RobotError(f"stroke {k}: canvas path must be a finite (n>=2, 2) array, got shape {p.shape}")
        p = chaikin(p, config.chaikin)
        smoothed.append(p)
        world = layout.canvas_to_world(p, z_draw)
        down = pen_down(at, world[0], config, phase="approach" if k == 0 else "travel")
        segs += down
        owner += [-1] + [k] * (len(down) - 1)
        segs.append(Segment("trace", _along(world, config.draw_speed, config.ramp_time, dt)))
        owner.append(k)
        last = k == len(canvas_paths) - 1
        up = pen_up(world[-1], home_tip if last else None, config)
        segs += up
        owner += [k] * 2 + [-1] * (len(up) - 2)
        at = above(world[-1], config)
    plan = Plan.of(segs, smoothed[0], dt)
    plan.stroke = np.concatenate([np.full(len(s.targets), o) for s, o in zip(segs, owner)])
    plan.paths = smoothed
    return plan


def plan_drawing(
    canvas_path: np.ndarray, layout: PaperLayout, home_tip: np.ndarray, config: MotionConfig = MotionConfig()
) -> Plan:
    """The whole motion for one stroke ``canvas_path (n, 2)`` (canvas units)."""
    p = np.asarray(canvas_path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
        raise RobotError(f"canvas path must be a finite (n>=2, 2) array, got shape {p.shape}")
    p = chaikin(p, config.chaikin)
    dt = config.control_dt
    z_draw = PAPER_TOP - config.press_depth
    world = layout.canvas_to_world(p, z_draw)
    home_tip = np.asarray(home_tip, dtype=np.float64)
    parts = [
        *pen_down(home_tip, world[0], config),
        Segment("trace", _along(world, config.draw_speed, config.ramp_time, dt)),
        *pen_up(world[-1], home_tip, config),
    ]
    return Plan.of(parts, p, dt)


__all__ = [
    "MotionConfig",
    "Plan",
    "Segment",
    "plan_drawing",
    "plan_strokes",
    "pen_down",
    "pen_up",
    "travel",
    "above",
    "chaikin",
    "min_jerk",
    "bspline",
]
