r"""Online execution: IK and physics tick by tick, with the stroke given by a path (open loop)
or by the learned policy reading the pen's measured position (closed loop), under a
disturbance (:mod:`robot.online.disturb`).

Phases as in :mod:`robot.control.motion`: approach and pen down at the start point, trace, pen up,
return home. Every control tick (``control_dt``) the IK (:class:`robot.control.ik.Controller`)
takes one step to the tick's pen-site target; the servo set-point over the tick is the uniform
cubic B-spline of the last four IK solutions (:func:`robot.control.motion.bspline`: C², so its
jerk is the motion's; about one tick behind the newest solution; causal, unlike the open-loop
planner's spline through all ticks), plus the servo lag fed forward.

**Closed loop** (:class:`ClosedLoop`). Every policy period :math:`T_p = \ell\,s / v`
(``max_step`` ℓ units of ``s`` m at ``draw_speed`` v) the pen site is measured — forward
kinematics of the simulated joints, expressed in the sheet's frame, in canvas units *u* —
and the policy's action moves the stroke's waypoint on:

.. math:: W_{j+1} = W_j + \pi(W_j), \qquad W_0 = u_0,

each step taken in :math:`T_p / \rho_j` — ρ a minimum-jerk ramp over ``ramp_time`` at the start
times the corner slowdown (:attr:`LoopConfig.corner_slowdown`). Slowing down stretches a
step's *time*, never its length: the waypoints are the policy's own steps, as in training, so
a policy with memory tracks its phase as it did there, and the learned stop (counted in
steps) ends the stroke where it ended on the canvas (``docs/design.md``, "The closed loop":
what shortened steps did). The measurement drives the stroke
through where it starts (where the pen really is), the sheet's frame (the waypoints live on
the sheet) and the gate below; the network is read at the waypoint (``read_at``) because the
pen runs a few millimetres behind it by design of the smoothing filter, and read there the
field bends the stroke's end past its start (see ``read_at``). The step is *gated*: it waits
(:math:`W_{j+1} = W_j`, not counted) while the pen is farther than ``gate_mm`` from its
command or has not touched the paper for ``contact_wait`` s — a push, a lifted pen — so the
stroke resumes where it was left instead of leaving a gap. The carrot moves linearly from
:math:`W_j` to :math:`W_{j+1}` over the period and a critically damped second-order filter
(time constant ``smooth_time``) turns it into the pen-site target, mapped to the world by the
sheet's current pose. The trace ends after the run's *learned stop* of counted steps
(:func:`kgrl.task.line.choose_stop`, saved with the policy like its pen-down point) plus its
overlap where the knowledge says the stroke is closed (:meth:`ClosedLoop.of`); a run without
one, after the task's step budget;
in any case after ``max_time_factor`` × the budget's time. Waits are not counted, so a push
delays the stop instead of cutting the stroke. The loop never looks at the stroke or its
rewards while drawing: what it knows is the policy, its start and its stop.

**Open loop** (:class:`OpenLoop`): a canvas path traced at ``draw_speed`` in the world frame
of the sheet's initial pose, from wherever the pen was set down.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from kgrl.config import require
from kgrl.task.policy import MemoryPolicy
from robot.control.ik import Controller, Execution
from robot.control.motion import MotionConfig, Plan, Segment, _along, above, chaikin, min_jerk, pen_down, pen_up
from robot.online.disturb import Disturbance, DisturbConfig, draw_disturbance
from robot.online.executor import Executor
from robot.online.sim import SimExecutor
from robot.scene.mapping import PAPER_TOP, PaperLayout


@dataclass(frozen=True)
class LoopConfig:
    """The closed loop's settings."""

    gate_mm: float = 2.0
    """The stroke waits while the pen is farther than this from its command, mm."""
    contact_wait: float = 0.03
    """... or has been off the paper this long, s."""
    smooth_time: float = 0.03
    """Time constant of the critically damped filter from carrot to pen target, s."""
    corner_slowdown: float = 0.3
    """A step is taken at max(this, (1 + cos θ)/2) of the drawing speed (its period stretched
    by the inverse), θ the sharpest turn between the last step and ``preview_steps`` steps of
    the policy ahead (0: never): the smoothing filter then cuts sharp corners less and the
    joints keep their jerk limits (docs/design.md)."""
    preview_steps: int = 0
    """Policy steps looked ahead (on the canvas) for :attr:`corner_slowdown` (0: the next step
    only; more look-ahead did not draw better, docs/design.md)."""
    max_time_factor: float = 3.0
    """Hard end of the trace: this many times the step budget's undisturbed time."""
    read_at: str = "waypoint"
    """Where the network is read: ``waypoint`` W_j, ``measured`` u_j (the pen), or
    ``waypoint+error`` W_j + (u_j - x_j). The waypoint: read at the lagging pen, the field bends
    the stroke's end past its start (docs/design.md)."""

    def __post_init__(self) -> None:
        require(self, "positive", "gate_mm", "smooth_time", "max_time_factor")
        require(self, "non_negative", "contact_wait")
        require(self, "fraction", "corner_slowdown")
        require(self, "non_negative", "preview_steps")
        if self.read_at not in ("waypoint", "measured", "waypoint+error"):
            from kgrl.errors import ConfigError

            raise ConfigError(
                f"read_at must be waypoint, measured or waypoint+error, got {self.read_at!r}", field="read_at"
            )


