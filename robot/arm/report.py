"""What a deployment drew, measured from the robot's own joint states.

The measured joints go through the forward kinematics of *our* pen (the drawing scene's
``pen_site`` on the Panda's link7 — the FR3 has the same kinematic chain), at the planned
reference time of each sample:

* joint tracking error ``q - q_plan(t)`` and pen-tip error ``|p(q) - p(q_plan(t))|`` (mm),
  over the whole stroke and over the part where the plan has the pen on the paper;
* ink: wherever the measured rigid pen site is at or below the paper surface plus
  ``ink_height`` (the spring-loaded tip then touches the paper), the tip's path is ink, split
  into strokes where it lifts, mapped to the canvas and scored with the task's reward map
  exactly as the simulated drawing's contacts are (:func:`robot.recording.ink.ink_report`).

Writes ``deploy.json``, ``deploy_trajectory.npz``, ``deploy.png`` (planned vs measured pen
path on the canvas) and ``deploy.rrd``.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from kgrl.io import atomic_write_json, atomic_write_npz
from kgrl.provenance import provenance
from robot.scene.mapping import PAPER_TOP


def tip_positions(scene, q: np.ndarray) -> np.ndarray:
    """World positions ``(N, 3)`` of the pen site for joint positions ``q`` ``(N, 7)``."""
    data = mujoco.MjData(scene.model)
    out = np.empty((len(q), 3))
    for i, qi in enumerate(q):  # forward kinematics only, ~5 µs a sample
        data.qpos[scene.arm_qpos] = qi
        mujoco.mj_kinematics(scene.model, data)
        out[i] = data.site_xpos[scene.pen_site]
    return out


def ink_strokes(tip: np.ndarray, ink_height: float = 0.0, min_points: int = 2) -> list[np.ndarray]:
    """Runs of consecutive samples with the pen site at or below ``PAPER_TOP + ink_height``."""
    down = tip[:, 2] <= PAPER_TOP + ink_height
    edges = np.flatnonzero(np.diff(np.r_[0, down.astype(np.int8), 0]))
    return [tip[a:b] for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_points]


def measure(rec: dict, scene, task, layout, commanded: np.ndarray, ink_height: float = 0.0) -> dict:
    """Tracking and ink figures of one deployment record (:func:`robot.arm.execute.execute`)."""
    from robot.recording.ink import ink_report

    t, q = rec["t"], rec["q"]
    t_plan, q_plan = rec["t_plan"], rec["q_plan"]
    if len(t) < 2:
        return {"n_samples": int(len(t))}
    at = rec.get("clock", t)  # the reference's clock: a stall paused the drawing (robot.arm.tracking)
    q_ref = np.column_stack([np.interp(at, t_plan, q_plan[:, j]) for j in range(7)])
    tip = tip_positions(scene, q)
    tip_ref = tip_positions(scene, q_ref)
    err_q = np.abs(q - q_ref)
    err_tip = np.linalg.norm(tip - tip_ref, axis=1) * 1e3
    on_paper = tip_ref[:, 2] <= PAPER_TOP
    strokes = ink_strokes(tip, ink_height)
    rep = ink_report(task, layout, commanded, strokes, np.zeros(0))
    rate = (len(t) - 1) / (t[-1] - t[0])
    out = {
        "n_samples": int(len(t)),
        "sample_rate_hz": float(rate),
        "joint_error_rad_max": float(err_q.max()),
        "joint_error_rad_rms": float(np.sqrt(np.mean(err_q**2))),
        "joint_error_rad_max_per_joint": err_q.max(0).tolist(),
        "tip_error_mm_rms": float(np.sqrt(np.mean(err_tip**2))),
        "tip_error_mm_max": float(err_tip.max()),
        "tip_error_mm_rms_drawing": float(np.sqrt(np.mean(err_tip[on_paper] ** 2))) if on_paper.any() else float("nan"),
        "tip_error_mm_max_drawing": float(err_tip[on_paper].max()) if on_paper.any() else float("nan"),
        "ink_score": rep["ink_score"],
        "canvas_score": rep["canvas_score"],
        "ink_ratio": rep["ink_ratio"],
        "ink_rms_error_mm": rep["rms_error_mm"],
        "ink_max_error_mm": rep["max_error_mm"],
        "inked_fraction": rep["inked_fraction"],
        "n_strokes": rep["n_strokes"],
        "pen_depth_mm_max": float(max(0.0, PAPER_TOP - tip[:, 2].min()) * 1e3),
        **ink_line_of(task, rep["ink_canvas"]),
    }
    return out | {"_tip": tip, "_tip_ref": tip_ref, "_ink": rep["ink_canvas"], "_err_tip": err_tip}


def ink_line_of(task, ink: list) -> dict:
    """What else the measured ink drew (:func:`kgrl.task.line.line_metrics`), against the
    stroke or, for a drawing, every stroke at once: ``ink_precision``, ``ink_stray_length``,
    ``ink_length_ratio``, ``ink_wobble`` and the rest, canvas units."""
    from kgrl.task.line import Strokes, line_metrics

    standards = getattr(task, "standards", None)
    strokes = Strokes(standards) if standards else task.standard
    c = task.config
    m = line_metrics(strokes, [p for p in ink if len(p) > 1], c.line_halfwidth, c.near_halfwidth)
    return {f"ink_{k}": v for k, v in m.items()}


def plot(path: Path, task, layout, tip_plan: np.ndarray, tip: np.ndarray, ink: list, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5.2), dpi=110)
    for k, s in enumerate(getattr(task, "standards", None) or [task.standard]):  # a drawing: every stroke
        std = s.polyline()
        ax.plot(std[:, 0], std[:, 1], color="0.8", lw=6, solid_capstyle="round", label="standard" if k == 0 else None)
    pc = layout.world_to_canvas(tip_plan)
    ax.plot(pc[:, 0], pc[:, 1], color="tab:blue", lw=1, label="planned pen path")
    mc = layout.world_to_canvas(tip)
    ax.plot(mc[:, 0], mc[:, 1], color="tab:orange", lw=0.8, ls="--", label="measured pen path")
    for k, s in enumerate(ink):
        ax.plot(s[:, 0], s[:, 1], color="k", lw=1.6, label="ink (measured)" if k == 0 else None)
    ax.set_xlim(0, task.config.width)
    ax.set_ylim(0, task.config.height)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def log_rerun(path: Path, rec: dict, m: dict, task, layout, summary: str) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    from kgrl.task.render import reward_image

    r = rr.RecordingStream("kgrl_deploy")
    r.save(
        str(path),
        default_blueprint=rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="pen tip: planned vs measured"),
                rrb.Vertical(
                    rrb.Spatial2DView(origin="canvas", name="canvas: planned, ink"),
                    rrb.TextDocumentView(origin="score", name="score"),
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="joints", name="joints (rad)"),
                    rrb.TimeSeriesView(origin="tracking", name="pen-tip error (mm)"),
                ),
            ),
            collapse_panels=True,
        ),
    )
    r.log("canvas/reward_map", rr.Image(reward_image(task)), static=True)
    flip = lambda p: np.column_stack([p[:, 0], task.config.height - p[:, 1]])
    r.log(
        "canvas/planned",
        rr.LineStrips2D([flip(layout.world_to_canvas(m["_tip_ref"]))], colors=[(40, 90, 200)]),
        static=True,
    )
    r.log("canvas/ink", rr.LineStrips2D([flip(s) for s in m["_ink"]], colors=[(10, 10, 10)]), static=True)
    r.log("world/planned_tip", rr.LineStrips3D([m["_tip_ref"]], colors=[(40, 90, 200)]), static=True)
    r.log("world/measured_tip", rr.LineStrips3D([m["_tip"]], colors=[(230, 120, 20)]), static=True)
    times = rr.TimeColumn("robot_time", duration=rec["t"])
    at = rec.get("clock", rec["t"])
    q_ref = np.column_stack([np.interp(at, rec["t_plan"], rec["q_plan"][:, j]) for j in range(7)])
    for j in range(7):
        r.send_columns(f"joints/measured/j{j + 1}", indexes=[times], columns=rr.Scalars.columns(scalars=rec["q"][:, j]))
        r.send_columns(f"joints/planned/j{j + 1}", indexes=[times], columns=rr.Scalars.columns(scalars=q_ref[:, j]))
    r.send_columns("tracking/tip_error_mm", indexes=[times], columns=rr.Scalars.columns(scalars=m["_err_tip"]))
    r.log("score", rr.TextDocument(summary, media_type=rr.MediaType.MARKDOWN), static=True)
    r.disconnect()


class Deployed(NamedTuple):
    """What a deploy executed and is scored against: the ``drawing`` (its ``folder`` and its
    simulated ``score``; a closed loop's run folder and ``{}``), the drawing scene, the task,
    the paper's layout and the commanded canvas path (or, for a drawing, one per stroke)."""

    drawing: object
    scene: object
    task: object
    layout: object
    commanded: object


def write(
    out: Path,
    rec: dict,
    deployed: Deployed,
    config,
    franka,
    ink_height: float = 0.0,
    rerun: bool = True,
) -> dict:
    """``deploy.json`` and its companions; returns ``deploy.json``'s content."""
    d = deployed
    out.mkdir(parents=True, exist_ok=True)
    m = measure(rec, d.scene, d.task, d.layout, d.commanded, ink_height)
    report = _report(m, rec, d.drawing, config, franka, ink_height)
    _write_trajectory(out / "deploy_trajectory.npz", rec, m)
    if "_tip" in m:
        title = (
            f"{franka.model} at {franka.host}, speed {config.speed:g}: ink ratio {m['ink_ratio']:.3f}, "
            f"pen-tip RMS {m['tip_error_mm_rms']:.2f} mm"
        )
        plot(out / "deploy.png", d.task, d.layout, m["_tip_ref"], m["_tip"], m["_ink"], title)
        if rerun:
            log_rerun(out / "deploy.rrd", rec, m, d.task, d.layout, "# " + title)
    atomic_write_json(out / "deploy.json", report)
    return report


def _report(m: dict, rec: dict, drawing, config, franka, ink_height: float) -> dict:
    """``deploy.json``'s content: the measured figures ``m`` (:func:`measure`), the record's
    times (s), errors and checks, the simulated drawing's figures, the config."""
    from dataclasses import asdict

    sim = drawing.score
    report = {k: v for k, v in m.items() if not k.startswith("_")}
    report.update(
        {
            "drawing": str(drawing.folder),
            "robot_model": franka.model,
            "host": franka.host,
            "speed": config.speed,
            "planned_duration_s": float(rec["t_plan"][-1]),
            "stream_s": rec["stream_s"],
            "robot_s": rec.get("robot_s"),
            "approach_s": rec["approach_s"],
            "total_s": rec.get("total_s"),
            "interrupted": rec.get("interrupted"),
            "errors": rec["errors"],
            "command_success_rate_min": float(np.min(rec["success"])) if len(rec.get("success", [])) else None,
            "stream_stall_max_s": rec.get("stall"),
            "reference_paused_s": rec.get("paused"),
            "simulated": {k: sim.get(k) for k in ("ink_score", "canvas_score", "ink_ratio", "rms_error_mm")},
            "checks": rec["plan"],
            "config": asdict(config),
            "ink_height_m": ink_height,
            "provenance": provenance(),
        }
    )
    return report


def _write_trajectory(path: Path, rec: dict, m: dict) -> None:
    """``deploy_trajectory.npz``: measured and planned joints (rad) over time (s), the command
    success rate, and the measured and planned pen tip (m, world frame)."""
    atomic_write_npz(
        path,
        {
            "t": rec["t"],
            "clock": np.asarray(rec.get("clock", rec["t"])),
            "q": rec["q"],
            "dq": rec["dq"],
            "t_plan": rec["t_plan"],
            "q_plan": rec["q_plan"],
            "command_success_rate": np.asarray(rec.get("success", np.zeros(0))),
            "tip": m.get("_tip", np.zeros((0, 3))),
            "tip_plan": m.get("_tip_ref", np.zeros((0, 3))),
        },
    )


__all__ = ["Deployed", "tip_positions", "ink_strokes", "measure", "write"]
