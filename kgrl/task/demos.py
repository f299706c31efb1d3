"""Human-like demonstrations: a seeded generator, and their statistics on a task.

Files (reading and writing demonstrations) live in :mod:`kgrl.task.files`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.config import at_most, defaults, require
from kgrl.errors import ConfigError
from kgrl.task.canvas import TaskConfig
from kgrl.task.reward import Task
from kgrl.task.scoring import polyline_coverage, polyline_return
from kgrl.task.stroke import StandardTrajectory

MAX_DEMOS = 1000
"""Most demonstrations a generated set may have (DTW aligns each to a reference)."""
MAX_POINTS = 100_000
"""Most points a generated demonstration may have."""
MAX_DTW_CELLS = 3e10
"""Most DTW cells (point pairs compared) the demonstrations' alignment may take: all pairs of
demonstrations for the medoid, then each against it — about (Σ n_i)² / 2 for n_i points each.
The compiled DTW fills ~0.5-1e9 cells a second here, so this is about a minute."""


@dataclass(frozen=True)
class DemoConfig:
    """How the synthetic human demonstrations deviate from the standard trajectory.

    Three profiles (``profile``), all with the same seeded speed variation, personal
    deviation and tremor:

    * ``paper`` (default) — the flower setting of the paper's experiments: every demo
      displaced by ``offset`` units along the stroke's right-hand normal (in the near band),
      less where another part of the stroke is near on that side (``offset_room``);
    * ``online`` — on the stroke (no systematic displacement), only noise;
    * ``offline`` — what people do when they copy a shape: the whole drawing shifted by
      ~``shift`` units (one direction for the demonstrator, each demo ±20 % of it), drawn
      at ``scale`` (±0.02) about the stroke's centre, turned by up to ±``rotate_deg``, and
      started and ended ``end_offset`` units beside the stroke's ends (a short lead-in and
      lead-out across the end).
    """

    profile: str = "paper"
    """'paper', 'online' or 'offline' (see the class doc)."""
    n_demos: int = 10
    """Number of demonstrations."""
    min_points: int = 300
    """Shortest demonstration, in points."""
    max_points: int = 480
    """Longest demonstration, in points."""
    offset: float = 6.0
    """Systematic offset along the stroke's right-hand normal (outward for a counter-clockwise
    closed stroke), in units: puts the demonstrations' mean in the near band, off the line."""
    deviation: float = 2.0
    """Amplitude (units) of each demonstrator's smooth personal deviation (3 harmonics)."""
    speed_variation: float = 0.5
    """Amplitude in [0, 1) of the speed modulation along the stroke (0 = constant speed)."""
    tremor: float = 0.25
    """Standard deviation (units) of the lightly smoothed hand tremor."""
    shift: float = 15.0
    """offline: length of the systematic shift, units."""
    scale: float = 0.93
    """offline: drawing scale about the stroke's centre (people draw copies ~7 % smaller)."""
    rotate_deg: float = 3.0
    """offline: largest rotation of a demo about the stroke's centre, degrees."""
    end_offset: float = 6.0
    """offline: how far beside the stroke's ends a demo starts and ends, units."""
    offset_room: float = 0.5
    """paper: the offset at a point is at most ``offset_room`` × half the room on its side —
    the distance along the right-hand normal to the next part of the stroke that way
    (:func:`room`). Two passes of a narrow loop offset toward each other then keep
    their gap, and a tight turn keeps its radius, where a plain offset would fold the loop
    into a cusp; a person copying a loop draws a loop. The flower has room everywhere: its
    demonstrations are the paper's setting's to the bit."""
    offset_slope: float = 0.5
    """paper: where ``offset_room`` caps the offset, it changes by at most this many units per
    unit of arc length (a smooth hand: no step at a crossing, where the room is nil)."""
    seed: int = 0
    """Seed of every random draw of the generator."""

    def __post_init__(self) -> None:
        if not 1 <= self.n_demos <= MAX_DEMOS:
            raise ConfigError(f"n_demos must be in 1..{MAX_DEMOS}, got {self.n_demos}", field="n_demos")
        if self.max_points > MAX_POINTS:
            raise ConfigError(
                f"max_points must be <= {MAX_POINTS:,} (a demonstration of more points "
                f"than that is not a person's), got {self.max_points}",
                field="max_points",
            )
        if not 2 <= self.min_points <= self.max_points:
            raise ConfigError(f"need 2 <= min_points <= max_points, got {self.min_points}, {self.max_points}")
        if not 0 <= self.speed_variation < 1:
            raise ConfigError(f"speed_variation must be in [0, 1), got {self.speed_variation}", field="speed_variation")
        require(self, "non_negative", "deviation", "tremor", "seed", "shift", "rotate_deg", "end_offset", "offset")
        require(self, "positive", "scale", "offset_room", "offset_slope")
        at_most(self, 2**32 - 1, "seed")
        work = self.n_demos**2 * self.max_points**2 / 2
        if work > MAX_DTW_CELLS:
            raise ConfigError(
                f"n_demos {self.n_demos} of up to {self.max_points:,} points: aligning them takes {work:.1e} DTW "
                f"cells, more than this machine does in a minute ({MAX_DTW_CELLS:.0e}); fewer or shorter demonstrations",
                field="n_demos",
            )
        if self.profile not in PROFILES:
            raise ConfigError(f"profile must be one of {PROFILES}, got {self.profile!r}", field="profile")
        for profile, names in PROFILE_FIELDS.items():
            changed = [f for f, d in defaults(DemoConfig, names).items() if getattr(self, f) != d]
            if changed and self.profile != profile:
                raise ConfigError(
                    f"{changed[0]} is read by the {profile!r} profile only, and the profile is {self.profile!r}",
                    field=changed[0],
                )