class OpenLoop:
    """Replays ``path`` (canvas units, ``(n, 2)``) from where the pen is set down."""

    closed_loop = False

    def __init__(self, path: np.ndarray, name: str = "open loop"):
        self.path = np.asarray(path, dtype=np.float64)
        self.start = self.path[0]
        self.name = name


class ClosedLoop:
    """The policy ``policy(u (n, 2)) -> actions (n, 2)`` (canvas units) from ``start``. A
    policy with memory (``tracked(phase0)``: the phase state) gets a new tracker, starting
    at phase 0, for every drawing (:meth:`drawing_policy`): it follows the pen's measured
    positions, so a push or a displaced start moves the phase as it moves the pen."""

    closed_loop = True

    def __init__(self, policy, start: np.ndarray, name: str = "closed loop", stop: int | None = None):
        self.policy, self.start, self.name = policy, np.asarray(start, dtype=np.float64), name
        self.stop = stop  # counted policy steps to draw: the learned stop and overlap (None: the budget)

    @classmethod
    def of(cls, lp, name: str) -> ClosedLoop:
        """The closed loop of a run's loaded policy ``lp``
        (:class:`kgrl.experiments.folder.LoadedPolicy`): from its learned pen-down point for
        its learned stop, plus its overlap where the knowledge says the stroke is closed."""
        steps = None if lp.stop is None else lp.stop + (lp.line.overlap if lp.know.stages.cyclic else 0)
        return cls(lp.policy, lp.know.start, name, stop=steps)

    def drawing_policy(self):
        """``(act, peek)`` for one drawing: ``act(pos)`` takes a policy step (the tracker
        moves on), ``peek(pos)`` previews one without moving it."""
        if isinstance(self.policy, MemoryPolicy):
            t = self.policy.tracked(0)
            return t, t.peek
        return self.policy, self.policy


@dataclass
class LoopResult:
    """What :func:`run` gives back: the executor's :class:`Execution` and how the trace went."""

    execution: Execution  # its ink is in the sheet's frame (the sheet at its initial pose)
    plan: Plan  # targets/phase per tick; canvas_path = the commanded stroke (sheet frame)
    disturbance: Disturbance
    measured_canvas: np.ndarray  # (m, 2) pen positions at the policy ticks (sheet frame)
    steps: int  # policy steps taken (closed loop)
    waits: int  # gated policy ticks (closed loop)
    end_reason: str

    @property
    def setpoints(self) -> np.ndarray:
        """(N, 7) joint position set-points at the execution's sample rate, rad."""
        return self.execution.q_set


class _Smooth:
    r"""Critically damped second-order filter :math:`\ddot x = \omega^2 (c - x) - 2\omega\dot x`,
    ω = 1/τ, stepped semi-implicitly: the pen target from a carrot whose velocity jumps."""

    def __init__(self, x0: np.ndarray, tau: float):
        self.x, self.v, self.om = np.array(x0, dtype=np.float64), np.zeros(len(x0)), 1.0 / tau

    def step(self, carrot: np.ndarray, dt: float) -> np.ndarray:
        self.v += dt * (self.om**2 * (carrot - self.x) - 2 * self.om * self.v)
        self.x = self.x + dt * self.v
        return self.x


