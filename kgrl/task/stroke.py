"""The standard trajectory: the stroke the robot must draw (the paper's flower, or any polyline)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from kgrl.task.canvas import TaskConfig
from kgrl.task.files import load_trajectory_file


def flower_curve(
    n: int = 1000,
    center: tuple[float, float] = (300.0, 250.0),
    radius: float = 80.0,
    petal_depth: float = 15.0,
    petals: int = 5,
    radial_offset: float = 0.0,
) -> np.ndarray:
    r"""The standard flower: a closed polar rose, counter-clockwise from its rightmost petal tip.

    .. math:: r(\theta) = r_0 + \delta \cos(k\theta) + o, \qquad \theta \in [0, 2\pi)

    with :math:`r_0` = ``radius``, :math:`\delta` = ``petal_depth``, :math:`k` = ``petals``
    and :math:`o` = ``radial_offset``. With the defaults the stroke is ~605 units long, so at
    the 4-unit step bound it is drawn in ~152 of the 200 steps (1.3× margin).

    Returns:
        ``(n, 2)`` points in canvas units; the closing point is not repeated.
    """
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    r = radius + petal_depth * np.cos(petals * theta) + radial_offset
    return np.stack([center[0] + r * np.cos(theta), center[1] + r * np.sin(theta)], axis=1)


@dataclass(frozen=True)
class StandardTrajectory:
    """The stroke the robot must draw: a polyline, open or closed.

    Attributes:
        points: ``(n, 2)`` vertices in canvas units, in drawing order. For a closed stroke the
            first vertex is not repeated at the end.
        closed: whether the last vertex connects back to the first.
    """

    points: np.ndarray
    closed: bool = True
    name: str = "flower"

    @classmethod
    def flower(cls, **kwargs) -> StandardTrajectory:
        """The default task: :func:`flower_curve` with ``kwargs``."""
        return cls(flower_curve(**kwargs), closed=True, name="flower")

    @classmethod
    def from_file(
        cls, path: str | Path, config: TaskConfig | None = None, closed: bool | None = None
    ) -> StandardTrajectory:
        """Read a user polyline (CSV or NPZ, same format as a demonstration file).

        ``closed=None`` infers it: closed when the end is within 2 cells of the start.
        """
        cfg = config or TaskConfig()
        pts = load_trajectory_file(path, cfg)  # validated: >= 2 finite points on the canvas
        if closed is None:
            closed = bool(np.linalg.norm(pts[-1] - pts[0]) <= 2 * cfg.cell) and len(pts) > 2
        if closed and np.linalg.norm(pts[-1] - pts[0]) < 1e-9:
            pts = pts[:-1]
        return cls(pts, closed=closed, name=Path(path).stem)

    def polyline(self) -> np.ndarray:
        """Vertices with the closing vertex appended for a closed stroke, ``(m, 2)``."""
        return np.vstack([self.points, self.points[:1]]) if self.closed else self.points

    def length(self) -> float:
        """Arc length in units."""
        return float(np.linalg.norm(np.diff(self.polyline(), axis=0), axis=1).sum())

    def resample(self, spacing: float) -> np.ndarray:
        """Points every ``spacing`` units of arc length from the start, ``(k, 2)``.

        For a closed stroke the last point is the start again (the stroke is completed).
        """
        poly = self.polyline()
        seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        q = np.arange(0.0, s[-1], spacing)
        q = np.append(q, s[-1])
        return np.stack([np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])], axis=1)

    def distance(self, points: np.ndarray, resolution: float = 0.1, upper: float = np.inf) -> np.ndarray:
        """Distance from each point ``(..., 2)`` to the stroke, approximated to ``resolution``/2;
        inf where it is more than ``upper`` (units; the search stops there, so a reward map
        that needs distances up to its far band only runs faster)."""
        trees = self.__dict__.setdefault("_trees", {})  # one KD-tree per resolution, built once
        if resolution not in trees:
            trees[resolution] = cKDTree(self.resample(resolution))
        d, _ = trees[resolution].query(np.asarray(points).reshape(-1, 2), distance_upper_bound=upper)
        return d.reshape(np.shape(points)[:-1])


__all__ = ["StandardTrajectory", "flower_curve"]
