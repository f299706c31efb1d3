"""Human-like demonstrations: a seeded generator, and their statistics on a task.

Files (reading and writing demonstrations) live in :mod:`kgrl.task.files`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError
from kgrl.task.canvas import TaskConfig
from kgrl.task.reward import Task
from kgrl.task.scoring import polyline_coverage, polyline_return
from kgrl.task.stroke import StandardTrajectory


@dataclass(frozen=True)
class DemoConfig:
    """How the synthetic human demonstrations deviate from the standard trajectory."""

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
    seed: int = 0
    """Seed of every random draw of the generator."""

    def __post_init__(self) -> None:
        if self.n_demos < 1:
            raise ConfigError(f"n_demos must be >= 1, got {self.n_demos}")
        if not 2 <= self.min_points <= self.max_points:
            raise ConfigError(f"need 2 <= min_points <= max_points, got "
                              f"{self.min_points}, {self.max_points}")
        if not 0 <= self.speed_variation < 1:
            raise ConfigError(f"speed_variation must be in [0, 1), got {self.speed_variation}",
                              field="speed_variation")
        require(self, "non_negative", "deviation", "tremor", "seed")


def generate_demos(standard: StandardTrajectory, config: DemoConfig = DemoConfig(),
                   task_config: TaskConfig = TaskConfig()) -> list[np.ndarray]:
    r"""Seeded human-like demonstrations of ``standard``.

    Demonstration :math:`i` with :math:`n_i` points follows the stroke's arc length
    :math:`s = L\,w_i(u)`, :math:`u \in [0, 1]`, with the monotone speed profile
    :math:`w(u) = u + a\,(\sin(2\pi f u + \phi) - \sin\phi)/(2\pi f)` (:math:`a` <
    ``speed_variation``), and is displaced along the right-hand normal by
    ``offset`` + a smooth deviation + tremor.

    Returns:
        list of ``(n_i, 2)`` arrays, clipped to the canvas.
    """
    rng = np.random.default_rng(config.seed)
    poly = standard.polyline()
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    length = s_knots[-1]
    demos = []
    for _ in range(config.n_demos):
        n = int(rng.integers(config.min_points, config.max_points + 1))
        u = np.linspace(0.0, 1.0, n)
        f = int(rng.integers(1, 4))
        a = rng.uniform(0.3, 1.0) * config.speed_variation
        phi = rng.uniform(0, 2 * np.pi)
        w = u + a * (np.sin(2 * np.pi * f * u + phi) - np.sin(phi)) / (2 * np.pi * f)
        s = length * w
        x = np.interp(s, s_knots, poly[:, 0])
        y = np.interp(s, s_knots, poly[:, 1])
        # tangent from the polyline segments, right-hand normal (tx, ty) -> (ty, -tx)
        k = np.clip(np.searchsorted(s_knots, s, side="right") - 1, 0, len(seg) - 1)
        tang = (poly[k + 1] - poly[k]) / np.maximum(seg[k], 1e-12)[:, None]
        normal = np.stack([tang[:, 1], -tang[:, 0]], axis=1)
        harmonics = np.arange(1, 4)
        amp = rng.normal(0.0, config.deviation / harmonics)
        ph = rng.uniform(0, 2 * np.pi, 3)
        dev = (amp * np.sin(2 * np.pi * harmonics * (s / length)[:, None] + ph)).sum(axis=1)
        pts = np.stack([x, y], axis=1) + normal * (config.offset + dev)[:, None]
        noise = rng.normal(0.0, config.tremor, (n + 4, 2))
        pts += np.stack([np.convolve(noise[:, j], np.ones(5) / np.sqrt(5), "valid")
                         for j in range(2)], axis=1)
        demos.append(np.clip(pts, 0.0, [task_config.width, task_config.height]))
    return demos


def demo_stats(task: Task, demos: list[np.ndarray]) -> dict:
    """Return and coverage of each demonstration drawn once as a polyline."""
    rets = [polyline_return(task, d) for d in demos]
    covs = [polyline_coverage(task, d) for d in demos]
    mean_off = [float(np.mean(task.standard.distance(d))) for d in demos]
    return {"returns": rets, "mean_return": float(np.mean(rets)),
            "coverage": covs, "mean_coverage": float(np.mean(covs)),
            "mean_distance_to_line": float(np.mean(mean_off)),
            "lengths": [int(len(d)) for d in demos]}


__all__ = ["DemoConfig", "generate_demos", "demo_stats"]
