"""The closed loop on a real arm: ``kgrl deploy --policy RUN --closed-loop --host HOST``.

:class:`RobotExecutor` gives :func:`robot.loop.run` a connected Franka instead of the
simulation: every control tick the mink IK (our Panda model with its pen, kinematic) steps
to the tick's pen target, and the tick's cubic-Hermite joint set-points are streamed to the
robot once per control cycle, timed by the robot's clock, through the same joint impedance
tracking motion as :func:`robot.deploy.execute` (integral term, watchdog). The pen is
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
from robot.deploy import DeployConfig, DeployInterrupted, DeployRefused, _end, _move
from robot.franka import Franka, _franky
from robot.limits import check_joint_trajectory
from robot.mapping import PAPER_TOP
from robot.motion import hermite
from robot.scene import HOME


class RobotExecutor:
    """:func:`robot.loop.run`'s executor on a connected arm (see the module docstring)."""

    def __init__(self, franka: Franka, scene, ctl, layout, config: DeployConfig, dist):
        franky = _franky()
        self.franka, self.sc, self.ctl, self.lay, self.cfg, self.dist = franka, scene, ctl, layout, config, dist
        self.robot = franka.robot
        self.fk = mujoco.MjData(scene.model)
        q0 = scene.home_qpos()
        ctl.reset(q0)
        self.q_prev = q0[scene.arm_qpos].copy()
        self.v_prev = np.zeros(7)
        self.rows: list[tuple] = []  # (t, q_ref (7), q (7), dq (7))
        self.ticks: dict[str, list] = {"target": [], "phase": [], "q": []}
        self.K = config.stiffness
        self.ki = self.K / config.integral_time if config.integral_time > 0 else np.zeros(7)
        self.integ = np.zeros(7)
        self.last_contact = 0.0
        self.motion = franky.JointImpedanceTrackingMotion(stiffness=self.K, damping=config.damping)
        self.motion.set_reference(franky.JointReference(self.q_prev, np.zeros(7), np.zeros(7)))
        self.robot.move(self.motion, asynchronous=True)
        self.t0 = self.robot.state.time.to_sec()
        self._now = 0.0
        self._q = franka.q
        self._measure(self._q)

    @property
    def time(self) -> float:
        return self._now

    def _measure(self, q: np.ndarray) -> None:
        self.fk.qpos[self.sc.arm_qpos] = q
        mujoco.mj_kinematics(self.sc.model, self.fk)
        self._site = self.fk.site_xpos[self.sc.pen_site].copy()
        if self._site[2] <= PAPER_TOP:
            self.last_contact = self._now

    def site(self) -> np.ndarray:
        return self._site.copy()

    def site_canvas(self) -> np.ndarray:
        return self.lay.world_to_canvas(self._site)[0]

    def record(self) -> dict:
        a = np.array(self.rows).reshape(-1, 22)
        return {"t": a[:, 0], "q_plan": a[:, 1:8], "t_plan": a[:, 0], "q": a[:, 8:15], "dq": a[:, 15:22]}

    def tick(self, target: np.ndarray, dt: float, phase: int) -> None:
        franky = _franky()
        q_new = self.ctl.ik_step(target, dt)[self.sc.arm_qpos].copy()
        v_new = (q_new - self.q_prev) / dt
        knots = np.stack([self.q_prev, dt * self.v_prev, q_new, dt * v_new])  # (4, 7)
        t_start = self._now
        robot, cfg = self.robot, self.cfg
        try:
            while self._now < t_start + dt - 1e-9:
                st = robot.state
                now = st.time.to_sec() - self.t0
                if self.rows and now <= self._now:
                    time.sleep(0.0002)
                    continue
                s = min(max((now - t_start) / dt, 0.0), 1.0)  # cubic Hermite over the tick
                q_ref, dq_ref = hermite(s, dt) @ knots
                qm = np.asarray(st.q)
                self.integ = np.clip(self.integ + self.ki * (q_ref - qm) * (now - self._now),
                                     -cfg.integral_limit, cfg.integral_limit)
                self.motion.set_reference(franky.JointReference(q_ref, dq_ref, self.integ))
                self._now, self._q = now, qm
                self.rows.append((now, *q_ref, *qm, *st.dq))
                err = float(np.abs(q_ref - qm).max())
                if err > cfg.max_tracking_error:
                    raise DeployInterrupted(f"watchdog: tracking error {err:.3f} rad > max_tracking_error "
                                            f"{cfg.max_tracking_error:g}", self.record())
                if len(self.rows) % 64 == 0 and (robot.has_errors or not robot.is_in_control):
                    raise DeployInterrupted("robot error mid-stroke: " + ", ".join(self.franka.errors() or
                                            ["the robot left the control loop"]), self.record())
        except KeyboardInterrupt as exc:
            from robot.deploy import interruption

            raise DeployInterrupted(interruption(exc), self.record()) from None
        except DeployInterrupted:
            raise
        except Exception as exc:  # lost connection
            raise DeployInterrupted(f"robot error mid-stroke: {exc}", self.record()) from None
        self._measure(self._q)
        self.q_prev, self.v_prev = q_new, v_new
        self.ticks["target"].append(np.array(target, dtype=np.float64))
        self.ticks["phase"].append(phase)
        self.ticks["q"].append(q_new)

    @property
    def setpoints(self) -> np.ndarray:
        return self.record()["q_plan"]

    def finish(self, wall: float):
        rec = self.record()
        rec["stream_s"] = wall
        rec["robot_s"] = float(rec["t"][-1]) if len(rec["t"]) else 0.0
        return rec, np.zeros((len(rec["t"]), 2))