def _turn_factor(policy, W: np.ndarray, a: np.ndarray, a_prev: np.ndarray, preview: int, floor: float) -> float:
    """max(floor, (1 + cos θ) / 2) for the sharpest turn θ between consecutive steps from the
    last step through ``preview`` steps of the policy ahead of ``W`` (a canvas preview)."""
    steps = [a_prev, a]
    p = W + a
    for _ in range(preview):
        nxt = np.asarray(policy(p[None]), dtype=np.float64)[0]
        steps.append(nxt)
        p = p + nxt
    v = np.array([x for x in steps if np.linalg.norm(x) > 1e-9])
    if len(v) < 2:
        return 1.0
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    c = float(np.min(np.sum(u[:-1] * u[1:], axis=1)))
    return max(floor, (1.0 + c) / 2)


def _check_filter(loop: LoopConfig, dt: float) -> None:
    """The semi-implicit filter needs ω·dt <= 1/2 to stay stable: ``smooth_time`` >= 2 dt."""
    if loop.smooth_time < 2 * dt:
        from kgrl.errors import ConfigError

        raise ConfigError(
            f"--loop-smooth-time ({loop.smooth_time:g} s) must be at least twice the control "
            f"period --motion-control-dt ({dt:g} s)",
            field="smooth_time",
        )


def _phase(name: str) -> int:
    return Plan.PHASES.index(name)


def _run_segments(sim, segments: list[Segment], dt: float) -> None:
    for seg in segments:
        k = _phase(seg.phase)
        for x in seg.targets:
            sim.tick(x, dt, k)


class Arm(NamedTuple):
    """The arm an online drawing runs on: the scene, its IK controller, the paper's layout and
    the motion settings (speeds, control period, press depth)."""

    scene: object
    ctl: Controller
    layout: PaperLayout
    motion: MotionConfig


def run(
    arm: Arm,
    task,
    source,
    disturb: DisturbConfig = DisturbConfig(),
    loop: LoopConfig = LoopConfig(),
    executor: Callable[[Disturbance], Executor] | None = None,
) -> LoopResult:
    """Draw with ``source`` (:class:`OpenLoop` or :class:`ClosedLoop`) under ``disturb``.

    ``executor(dist) -> Executor`` replaces the simulation (:class:`robot.online.sim.SimExecutor`)
    by another :class:`robot.online.executor.Executor`, e.g. a real arm
    (:class:`robot.arm.closed_loop.RobotExecutor`)."""
    layout, motion = arm.layout, arm.motion
    dt = motion.control_dt
    _check_filter(loop, dt)
    z_draw = PAPER_TOP - motion.press_depth
    home = arm.ctl.home_tip()
    expected = task.standard.length() * layout.scale / motion.draw_speed
    # the start, displaced for `start` (drawn before the time of the trace is known)
    pre_dist = draw_disturbance(disturb, 0.0, expected) if disturb.kind == "start" else None
    start = np.asarray(source.start, dtype=np.float64)
    if pre_dist is not None:
        start = _displaced(start, pre_dist.start_offset(), layout, task.config)
    w0 = layout.canvas_to_world(start, z_draw)[0]
    pre = pen_down(home, w0, motion)
    t_trace = sum(len(s.targets) for s in pre) * dt
    dist = pre_dist or draw_disturbance(disturb, t_trace, expected)
    sim = executor(dist) if executor is not None else SimExecutor(arm.scene, arm.ctl, dist, layout)
    wall0 = time.perf_counter()
    _run_segments(sim, pre, dt)
    tr = _trace(sim, source, task, arm, loop, start)
    _run_segments(sim, pen_up(tr.last, home, motion), dt)
    exe = sim.finish(time.perf_counter() - wall0)
    plan = Plan(np.array(sim.ticks["target"]), np.array(sim.ticks["phase"]), tr.commanded, dt)
    return LoopResult(exe, plan, dist, tr.measured, tr.steps, tr.waits, tr.reason)


def _displaced(start: np.ndarray, offset: np.ndarray, layout: PaperLayout, cfg) -> np.ndarray:
    """The canvas point ``start`` moved by ``offset`` (m, world frame: turned into the sheet's
    frame by its yaw), kept on the canvas."""
    c, s_ = np.cos(layout.yaw), np.sin(layout.yaw)
    start = start + np.array([c * offset[0] + s_ * offset[1], -s_ * offset[0] + c * offset[1]]) / layout.scale
    return np.clip(start, 0.0, [cfg.width, cfg.height])


