"""The drawing task: canvas, standard trajectory and its reward map (paper §5, Figure 3).

Conventions used everywhere in kgrl:

* The canvas spans ``x ∈ [0, width]`` (right) and ``y ∈ [0, height]`` (up), in abstract
  *units* (600 × 500 by default). Points are arrays of shape ``(..., 2)`` holding ``(x, y)``.
* Reward *locations* are the cells of a regular grid of side ``cell`` units: cell ``(i, j)``
  covers ``[i·cell, (i+1)·cell) × [j·cell, (j+1)·cell)``; its flat index is ``j·nx + i``.
  Arrays over the grid have shape ``(ny, nx)`` with row ``j`` = y (row 0 at the *bottom*).
* The reward of a cell is set by the distance ``d`` from its centre to the standard
  trajectory: ``r_line`` if ``d ≤ line_halfwidth``, ``r_near`` if ``d ≤ near_halfwidth``,
  ``r_far`` if ``d ≤ far_halfwidth``, else 0 (the paper's black, dark-yellow, light-yellow
  and white parts).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from kgrl.errors import ConfigError


@dataclass(frozen=True)
class TaskConfig:
    """Parameters of the drawing task. Defaults reproduce the paper's flower task."""

    width: float = 600.0
    """Canvas width in units (x axis, pointing right)."""
    height: float = 500.0
    """Canvas height in units (y axis, pointing up)."""
    cell: float = 2.0
    """Side of a reward location (grid cell) in units."""
    line_halfwidth: float = 3.0
    """Cells whose centre is within this distance of the standard trajectory earn ``r_line``."""
    near_halfwidth: float = 10.0
    """Outer edge of the near (dark yellow) band, in units from the trajectory."""
    far_halfwidth: float = 20.0
    """Outer edge of the far (light yellow) band, in units from the trajectory."""
    r_line: float = 100.0
    """Reward of a cell on the line (paper: 100)."""
    r_near: float = 2.0
    """Reward of a cell in the near band (paper: 2)."""
    r_far: float = 0.05
    """Reward of a cell in the far band (paper: 0.05)."""
    max_step: float = 4.0
    """Bound on the length of one action (displacement) in units."""
    episode_steps: int = 200
    """Steps per episode."""

    def __post_init__(self) -> None:
        if not (self.width > 0 and self.height > 0):
            raise ConfigError(f"canvas must have positive size, got {self.width} x {self.height}")
        if not self.cell > 0:
            raise ConfigError(f"cell must be > 0, got {self.cell}")
        if not (0 < self.line_halfwidth <= self.near_halfwidth <= self.far_halfwidth):
            raise ConfigError(
                "need 0 < line_halfwidth <= near_halfwidth <= far_halfwidth, got "
                f"{self.line_halfwidth}, {self.near_halfwidth}, {self.far_halfwidth}"
            )
        if not self.max_step > 0:
            raise ConfigError(f"max_step must be > 0, got {self.max_step}")
        if not self.episode_steps >= 1:
            raise ConfigError(f"episode_steps must be >= 1, got {self.episode_steps}")

    @property
    def nx(self) -> int:
        """Number of grid columns."""
        return int(np.ceil(self.width / self.cell))

    @property
    def ny(self) -> int:
        """Number of grid rows."""
        return int(np.ceil(self.height / self.cell))

    def to_dict(self) -> dict:
        return asdict(self)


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
    def flower(cls, **kwargs) -> "StandardTrajectory":
        """The default task: :func:`flower_curve` with ``kwargs``."""
        return cls(flower_curve(**kwargs), closed=True, name="flower")

    @classmethod
    def from_file(cls, path: str | Path, config: TaskConfig | None = None,
                  closed: bool | None = None) -> "StandardTrajectory":
        """Read a user polyline (CSV or NPZ, same format as a demonstration file).

        ``closed=None`` infers it: closed when the end is within 2 cells of the start.
        """
        from kgrl.demos import load_trajectory_file  # local: demos imports task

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

    def distance(self, points: np.ndarray, resolution: float = 0.1) -> np.ndarray:
        """Distance from each point ``(..., 2)`` to the stroke, approximated to ``resolution``/2."""
        dense = self.resample(resolution)
        d, _ = cKDTree(dense).query(np.asarray(points).reshape(-1, 2))
        return d.reshape(np.shape(points)[:-1])


