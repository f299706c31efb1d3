"""Scores of whole polylines with the task's exact one-time reward semantics."""

from __future__ import annotations

import numpy as np

from kgrl.task.grid import traverse_segment
from kgrl.task.reward import Task


def polyline_cells(task: Task, points: np.ndarray) -> np.ndarray:
    """Distinct flat cell indices visited by the polyline ``(n, 2)``, in first-visit order.

    Points are clipped to the canvas; segments may be of any length.
    """
    cfg = task.config
    pts = np.clip(np.asarray(points, dtype=np.float64), 0.0, [cfg.width, cfg.height])
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    seen: dict[int, None] = {}
    for a, b in zip(pts[:-1], pts[1:]):
        for c in traverse_segment(a, b, cfg.cell, cfg.nx, cfg.ny):
            seen.setdefault(c, None)
    return np.fromiter(seen, dtype=np.int64)


def polyline_return(task: Task, points: np.ndarray) -> float:
    """Reward earned by drawing the polyline once (each cell paid at most once)."""
    return float(task.reward_map.ravel()[polyline_cells(task, points)].sum())


def polyline_drawn(task: Task, points: np.ndarray) -> np.ndarray:
    """Which of the task's ``coverage_points`` the polyline draws, ``(k,)`` bool."""
    ids = task.reward_ids[polyline_cells(task, points)]
    visited = np.zeros(task.rewards.size, dtype=np.float32)
    visited[ids[ids >= 0]] = 1.0
    return np.asarray(task.coverage_matrix @ visited) > 0


def polyline_coverage(task: Task, points: np.ndarray) -> float:
    """Fraction of the standard trajectory the polyline draws (:meth:`Task.coverage_of`)."""
    return float(polyline_drawn(task, points).mean())


def reference_score(task: Task) -> float:
    """Return of tracing the standard trajectory itself at the longest step (``max_step``).

    The trajectory is resampled every ``max_step`` units of arc length from its start and
    drawn as at most ``episode_steps`` steps: the score every drawing is compared with.
    """
    pts = task.standard.resample(task.config.max_step)[: task.config.episode_steps + 1]
    return polyline_return(task, pts)


__all__ = ["polyline_cells", "polyline_return", "polyline_drawn", "polyline_coverage", "reference_score"]
