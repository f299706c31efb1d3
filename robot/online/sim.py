"""The MuJoCo side of an online drawing (:func:`robot.online.loop.run`); the real arm's counterpart
is :class:`robot.arm.closed_loop.RobotExecutor`."""

from __future__ import annotations

import mujoco
import numpy as np

from robot.control.ik import Controller, Execution
from robot.control.motion import bspline
from robot.online.disturb import Disturbance
from robot.recording.ink import InkRecorder
from robot.scene.mapping import PaperLayout


def _as_slice(idx: np.ndarray):
    """A slice for contiguous indices (no fancy-indexing copies in the physics loop)."""
    idx = np.asarray(idx)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class SimExecutor:  # a robot.online.executor.Executor
    """The simulated arm of :func:`robot.online.loop.run`: per control tick one IK step to the tick's
    target, the tick's B-spline joint set-points (plus the servo lag fed forward) into the
    position servos, ``mj_step`` at the physics rate with the disturbance applied, and the
    record (joints, pen, contacts, ticks) that becomes an :class:`robot.control.ik.Execution`."""

    def __init__(self, scene, ctl: Controller, disturbance: Disturbance, lay: PaperLayout):
        self.sc, self.m, self.ctl, self.dist, self.lay = scene, scene.model, ctl, disturbance, lay
        m = self.m
        self.data = mujoco.MjData(m)
        q0 = scene.home_qpos()
        self.data.qpos[:] = q0
        self.data.ctrl[scene.arm_act] = q0[scene.arm_qpos]
        mujoco.mj_forward(m, self.data)
        ctl.reset(q0)
        self.sub = None
        self.knots = np.repeat(q0[scene.arm_qpos][None], 4, axis=0)  # the last four IK results
        self.ink = InkRecorder(scene)
        self.rows: dict[str, list] = {k: [] for k in ("t", "q", "pen", "f", "off", "u")}
        self.ticks: dict[str, list] = {k: [] for k in ("t", "q", "target", "ik", "act", "xpos", "xquat", "phase")}
        self.hand = m.body("panda/link7").id
        self.paper = int(m.geom_bodyid[scene.paper_geom])
        self.paper_pos0 = m.body_pos[self.paper].copy()
        self.pen = m.body("panda/pen").id
        self.q_slice = _as_slice(scene.arm_qpos)
        self.act_slice = _as_slice(scene.arm_act)
        self.last_contact = 0.0

    def _basis(self, n: int, dt: float) -> np.ndarray:
        """The B-spline basis (:func:`robot.control.motion.bspline`) at the ``n`` physics steps
        of a tick and its time derivative: ``(2, 4, n)`` over the last four knots."""
        if self.sub is None or self.sub[0] != (n, dt):
            self.sub = ((n, dt), bspline(np.arange(1, n + 1) / n, dt))
        return self.sub[1]

    def tick(self, target: np.ndarray, dt: float, phase: int) -> None:
        sc, m, d = self.sc, self.m, self.data
        q_new = self.ctl.ik_step(target, dt)[sc.arm_qpos].copy()
        n = max(int(round(dt / m.opt.timestep)), 1)
        B = self._basis(n, dt)
        knots = self.knots = np.vstack([self.knots[1:], q_new])  # (4, 7), newest last
        q_sp = B[0].T @ knots  # the joint position set-points of this tick
        u = q_sp + self.ctl.lag * (B[1].T @ knots)  # ... with the servo lag fed forward
        kind = self.dist.kind
        r = self.rows
        qs, act = self.q_slice, self.act_slice
        ink = self.ink
        for i in range(n):
            t = d.time
            if kind == "push":
                d.xfrc_applied[self.hand, :3] = self.dist.force(t)
            elif kind == "slip":
                off = self.dist.sheet_offset(t)
                m.body_pos[self.paper, :2] = self.paper_pos0[:2] + off
                r["off"].append(off)
            elif kind == "lift":
                d.xfrc_applied[self.pen, :3] = self.dist.force(t)
            d.ctrl[act] = u[i]
            mujoco.mj_step(m, d)
            f = ink.record(d) if d.ncon else 0.0
            if f > 0:
                self.last_contact = d.time
            r["t"].append(d.time)
            r["q"].append(d.qpos[qs].copy())
            r["pen"].append(d.qpos[sc.pen_qpos])
            r["f"].append(f)
        r["u"].append(q_sp)
        k = self.ticks
        k["t"].append(d.time)
        k["q"].append(q_new)
        k["target"].append(np.array(target, dtype=np.float64))
        k["ik"].append(self.ctl.configuration.data.site_xpos[sc.pen_site].copy())
        k["act"].append(d.site_xpos[sc.pen_site].copy())
        k["xpos"].append(d.xpos.copy())
        k["xquat"].append(d.xquat.copy())
        k["phase"].append(phase)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def site(self) -> np.ndarray:
        return self.data.site_xpos[self.sc.pen_site].copy()

    def site_canvas(self) -> np.ndarray:
        """The pen site in the sheet's frame, canvas units."""
        p = self.site()
        p[:2] -= self.dist.sheet_offset(self.time)
        return self.lay.world_to_canvas(p)[0]

    def finish(self, wall: float) -> Execution:
        m = self.m
        m.body_pos[self.paper] = self.paper_pos0
        self.data.xfrc_applied[:] = 0.0
        r, k = self.rows, self.ticks
        off = np.array(r["off"]) if r["off"] else np.zeros((len(r["t"]), 2))
        if r["off"] and self.ink.rows:  # ink where it lies on the sheet, in its initial pose
            t_all = np.array(r["t"])
            rows = np.array(self.ink.rows)
            rows[:, 1:3] -= off[np.clip(np.searchsorted(t_all, rows[:, 0] - 1e-9), 0, len(t_all) - 1)]
            self.ink.rows = [tuple(x) for x in rows]
        return Execution(
            np.array(r["t"]),
            np.array(r["q"]),
            np.array(r["pen"]),
            np.array(k["t"]),
            np.array(k["q"]),
            np.array(k["target"]),
            np.array(k["ik"]),
            np.array(k["act"]),
            np.array(r["f"]),
            np.array(k["xpos"]),
            np.array(k["xquat"]),
            self.ink,
            wall,
            q_set=np.concatenate(r["u"]) if r["u"] else np.zeros((0, 7)),
            sheet_offset=off,
        )


__all__ = ["SimExecutor"]