@dataclass
class Task:
    """A standard trajectory rasterised into a reward map on a :class:`TaskConfig` grid.

    Attributes:
        config: the task's parameters.
        standard: the stroke to draw.
        reward_map: ``(ny, nx)`` reward of each cell.
        reward_ids: ``(ny*nx,)`` int32, the index of each cell among the rewarded cells, or -1
            for cells that pay nothing (the batch core keeps one-time memory only for those).
        rewards: ``(n_rewarded,)`` reward of each rewarded cell, in ``reward_ids`` order.
        coverage_points: ``(k, 2)`` points every ``cell`` units along the standard trajectory;
            *coverage* is the fraction of them drawn (see :meth:`coverage_of`).
    """

    config: TaskConfig = field(default_factory=TaskConfig)
    standard: StandardTrajectory = field(default_factory=StandardTrajectory.flower)

    def __post_init__(self) -> None:
        cfg = self.config
        pts = self.standard.points
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ConfigError(f"standard trajectory must be (n>=2, 2), got {pts.shape}")
        if (pts < 0).any() or (pts[:, 0] > cfg.width).any() or (pts[:, 1] > cfg.height).any():
            raise ConfigError("standard trajectory leaves the canvas "
                              f"[0, {cfg.width}] x [0, {cfg.height}]")
        d = self.standard.distance(self.cell_centers())
        rmap = np.zeros((cfg.ny, cfg.nx))
        rmap[d <= cfg.far_halfwidth] = cfg.r_far
        rmap[d <= cfg.near_halfwidth] = cfg.r_near
        rmap[d <= cfg.line_halfwidth] = cfg.r_line
        self.reward_map = rmap
        flat = rmap.ravel()
        rewarded = np.flatnonzero(flat > 0)
        ids = np.full(flat.size, -1, dtype=np.int32)
        ids[rewarded] = np.arange(rewarded.size, dtype=np.int32)
        self.reward_ids = ids
        self.rewards = flat[rewarded].copy()
        self.line_cells = np.flatnonzero(flat >= cfg.r_line)
        self._build_coverage()

    def _build_coverage(self) -> None:
        """Coverage points: the standard trajectory every ``cell`` units; point k counts as
        drawn once the pen has passed through a cell whose centre lies within
        ``line_halfwidth`` of it (≈ "the path came within the line's half-width")."""
        pts = self.standard.resample(self.config.cell)
        if self.standard.closed:
            pts = pts[:-1]
        rewarded = np.flatnonzero(self.reward_ids >= 0)
        centers = self.cell_centers().reshape(-1, 2)[rewarded]
        near = cKDTree(centers).query_ball_point(pts, r=self.config.line_halfwidth)
        rows = np.repeat(np.arange(len(pts)), [len(x) for x in near])
        cols = np.concatenate([np.asarray(x, dtype=np.int64) for x in near])
        self.coverage_points = pts
        self.coverage_matrix = csr_matrix((np.ones(len(rows), np.float32), (rows, cols)),
                                          shape=(len(pts), rewarded.size))

    def coverage_of(self, visited: np.ndarray) -> np.ndarray:
        """Fraction of coverage points drawn, from ``visited`` ``(n, n_rewarded)`` bool → ``(n,)``."""
        hits = self.coverage_matrix @ np.asarray(visited, dtype=np.float32).T
        return (np.asarray(hits) > 0).mean(axis=0)

    def cell_centers(self) -> np.ndarray:
        """Centres of all cells, ``(ny, nx, 2)``."""
        c = self.config.cell
        xs = (np.arange(self.config.nx) + 0.5) * c
        ys = (np.arange(self.config.ny) + 0.5) * c
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)

    @property
    def start(self) -> np.ndarray:
        """First point of the standard trajectory, ``(2,)``."""
        return self.standard.points[0].copy()

    def describe(self) -> dict:
        """Plain-data summary for printing and run folders."""
        return {
            "config": self.config.to_dict(),
            "standard": {"name": self.standard.name, "closed": self.standard.closed,
                         "n_points": int(len(self.standard.points)),
                         "length": round(self.standard.length(), 3)},
            "n_rewarded_cells": int(self.rewards.size),
            "n_line_cells": int(self.line_cells.size),
        }


__all__ = ["TaskConfig", "StandardTrajectory", "Task", "flower_curve"]
