r"""Differential IK with mink and joint position control through ``mj_step``.

Each control tick (``control_dt``) the IK integrates its own kinematic configuration one
step towards the pen-site target, solving (mink, QP solver ``daqp``)

* a :class:`mink.FrameTask` on ``pen_site``: position cost ``position_cost``, no orientation;
* a :class:`mink.AxisAlignTask`: the pen axis (site +z) along world −z, perpendicular to the
  paper;
* a :class:`mink.PostureTask` towards the home posture (cost ``posture_cost``): resolves the
  redundancy;
* the pen's slide DOF frozen (:class:`mink.DofFreezingTask` as a constraint): the IK targets
  the rigid site, the spring does the rest;
* :class:`mink.ConfigurationLimit` and :class:`mink.VelocityLimit` (``velocity_scale`` × the
  Panda's published joint speed limits).

The IK runs one tick ahead of the physics (it is kinematic: it integrates its own
configuration, never the simulated one), so the joint targets of consecutive ticks are known
and the servo set-point is their cubic spline evaluated at every physics step — holding a
target for a whole 10 ms tick instead makes the stiff wrist servos jerk at 100 Hz, beyond
the Panda's acceleration and jerk limits. The servo's lag is fed forward,
:math:`u = q(t) + (k_v/k_p)\,\dot q(t)`: a plain :math:`u = q` runs millimetres behind
at drawing speed (docs/design.md). No ``qpos`` is ever written after the initial home posture.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from scipy.interpolate import CubicSpline

from kgrl.config import require
from kgrl.errors import ConfigError, RobotError
from robot.control.limits import PANDA_LIMITS
from robot.control.motion import Plan
from robot.recording.ink import InkRecorder
from robot.scene.build import HOME, PREFIX, Scene


@dataclass(frozen=True)
class ControlConfig:
    """IK and servo settings."""

    position_cost: float = 10.0
    """FrameTask position cost: weighted 10× the orientation so the pen site's IK error
    stays far below the ink's width (docs/design.md)."""
    axis_cost: float = 1.0
    """AxisAlignTask cost (pen perpendicular to the paper)."""
    posture_cost: float = 1e-2
    """PostureTask cost towards the home posture."""
    damping: float = 1e-3
    """Levenberg–Marquardt damping of the IK QP."""
    velocity_scale: float = 0.8
    """Fraction of the Panda's joint speed limits given to the IK's VelocityLimit."""
    feedforward: bool = True
    """Feed the servo lag forward (u = q + kv/kp · qdot)."""

    def __post_init__(self) -> None:
        require(self, "non_negative", "position_cost", "axis_cost", "posture_cost", "damping")
        require(self, "positive", "velocity_scale")
        if self.velocity_scale > 1:
            raise ConfigError(f"velocity_scale must be in (0, 1], got {self.velocity_scale}", field="velocity_scale")


@dataclass
class Execution:
    """What happened, sampled at the physics rate (``t``, ``q``) and the control rate."""

    t: np.ndarray  # (N,) physics time, s
    q: np.ndarray  # (N, 7) executed arm joint positions, rad
    pen_q: np.ndarray  # (N,) pen slide position, m
    tick_t: np.ndarray  # (K,) control tick times
    q_target: np.ndarray  # (K, 7) IK joint targets
    site_target: np.ndarray  # (K, 3) commanded site positions
    site_ik: np.ndarray  # (K, 3) where the IK's own configuration puts the site
    site_actual: np.ndarray  # (K, 3) where the physics puts it
    force: np.ndarray  # (N,) pen-paper normal force, N
    xpos: np.ndarray  # (K, nbody, 3) body positions (for Rerun)
    xquat: np.ndarray  # (K, nbody, 4) body orientations (wxyz)
    ink: InkRecorder | None  # the simulated pen's contacts (None on a real arm: no ink sensor)
    wall_time: float  # IK + physics only, s
    q_set: np.ndarray | None = None  # (N, 7) joint position set-points sent, rad
    dq: np.ndarray | None = None  # (N, 7) measured joint velocities, rad/s (a real arm)
    sheet_offset: np.ndarray | None = None  # (N, 2) displacement of the sheet (a slip), m

    @property
    def realtime_factor(self) -> float:
        return float(self.t[-1] / self.wall_time) if self.wall_time > 0 else float("inf")


