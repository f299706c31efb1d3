"""Ink: pen-tip/paper contacts recorded each physics step, mapped back to the canvas, scored.

Scoring uses the task's exact reward map and one-time semantics (:mod:`kgrl.task.scoring`): the
ink strokes (consecutive contact samples, split where the pen lifts) are drawn as polylines
and every cell they pass through is paid once.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import cKDTree

from kgrl.task import StandardTrajectory, Task
from kgrl.task.scoring import polyline_cells
from robot.scene.mapping import PaperLayout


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
        return split_rows(self.array(), dt, gap)


def split_rows(rows: np.ndarray, dt: float, gap: float = 3.0) -> list[np.ndarray]:
    """Contact rows ``(n, 5)`` of (t, x, y, z, force) split into strokes where contact was
    lost for more than ``gap`` physics steps of ``dt``; world points ``(n_i, 3)``."""
    if len(rows) == 0:
        return []
    breaks = np.flatnonzero(np.diff(rows[:, 0]) > gap * dt) + 1
    return [s[:, 1:4] for s in np.split(rows, breaks)]


def _one_time(task, polylines: list[np.ndarray]) -> float:
    """Reward of the cells the polylines pass, each paid once."""
    cells = [polyline_cells(task, p) for p in polylines if len(p)]
    return float(task.reward_map.ravel()[np.unique(np.concatenate(cells))].sum()) if cells else 0.0


def ink_report(
    task: Task, layout: PaperLayout, commanded, strokes: list[np.ndarray], force: np.ndarray, inked_tol_mm: float = 0.5
) -> dict:
    """Scores and tracking figures of a drawing.

    Args:
        task: the task (or a :class:`kgrl.task.drawing.DrawingTask`: only ``config`` and
            ``reward_map`` are read).
        commanded: the commanded canvas path ``(n, 2)`` (units), or a list of them (a drawing
            of several strokes; each cell is paid once over all of them).
        strokes: ink strokes in world coordinates.
        force: normal force at every physics step while tracing, N.
        inked_tol_mm: a commanded point counts as inked if ink lies within this distance.
    """
    paths = [
        np.asarray(c, dtype=np.float64) for c in (commanded if isinstance(commanded, (list, tuple)) else [commanded])
    ]
    canvas_score = _one_time(task, paths)
    ink_canvas = [layout.world_to_canvas(s) for s in strokes]
    ink_score = _one_time(task, ink_canvas)
    mm = layout.scale * 1e3  # mm per canvas unit
    cmds = [StandardTrajectory(c, closed=False) for c in paths]
    dense = np.concatenate([c.resample(0.1) for c in cmds])
    ink_pts = np.concatenate(ink_canvas) if ink_canvas else np.zeros((0, 2))
    if len(ink_pts):
        d_ink, _ = cKDTree(dense).query(ink_pts)  # ink → commanded path
        d_cmd, _ = cKDTree(ink_pts).query(np.concatenate([c.resample(0.5) for c in cmds]))  # commanded → ink
        rms, mx = float(np.sqrt(np.mean(d_ink**2)) * mm), float(d_ink.max() * mm)
        inked = float(np.mean(d_cmd * mm <= inked_tol_mm))
    else:
        rms = mx = float("nan")
        inked = 0.0
    f = force[force > 0]
    return {
        "canvas_score": canvas_score,
        "ink_score": ink_score,
        "ink_ratio": ink_score / canvas_score if canvas_score > 0 else float("nan"),
        "rms_error_mm": rms,
        "max_error_mm": mx,
        "inked_fraction": inked,
        "n_strokes": len(strokes),
        "n_ink_points": int(len(ink_pts)),
        "force_mean_n": float(f.mean()) if len(f) else 0.0,
        "force_max_n": float(f.max()) if len(f) else 0.0,
        "force_std_n": float(f.std()) if len(f) else 0.0,
        "ink_canvas": ink_canvas,
    }


@dataclass
class InkScore:
    """A drawing's ink against its task: JSON-ready ``figures`` and the ink itself."""

    figures: dict
    ink_canvas: list[np.ndarray]  # ink strokes in canvas units (the sheet's frame)

    @property
    def points(self) -> np.ndarray:
        """All ink points, ``(n, 2)`` canvas units."""
        return np.concatenate(self.ink_canvas) if self.ink_canvas else np.zeros((0, 2))


def score_execution(task: Task, layout: PaperLayout, execution, plan, timestep: float) -> InkScore:
    """Score a simulated drawing's ink: :func:`ink_report` over its contacts (the force figures
    over the trace phase only, where the pen is meant to touch), plus the evaluation's own
    figures of the ink (:func:`kgrl.task.evaluate.stroke_metrics`: ``ink_coverage``,
    ``ink_closed``) and ``ink_fraction_of_reference``, the ink's one-time return over the
    standard trajectory's (:func:`kgrl.task.scoring.reference_score`).

    Args:
        execution: a :class:`robot.control.ik.Execution` with ink (the simulation's).
        plan: its :class:`robot.control.motion.Plan` (phases per tick, the commanded path).
        timestep: the physics step, s (ink strokes split where contact is lost for 3 steps).
    """
    from kgrl.task.evaluate import stroke_metrics
    from kgrl.task.scoring import reference_score

    trace = np.repeat(plan.phase == plan.PHASES.index("trace"), len(execution.t) // len(plan.phase))
    rep = ink_report(task, layout, plan.canvas_path, execution.ink.strokes(timestep), execution.force[trace])
    score = InkScore({k: v for k, v in rep.items() if k != "ink_canvas"}, rep["ink_canvas"])
    pts = score.points
    sm = stroke_metrics(task, pts) if len(pts) > 1 else {"coverage": 0.0, "closed": False}
    ref = reference_score(task)
    score.figures.update(
        reference_score=ref,
        ink_fraction_of_reference=rep["ink_score"] / ref,
        ink_coverage=sm["coverage"],
        ink_closed=sm["closed"],
        **ink_line(task, score.ink_canvas),
    )
    return score


def ink_line(task, ink_canvas: list[np.ndarray]) -> dict:
    """What else the ink drew (:func:`kgrl.task.line.line_metrics` over its pieces):
    ``ink_precision``, ``ink_off_length``, ``ink_stray_length``, ``ink_drawn_length``,
    ``ink_length_ratio``, ``ink_wobble`` (canvas units)."""
    from kgrl.task.line import line_metrics

    c = task.config
    m = line_metrics(task.standard, [p for p in ink_canvas if len(p) > 1], c.line_halfwidth, c.near_halfwidth)
    return {f"ink_{k}": v for k, v in m.items()}


__all__ = ["InkRecorder", "InkScore", "ink_line", "ink_report", "score_execution", "split_rows"]