def run_strokes(
    arm: Arm,
    strokes: list,
    loop: LoopConfig = LoopConfig(),
    executor: Callable[[Disturbance], Executor] | None = None,
):
    """Draw a drawing of several strokes online, in the order given: ``strokes`` is a list of
    ``(task, source)`` (:class:`OpenLoop` or :class:`ClosedLoop`, each with its own task).
    The pen goes down where each source starts (a closed loop: its policy's learned pen-down
    point), traces it as :func:`run` does, lifts (``pen_up``) and travels in the air to the
    next; no disturbance. Returns ``(LoopResult, traces)``: the whole drawing's execution and
    plan (``plan.stroke`` per tick, ``plan.paths`` the commanded paths) and one :class:`Trace`
    per stroke."""
    layout, motion = arm.layout, arm.motion
    dt = motion.control_dt
    _check_filter(loop, dt)
    z_draw = PAPER_TOP - motion.press_depth
    home = arm.ctl.home_tip()
    dist = draw_disturbance(DisturbConfig(), 0.0, 1.0)
    sim = executor(dist) if executor is not None else SimExecutor(arm.scene, arm.ctl, dist, layout)
    wall0 = time.perf_counter()
    at, traces, owner = home, [], []
    for k, (task, source) in enumerate(strokes):
        start = np.clip(np.asarray(source.start, dtype=np.float64), 0.0, [task.config.width, task.config.height])
        w0 = layout.canvas_to_world(start, z_draw)[0]
        down = pen_down(at, w0, motion, phase="approach" if k == 0 else "travel")
        _run_segments(sim, down[:1], dt)
        n0 = len(sim.ticks["phase"])
        _run_segments(sim, down[1:], dt)
        traces.append(_trace(sim, source, task, arm, loop, start))
        up = pen_up(traces[-1].last, home if k == len(strokes) - 1 else None, motion)
        _run_segments(sim, up[:2], dt)
        owner.append((n0, len(sim.ticks["phase"])))
        _run_segments(sim, up[2:], dt)
        at = above(traces[-1].last, motion)
    exe = sim.finish(time.perf_counter() - wall0)
    plan = Plan(np.array(sim.ticks["target"]), np.array(sim.ticks["phase"]), traces[0].commanded, dt)
    plan.stroke = np.full(len(plan.phase), -1)
    for k, (a, b) in enumerate(owner):
        plan.stroke[a:b] = k
    plan.paths = [tr.commanded for tr in traces]
    res = LoopResult(
        exe,
        plan,
        dist,
        np.concatenate([tr.measured for tr in traces]),
        sum(tr.steps for tr in traces),
        sum(tr.waits for tr in traces),
        ", ".join(tr.reason for tr in traces),
    )
    return res, traces


class Trace(NamedTuple):
    """One stroke's trace: the commanded canvas path (sheet frame), the last world target,
    policy steps and gated waits (closed loop), why it ended, the measured pen (canvas)."""

    commanded: np.ndarray
    last: np.ndarray
    steps: int
    waits: int
    reason: str
    measured: np.ndarray


def _trace(sim, source, task, arm: Arm, loop: LoopConfig, start) -> Trace:
    """Trace one stroke from ``start`` (canvas units): an open-loop path, or the closed loop."""
    if source.closed_loop:
        return _closed_trace(sim, source, task, arm, loop, start)
    layout, motion = arm.layout, arm.motion
    dt = motion.control_dt
    z_draw = PAPER_TOP - motion.press_depth
    cfg = task.config
    path = source.path - source.path[0] + start  # from where the pen was set down
    world = layout.canvas_to_world(chaikin(np.clip(path, 0, [cfg.width, cfg.height]), motion.chaikin), z_draw)
    f = _Smooth(world[0], loop.smooth_time)  # the same smoothing as the closed loop's
    for x in _along(world, motion.draw_speed, motion.ramp_time, dt):
        sim.tick(f.step(x, dt), dt, _phase("trace"))
    for _ in range(int(6 * loop.smooth_time / dt)):
        sim.tick(f.step(world[-1], dt), dt, _phase("trace"))
    return Trace(layout.world_to_canvas(world), f.x, 0, 0, "path traced", np.zeros((0, 2)))


class _Waypoint:
    """The closed loop's moving state: the waypoint ``W`` (canvas, sheet frame) stepping to
    ``W_next`` over a policy period, the filter ``f`` turning it into the pen target, the last
    action, and what was measured and commanded so far."""

    def __init__(self, start: np.ndarray, smooth_time: float):
        self.W = np.array(start, dtype=np.float64)
        self.W_next = self.W.copy()
        self.a_prev = np.zeros(2)
        self.f = _Smooth(self.W, smooth_time)
        self.measured: list = []
        self.commanded = [self.W.copy()]
        self.steps = self.waits = 0


