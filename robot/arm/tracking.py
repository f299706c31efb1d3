r"""The one streaming loop to a connected arm: a joint impedance *tracking* motion whose
reference is set from Python once per control cycle, timed by the robot's own clock.

Both ways of drawing on the arm stream through :class:`TrackingStream` — a recorded drawing
(:func:`robot.arm.execute.execute`) and the closed loop
(:class:`robot.arm.closed_loop.RobotExecutor`). Per control cycle, with reference
:math:`(q_r, \dot q_r, \tau_r)` from the caller:

.. math:: \tau = K (q_r - q) + D (\dot q_r - \dot q) + \tau_r + \tfrac{K}{T_i}\textstyle\int (q_r - q)\,dt,

the integral clamped at ``integral_limit`` N·m (it removes the steady offsets of the robot's
gravity and friction models). A *watchdog* stops the stream when the tracking error
:math:`\max_j |q_r - q|` exceeds ``max_tracking_error``; robot errors (a reflex, the robot
leaving the control loop, a lost connection) and Ctrl-C/SIGTERM stop it too. Every stop is a
:class:`Stopped` carrying the reason in words; the caller brakes the arm (:func:`end`).

**The reference's clock.** The reference is read at the stream's *clock* :math:`\tau`, which
advances by the robot's time between two streamed control cycles, but by at most
``max_reference_step`` (:math:`\tau_{k+1} = \tau_k + \min(t_{k+1} - t_k, \Delta_{max})`).
When this Python loop stalls — on a busy machine the process
may not be scheduled for a tenth of a second (``docs/design.md``, "The deploy under load") —
the arm holds the last reference meanwhile, and the drawing then *resumes where it paused*
instead of its reference jumping ahead of the arm. The pauses add up in ``paused`` (s).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from robot.arm.connection import Franka, _franky

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""``reference(t) -> (q_r, dq_r, tau_r)`` at robot time ``t`` (s since the stream started)."""

STALL_WARN_S = 0.02
"""A gap this long (robot time) between two streamed control cycles is named in a watchdog
stop: the reference was stale for 20 cycles, usually because the machine is busy."""

ERROR_CHECK_EVERY = 64
"""Control cycles between two reads of the robot's error flags (each read costs a lock)."""


def _sigterm(exc: KeyboardInterrupt) -> bool:
    """Whether ``exc`` is SIGTERM (``kgrl.cli.Terminated``, by name: robot does not import
    kgrl.cli) rather than Ctrl-C."""
    return type(exc).__name__ == "Terminated"


def interruption(exc: KeyboardInterrupt) -> str:
    """How a deploy was interrupted, in words: Ctrl-C, or SIGTERM (``kgrl.cli.Terminated``,
    handled the same way: the robot is braked and what was measured is saved)."""
    return "terminated (SIGTERM)" if _sigterm(exc) else "interrupted (Ctrl-C)"


class Stopped(Exception):
    """The stream stopped before its end: ``reason`` in words, the robot's ``errors``."""

    exit_code = 1
    """The exit status of a deploy this stop ends: 1 (a watchdog, a robot error, a request)."""

    def __init__(self, reason: str, errors: list[str] | None = None):
        super().__init__(reason)
        self.reason, self.errors = reason, list(errors or [])


class StoppedByCtrlC(Stopped):
    """The stream stopped by Ctrl-C (SIGINT)."""

    exit_code = 130  # 128 + SIGINT, as a shell reports it


class StoppedBySigterm(Stopped):
    """The stream stopped by SIGTERM (``kgrl.cli.Terminated``)."""

    exit_code = 143  # 128 + SIGTERM


def stopped_by(exc: KeyboardInterrupt) -> Stopped:
    """The stop for a Ctrl-C or a SIGTERM, its reason in words (:func:`interruption`)."""
    return (StoppedBySigterm if _sigterm(exc) else StoppedByCtrlC)(interruption(exc))


