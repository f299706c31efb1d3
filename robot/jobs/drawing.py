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

import numpy as np

from kgrl.io import atomic_write_json, atomic_write_npz
from kgrl.provenance import provenance
from robot.control.limits import check_joint_trajectory
from robot.control.motion import Plan, plan_strokes
from robot.recording.ink import ink_report


def _stroke_policies(run: Path, d: dict, style: str | None):
    from robot.online.policy import load_policy, policy_path

    tasks, paths, descs = [], [], []
    for s in d["strokes"]:
        lp = load_policy(run / s["folder"], style)
        path, _ = policy_path(lp.task, lp.know, lp.policy, None, False)
        tasks.append(lp.task)
        paths.append(path)
        descs.append(lp.description)
    return tasks, paths, descs


def _ink_by_stroke(exe, plan: Plan, timestep: float, n: int):
    """Ink rows split by owner: ``(per stroke [world strokes], per stroke force, travel rows)``."""
    a = exe.ink.array()
    tick = np.clip(np.ceil(a[:, 0] / plan.dt - 1e-6).astype(int) - 1, 0, len(plan.stroke) - 1)
    owner = plan.stroke[tick] if len(a) else np.zeros(0, int)
    per = []
    for k in range(n):
        rows = a[owner == k]
        if len(rows) == 0:
            per.append([])
            continue
        breaks = np.flatnonzero(np.diff(rows[:, 0]) > 3 * timestep) + 1
        per.append([s[:, 1:4] for s in np.split(rows, breaks)])
    sub = max(len(exe.t) // len(plan.phase), 1)
    owner_phys = np.repeat(plan.stroke, sub)[: len(exe.force)]
    forces = [exe.force[owner_phys == k] for k in range(n)]
    return per, forces, a[owner < 0] if len(a) else a


def draw_drawing(run: str | Path, out_dir: str | Path, config=None, style: str | None = None,
                 progress: bool = True) -> dict:
    """Plan, execute, score, render and log a drawing run on the simulated arm; returns
    ``score.json``'s content (see the module docstring)."""
    from kgrl.experiments.drawing import load_drawing_run
    from kgrl.task.drawing import DrawingTask, Stroke, order_strokes
    from kgrl.task.evaluate import stroke_metrics
    from kgrl.task.scoring import reference_score
    from robot.jobs.draw import DrawConfig, _setup, _write_joint_trajectory
    from robot.recording.render import render_frames

    run, out = Path(run), Path(out_dir)
    config = config or DrawConfig()
    d = load_drawing_run(run)
    tasks, paths, descs = _stroke_policies(run, d, style)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    config, scene, ctl, reach = _setup(tasks[0], config)
    lay = config.layout
    home_uv = lay.world_to_canvas(ctl.home_tip()[None])[0]
    order = order_strokes([Stroke(str(k), p, False) for k, p in enumerate(paths)], home_uv)
    setup_s = time.perf_counter() - t0
    tried = []
    for factor in (1.0, *config.motion.slowdown):  # slower until the Franka limits hold
        motion = replace(config.motion, draw_speed=config.motion.draw_speed * factor)
        plan = plan_strokes([paths[k] for k in order], lay, ctl.home_tip(), motion)
        exe = ctl.execute(plan)
        limits = check_joint_trajectory(exe.t, exe.q)
        tried.append({"draw_speed": motion.draw_speed, "joint_limits_ok": limits["ok"]})
        if limits["ok"]:
            break
    ts = scene.model.opt.timestep
    ink_w, forces, travel = _ink_by_stroke(exe, plan, ts, len(order))
    strokes_out, ink_all = [], []
    for j, k in enumerate(order):  # j: drawing position, k: the stroke in the file
        task = tasks[k]
        rep = ink_report(task, lay, plan.paths[j], ink_w[j], forces[j])
        pts = np.concatenate(rep["ink_canvas"]) if rep["ink_canvas"] else np.zeros((0, 2))
        ink_all += rep["ink_canvas"]
        sm = stroke_metrics(task, pts) if len(pts) > 1 else {"coverage": 0.0, "closed": False}
        ref = reference_score(task)
        strokes_out.append({
            "stroke": d["strokes"][k]["name"], "folder": d["strokes"][k]["folder"], "drawn_as": j,
            "policy": descs[k], "closed_stroke": bool(task.standard.closed),
            "ink_coverage": sm["coverage"], "ink_closed": bool(sm["closed"]),
            "ink_fraction_of_reference": rep["ink_score"] / ref,
            **{key: v for key, v in rep.items() if key != "ink_canvas"}})
    whole = DrawingTask(tasks)
    trace = np.repeat(plan.phase == Plan.PHASES.index("trace"), max(len(exe.t) // len(plan.phase), 1))
    rep_all = ink_report(whole, lay, plan.paths, [s for per in ink_w for s in per], exe.force[trace])
    ref_union = ink_report(whole, lay, [t.standard.resample(t.config.max_step) for t in tasks], [],
                           np.zeros(0))["canvas_score"]
    travel_canvas = lay.world_to_canvas(travel[:, 1:4]) if len(travel) else np.zeros((0, 2))
    travel_mm = float(np.linalg.norm(np.diff(travel_canvas, axis=0), axis=1).clip(max=2.0).sum()
                      * lay.scale * 1e3) if len(travel_canvas) > 1 else 0.0
    ik_err = np.linalg.norm(exe.site_ik - exe.site_target, axis=1)
    score = {
        "drawing": str(run), "n_strokes": len(order), "order": [int(k) for k in order],
        "order_rule": "nearest next pen-down point from the pen's position (home first); strokes never reversed",
        "strokes": strokes_out,
        "ink_coverage_min": min(s["ink_coverage"] for s in strokes_out),
        **{k: v for k, v in rep_all.items() if k not in ("ink_canvas", "n_strokes")},
        "n_ink_strokes": rep_all["n_strokes"],
        "reference_score": ref_union, "ink_fraction_of_reference": rep_all["ink_score"] / ref_union,
        "travel_ink_points": int(len(travel)), "travel_ink_mm": travel_mm,
        "joint_limits": limits, "joint_limits_ok": limits["ok"],
        "draw_speed_used": motion.draw_speed, "speeds_tried": tried,
        "sim_time_s": float(exe.t[-1]), "ik_physics_wall_s": exe.wall_time, "setup_s": setup_s,
        "realtime_factor": exe.realtime_factor, "ik_error_mm_max": float(ik_err.max() * 1e3),
        "reachability": reach, "config": asdict(config), "provenance": provenance(),
    }
    if not limits["ok"]:
        score["warning"] = ("the executed joint trajectory violates the Panda's limits: "
                            + ", ".join(limits["violations"]) + " — do not replay it on a real robot")
    _write_joint_trajectory(out, exe.t, exe.q)
    guide = np.vstack([np.vstack([t.standard.resample(0.5), t.standard.points[:1]]) if t.standard.closed
                       else t.standard.resample(0.5) for t in tasks])
    t_r = time.perf_counter()
    score["render"] = render_frames(scene, exe, out / "drawing.mp4" if config.video else None,
                                    out / "drawing.png", template=guide, fps=config.fps, progress=progress,
                                    workers=config.render_workers)
    score["render_s"] = time.perf_counter() - t_r
    if config.rerun:
        from robot.recording.rerun_log import log_run

        info = log_run(config.rerun_save or out / "run.rrd", scene, exe, plan, whole,
                       {**score, "ink_canvas": ink_all})
        score["rerun_log_s"] = info["log_time_s"]
    atomic_write_npz(out / "paths.npz", {"commanded": np.concatenate(plan.paths),
                                         "ink": np.concatenate(ink_all) if ink_all else np.zeros((0, 2)),
                                         **{f"commanded_{j}": p for j, p in enumerate(plan.paths)}})
    atomic_write_json(out / "tasks.json", [{"config": asdict(t.config), "name": t.standard.name,
                                            "closed": bool(t.standard.closed),
                                            "standard": t.standard.points.tolist()} for t in tasks])
    atomic_write_json(out / "score.json", score)
    return score


__all__ = ["draw_drawing"]
