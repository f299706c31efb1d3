"""A whole drawing run logged to an ``.rrd`` file with Rerun (no viewer).

Entity tree: ``world/robot/<body>`` (static meshes of the visual geoms under each body,
transforms over time), ``world/commanded`` and ``world/ink`` (3D strokes),
``canvas/reward_map`` (image), ``canvas/commanded`` and ``canvas/ink`` (2D strokes),
``joints/q/jK`` and ``joints/target/jK``, ``pen/force`` and ``pen/slide`` (scalars),
``score`` (text). Time series go through ``send_columns`` (one call per entity instead of
one ``log`` per row, an order of magnitude faster) on the ``sim_time`` timeline.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
import rerun as rr

from kgrl.task.render import reward_image


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


def blueprint():
    """The layout a user of Rerun expects: the arm in 3D; the canvas (reward map, commanded
    path, ink) in 2D with the scores under it; joint angles, pen force and tracking error as
    time series, and the disturbances as a log."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="arm"),
            rrb.Vertical(
                rrb.Spatial2DView(origin="canvas", name="canvas: reward map, commanded, ink"),
                rrb.TextDocumentView(origin="score", name="score"),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="joints/q", name="joint angles (rad)"),
                rrb.TimeSeriesView(origin="pen", name="pen force (N) and slide (m)"),
                rrb.TimeSeriesView(origin="tracking", name="tracking error (mm)"),
                rrb.TextLogView(origin="events", name="disturbances"),
            ),
            column_shares=[2, 1.4, 1.4],
        ),
        collapse_panels=True,
    )


def _viewer_listening(url: str, timeout: float = 2.0) -> None:
    """Refuse a ``--connect`` URL where no viewer listens (Rerun would log errors for seconds
    and the command would still succeed)."""
    import socket
    from urllib.parse import urlparse

    from kgrl.errors import RobotError

    u = urlparse(url)
    try:
        port = u.port or 9876
    except ValueError:
        raise RobotError(f"--connect {url}: the port is not a number in 1..65535") from None
    try:
        socket.create_connection((u.hostname or "127.0.0.1", port), timeout=timeout).close()
    except OSError as exc:
        raise RobotError(
            f"--connect {url}: no Rerun viewer listens there ({exc.strerror or exc}); "
            "start one (`rerun`), or leave --connect out (run.rrd is written anyway)"
        ) from None


def recording(path: str | Path | None, connect: str | None = None, serve: tuple[str, int] | None = None):
    """A recording stream writing ``path`` (.rrd) and, optionally, streaming to a viewer at
    ``connect`` (a ``rerun+http://…/proxy`` URL) and/or serving on ``serve = (ip, port)``
    (gRPC; the caller keeps the stream alive while viewers fetch it). Nothing listens unless
    ``serve`` is given."""
    rec = rr.RecordingStream("kgrl_draw")
    sinks = []
    if path is not None:
        sinks.append(rr.FileSink(str(path)))
    if connect is not None:
        _viewer_listening(connect)
        sinks.append(rr.GrpcSink(connect))
    if serve is not None:
        sinks.append(rr.GrpcServerSink(bind_ip=serve[0], port=serve[1]))
    try:
        rec.set_sinks(*sinks, default_blueprint=blueprint())
    except RuntimeError as exc:  # a file that cannot be made, a port in use, ...
        from kgrl.errors import RobotError

        raise RobotError(f"Rerun: {exc}") from None
    return rec


def _score_markdown(report: dict) -> str:
    rows = [(k, v) for k, v in report.items() if isinstance(v, (int, float, str, bool)) and k != "source"]
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)
    head = f"# {report.get('source', 'drawing')}\n\n| | |\n|---|---|\n"
    return head + "\n".join(f"| {k.replace('_', ' ')} | {fmt(v)} |" for k, v in rows)


def _entity_name(m, g: int) -> str:
    """A mesh geom's entity name: the geom's name, else its mesh's, else its index."""
    name = m.geom(g).name or (m.mesh(m.geom_dataid[g]).name if m.geom_dataid[g] >= 0 else "")
    return (name or f"geom_{g}").replace("/", "_")