class TrackingStream:
    """A started joint impedance tracking motion on ``franka``, holding ``q0``.

    Args:
        franka: the connected arm.
        config: a :class:`robot.arm.execute.DeployConfig` (gains, integral term, watchdog).
        q0: the first reference (the arm's pose), rad.
    """

    def __init__(self, franka: Franka, config, q0: np.ndarray):
        franky = _franky()
        self.franka, self.robot, self.cfg = franka, franka.robot, config
        K = config.stiffness
        self.ki = K / config.integral_time if config.integral_time > 0 else np.zeros(7)
        self.integral = np.zeros(7)
        self.motion = franky.JointImpedanceTrackingMotion(stiffness=K, damping=config.damping)
        self.motion.set_reference(franky.JointReference(np.asarray(q0, float), np.zeros(7), np.zeros(7)))
        self.robot.move(self.motion, asynchronous=True)
        self.t0 = self.robot.state.time.to_sec()
        self.now = 0.0  # robot time of the last control cycle streamed, s
        self.clock = 0.0  # the reference's time at that cycle, s (module doc)
        self.q = franka.q  # measured at that cycle, rad
        self.rows: list[tuple] = []  # (t, clock, q_r (7), q (7), dq (7), command success rate) per cycle
        self.stall = 0.0  # the longest robot time between two streamed cycles, s (after the first)
        self.paused = 0.0  # robot time the reference's clock did not advance, s

    def follow(self, reference: Reference, until: float, stop=None, on_progress=None) -> None:
        """Stream ``reference(clock)`` until the stream's clock (module doc) reaches ``until``
        (s); raises :class:`Stopped`. ``stop`` (a ``threading.Event``) stops on request; ``on_progress(t)``
        is called about twice a second of the stream's clock."""
        franky = _franky()
        robot, cfg = self.robot, self.cfg
        next_report = self.clock
        try:
            while self.clock < until - 1e-9:
                # the robot's clock, not ours: libfranka's state arrives once per control cycle
                # (reading it waits for the next one), and a simulator may run slower than real time
                st = robot.state
                now = st.time.to_sec() - self.t0
                if self.rows and now <= self.now:  # no new control cycle yet: do not spin on the lock
                    time.sleep(0.0002)
                    continue
                step = now - self.now
                dt = min(step, cfg.max_reference_step)  # a stall pauses the reference, not a jump
                if self.rows:
                    self.clock += dt
                    self.paused += step - dt
                q_r, dq_r, tau_r = reference(self.clock)
                qm = np.asarray(st.q)
                self.integral = np.clip(
                    self.integral + self.ki * (q_r - qm) * dt, -cfg.integral_limit, cfg.integral_limit
                )
                self.motion.set_reference(franky.JointReference(q_r, dq_r, tau_r + self.integral))
                self.now, self.q = now, qm
                self.rows.append((now, self.clock, *q_r, *qm, *st.dq, st.control_command_success_rate))
                if on_progress is not None and self.clock >= next_report:
                    on_progress(self.clock)
                    next_report = self.clock + 0.5
                if len(self.rows) > 2:  # the first interval is the motion's start-up, not a stall
                    self.stall = max(self.stall, now - self.rows[-2][0])
                err = float(np.abs(q_r - qm).max())
                if err > cfg.max_tracking_error:
                    msg = f"tracking error {err:.3f} rad > max_tracking_error {cfg.max_tracking_error:g}"
                    if self.stall > STALL_WARN_S:
                        msg += (
                            f" (this loop stalled up to {self.stall:.3f} s between control cycles, "
                            f"the drawing paused {self.paused:.3f} s in all: the machine is busy; free a "
                            "core, or give the stream its real-time priority, --priority, as root or "
                            "with an rtprio limit)"
                        )
                    raise Stopped(f"watchdog: {msg}", [msg])
                if len(self.rows) % ERROR_CHECK_EVERY == 0 and (robot.has_errors or not robot.is_in_control):
                    errors = self.franka.errors() or ["the robot left the control loop"]
                    raise Stopped(f"robot error mid-stroke: {', '.join(errors)}", errors)
                if stop is not None and stop.is_set():
                    raise Stopped("stopped on request")
        except Stopped:
            raise
        except KeyboardInterrupt as exc:
            raise stopped_by(exc) from None
        except Exception as exc:  # franky's NetworkException / ControlException: connection lost, reflex
            raise Stopped(f"robot error mid-stroke: {exc}", [str(exc)]) from None

    def hold(self, q: np.ndarray, seconds: float) -> None:
        """Hold the reference ``q`` (and the integral term) for ``seconds`` of wall time."""
        franky = _franky()
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end:
            self.motion.set_reference(franky.JointReference(q, np.zeros(7), self.integral))
            time.sleep(0.002)

    def record(self) -> dict:
        """``t`` (robot time, s), ``clock`` (the reference's, s), ``q_ref``, ``q``, ``dq`` per
        streamed control cycle, and ``success``: libfranka's ``control_command_success_rate``
        (the share of the last 100 control commands that reached the robot in time; below 1 the
        arm ran on stale torques)."""
        a = np.array(self.rows).reshape(-1, 24)
        return {
            "t": a[:, 0],
            "clock": a[:, 1],
            "q_ref": a[:, 2:9],
            "q": a[:, 9:16],
            "dq": a[:, 16:23],
            "success": a[:, 23],
        }


PREEMPTED = "Move command preempted!"
"""libfranka's message when a new motion replaces a running one; it has no exception type of
its own (a ``ControlException``), so franky's own tracker matches this text too."""


def end(franka: Franka, stop_time: float) -> None:
    """End the tracking motion with franky's ``TorqueStopMotion``: the last torque blends into
    joint damping over ``stop_time`` and the motion finishes once the arm is at rest. The
    tracking motion's own end — preempted by the stop motion — is not an error."""
    franky = _franky()
    robot = franka.robot
    try:
        if robot.is_in_control:
            robot.move(franky.TorqueStopMotion(ramp_duration=stop_time), asynchronous=True)
        robot.join_motion()
    except franky.ControlException as exc:
        if PREEMPTED not in str(exc):
            raise


__all__ = [
    "TrackingStream",
    "Stopped",
    "StoppedByCtrlC",
    "StoppedBySigterm",
    "Reference",
    "interruption",
    "stopped_by",
    "end",
]
