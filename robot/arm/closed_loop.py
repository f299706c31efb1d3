"""The closed loop on a real arm: ``kgrl deploy --policy RUN --closed-loop --host HOST``.

:class:`RobotExecutor` gives :func:`robot.online.loop.run` a connected Franka instead of the
simulation: every control tick the mink IK (our Panda model with its pen, kinematic) steps
to the tick's pen target, and the tick's B-spline joint set-points (the simulation's,
:func:`robot.control.motion.bspline`) are streamed to the
robot once per control cycle, timed by the robot's clock, through the same joint impedance
tracking motion as :func:`robot.arm.execute.execute` (integral term, watchdog). The pen is
measured by forward kinematics of the robot's reported joints; contact is taken to be the
measured pen site at or below the paper surface (an arm has no ink sensor).

Before any motion, :func:`rehearse` runs the same closed loop in simulation and checks its
joint trajectory against the connected robot's limits — the closed loop's trajectory is not
known in advance, so this is the plan that is checked — and the robot must stand at the
drawing's home posture (or ``approach`` moves it there).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from kgrl.errors import RobotError
from robot.arm.checks import Reading, check_limits, refuse_errors, start_distance
from robot.arm.connection import Franka
from robot.arm.execute import DeployConfig, DeployInterrupted, _move
from robot.arm.tracking import Stopped, TrackingStream, end
from robot.control.ik import Execution
from robot.control.motion import bspline
from robot.scene.build import HOME
from robot.scene.mapping import PAPER_TOP


class RobotExecutor:  # a robot.online.executor.Executor
    """:func:`robot.online.loop.run`'s executor on a connected arm (see the module docstring)."""

    def __init__(self, franka: Franka, scene, ctl, layout, config: DeployConfig, dist):
        self.franka, self.sc, self.ctl, self.lay, self.cfg, self.dist = franka, scene, ctl, layout, config, dist
        self.fk = mujoco.MjData(scene.model)
        q0 = scene.home_qpos()
        ctl.reset(q0)
        self.knots = np.repeat(q0[scene.arm_qpos][None], 4, axis=0)  # the last four IK results
        self.ticks: dict[str, list] = {"t": [], "target": [], "phase": [], "q": [], "ik": [], "act": []}
        self.last_contact = 0.0
        self.stream = TrackingStream(franka, config, self.knots[-1])
        self._measure(self.stream.q)

    @property
    def time(self) -> float:
        """The drawing's time: the stream's reference clock (paused by a stall), s."""
        return self.stream.clock

    def _measure(self, q: np.ndarray) -> None:
        self.fk.qpos[self.sc.arm_qpos] = q
        mujoco.mj_kinematics(self.sc.model, self.fk)
        self._site = self.fk.site_xpos[self.sc.pen_site].copy()
        if self._site[2] <= PAPER_TOP:
            self.last_contact = self.stream.clock

    def site(self) -> np.ndarray:
        return self._site.copy()

    def site_canvas(self) -> np.ndarray:
        return self.lay.world_to_canvas(self._site)[0]

    def record(self) -> dict:
        """The deploy record's measurement: ``t``, ``q``, ``dq``, the streamed ``q_plan`` and
        the stream's ``clock``, longest ``stall`` and ``paused`` time (s)."""
        m = self.stream.record()
        return {
            "t": m["t"],
            "clock": m["clock"],
            "q_plan": m["q_ref"],
            "t_plan": m["clock"],
            "q": m["q"],
            "dq": m["dq"],
            "success": m["success"],
            "stall": self.stream.stall,
            "paused": self.stream.paused,
        }

    def tick(self, target: np.ndarray, dt: float, phase: int) -> None:
        q_new = self.ctl.ik_step(target, dt)[self.sc.arm_qpos].copy()
        knots = np.vstack([self.knots[1:], q_new])  # (4, 7), newest last
        t_start = self.stream.clock

        def reference(now: float):  # the B-spline over the tick (the simulation's set-points)
            q_r, dq_r = bspline(min(max((now - t_start) / dt, 0.0), 1.0), dt) @ knots
            return q_r, dq_r, np.zeros(7)

        try:
            self.stream.follow(reference, t_start + dt)
        except Stopped as exc:
            raise DeployInterrupted(exc.reason, self.record(), exc) from None
        self._measure(self.stream.q)
        self.knots = knots
        k = self.ticks
        k["t"].append(self.stream.now)
        k["target"].append(np.array(target, dtype=np.float64))
        k["phase"].append(phase)
        k["q"].append(q_new)
        k["ik"].append(self.ctl.configuration.data.site_xpos[self.sc.pen_site].copy())
        k["act"].append(self._site.copy())

    def finish(self, wall: float) -> Execution:
        m, k = self.stream.record(), self.ticks
        n, nk = len(m["t"]), len(k["t"])
        return Execution(
            m["t"],
            m["q"],
            np.zeros(n),
            np.array(k["t"]),
            np.array(k["q"]).reshape(nk, 7),
            np.array(k["target"]).reshape(nk, 3),
            np.array(k["ik"]).reshape(nk, 3),
            np.array(k["act"]).reshape(nk, 3),
            np.zeros(n),
            np.zeros((nk, 0, 3)),
            np.zeros((nk, 0, 4)),
            None,
            wall,
            q_set=m["q_ref"],
            dq=m["dq"],
            sheet_offset=np.zeros((n, 2)),
        )


