"""Ink: pen-tip/paper contacts recorded each physics step, mapped back to the canvas, scored.

Scoring uses the task's exact reward map and one-time semantics (:mod:`kgrl.task.scoring`): the
ink strokes (consecutive contact samples, split where the pen lifts) are drawn as polylines
and every cell they pass through is paid once.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial import cKDTree

from kgrl.task import StandardTrajectory, Task
from kgrl.task.scoring import polyline_cells, polyline_return
from robot.mapping import PaperLayout


class InkRecorder:
    """Collects contact points between the pen tip and the paper.

    Attributes:
        points: list of ``(t, x, y, z, force)`` while in contact.
    """

    def __init__(self, scene):
        self.tip, self.paper = scene.tip_geom, scene.paper_geom
        self.model = scene.model
        self.rows: list[tuple[float, float, float, float, float]] = []
        self._f6 = np.zeros(6)

    def record(self, data: mujoco.MjData) -> float:
        """Record this physics step's tip–paper contact (if any); returns the normal force, N."""
        force = 0.0
        pos = None
        for i in range(data.ncon):  # a handful of contacts at most: only tip and paper collide
            c = data.contact[i]
            if {c.geom1, c.geom2} == {self.tip, self.paper}:
                mujoco.mj_contactForce(self.model, data, i, self._f6)
                force += abs(self._f6[0])
                pos = c.pos
        if pos is not None:
            self.rows.append((data.time, pos[0], pos[1], pos[2], force))
        return force

    def array(self) -> np.ndarray:
        """``(n, 5)`` rows of (t, x, y, z, force)."""
        return np.array(self.rows) if self.rows else np.zeros((0, 5))

    def strokes(self, dt: float, gap: float = 3.0) -> list[np.ndarray]:
        """Ink split into strokes where contact was lost for more than ``gap`` physics steps;
        world points ``(n_i, 3)``."""
        a = self.array()
        if len(a) == 0:
            return []
        breaks = np.flatnonzero(np.diff(a[:, 0]) > gap * dt) + 1
        return [s[:, 1:4] for s in np.split(a, breaks)]


def ink_report(task: Task, layout: PaperLayout, commanded: np.ndarray, strokes: list[np.ndarray],
               force: np.ndarray, inked_tol_mm: float = 0.5) -> dict:
    """Scores and tracking figures of a drawing.

    Args:
        commanded: the commanded canvas path ``(n, 2)`` (units).
        strokes: ink strokes in world coordinates.
        force: normal force at every physics step while tracing, N.
        inked_tol_mm: a commanded point counts as inked if ink lies within this distance.
    """
    canvas_score = polyline_return(task, commanded)
    ink_canvas = [layout.world_to_canvas(s) for s in strokes]
    cells = np.unique(np.concatenate([polyline_cells(task, s) for s in ink_canvas])) if ink_canvas else np.zeros(0, int)
    ink_score = float(task.reward_map.ravel()[cells].sum())
    mm = layout.scale * 1e3  # mm per canvas unit
    cmd = StandardTrajectory(np.asarray(commanded, dtype=np.float64), closed=False)
    dense = cmd.resample(0.1)
    ink_pts = np.concatenate(ink_canvas) if ink_canvas else np.zeros((0, 2))
    if len(ink_pts):
        d_ink, _ = cKDTree(dense).query(ink_pts)  # ink → commanded path
        d_cmd, _ = cKDTree(ink_pts).query(cmd.resample(0.5))  # commanded → ink
        rms, mx = float(np.sqrt(np.mean(d_ink ** 2)) * mm), float(d_ink.max() * mm)
        inked = float(np.mean(d_cmd * mm <= inked_tol_mm))
    else:
        rms = mx = float("nan")
        inked = 0.0
    f = force[force > 0]
    return {"canvas_score": canvas_score, "ink_score": ink_score,
            "ink_ratio": ink_score / canvas_score if canvas_score > 0 else float("nan"),
            "rms_error_mm": rms, "max_error_mm": mx, "inked_fraction": inked,
            "n_strokes": len(strokes), "n_ink_points": int(len(ink_pts)),
            "force_mean_n": float(f.mean()) if len(f) else 0.0,
            "force_max_n": float(f.max()) if len(f) else 0.0,
            "force_std_n": float(f.std()) if len(f) else 0.0,
            "ink_canvas": ink_canvas}


__all__ = ["InkRecorder", "ink_report"]