class Sinks(NamedTuple):
    """Where a recording goes: the ``.rrd`` file (None: none), a viewer to stream to
    (``connect``, a ``rerun+http://…/proxy`` URL), an ``(ip, port)`` to serve on over gRPC
    (:func:`recording`), and whether the open stream is handed back (``keep``) for the caller
    to keep serving."""

    path: str | Path | None
    connect: str | None = None
    serve: tuple[str, int] | None = None
    keep: bool = False


def log_run(sinks: Sinks, scene, execution, plan, task, report: dict, body_hz: float = 50.0, events=()):
    """Write ``sinks.path`` (.rrd) with :func:`blueprint`, and stream it where asked; returns the
    logging time and entity counts (and the open stream under ``"stream"`` when ``sinks.keep``).
    ``body_hz``: the rate the bodies' transforms are logged at, Hz; ``events``: the disturbance
    events (``t0``, ``duration`` in s of simulated time)."""
    t0 = time.perf_counter()
    rec = recording(sinks.path, sinks.connect, sinks.serve)
    names = _log_meshes(rec, scene.model)
    _log_sheet(rec, scene.layout, task)
    _log_motion(rec, scene.model, names, execution, plan, body_hz)
    _log_strokes(rec, scene, execution, plan, task, report)
    _log_events(rec, events)
    _log_score(rec, report)
    out = {"log_time_s": time.perf_counter() - t0, "n_bodies": len(names), "path": str(sinks.path)}
    if sinks.keep:
        rec.flush()
        out["stream"] = rec
    else:
        rec.disconnect()
    return out


def _log_meshes(rec, m) -> dict[int, str]:
    """The meshes of the visual geoms, static, under their bodies; returns body id -> entity."""
    bodies = sorted(
        {
            int(m.geom_bodyid[g])
            for g in range(m.ngeom)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and m.geom_bodyid[g] > 0
        }
    )
    names = {b: f"world/robot/{m.body(b).name.replace('/', '_')}" for b in bodies}
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b not in names or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or m.geom_group[g] == 3:
            continue
        mid = m.geom_dataid[g]
        v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
        f = m.mesh_face[m.mesh_faceadr[mid] : m.mesh_faceadr[mid] + m.mesh_facenum[mid]]
        rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
        ent = f"{names[b]}/{_entity_name(m, g)}"
        rec.log(
            ent,
            rr.Transform3D(translation=m.geom_pos[g], quaternion=rr.Quaternion(xyzw=_xyzw(m.geom_quat[g]))),
            static=True,
        )
        rec.log(
            ent,
            rr.Mesh3D(vertex_positions=v, triangle_indices=f, albedo_factor=(np.asarray(rgba) * 255).astype(np.uint8)),
            static=True,
        )
    return names


def _log_sheet(rec, lay, task) -> None:
    """The paper (a thin box in the world, m) and the task's reward map, static."""
    rec.log(
        "world/paper",
        rr.Boxes3D(
            centers=[[lay.center[0], lay.center[1], 0.0005]],
            half_sizes=[[lay.width / 2, lay.height / 2, 0.0005]],
            colors=[[250, 250, 250]],
        ),
        static=True,
    )
    rec.log("canvas/reward_map", rr.Image(reward_image(task)), static=True)


def _log_motion(rec, m, names: dict, execution, plan, body_hz: float) -> None:
    """Over simulated time: the bodies' transforms (at ``body_hz``), the joint angles (at the
    control rate) and their IK targets (rad), the pen's force (N) and slide (m)."""
    step = max(int(round(1.0 / (body_hz * plan.dt))), 1)
    kt = execution.tick_t[::step]
    for b, ent in names.items():
        rec.send_columns(
            ent,
            indexes=[rr.TimeColumn("sim_time", duration=kt)],
            columns=rr.Transform3D.columns(
                translation=execution.xpos[::step, b], quaternion=_xyzw(execution.xquat[::step, b])
            ),
        )
    phys = slice(None, None, max(int(round(plan.dt / m.opt.timestep)), 1))  # control rate
    t_phys = execution.t[phys]
    for j in range(7):
        rec.send_columns(
            f"joints/q/j{j + 1}",
            indexes=[rr.TimeColumn("sim_time", duration=t_phys)],
            columns=rr.Scalars.columns(scalars=execution.q[phys, j]),
        )
        rec.send_columns(
            f"joints/target/j{j + 1}",
            indexes=[rr.TimeColumn("sim_time", duration=execution.tick_t)],
            columns=rr.Scalars.columns(scalars=execution.q_target[:, j]),
        )
    rec.send_columns(
        "pen/force",
        indexes=[rr.TimeColumn("sim_time", duration=execution.t)],
        columns=rr.Scalars.columns(scalars=execution.force),
    )
    rec.send_columns(
        "pen/slide",
        indexes=[rr.TimeColumn("sim_time", duration=t_phys)],
        columns=rr.Scalars.columns(scalars=execution.pen_q[phys]),
    )