PROFILES = ("paper", "online", "offline")
PROFILE_FIELDS = {
    "paper": ("offset", "offset_room", "offset_slope"),
    "offline": ("shift", "scale", "rotate_deg", "end_offset"),
}
"""The fields one profile reads (set with another, they are refused, not ignored)."""


def generate_demos(
    standard: StandardTrajectory, config: DemoConfig = DemoConfig(), task_config: TaskConfig = TaskConfig()
) -> list[np.ndarray]:
    r"""Seeded human-like demonstrations of ``standard``.

    Demonstration :math:`i` with :math:`n_i` points follows the stroke's arc length
    :math:`s = L\,w_i(u)`, :math:`u \in [0, 1]`, with the monotone speed profile
    :math:`w(u) = u + a\,(\sin(2\pi f u + \phi) - \sin\phi)/(2\pi f)` (:math:`a` <
    ``speed_variation``), and is displaced along the right-hand normal by
    ``offset`` + a smooth deviation + tremor. The offset ('paper') is capped where the
    stroke has little room on that side (``offset_room``, ``offset_slope``): a narrow loop
    stays a loop.

    Returns:
        list of ``(n_i, 2)`` arrays, clipped to the canvas.
    """
    rng = np.random.default_rng(config.seed)
    extra = np.random.default_rng([config.seed, 1])  # the offline profile's own draws: the
    a = extra.uniform(0, 2 * np.pi)  # shared ones stay those of 'paper'
    direction = np.array([np.cos(a), np.sin(a)])
    poly = standard.polyline()
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    length = s_knots[-1]
    along = lambda s: _on_polyline(poly, s_knots, seg, s)  # points and right-hand normals
    if config.profile == "paper":  # the offset at each arc length, capped where room is short
        s_room = np.linspace(0.0, length, max(int(np.ceil(length)), 2))
        reach = 2 * config.offset / config.offset_room  # more room than this: no cap
        cap = config.offset_room * room(poly, *along(s_room), reach) / 2
        cap = slope_limited(s_room, np.minimum(cap, config.offset), config.offset_slope)
        offset_at = lambda s: np.interp(s, s_room, cap)  # <= offset; offset itself to the bit
    else:
        offset_at = np.zeros_like
    demos = []
    for _ in range(config.n_demos):
        n = int(rng.integers(config.min_points, config.max_points + 1))
        u = np.linspace(0.0, 1.0, n)
        f = int(rng.integers(1, 4))
        a = rng.uniform(0.3, 1.0) * config.speed_variation
        phi = rng.uniform(0, 2 * np.pi)
        w = u + a * (np.sin(2 * np.pi * f * u + phi) - np.sin(phi)) / (2 * np.pi * f)
        s = length * w
        xy, normal = along(s)
        harmonics = np.arange(1, 4)
        amp = rng.normal(0.0, config.deviation / harmonics)
        ph = rng.uniform(0, 2 * np.pi, 3)
        dev = (amp * np.sin(2 * np.pi * harmonics * (s / length)[:, None] + ph)).sum(axis=1)
        pts = xy + normal * (offset_at(s) + dev)[:, None]
        noise = rng.normal(0.0, config.tremor, (n + 4, 2))
        pts += np.stack([np.convolve(noise[:, j], np.ones(5) / np.sqrt(5), "valid") for j in range(2)], axis=1)
        if config.profile == "offline":
            pts = _copy_deviation(pts, normal[0], normal[-1], poly.mean(axis=0), direction, config, extra)
        demos.append(np.clip(pts, 0.0, [task_config.width, task_config.height]))
    return demos


