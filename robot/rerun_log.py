"""A whole drawing run logged to an ``.rrd`` file with Rerun (no viewer).

Entity tree: ``world/robot/<body>`` (static meshes of the visual geoms under each body,
transforms over time), ``world/commanded`` and ``world/ink`` (3D strokes),
``canvas/reward_map`` (image), ``canvas/commanded`` and ``canvas/ink`` (2D strokes),
``joints/q/jK`` and ``joints/target/jK``, ``pen/force`` and ``pen/slide`` (scalars),
``score`` (text). Time series go through ``send_columns`` (one call per entity instead of
one ``log`` per row, ~16× faster, robot-notes) on the ``sim_time`` timeline.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from kgrl.task.render import reward_image


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


def log_run(path: str | Path, scene, execution, plan, task, report: dict, body_hz: float = 50.0) -> dict:
    """Write ``path`` (.rrd); returns the logging time and entity counts."""
    t0 = time.perf_counter()
    m = scene.model
    rec = rr.RecordingStream("kgrl_draw")
    rec.save(str(path))
    # static: meshes of visual geoms, under their bodies
    bodies = sorted({int(m.geom_bodyid[g]) for g in range(m.ngeom)
                     if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and m.geom_bodyid[g] > 0})
    names = {b: f"world/robot/{m.body(b).name.replace('/', '_')}" for b in bodies}
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b not in names or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or m.geom_group[g] == 3:
            continue
        mid = m.geom_dataid[g]
        v = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
        f = m.mesh_face[m.mesh_faceadr[mid]:m.mesh_faceadr[mid] + m.mesh_facenum[mid]]
        rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
        ent = f"{names[b]}/geom_{g}"
        rec.log(ent, rr.Transform3D(translation=m.geom_pos[g], quaternion=rr.Quaternion(xyzw=_xyzw(m.geom_quat[g]))),
                static=True)
        rec.log(ent, rr.Mesh3D(vertex_positions=v, triangle_indices=f,
                               albedo_factor=(np.asarray(rgba) * 255).astype(np.uint8)), static=True)
    lay = scene.layout
    rec.log("world/paper", rr.Boxes3D(centers=[[lay.center[0], lay.center[1], 0.0005]],
                                      half_sizes=[[lay.width / 2, lay.height / 2, 0.0005]],
                                      colors=[[250, 250, 250]]), static=True)
    rec.log("canvas/reward_map", rr.Image(reward_image(task)), static=True)
    # body transforms over time (downsampled), joint scalars, force
    step = max(int(round(1.0 / (body_hz * plan.dt))), 1)
    kt = execution.tick_t[::step]
    for b, ent in names.items():
        rec.send_columns(ent, indexes=[rr.TimeColumn("sim_time", duration=kt)],
                         columns=rr.Transform3D.columns(translation=execution.xpos[::step, b],
                                                        quaternion=_xyzw(execution.xquat[::step, b])))
    phys = slice(None, None, max(int(round(plan.dt / m.opt.timestep)), 1))  # control rate
    t_phys = execution.t[phys]
    for j in range(7):
        rec.send_columns(f"joints/q/j{j + 1}", indexes=[rr.TimeColumn("sim_time", duration=t_phys)],
                         columns=rr.Scalars.columns(scalars=execution.q[phys, j]))
        rec.send_columns(f"joints/target/j{j + 1}", indexes=[rr.TimeColumn("sim_time", duration=execution.tick_t)],
                         columns=rr.Scalars.columns(scalars=execution.q_target[:, j]))
    rec.send_columns("pen/force", indexes=[rr.TimeColumn("sim_time", duration=execution.t)],
                     columns=rr.Scalars.columns(scalars=execution.force))
    rec.send_columns("pen/slide", indexes=[rr.TimeColumn("sim_time", duration=t_phys)],
                     columns=rr.Scalars.columns(scalars=execution.pen_q[phys]))
    # strokes, at the end of the run
    rec.set_time("sim_time", duration=float(execution.t[-1]))
    cmd3 = lay.canvas_to_world(plan.canvas_path)
    rec.log("world/commanded", rr.LineStrips3D([cmd3], colors=[[200, 60, 60]], radii=0.0004))
    ink = execution.ink.strokes(m.opt.timestep)
    if ink:
        rec.log("world/ink", rr.LineStrips3D(ink, colors=[[30, 30, 140]], radii=0.0005))
    H = task.config.height
    flip = lambda uv: np.column_stack([uv[:, 0], H - uv[:, 1]])  # image rows grow downwards
    rec.log("canvas/commanded", rr.LineStrips2D([flip(plan.canvas_path)], colors=[[200, 60, 60]]))
    if report.get("ink_canvas"):
        rec.log("canvas/ink", rr.LineStrips2D([flip(s) for s in report["ink_canvas"]], colors=[[30, 30, 140]]))
    text = {k: v for k, v in report.items() if isinstance(v, (int, float, str, bool))}
    rec.log("score", rr.TextDocument(json.dumps(text, indent=2), media_type="text/markdown"), static=True)
    for k in ("canvas_score", "ink_score", "ink_ratio", "rms_error_mm"):
        if k in text:
            rec.log(f"scores/{k}", rr.Scalars(float(text[k])))
    rec.disconnect()
    return {"log_time_s": time.perf_counter() - t0, "n_bodies": len(names), "path": str(path)}


def read_rrd(path: str | Path) -> dict:
    """Entity → (rows, static, timelines) of an .rrd file (used by tests and ``kgrl draw``)."""
    from rerun.chunk import RrdReader

    out: dict = {}
    for chunk in RrdReader(str(path)).stream():
        e = str(chunk.entity_path)
        rows, static, tl = out.get(e, (0, False, set()))
        out[e] = (rows + chunk.num_rows, static or chunk.is_static, tl | set(chunk.timeline_names))
    return out


__all__ = ["log_run", "read_rrd"]