def _gated(sim, w: _Waypoint, layout, loop: LoopConfig, z_draw: float) -> bool:
    """Whether the step waits: the pen farther than ``gate_mm`` from its target, or off the
    paper longer than ``contact_wait``."""
    target = layout.canvas_to_world(w.f.x, z_draw)[0]
    target[:2] += sim.dist.sheet_offset(sim.time)
    far = np.linalg.norm(sim.site()[:2] - target[:2]) > loop.gate_mm * 1e-3
    return bool(far or sim.time - sim.last_contact > loop.contact_wait)


def _advance(w: _Waypoint, act, peek, u: np.ndarray, cfg, loop: LoopConfig, ramp_steps: float) -> float:
    """One counted policy step: the action read at ``read_at`` moves ``W_next`` on by the
    whole action; returns the step's speed factor ρ ∈ (0, 1] — the start ramp times the corner
    slowdown — by which its period is divided."""
    at = {"waypoint": w.W, "measured": u, "waypoint+error": w.W + u - w.f.x}[loop.read_at]
    a = np.asarray(act(at[None]), dtype=np.float64)[0]
    rho = float(min_jerk(np.array([(w.steps + 1) / ramp_steps]))[0])
    if loop.corner_slowdown:  # slower into and through sharp turns ahead
        rho *= _turn_factor(peek, w.W, a, w.a_prev, loop.preview_steps, loop.corner_slowdown)
    w.a_prev = a
    w.W_next = np.clip(w.W + a, 0.0, [cfg.width, cfg.height])
    w.steps += 1
    w.commanded.append(w.W_next.copy())
    return max(rho, MIN_SPEED)


MIN_SPEED = 0.05
"""The slowest step, a share of the drawing speed (a bound on a step's stretched period)."""


def _closed_trace(sim, source: ClosedLoop, task, arm: Arm, loop: LoopConfig, start) -> Trace:
    """The closed-loop trace (see the module docstring): a policy tick at the end of each
    step — ``n_p`` control ticks at full speed (a step of ``max_step`` at ``draw_speed``),
    ``n_p / ρ`` slowed, ``n_p`` for a gated wait — until the counted policy steps reach the
    source's (the run's learned stop and its overlap: :meth:`ClosedLoop.of`), the step budget,
    or the time limit."""
    layout, motion = arm.layout, arm.motion
    dt = motion.control_dt
    z_draw = PAPER_TOP - motion.press_depth
    cfg = task.config
    n_p = max(int(round(cfg.max_step * layout.scale / motion.draw_speed / dt)), 1)
    end, why = cfg.episode_steps, "step budget"
    if source.stop is not None and source.stop <= end:
        end, why = source.stop, "learned stop"
    act, peek = source.drawing_policy()
    w = _Waypoint(start, loop.smooth_time)
    ramp_steps = max(motion.ramp_time / (n_p * dt), 1.0)
    t_end = sim.time + loop.max_time_factor * cfg.episode_steps * n_p * dt
    tick, n_step = n_p, n_p  # ticks into the current step, and its ticks: the first decides

    def follow(canvas: np.ndarray) -> np.ndarray:  # the filtered target, on the moving sheet
        tw = layout.canvas_to_world(w.f.step(canvas, dt), z_draw)[0]
        tw[:2] += sim.dist.sheet_offset(sim.time)
        sim.tick(tw, dt, _phase("trace"))
        return tw

    while True:
        if tick == n_step:  # a policy tick: measure, decide, move the waypoint on
            tick, n_step = 0, n_p
            w.W = w.W_next
            u = sim.site_canvas()
            w.measured.append(u)
            if w.steps >= end or sim.time > t_end:
                reason = why if w.steps >= end else "time limit"
                break
            if _gated(sim, w, layout, loop, z_draw):
                w.waits += 1
            else:
                n_step = max(1, int(round(n_p / _advance(w, act, peek, u, cfg, loop, ramp_steps))))
        follow(w.W + (tick + 1) / n_step * (w.W_next - w.W))
        tick += 1
    for _ in range(int(6 * loop.smooth_time / dt)):  # let the filter come to rest on W
        tw = follow(w.W)
    return Trace(np.array(w.commanded), tw, w.steps, w.waits, reason, np.array(w.measured).reshape(-1, 2))


__all__ = ["LoopConfig", "OpenLoop", "ClosedLoop", "LoopResult", "Trace", "Arm", "run", "run_strokes"]