class Controller:
    """mink IK + position servos for a :class:`robot.scene.build.Scene`."""

    def __init__(self, scene: Scene, config: ControlConfig = ControlConfig()):
        self.scene, self.cfg = scene, config
        m = scene.model
        self.configuration = mink.Configuration(m)
        site = PREFIX + "pen_site"
        self.frame_task = mink.FrameTask(site, "site", position_cost=config.position_cost, orientation_cost=0.0)
        self.axis_task = mink.AxisAlignTask(site, "site", axis=(0.0, 0.0, 1.0), cost=config.axis_cost)
        self.axis_task.set_target(np.array([0.0, 0.0, -1.0]))
        self.posture_task = mink.PostureTask(m, cost=config.posture_cost)
        self.tasks = [self.frame_task, self.axis_task, self.posture_task]
        self.constraints = [mink.DofFreezingTask(m, dof_indices=[scene.pen_dof])]
        vmax = {
            n: config.velocity_scale * v
            for n, v in zip([PREFIX + f"joint{i}" for i in range(1, 8)], PANDA_LIMITS.velocity)
        }
        self.limits = [mink.ConfigurationLimit(m), mink.VelocityLimit(m, vmax)]
        self.lag = scene.servo_lag() if config.feedforward else np.zeros(7)

    def reset(self, q: np.ndarray) -> None:
        self.configuration.update(q)
        self.posture_task.set_target(q)

    def ik_step(self, target: np.ndarray, dt: float) -> np.ndarray:
        """One IK step towards the site position ``target (3,)``; returns the new full q."""
        self.frame_task.set_target(mink.SE3.from_translation(target))
        try:
            v = mink.solve_ik(
                self.configuration,
                self.tasks,
                dt,
                "daqp",
                damping=self.cfg.damping,
                limits=self.limits,
                constraints=self.constraints,
            )
        except mink.exceptions.NoSolutionFound:
            raise RobotError(
                f"the IK found no joint velocity within the limits towards the pen target "
                f"{np.round(target, 4).tolist()} m: the commanded motion is too fast or "
                "leaves the workspace (a slower --motion-draw-speed, a longer "
                "--loop-smooth-time, or the paper closer to the robot)"
            ) from None
        self.configuration.integrate_inplace(v, dt)
        return self.configuration.q

    def home_tip(self) -> np.ndarray:
        """Pen-site position at the home posture, ``(3,)``."""
        self.reset(self.scene.home_qpos())
        return self.configuration.get_transform_frame_to_world(PREFIX + "pen_site", "site").translation()

    def execute(self, plan: Plan) -> Execution:
        """Run the plan through IK and physics; record joints, contacts and poses."""
        sc, m = self.scene, self.scene.model
        data = mujoco.MjData(m)
        q0 = sc.home_qpos()
        data.qpos[:] = q0  # the only qpos write: the start posture
        data.ctrl[sc.arm_act] = HOME
        mujoco.mj_forward(m, data)
        self.reset(q0)
        substeps = max(int(round(plan.dt / m.opt.timestep)), 1)
        K = len(plan.targets)
        N = K * substeps
        ink = InkRecorder(sc)
        out_t, out_q, out_pen, out_f = (np.empty(N), np.empty((N, 7)), np.empty(N), np.empty(N))
        q_t, s_ik, s_act = np.empty((K, 7)), np.empty((K, 3)), np.empty((K, 3))
        xpos, xquat = np.empty((K, m.nbody, 3)), np.empty((K, m.nbody, 4))
        t0 = time.perf_counter()
        for k in range(K):  # IK, one tick ahead of the physics below
            q_t[k] = self.ik_step(plan.targets[k], plan.dt)[sc.arm_qpos]
            s_ik[k] = self.configuration.data.site_xpos[sc.pen_site]
        knots = np.concatenate([[0.0], np.arange(1, K + 1) * plan.dt])
        spline = CubicSpline(knots, np.vstack([q0[sc.arm_qpos], q_t]), bc_type="clamped")
        ts = np.arange(1, N + 1) * m.opt.timestep
        u = spline(ts) + self.lag * spline(ts, 1)  # set-point with the servo lag fed forward
        for k in range(K):
            for j in range(substeps):
                data.ctrl[sc.arm_act] = u[k * substeps + j]
                mujoco.mj_step(m, data)
                i = k * substeps + j
                out_t[i] = data.time
                out_q[i] = data.qpos[sc.arm_qpos]
                out_pen[i] = data.qpos[sc.pen_qpos]
                out_f[i] = ink.record(data)
            s_act[k] = data.site_xpos[sc.pen_site]
            xpos[k], xquat[k] = data.xpos, data.xquat
        wall = time.perf_counter() - t0
        return Execution(
            out_t,
            out_q,
            out_pen,
            np.arange(1, K + 1) * plan.dt,
            q_t,
            plan.targets,
            s_ik,
            s_act,
            out_f,
            xpos,
            xquat,
            ink,
            wall,
            q_set=spline(ts),
            sheet_offset=np.zeros((N, 2)),
        )


__all__ = ["ControlConfig", "Controller", "Execution"]