def _drive(scene, ctl, task, source, config, loop, executor=None):
    """One stroke's closed loop (:func:`robot.online.loop.run`), or a drawing's strokes with
    pen lifts when ``source`` is a list of ``(task, source)`` in drawing order
    (:func:`robot.online.loop.run_strokes`; its plan's ``paths`` are the commanded strokes)."""
    from robot.online.loop import Arm, run, run_strokes

    arm = Arm(scene, ctl, config.layout, config.motion)
    if isinstance(source, list):
        return run_strokes(arm, source, loop, executor)[0]
    return run(arm, task, source, loop=loop, executor=executor)


def rehearse(task, source, config, deploy: DeployConfig, franka: Franka, loop) -> dict:
    """The closed loop in simulation, checked against ``franka``'s limits; raises
    :class:`DeployRefused` (robot untouched) when they are exceeded or the robot is in error.
    ``source``: one stroke's, or a drawing's list of ``(task, source)`` (:func:`_drive`)."""

    from robot.control.ik import Controller
    from robot.scene.build import build_scene

    reading = Reading.of(franka)
    refuse_errors(reading)
    scene = build_scene(config.layout, config.pen)
    r = _drive(scene, Controller(scene, config.control), task, source, config, loop)
    report = check_limits(
        r.execution.t,
        r.setpoints,
        reading,
        deploy.limit_margin,
        "the closed loop, rehearsed in simulation,",
        "lower --speed",
    )
    dist = start_distance(reading, HOME, deploy.start_tolerance, deploy.approach, "the drawing's home posture")
    return {
        "robot_model": franka.model,
        "host": franka.host,
        "rehearsal_s": float(r.execution.t[-1]),
        "rehearsal_ink_steps": r.steps,
        "start_distance_rad": dist,
        "approach": dist > deploy.start_tolerance,
        "limits": report,
        "q_robot": np.asarray(reading.q).tolist(),
        "q_start": HOME.tolist(),
        "speed": deploy.speed,
        "duration_s": float(r.execution.t[-1]),
        "n_samples": int(len(r.execution.t)),
        "q_rehearsed": r.setpoints,
    }


def run_closed_loop(task, source, config, deploy: DeployConfig, franka: Franka, loop, plan: dict) -> dict:
    """Approach (if allowed), the closed loop on the arm, stop, return; the deploy record."""
    from robot.control.ik import Controller
    from robot.scene.build import build_scene

    robot = franka.robot
    robot.set_collision_behavior([deploy.torque_threshold] * 7, [deploy.force_threshold] * 6)
    q_home = franka.q
    t0 = time.perf_counter()
    if plan["approach"]:
        _move(franka, HOME, deploy.approach_factor)
    approach_s = time.perf_counter() - t0
    scene = build_scene(config.layout, config.pen)
    ctl = Controller(scene, config.control)
    box: dict = {}

    def executor(dist):
        box["ex"] = RobotExecutor(franka, scene, ctl, config.layout, deploy, dist)
        return box["ex"]

    try:
        r = _drive(scene, ctl, task, source, config, loop, executor)
    except DeployInterrupted as exc:
        try:
            end(franka, deploy.stop_time)
        except Exception as e:
            exc.record.setdefault("errors", []).append(f"ending the motion: {e}")
        exc.record.update(
            approach_s=approach_s,
            stream_s=time.perf_counter() - t0,
            plan=plan,
            interrupted=str(exc),
            errors=exc.record.get("errors", []) + [str(exc)],
            robot_s=float(exc.record["t"][-1]) if len(exc.record["t"]) else 0.0,
        )
        raise
    except RobotError:
        raise
    end(franka, deploy.stop_time)
    if deploy.return_home and np.abs(franka.q - q_home).max() > deploy.start_tolerance:
        _move(franka, q_home, deploy.approach_factor)
    exe = r.execution
    rec = {**box["ex"].record(), "stream_s": exe.wall_time, "robot_s": float(exe.t[-1]) if len(exe.t) else 0.0}
    rec.update(
        approach_s=approach_s,
        total_s=time.perf_counter() - t0,
        plan=plan,
        errors=[],
        interrupted=None,
        commanded=getattr(r.plan, "paths", None) or r.plan.canvas_path,
        steps=r.steps,
        waits=r.waits,
        end=r.end_reason,
    )
    return rec


__all__ = ["RobotExecutor", "rehearse", "run_closed_loop"]