def _on_polyline(poly, s_knots, seg, s):
    """Points ``(m, 2)`` of polyline ``poly`` at arc lengths ``s (m,)`` and the unit right-hand
    normals of their segments, (tx, ty) -> (ty, -tx)."""
    k = np.clip(np.searchsorted(s_knots, s, side="right") - 1, 0, len(seg) - 1)
    tang = (poly[k + 1] - poly[k]) / np.maximum(seg[k], 1e-12)[:, None]
    xy = np.stack([np.interp(s, s_knots, poly[:, 0]), np.interp(s, s_knots, poly[:, 1])], axis=1)
    return xy, np.stack([tang[:, 1], -tang[:, 0]], axis=1)


def room(poly: np.ndarray, points: np.ndarray, normals: np.ndarray, reach: float, skip: float = 0.5) -> np.ndarray:
    """Distance ``(m,)`` (units) from each of ``points (m, 2)`` along its unit ``normals`` to the
    nearest crossing with polyline ``poly`` within ``reach`` units, hits nearer than ``skip``
    (the point's own segment) not counted; ``inf`` where the ray meets nothing that near.
    Ray-segment intersection over the (point, segment) pairs a KD-tree finds within reach."""
    from scipy.spatial import cKDTree

    a, e = poly[:-1], np.diff(poly, axis=0)
    half = 0.5 * float(np.linalg.norm(e, axis=1).max(initial=0.0))
    pairs = cKDTree(points).sparse_distance_matrix(cKDTree(a + e / 2), reach + half, output_type="ndarray")
    i, j = pairs["i"], pairs["j"]
    n, w, d = normals[i], a[j] - points[i], e[j]
    den = n[:, 0] * d[:, 1] - n[:, 1] * d[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / den
        u = (w[:, 0] * n[:, 1] - w[:, 1] * n[:, 0]) / den
    hit = (np.abs(den) > 1e-12) & (u >= 0) & (u <= 1) & (t > skip) & (t <= reach)
    out = np.full(len(points), np.inf)
    np.minimum.at(out, i[hit], t[hit])
    return out


def slope_limited(s: np.ndarray, f: np.ndarray, slope: float) -> np.ndarray:
    """The largest function below ``f`` (sampled at increasing ``s``) whose slope is at most
    ``slope``: min over j of f_j + slope · |s - s_j|, as two running minima."""
    ahead = slope * s + np.minimum.accumulate(f - slope * s)
    behind = -slope * s + np.minimum.accumulate((f + slope * s)[::-1])[::-1]
    low = np.minimum(ahead, behind)
    return np.where(low < f - 1e-9, low, f)  # f itself, to the bit, where it is not lowered


def _copy_deviation(pts, n_start, n_end, centre, direction, config: DemoConfig, rng):
    """The offline profile's systematic deviations of one demo ``pts (n, 2)``."""
    ang = np.radians(rng.uniform(-config.rotate_deg, config.rotate_deg))
    c, s = np.cos(ang), np.sin(ang)
    scale = config.scale + rng.uniform(-0.02, 0.02)
    shift = config.shift * rng.uniform(0.8, 1.2) * direction
    out = (pts - centre) @ np.array([[c, s], [-s, c]]) * scale + centre + shift
    k = max(len(out) // 40, 2)  # lead-in and lead-out over ~2.5 % of the demo each
    side = rng.choice([-1.0, 1.0], 2)
    out[:k] += np.linspace(1.0, 0.0, k)[:, None] * side[0] * config.end_offset * n_start
    out[-k:] += np.linspace(0.0, 1.0, k)[:, None] * side[1] * config.end_offset * n_end
    return out


def demo_stats(task: Task, demos: list[np.ndarray]) -> dict:
    """Return and coverage of each demonstration drawn once as a polyline."""
    rets = [polyline_return(task, d) for d in demos]
    covs = [polyline_coverage(task, d) for d in demos]
    mean_off = [float(np.mean(task.standard.distance(d))) for d in demos]
    return {
        "returns": rets,
        "mean_return": float(np.mean(rets)),
        "coverage": covs,
        "mean_coverage": float(np.mean(covs)),
        "mean_distance_to_line": float(np.mean(mean_off)),
        "lengths": [int(len(d)) for d in demos],
    }


__all__ = ["DemoConfig", "generate_demos", "demo_stats", "PROFILES"]