def rehearse(task, source, config, deploy: DeployConfig, franka: Franka, loop) -> dict:
    """The closed loop in simulation, checked against ``franka``'s limits; raises
    :class:`DeployRefused` (robot untouched) when they are exceeded or the robot is in error."""

    from robot.control import Controller
    from robot.loop import run
    from robot.scene import build_scene

    errs = franka.errors()
    if errs:
        raise DeployRefused(f"robot {franka.host} is in an error state ({', '.join(errs)}) — robot not moved")
    scene = build_scene(config.layout, config.pen)
    r = run(scene, Controller(scene, config.control), task, config.layout, config.motion, source, loop=loop)
    report = check_joint_trajectory(r.execution.t, r.setpoints, franka.limits.scaled(1.0 - deploy.limit_margin))
    if not report["ok"]:
        raise DeployRefused(f"the closed loop, rehearsed in simulation, violates the {franka.model}'s limits: "
                            f"{', '.join(report['violations'][:6])} — robot not moved; lower --speed")
    dist = float(np.abs(franka.q - HOME).max())
    if dist > deploy.start_tolerance and not deploy.approach:
        raise DeployRefused(f"the robot is {dist:.3f} rad from the drawing's home posture (tolerance "
                            f"{deploy.start_tolerance:g} rad); pass --approach to move there first — robot not moved")
    return {"robot_model": franka.model, "host": franka.host, "rehearsal_s": float(r.execution.t[-1]),
            "rehearsal_ink_steps": r.steps, "start_distance_rad": dist, "approach": dist > deploy.start_tolerance,
            "limits": report, "q_robot": franka.q.tolist(), "q_start": HOME.tolist(), "speed": deploy.speed,
            "duration_s": float(r.execution.t[-1]), "n_samples": int(len(r.execution.t)),
            "q_rehearsed": r.setpoints}


def run_closed_loop(task, source, config, deploy: DeployConfig, franka: Franka, loop, plan: dict) -> dict:
    """Approach (if allowed), the closed loop on the arm, stop, return; the deploy record."""
    from robot.control import Controller
    from robot.loop import run
    from robot.scene import build_scene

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
        r = run(scene, ctl, task, config.layout, config.motion, source, loop=loop, executor=executor)
    except DeployInterrupted as exc:
        try:
            _end(franka, deploy.stop_time)
        except Exception as e:
            exc.record.setdefault("errors", []).append(f"ending the motion: {e}")
        exc.record.update(approach_s=approach_s, stream_s=time.perf_counter() - t0, plan=plan,
                          interrupted=str(exc), errors=exc.record.get("errors", []) + [str(exc)],
                          robot_s=float(exc.record["t"][-1]) if len(exc.record["t"]) else 0.0)
        raise
    except RobotError:
        raise
    _end(franka, deploy.stop_time)
    if deploy.return_home and np.abs(franka.q - q_home).max() > deploy.start_tolerance:
        _move(franka, q_home, deploy.approach_factor)
    rec = r.execution
    rec.update(approach_s=approach_s, total_s=time.perf_counter() - t0, plan=plan, errors=[],
               interrupted=None, commanded=r.plan.canvas_path, steps=r.steps, waits=r.waits, end=r.end_reason)
    return rec


__all__ = ["RobotExecutor", "rehearse", "run_closed_loop"]
