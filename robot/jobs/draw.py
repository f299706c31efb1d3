"""Draw a canvas path with the simulated Panda, end to end, into an output folder.

Writes ``score.json`` (canvas_score, ink_score, ink_ratio, rms_error_mm, max_error_mm,
inked_fraction, realtime_factor — IK + physics only — plus forces, timings and the
joint-limit check), ``drawing.png``, ``drawing.mp4``, ``run.rrd`` and the executed joint
trajectory at 1 kHz (``joint_trajectory.npz`` / ``.csv``: time, q1..q7).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from kgrl.errors import RobotError
from kgrl.io import atomic_write_bytes, atomic_write_json, atomic_write_npz
from kgrl.provenance import provenance
from kgrl.task import Task
from robot.control.ik import ControlConfig, Controller
from robot.control.limits import check_joint_trajectory
from robot.control.motion import MotionConfig, Plan, plan_drawing
from robot.recording.ink import score_execution
from robot.scene.build import PenConfig, build_scene
from robot.scene.mapping import PAPER_TOP, PaperLayout


@dataclass(frozen=True)
class DrawConfig:
    """Everything about the arm side of a drawing."""

    layout: PaperLayout = field(default_factory=PaperLayout)
    pen: PenConfig = field(default_factory=PenConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    video: bool = True
    rerun: bool = True
    fps: int = 20
    render_workers: int = 0
    """Processes rendering the video (0: one per core)."""
    reach_tol: float = 0.001
    """Largest IK position error (m) accepted when checking that the paper is reachable."""
    rerun_save: str = ""
    """Where the .rrd goes ("" = run.rrd in the output folder)."""
    rerun_connect: str = ""
    """Also stream the recording to a running viewer at this URL (rerun+http://…/proxy)."""
    rerun_serve: str = ""
    """Also serve the recording over gRPC on this address ("" = do not; 127.0.0.1 = this
    machine only); :func:`draw` hands the live stream to its ``keep_stream``."""
    rerun_port: int = 9876
    """Port of ``rerun_serve``."""

    def __post_init__(self) -> None:
        import ipaddress

        from kgrl.errors import ConfigError

        if self.rerun_connect and not self.rerun_connect.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise ConfigError(
                f"--connect {self.rerun_connect!r}: expected a viewer URL such as rerun+http://127.0.0.1:9876/proxy",
                field="rerun_connect",
            )
        if self.rerun_save:
            f = Path(self.rerun_save)
            if f.suffix != ".rrd" or not f.parent.is_dir():
                raise ConfigError(f"--save {f}: expected an .rrd file in an existing folder", field="rerun_save")
        if self.rerun_serve:
            try:
                ipaddress.ip_address("127.0.0.1" if self.rerun_serve == "localhost" else self.rerun_serve)
            except ValueError:
                raise ConfigError(
                    f"--serve {self.rerun_serve!r}: expected an IP address to bind to (127.0.0.1: this machine only)",
                    field="rerun_serve",
                ) from None
        if not 0 < self.rerun_port < 65536:
            raise ConfigError(f"--serve-port must be in 1..65535, got {self.rerun_port}", field="rerun_port")


def draw_config_from_dict(d: dict, source: str = "score.json") -> DrawConfig:
    """A :class:`DrawConfig` from ``score.json``'s ``config``."""
    from kgrl.config import dataclass_from_dict

    try:
        lay = dict(d["layout"], center=tuple(d["layout"]["center"]))
        return DrawConfig(
            layout=dataclass_from_dict(PaperLayout, lay, source),
            pen=dataclass_from_dict(PenConfig, d["pen"], source),
            motion=dataclass_from_dict(MotionConfig, d["motion"], source),
            control=dataclass_from_dict(ControlConfig, d["control"], source),
        )
    except (KeyError, TypeError) as exc:
        from kgrl.errors import RunFolderError

        raise RunFolderError(f"{source}: malformed drawing config ({exc})") from None


def check_reachable(scene, config: DrawConfig) -> dict:
    """Solve IK from home to the paper's corners and centre (pen down); raise if any fails.

    Each point gets 300 IK steps of 10 ms; it must end within ``reach_tol`` with the pen
    perpendicular to the paper and inside the joint limits.
    """
    lay = config.layout
    pts = np.vstack([lay.corners(), [[lay.canvas_width / 2, lay.canvas_height / 2]]])
    world = lay.canvas_to_world(pts, PAPER_TOP - config.motion.press_depth)
    errs = []
    ctl = Controller(scene, replace(config.control, velocity_scale=1.0))
    for p in world:
        ctl.reset(scene.home_qpos())
        for _ in range(300):
            q = ctl.ik_step(p, 0.01)
        site = ctl.configuration.data.site_xpos[scene.pen_site]
        axis = ctl.configuration.data.site_xmat[scene.pen_site].reshape(3, 3)[:, 2]
        errs.append(float(np.linalg.norm(site - p)))
        lo, hi = scene.model.jnt_range[:7].T
        if errs[-1] > config.reach_tol or axis[2] > -0.99 or not np.all((q[:7] >= lo - 1e-6) & (q[:7] <= hi + 1e-6)):
            raise RobotError(
                f"the paper layout is not reachable: canvas point ({pts[len(errs) - 1][0]:g}, "
                f"{pts[len(errs) - 1][1]:g}) at world {np.round(p, 3).tolist()} m ends "
                f"{errs[-1] * 1e3:.1f} mm off (tolerance {config.reach_tol * 1e3:.1f} mm), pen axis "
                f"z = {axis[2]:.3f}. Move the paper (center={lay.center}, width={lay.width} m) "
                "closer to the robot, e.g. center 0.45-0.55 m in front of it."
            )
    return {"points": pts.tolist(), "ik_errors_mm": [e * 1e3 for e in errs]}


def _write_joint_trajectory(out: Path, t: np.ndarray, q: np.ndarray) -> None:
    atomic_write_npz(out / "joint_trajectory.npz", {"t": t, "q": q})
    buf = io.StringIO()
    buf.write("t," + ",".join(f"q{i}" for i in range(1, 8)) + "\n")
    np.savetxt(buf, np.column_stack([t, q]), delimiter=",", fmt="%.9f")
    atomic_write_bytes(out / "joint_trajectory.csv", buf.getvalue().encode())


class Outputs(NamedTuple):
    """Where a drawing's outputs go: the ``folder``, whether progress bars show while the video
    renders, and ``keep_stream(stream)``, handed the live Rerun stream when the recording is
    served (None: it is disconnected)."""

    folder: Path
    progress: bool = True
    keep_stream: Callable | None = None


class _Setup(NamedTuple):
    """The arm set up for a task: the config (its layout sized to the canvas), the scene, the
    IK controller, the paper's reachability (:func:`check_reachable`) and the time all this
    took, s."""

    config: DrawConfig
    scene: object
    ctl: Controller
    reach: dict
    setup_s: float


def draw(
    task: Task,
    canvas_path: np.ndarray,
    out_dir: str | Path,
    config: DrawConfig = DrawConfig(),
    progress: bool = True,
    source: str = "",
    keep_stream=None,
) -> dict:
    """Plan, execute, score, render and log one drawing; returns ``score.json``'s content.

    ``keep_stream(stream)`` receives the live Rerun stream when the recording is served
    (``rerun_serve``); the caller keeps it serving and disconnects it."""
    out = _outputs(out_dir, progress, keep_stream)
    setup = _setup(task, config)
    config, ctl = setup.config, setup.ctl
    tried = []
    for factor in (1.0, *config.motion.slowdown):  # slower until the Franka limits hold
        motion = replace(config.motion, draw_speed=config.motion.draw_speed * factor)
        plan: Plan = plan_drawing(canvas_path, config.layout, ctl.home_tip(), motion)
        exe = ctl.execute(plan)
        ok = check_joint_trajectory(exe.t, exe.q)["ok"]
        tried.append({"draw_speed": motion.draw_speed, "joint_limits_ok": ok})
        if ok:
            break
    extra = {"draw_speed_used": motion.draw_speed, "speeds_tried": tried}
    return _finish(out, task, setup, exe, plan, source, extra)


def draw_online(
    task: Task,
    source,
    out_dir: str | Path,
    config: DrawConfig = DrawConfig(),
    disturb=None,
    loop=None,
    progress: bool = True,
    keep_stream=None,
) -> dict:
    """A drawing executed tick by tick (:mod:`robot.online.loop`): the closed-loop policy
    (:class:`robot.online.loop.ClosedLoop`) or an open-loop path under a disturbance; the same outputs as
    :func:`draw` (its ``source`` the source's ``name``), plus the disturbance, the policy steps
    and waits, and the set-points' limits."""
    from robot.online.disturb import DisturbConfig
    from robot.online.loop import Arm, LoopConfig, run

    out = _outputs(out_dir, progress, keep_stream)
    setup = _setup(task, config)
    config = setup.config
    arm = Arm(setup.scene, setup.ctl, config.layout, config.motion)
    r = run(arm, task, source, disturb or DisturbConfig(), loop or LoopConfig())
    sp = check_joint_trajectory(r.execution.t, r.setpoints)
    extra = {
        "closed_loop": bool(source.closed_loop),
        "controller": source.name,
        "disturbance": r.disturbance.event(),
        "policy_steps": r.steps,
        "policy_waits": r.waits,
        "end": r.end_reason,
        "setpoint_limits_ok": sp["ok"],
        "setpoint_limits": sp,
        "loop": asdict(loop or LoopConfig()),
    }
    events = [r.disturbance.event()] if r.disturbance.kind != "none" else []
    return _finish(out, task, setup, r.execution, r.plan, source.name, extra, events)


def _outputs(out_dir: str | Path, progress: bool, keep_stream) -> Outputs:
    """The :class:`Outputs` of ``out_dir``, the folder made."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return Outputs(out, progress, keep_stream)


def _setup(task: Task, config: DrawConfig) -> _Setup:
    """The scene and controller for ``task``'s canvas, the paper checked reachable."""
    t0 = time.perf_counter()
    lay = replace(config.layout, canvas_width=task.config.width, canvas_height=task.config.height)
    config = replace(config, layout=lay)
    scene = build_scene(lay, config.pen)
    reach = check_reachable(scene, config)
    return _Setup(config, scene, Controller(scene, config.control), reach, time.perf_counter() - t0)


def _finish(out: Outputs, task: Task, setup: _Setup, exe, plan: Plan, source: str, extra: dict, events=()) -> dict:
    """Score the drawing, write its folder (joints, video, PNG, Rerun, paths, task, score);
    returns ``score.json``'s content. ``source``: what was drawn, in words; ``extra``: more
    fields for the score; ``events``: the disturbance events for the Rerun timeline."""
    ink = score_execution(task, setup.config.layout, exe, plan, setup.scene.model.opt.timestep)
    limits = check_joint_trajectory(exe.t, exe.q)
    _write_joint_trajectory(out.folder, exe.t, exe.q)
    score = _score(setup, exe, plan, ink.figures, limits, source, extra)
    _render(out, task, setup, exe, score)
    info = _log(out, task, setup, exe, plan, {**score, "ink_canvas": ink.ink_canvas}, events)
    if info:
        score["rerun_log_s"] = info["log_time_s"]
        score["realtime_factor_with_rerun"] = float(exe.t[-1] / (exe.wall_time + info["log_time_s"]))
    atomic_write_npz(out.folder / "paths.npz", {"commanded": plan.canvas_path, "ink": ink.points})
    write_task(out.folder, task)
    atomic_write_json(out.folder / "score.json", score)
    if "stream" in info:
        if out.keep_stream is None:
            info["stream"].disconnect()
        else:
            out.keep_stream(info["stream"])
    return score


def _score(setup: _Setup, exe, plan: Plan, figures: dict, limits: dict, source: str, extra: dict) -> dict:
    """``score.json`` before rendering: the ink's ``figures``, the timings (s), the IK and
    tracking errors (mm), the joint-limit check, ``extra``, the config and provenance."""
    ik_err = np.linalg.norm(exe.site_ik - exe.site_target, axis=1)
    track = np.linalg.norm(exe.site_actual - exe.site_target, axis=1)
    score = dict(figures)
    score.update(
        {
            "source": source,
            "realtime_factor": exe.realtime_factor,
            "sim_time_s": float(exe.t[-1]),
            "ik_physics_wall_s": exe.wall_time,
            "setup_s": setup.setup_s,
            "ik_error_mm_max": float(ik_err.max() * 1e3),
            "trace_tracking_mm_max": float(track[plan.phase == Plan.PHASES.index("trace")].max() * 1e3),
            "joint_limits": limits,
            "joint_limits_ok": limits["ok"],
            **extra,
            "reachability": setup.reach,
            "config": asdict(setup.config),
            "provenance": provenance(),
        }
    )
    if not limits["ok"]:
        score["warning"] = (
            "the executed joint trajectory violates the Panda's limits: "
            + ", ".join(limits["violations"])
            + " — do not replay it on a real robot"
        )
    return score


def _render(out: Outputs, task: Task, setup: _Setup, exe, score: dict) -> None:
    """``drawing.png`` (the worksheet's guide under the ink) and ``drawing.mp4`` (unless
    ``video`` is off); their figures and time (s) into ``score``."""
    from robot.recording.render import Guide, Video, render_frames

    config = setup.config
    guide = Guide(_worksheet(task), task.standard, (task.config.line_halfwidth, task.config.near_halfwidth))
    t_r = time.perf_counter()
    score["render"] = render_frames(
        setup.scene,
        exe,
        out.folder / "drawing.mp4" if config.video else None,
        out.folder / "drawing.png",
        guide,
        Video(fps=config.fps, workers=config.render_workers, progress=out.progress),
    )
    score["render_s"] = time.perf_counter() - t_r


def _log(out: Outputs, task: Task, setup: _Setup, exe, plan: Plan, report: dict, events) -> dict:
    """``run.rrd`` (or ``rerun_save``), streamed or served where the config says; the logging's
    figures (:func:`robot.recording.rerun_log.log_run`), or ``{}`` with ``rerun`` off."""
    config = setup.config
    if not config.rerun:
        return {}
    from robot.recording.rerun_log import Sinks, log_run

    serve = (config.rerun_serve, config.rerun_port) if config.rerun_serve else None
    sinks = Sinks(config.rerun_save or out.folder / "run.rrd", config.rerun_connect or None, serve, serve is not None)
    return log_run(sinks, setup.scene, exe, plan, task, report, events=events)


def _worksheet(task: Task) -> np.ndarray:
    """The standard trajectory as printed on the sheet: points every half unit (the texture has
    one texel per unit), so the faint guide is a continuous line under the ink."""
    pts = task.standard.resample(0.5)
    return np.vstack([pts, pts[:1]]) if task.standard.closed else pts


def write_task(out: Path, task: Task) -> None:
    """``task.json``: the task's config and standard stroke, so that the drawing can be
    scored again later (``kgrl deploy``) without the run folder."""
    atomic_write_json(
        out / "task.json",
        {
            "config": asdict(task.config),
            "name": task.standard.name,
            "closed": bool(task.standard.closed),
            "standard": task.standard.points.tolist(),
        },
    )


def read_task(folder: Path):
    """The :class:`Task` of a drawing folder (its ``task.json``), or for a drawing of several
    strokes (``tasks.json``) their :class:`kgrl.task.drawing.DrawingTask`."""
    from kgrl.errors import RunFolderError
    from kgrl.io import read_json

    f = Path(folder) / "task.json"
    if not f.exists() and (Path(folder) / "tasks.json").exists():  # a drawing of several strokes
        from kgrl.task.drawing import DrawingTask

        f = Path(folder) / "tasks.json"
        tasks = read_json(f).get("tasks")
        if not isinstance(tasks, list) or not tasks:
            raise RunFolderError(f"{f}: no 'tasks' list")
        return DrawingTask([_task_of(d, f) for d in tasks])
    if not f.exists():
        raise RunFolderError(f"{folder}: no task.json (drawn by an older kgrl): run `kgrl draw` again")
    return _task_of(read_json(f), f)


def _task_of(d, f: Path) -> Task:
    """A :class:`Task` from its ``task.json`` record ``d``."""
    from kgrl.config import dataclass_from_dict
    from kgrl.errors import RunFolderError
    from kgrl.task import StandardTrajectory, TaskConfig

    try:
        cfg = dataclass_from_dict(TaskConfig, d["config"], str(f))
        std = StandardTrajectory(
            np.asarray(d["standard"], dtype=np.float64), closed=bool(d["closed"]), name=str(d.get("name", "stroke"))
        )
        return Task(cfg, std)
    except (KeyError, TypeError, ValueError) as exc:
        raise RunFolderError(f"{f}: malformed ({exc})") from None


__all__ = ["DrawConfig", "draw", "draw_online", "check_reachable", "write_task", "read_task", "draw_config_from_dict"]