def _log_strokes(rec, scene, execution, plan, task, report: dict) -> None:
    """At the end of the run: the commanded path and the ink in the world (m) and on the canvas
    (units, image rows downwards); the tracking error over time (mm)."""
    rec.set_time("sim_time", duration=float(execution.t[-1]))
    cmd3 = scene.layout.canvas_to_world(plan.canvas_path)
    rec.log("world/commanded", rr.LineStrips3D([cmd3], colors=[[200, 60, 60]], radii=0.0004))
    ink = execution.ink.strokes(scene.model.opt.timestep)
    if ink:
        rec.log("world/ink", rr.LineStrips3D(ink, colors=[[30, 30, 140]], radii=0.0005))
    H = task.config.height
    flip = lambda uv: np.column_stack([uv[:, 0], H - uv[:, 1]])  # image rows grow downwards
    rec.log("canvas/commanded", rr.LineStrips2D([flip(plan.canvas_path)], colors=[[200, 60, 60]]))
    if report.get("ink_canvas"):
        rec.log("canvas/ink", rr.LineStrips2D([flip(s) for s in report["ink_canvas"]], colors=[[30, 30, 140]]))
    err = np.linalg.norm(execution.site_actual - execution.site_target, axis=1) * 1e3
    rec.send_columns(
        "tracking/error_mm",
        indexes=[rr.TimeColumn("sim_time", duration=execution.tick_t)],
        columns=rr.Scalars.columns(scalars=err),
    )


def _log_events(rec, events) -> None:
    """The disturbance events, on the timeline where they start and end."""
    for ev in events:
        rec.set_time("sim_time", duration=float(ev["t0"]))
        rec.log("events/disturbance", rr.TextLog(f"{ev['kind']} starts: {json.dumps(ev)}", level="WARN"))
        if ev.get("duration"):
            rec.set_time("sim_time", duration=float(ev["t0"] + ev["duration"]))
            rec.log("events/disturbance", rr.TextLog(f"{ev['kind']} ends", level="INFO"))


def _log_score(rec, report: dict) -> None:
    """The score table (markdown, static) and the headline scores as scalars."""
    text = {k: v for k, v in report.items() if isinstance(v, (int, float, str, bool))}
    rec.log("score", rr.TextDocument(_score_markdown(report), media_type=rr.MediaType.MARKDOWN), static=True)
    for k in ("canvas_score", "ink_score", "ink_ratio", "rms_error_mm"):
        if k in text:
            rec.log(f"scores/{k}", rr.Scalars(float(text[k])))


def read_rrd(path: str | Path) -> dict:
    """Entity → (rows, static, timelines) of an .rrd file (used by tests and ``kgrl draw``)."""
    from rerun.chunk import RrdReader

    out: dict = {}
    for chunk in RrdReader(str(path)).stream():
        e = str(chunk.entity_path)
        rows, static, tl = out.get(e, (0, False, set()))
        out[e] = (rows + chunk.num_rows, static or chunk.is_static, tl | set(chunk.timeline_names))
    return out


def blueprint_views(path: str | Path) -> int:
    """Number of views in the blueprint stored with an .rrd file (0: none)."""
    from rerun.chunk import RrdReader

    r = RrdReader(str(path))
    bps = r.blueprints()
    if not bps:
        return 0
    ents = {str(c.entity_path) for c in r.stream(store=bps[0])}
    return sum(1 for e in ents if e.startswith("/view/") and e.count("/") == 2)


__all__ = ["Sinks", "log_run", "read_rrd", "blueprint", "blueprint_views", "recording"]
