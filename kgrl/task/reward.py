"""A standard trajectory rasterised into the task's reward map (paper §5, Figure 3)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from kgrl.errors import ConfigError
from kgrl.task.canvas import TaskConfig
from kgrl.task.stroke import StandardTrajectory


@dataclass
class Task:
    """A standard trajectory rasterised into a reward map on a :class:`TaskConfig` grid.

    ``config.episode_steps`` is always concrete here: 0 in the given config becomes the
    budget for the stroke's length (:meth:`TaskConfig.steps_for`).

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
        if not self.config.episode_steps:  # the budget from the stroke's length
            self.config = replace(self.config, episode_steps=self.config.steps_for(self.standard.length()))
        cfg = self.config
        pts = self.standard.points
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ConfigError(f"standard trajectory must be (n>=2, 2), got {pts.shape}")
        if (pts < 0).any() or (pts[:, 0] > cfg.width).any() or (pts[:, 1] > cfg.height).any():
            raise ConfigError(f"standard trajectory leaves the canvas [0, {cfg.width}] x [0, {cfg.height}]")
        # beyond the far band a cell pays nothing, whatever its distance (a margin keeps a
        # cell exactly at far_halfwidth inside the search)
        d = self.standard.distance(self.cell_centers(), upper=cfg.far_halfwidth * (1 + 1e-9) + 1e-9)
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
        self.coverage_matrix = csr_matrix(
            (np.ones(len(rows), np.float32), (rows, cols)), shape=(len(pts), rewarded.size)
        )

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
            "standard": {
                "name": self.standard.name,
                "closed": self.standard.closed,
                "n_points": int(len(self.standard.points)),
                "length": round(self.standard.length(), 3),
            },
            "n_rewarded_cells": int(self.rewards.size),
            "n_line_cells": int(self.line_cells.size),
        }


__all__ = ["Task"]
