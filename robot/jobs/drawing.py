"""Draw a learned drawing of several strokes with the simulated Panda, into one folder.

Input: a ``kgrl train --drawing`` folder (:mod:`kgrl.experiments.drawing`). Each stroke's
policy gives its canvas path from its own learned pen-down point
(:func:`robot.online.policy.policy_path`). The strokes are drawn in the order of
:func:`kgrl.task.drawing.order_strokes` applied to those paths from the pen's home over the
sheet (nearest next pen-down point; never reversed), with the pen lifted between strokes and
travelling in the air (:func:`robot.control.motion.plan_strokes`).

Writes what ``kgrl draw`` writes for a stroke — ``score.json``, ``drawing.png``,
``drawing.mp4``, ``run.rrd``, ``joint_trajectory.npz``/``.csv``, ``paths.npz`` — for the
whole drawing, plus ``tasks.json`` (every stroke's task, so the drawing can be scored again
after ``kgrl deploy``). ``score.json`` holds, per stroke, the ink's coverage and closure (the
evaluation's rule, :func:`kgrl.task.evaluate.stroke_metrics`) and its ink figures
(:func:`robot.recording.ink.ink_report`); for the whole drawing the ink's one-time score
against the *union* of the strokes' reward maps (:class:`kgrl.task.drawing.DrawingTask`: the
cell-wise maximum) over that map's score of the standard strokes, and the ink laid while travelling (contacts outside every
stroke's pen-down … pen-up).
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from kgrl.io import atomic_write_json, atomic_write_npz
from kgrl.provenance import provenance
from kgrl.task.drawing import Stroke, order_strokes
from robot.control.limits import check_joint_trajectory
from robot.control.motion import Plan, plan_strokes
from robot.recording.ink import ink_line, ink_report, split_rows


def stroke_policies(run: Path, d: dict, style: str | None):
    """Each stroke's loaded policy (:func:`robot.online.policy.load_policy`) and the canvas
    path it draws from its learned pen-down point."""
    from robot.online.policy import load_policy, policy_path

    loaded, paths = [], []
    for s in d["strokes"]:
        lp = load_policy(run / s["folder"], style)
        paths.append(policy_path(lp)[0])
        loaded.append(lp)
    return loaded, paths


def _ink_by_stroke(exe, plan: Plan, timestep: float, n: int):
    """Ink rows split by owner: ``(per stroke [world strokes], per stroke force, travel rows)``."""
    a = exe.ink.array()
    tick = np.clip(np.ceil(a[:, 0] / plan.dt - 1e-6).astype(int) - 1, 0, len(plan.stroke) - 1)
    owner = plan.stroke[tick] if len(a) else np.zeros(0, int)
    per = [split_rows(a[owner == k], timestep) for k in range(n)]
    sub = max(len(exe.t) // len(plan.phase), 1)
    owner_phys = np.repeat(plan.stroke, sub)[: len(exe.force)]
    forces = [exe.force[owner_phys == k] for k in range(n)]
    return per, forces, a[owner < 0] if len(a) else a


def draw_drawing(
    run: str | Path,
    out_dir: str | Path,
    config=None,
    style: str | None = None,
    progress: bool = True,
    closed_loop: bool = False,
    loop=None,
) -> dict:
    """Draw a ``kgrl train --drawing`` run on the simulated arm; returns ``score.json``'s content.

    Open loop (:func:`draw_paths`): each stroke's policy path, planned and executed as one
    motion. ``closed_loop``: each stroke's BC network drives the arm tick by tick from its
    learned pen-down point, as ``kgrl draw --closed-loop`` drives a stroke
    (:func:`robot.online.loop.run_strokes`, with ``loop``); the order is the same (from the
    policies' paths)."""
    from kgrl.experiments.drawing import load_drawing_run

    run = Path(run)
    d = load_drawing_run(run)
    loaded, paths = stroke_policies(run, d, style)
    tasks = [lp.task for lp in loaded]
    names = [(s["name"], s["folder"]) for s in d["strokes"]]
    extra = {"drawing": str(run), "closed_loop": closed_loop}
    if not closed_loop:
        return draw_paths(
            tasks,
            paths,
            out_dir,
            config,
            names=names,
            progress=progress,
            extra=extra,
            sources=[lp.description for lp in loaded],
        )
    from robot.online.loop import Arm, ClosedLoop, LoopConfig, run_strokes

    prep = _prepare(tasks, paths, out_dir, config)
    sources = [ClosedLoop.of(lp, f"closed-loop {lp.description}") for lp in loaded]
    arm = Arm(prep.scene, prep.ctl, prep.config.layout, prep.config.motion)
    r, traces = run_strokes(arm, [(tasks[k], sources[k]) for k in prep.order], loop or LoopConfig())
    limits = check_joint_trajectory(r.execution.t, r.execution.q)
    sp = check_joint_trajectory(r.execution.t, r.setpoints)
    extra.update(
        policy_steps=[tr.steps for tr in traces],
        policy_waits=[tr.waits for tr in traces],
        ends=[tr.reason for tr in traces],
        setpoint_limits_ok=sp["ok"],
        loop=asdict(loop or LoopConfig()),
    )
    labels = _Labels(names, [s.name for s in sources])
    return _finish(prep, tasks, _Executed(r.plan, r.execution, limits, {}), labels, progress, extra)


class _Prepared(NamedTuple):
    out: Path
    config: object  # the DrawConfig, its layout sized to the canvas
    scene: object
    ctl: object
    reach: dict
    order: list[int]
    setup_s: float


class _Executed(NamedTuple):
    """A drawing planned and executed: the plan, the execution, its joint-limit check and the
    drawing speeds tried (``draw_speed_used``, ``speeds_tried``; ``{}`` in closed loop)."""

    plan: Plan
    exe: object
    limits: dict
    speeds: dict


class _Ink(NamedTuple):
    """A drawing's ink: per stroke drawn its ink strokes in the world (m, :func:`_ink_by_stroke`),
    every ink stroke on the canvas (units), and the ink rows laid while travelling."""

    world: list
    canvas: list
    travel: np.ndarray


class _Labels(NamedTuple):
    """Per stroke, in the file's order: ``(name, folder)`` and the policy that drew it, in words."""

    names: list
    sources: list


def _prepare(tasks, paths, out_dir, config) -> _Prepared:
    """The scene, the controller and the drawing order (:func:`stroke_order`)."""
    from robot.jobs.draw import DrawConfig, _setup

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    config, scene, ctl, reach, _ = _setup(tasks[0], config or DrawConfig())
    return _Prepared(out, config, scene, ctl, reach, _order(config, ctl, paths), time.perf_counter() - t0)


def _order(config, ctl, paths) -> list[int]:
    home_uv = config.layout.world_to_canvas(ctl.home_tip()[None])[0]
    return order_strokes([Stroke(str(k), p, False) for k, p in enumerate(paths)], home_uv)


def stroke_order(tasks, paths, config=None) -> list[int]:
    """The order the strokes are drawn in: nearest next pen-down point from the pen's home
    (:func:`kgrl.task.drawing.order_strokes` on the policies' ``paths``; never reversed)."""
    from robot.jobs.draw import DrawConfig, _setup

    setup = _setup(tasks[0], config or DrawConfig())
    return _order(setup.config, setup.ctl, paths)


def _execute(ctl, lay, paths: list[np.ndarray], motion) -> _Executed:
    """The plan and its execution, slower (``motion.slowdown``) until the Franka limits hold."""
    tried = []
    for factor in (1.0, *motion.slowdown):
        m = replace(motion, draw_speed=motion.draw_speed * factor)
        plan = plan_strokes(paths, lay, ctl.home_tip(), m)
        exe = ctl.execute(plan)
        limits = check_joint_trajectory(exe.t, exe.q)
        tried.append({"draw_speed": m.draw_speed, "joint_limits_ok": limits["ok"]})
        if limits["ok"]:
            break
    return _Executed(plan, exe, limits, {"draw_speed_used": m.draw_speed, "speeds_tried": tried})


def _stroke_scores(tasks, order, plan, lay, ink_w, forces, labels: _Labels) -> list[dict]:
    """Each stroke's ink figures, in the order drawn (``ink_w``, ``forces``: its ink strokes
    and pen forces, :func:`_ink_by_stroke`); ``_ink``: its ink on the canvas."""
    from kgrl.task.evaluate import stroke_metrics
    from kgrl.task.scoring import reference_score

    out = []
    for j, k in enumerate(order):  # j: drawing position, k: the stroke in the file
        task = tasks[k]
        rep = ink_report(task, lay, plan.paths[j], ink_w[j], forces[j])
        pts = np.concatenate(rep["ink_canvas"]) if rep["ink_canvas"] else np.zeros((0, 2))
        sm = stroke_metrics(task, pts) if len(pts) > 1 else {"coverage": 0.0, "closed": False}
        out.append(
            {
                "stroke": labels.names[k][0],
                "folder": labels.names[k][1],
                "drawn_as": j,
                "policy": labels.sources[k],
                "closed_stroke": bool(task.standard.closed),
                "ink_coverage": sm["coverage"],
                "ink_closed": bool(sm["closed"]),
                "ink_fraction_of_reference": rep["ink_score"] / reference_score(task),
                **ink_line(task, rep["ink_canvas"]),
                **{key: v for key, v in rep.items() if key != "ink_canvas"},
                "_ink": rep["ink_canvas"],
            }
        )
    return out


def draw_paths(
    tasks: list,
    paths: list[np.ndarray],
    out_dir: str | Path,
    config=None,
    names=None,
    sources=None,
    progress: bool = True,
    extra: dict | None = None,
) -> dict:
    """Plan, execute, score, render and log the canvas ``paths`` of a drawing's strokes (one
    per task, in the file's order) on the simulated arm, open loop; returns ``score.json``'s
    content (see the module docstring)."""
    prep = _prepare(tasks, paths, out_dir, config)
    done = _execute(prep.ctl, prep.config.layout, [paths[k] for k in prep.order], prep.config.motion)
    labels = _Labels(
        names or [(f"stroke {k}", f"{k:02d}") for k in range(len(paths))], sources or ["canvas path"] * len(paths)
    )
    return _finish(prep, tasks, done, labels, progress, extra or {})


def _finish(prep: _Prepared, tasks, done: _Executed, labels: _Labels, progress: bool, extra: dict) -> dict:
    """Score the drawing (per stroke and whole), write its folder; returns ``score.json``."""
    from kgrl.task.drawing import DrawingTask
    from robot.jobs.draw import _write_joint_trajectory

    plan, exe = done.plan, done.exe
    ink_w, forces, travel = _ink_by_stroke(exe, plan, prep.scene.model.opt.timestep, len(prep.order))
    strokes = _stroke_scores(tasks, prep.order, plan, prep.config.layout, ink_w, forces, labels)
    ink = _Ink(ink_w, [s for st in strokes for s in st.pop("_ink")], travel)
    whole = DrawingTask(tasks)
    score = _score(prep, whole, done, strokes, ink, extra)
    _write_joint_trajectory(prep.out, exe.t, exe.q)
    _render_and_log(prep, done, whole, score, ink.canvas, progress)
    atomic_write_npz(
        prep.out / "paths.npz",
        {
            "commanded": np.concatenate(plan.paths),
            "ink": np.concatenate(ink.canvas) if ink.canvas else np.zeros((0, 2)),
            **{f"commanded_{j}": p for j, p in enumerate(plan.paths)},
        },
    )
    atomic_write_json(
        prep.out / "tasks.json",
        {
            "tasks": [
                {
                    "config": asdict(t.config),
                    "name": t.standard.name,
                    "closed": bool(t.standard.closed),
                    "standard": t.standard.points.tolist(),
                }
                for t in tasks
            ]
        },
    )
    atomic_write_json(prep.out / "score.json", score)
    return score


def _score(prep: _Prepared, whole, done: _Executed, strokes: list[dict], ink: _Ink, extra: dict) -> dict:
    """``score.json`` before rendering: ``extra``, the order, the per-stroke ``strokes``, the
    whole drawing's ink against the union of the strokes' maps (``whole``), the ink laid while
    travelling, the limits, timings (s), the config and provenance."""
    plan, exe, limits, lay = done.plan, done.exe, done.limits, prep.config.layout
    trace = np.repeat(plan.phase == Plan.PHASES.index("trace"), max(len(exe.t) // len(plan.phase), 1))
    rep = ink_report(whole, lay, plan.paths, [s for per in ink.world for s in per], exe.force[trace])
    ref = ink_report(whole, lay, [t.standard.resample(t.config.max_step) for t in whole.tasks], [], np.zeros(0))[
        "canvas_score"
    ]
    ik_err = np.linalg.norm(exe.site_ik - exe.site_target, axis=1)
    score = {
        **extra,
        "n_strokes": len(prep.order),
        "order": [int(k) for k in prep.order],
        "order_rule": "nearest next pen-down point from the pen's position (home first); strokes never reversed",
        "strokes": strokes,
        "ink_coverage_min": min(s["ink_coverage"] for s in strokes),
        "ink_precision_min": min(s["ink_precision"] for s in strokes),
        "ink_stray_length_max": max(s["ink_stray_length"] for s in strokes),
        **_whole_line(whole, ink.canvas),
        **{k: v for k, v in rep.items() if k not in ("ink_canvas", "n_strokes")},
        "n_ink_strokes": rep["n_strokes"],
        "reference_score": ref,
        "ink_fraction_of_reference": rep["ink_score"] / ref if ref else 0.0,
        "travel_ink_points": int(len(ink.travel)),
        "travel_ink_mm": _travel_mm(ink.travel, lay),
        "joint_limits": limits,
        "joint_limits_ok": limits["ok"],
        **done.speeds,
        "sim_time_s": float(exe.t[-1]),
        "ik_physics_wall_s": exe.wall_time,
        "setup_s": prep.setup_s,
        "realtime_factor": exe.realtime_factor,
        "ik_error_mm_max": float(ik_err.max() * 1e3),
        "reachability": prep.reach,
        "config": asdict(prep.config),
        "provenance": provenance(),
    }
    if not limits["ok"]:
        score["warning"] = (
            "the executed joint trajectory violates the Panda's limits: "
            + ", ".join(limits["violations"])
            + " — do not replay it on a real robot"
        )
    return score


def _travel_mm(travel: np.ndarray, lay) -> float:
    """The length of the ink laid while travelling, mm (its steps capped at 2 canvas units)."""
    travel_uv = lay.world_to_canvas(travel[:, 1:4]) if len(travel) else np.zeros((0, 2))
    if len(travel_uv) <= 1:
        return 0.0
    return float(np.linalg.norm(np.diff(travel_uv, axis=0), axis=1).clip(max=2.0).sum() * lay.scale * 1e3)


def _whole_line(whole, ink: list[np.ndarray]) -> dict:
    """What else the whole drawing's ink drew, against every stroke at once (ink beside one
    stroke but on another is on the drawing): ``drawing_precision``, ``drawing_stray_length``,
    ``drawing_off_length`` (:func:`kgrl.task.line.line_metrics`)."""
    from kgrl.task.line import Strokes, line_metrics

    c = whole.config
    m = line_metrics(Strokes(whole.standards), [p for p in ink if len(p) > 1], c.line_halfwidth, c.near_halfwidth)
    return {f"drawing_{k}": m[k] for k in ("precision", "off_length", "stray_length", "drawn_length")}


def _render_and_log(prep: _Prepared, done: _Executed, whole, score: dict, ink: list, progress: bool) -> None:
    """``drawing.png`` (every stroke's guide under the ink), ``drawing.mp4``, ``run.rrd``."""
    from kgrl.task.line import Strokes
    from robot.recording.render import Guide, Video, render_frames

    out, config = prep.out, prep.config
    guide = np.vstack(
        [np.vstack([s.resample(0.5), s.points[:1]]) if s.closed else s.resample(0.5) for s in whole.standards]
    )
    t_r = time.perf_counter()
    score["render"] = render_frames(
        prep.scene,
        done.exe,
        out / "drawing.mp4" if config.video else None,
        out / "drawing.png",
        Guide(guide, Strokes(whole.standards), (whole.config.line_halfwidth, whole.config.near_halfwidth)),
        Video(fps=config.fps, workers=config.render_workers, progress=progress),
    )
    score["render_s"] = time.perf_counter() - t_r
    if config.rerun:
        from robot.recording.rerun_log import Sinks, log_run

        sinks = Sinks(config.rerun_save or out / "run.rrd")
        info = log_run(sinks, prep.scene, done.exe, done.plan, whole, {**score, "ink_canvas": ink})
        score["rerun_log_s"] = info["log_time_s"]


__all__ = ["draw_drawing", "draw_paths", "stroke_policies", "stroke_order"]
