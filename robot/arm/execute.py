r"""Executing a drawing's joint trajectory on a connected Franka (:mod:`robot.arm.connection`).

The input is a ``kgrl draw`` folder (:class:`Drawing`): its 1 kHz joint trajectory, the paper,
pen and task it was drawn with. :func:`check` does everything that can be checked before a
motion — robot errors, the connected robot's position/velocity/acceleration/jerk limits at the
chosen speed, the start pose against the current one — and raises :class:`DeployRefused` with
the robot untouched. :func:`execute` then

1. sets the collision thresholds and the dynamics factor explicitly;
2. approaches the trajectory's first pose with a slow ``JointMotion`` (``approach_factor`` of
   the robot's dynamics limits), only when allowed (``approach``);
3. streams the stroke with its timing (time scaled by ``1/speed``) through a joint impedance
   *tracking* motion whose reference is updated from Python once per control cycle, timed
   by the robot's own clock (``RobotState.time``):

   .. math:: \tau = K (q_r - q) + D (\dot q_r - \dot q) + M(q_r)\,\ddot q_r
             + \tfrac{K}{T_i}\textstyle\int (q_r - q)\,dt,

   with :math:`D = 2\zeta\sqrt{K}` (``damping_ratio`` ζ), the mass matrix from the robot's own
   model (libfranka's, via franky) and an integral term (time ``integral_time``, clamped at
   ``integral_limit`` N·m) that removes the steady offsets of gravity and friction models;
   the robot adds gravity and Coriolis compensation itself. A position-controlled waypoint
   motion (franky's ``JointWaypointMotion``) stops at its waypoints and so falls far behind
   a timed reference (docs/design.md); it is used only for the slow moves;
4. holds the last reference ``settle_time``, ends the tracking motion, and returns to the pose
   the robot started from (``return_home``).

A stop request (Ctrl-C, or ``stop`` set from another thread) brakes with franky's
``TorqueStopMotion`` (the torque blends into joint damping until the arm rests); the robot is left
standing and :class:`DeployInterrupted` carries what was measured. A robot error (reflex, lost
connection) ends the stream the same way, reported in ``errors``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError, RobotError, RunFolderError
from robot.arm.checks import DeployRefused, Reading, check_limits, refuse_errors, start_distance
from robot.arm.connection import Franka, _franky
from robot.arm.tracking import Stopped, TrackingStream, end, interruption, stopped_by

LIBFRANKA_STIFFNESS = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
"""libfranka's example joint impedance gains, N·m/rad."""


class DeployInterrupted(RobotError):
    """The stroke was stopped (Ctrl-C or a robot error) with the robot braked to a stand.

    Attributes:
        record: what was measured until the stop.
        exit_code: the command's exit status, from the stop's type (:class:`Stopped`): 130
            after Ctrl-C, 143 after SIGTERM, 1 otherwise.
    """

    def __init__(self, message: str, record: dict, stop: Stopped | None = None):
        super().__init__(message)
        self.record = record
        self.exit_code = Stopped.exit_code if stop is None else stop.exit_code


@dataclass(frozen=True)
class DeployConfig:
    """How a drawing is executed on the arm."""

    speed: float = 1.0
    """Time scaling of the stroke: 1 keeps the drawing's timing, 0.5 takes twice as long."""
    approach: bool = False
    """Move to the trajectory's first pose when the robot is not there already."""
    start_tolerance: float = 0.02
    """Largest joint distance (rad) between the robot and the first pose without ``approach``."""
    approach_factor: float = 0.1
    """Relative dynamics factor (fraction of the velocity/acceleration/jerk limits) of the
    approach and return moves."""
    return_home: bool = True
    """After the stroke, move back to the pose the robot started from."""
    stiffness_scale: float = 2.0
    """Joint stiffness K as a multiple of libfranka's example gains (600, …, 50 N·m/rad). 2×
    recovers from the stalls of a busy machine, where 4× (stiffer, more precise when idle)
    oscillated until the watchdog; docs/design.md, "The deploy under load"."""
    damping_ratio: float = 1.0
    """ζ in D = 2ζ√K."""
    integral_time: float = 0.1
    """T_i of the integral term, s (0: off)."""
    integral_limit: float = 10.0
    """Clamp of the integral torque per joint, N·m."""
    torque_threshold: float = 40.0
    """Collision reflex threshold on every joint, N·m (set explicitly before moving)."""
    force_threshold: float = 40.0
    """Collision reflex threshold on the Cartesian force, N."""
    settle_time: float = 0.3
    """Hold of the last reference before the tracking motion ends, s."""
    stop_time: float = 0.2
    """Ramp of franky's ``TorqueStopMotion`` (last torque → joint damping) that ends the
    stroke, or brakes it on a stop request, s."""
    limit_margin: float = 0.0
    """Fraction of each velocity/acceleration/jerk limit kept in reserve by the check."""
    connect_timeout: float = 3.0
    """Seconds the connection probe waits."""
    max_tracking_error: float = 0.05
    """Watchdog: the stroke is braked and aborted when any joint is this far (rad) from its
    reference (a pen-tip error of several centimetres)."""
    priority: int = 20
    """SCHED_RR real-time priority (1-99) of the streaming loop and of franky's control thread
    during the motion (:func:`robot.arm.connection.realtime_priority`); 0 leaves the scheduler
    alone. Why, measured: docs/design.md, "The deploy under load"."""
    max_reference_step: float = 0.01
    """The reference's clock advances at most this much (s) between two streamed control
    cycles (1 ms apart): a longer stall of the streaming loop pauses the drawing instead of
    making its reference jump ahead of the arm (:mod:`robot.arm.tracking`)."""

    def __post_init__(self) -> None:
        require(
            self,
            "positive",
            "speed",
            "approach_factor",
            "stiffness_scale",
            "damping_ratio",
            "connect_timeout",
            "max_tracking_error",
            "stop_time",
            "max_reference_step",
        )
        require(
            self, "non_negative", "start_tolerance", "integral_time", "integral_limit", "settle_time", "limit_margin"
        )
        if self.speed > 2.0:
            raise ConfigError(f"speed must be in (0, 2], got {self.speed}", field="speed")
        if self.approach_factor > 1.0:
            raise ConfigError(f"approach_factor must be in (0, 1], got {self.approach_factor}", field="approach_factor")
        if not (isinstance(self.priority, int) and 0 <= self.priority <= 99):
            raise ConfigError(f"priority must be an integer in 0..99, got {self.priority}", field="priority")
        if not 0 <= self.limit_margin < 1:
            raise ConfigError(f"limit_margin must be in [0, 1), got {self.limit_margin}", field="limit_margin")
        for f in ("torque_threshold", "force_threshold"):
            if not 0 < getattr(self, f) <= 100:
                raise ConfigError(f"{f} must be in (0, 100], got {getattr(self, f)}", field=f)

    @property
    def stiffness(self) -> np.ndarray:
        return self.stiffness_scale * np.array(LIBFRANKA_STIFFNESS)

    @property
    def damping(self) -> np.ndarray:
        return 2.0 * self.damping_ratio * np.sqrt(self.stiffness)


@dataclass
class Drawing:
    """A ``kgrl draw`` folder: what deployment streams, and what scores it."""

    folder: Path
    t: np.ndarray  # (N,) s, uniform
    q: np.ndarray  # (N, 7) rad
    score: dict = field(default_factory=dict)

    @classmethod
    def load(cls, folder: str | Path) -> Drawing:
        from kgrl.io import load_npz, read_json

        folder = Path(folder)
        if not folder.is_dir():
            raise RunFolderError(f"{folder}: no such drawing folder (the --out of `kgrl draw`)")
        for name in ("joint_trajectory.npz", "score.json", "paths.npz"):
            if not (folder / name).exists():
                raise RunFolderError(f"{folder}: not a `kgrl draw` folder (no {name})")
        d = load_npz(folder / "joint_trajectory.npz", keys=("t", "q"))
        t, q = np.asarray(d["t"], np.float64), np.asarray(d["q"], np.float64)
        if t.ndim != 1 or q.shape != (len(t), 7) or len(t) < 10 or not np.isfinite(q).all():
            raise RunFolderError(
                f"{folder}/joint_trajectory.npz: need t (N,) and q (N, 7) finite, N >= 10; got t {t.shape}, q {q.shape}"
            )
        dt = np.diff(t)
        if dt.min() <= 0 or dt.max() - dt.min() > 1e-6:
            raise RunFolderError(f"{folder}/joint_trajectory.npz: t must be uniformly spaced and increasing")
        return cls(folder=folder, t=t - t[0], q=q, score=read_json(folder / "score.json"))


def scaled(drawing: Drawing, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """The trajectory's times at ``speed`` (``t / speed``, s) and its joint positions (rad):
    at speed 0.5 the stroke takes twice as long, its velocities halve, its accelerations
    quarter and its jerks fall eightfold."""
    return drawing.t / speed, drawing.q


def check_reading(drawing: Drawing, reading: Reading, config: DeployConfig) -> dict:
    """Every check before motion on what was read of the robot (:mod:`robot.arm.checks`):
    its errors, its limits at ``config.speed`` (less ``limit_margin``), the distance from its
    joints to the trajectory's first pose. Returns the plan; raises :class:`DeployRefused`."""
    t, q = scaled(drawing, config.speed)
    refuse_errors(reading)
    report = check_limits(
        t,
        q,
        reading,
        config.limit_margin,
        f"the trajectory of {drawing.folder} at speed {config.speed:g}",
        "lower --speed or redraw",
    )
    dist = start_distance(reading, q[0], config.start_tolerance, config.approach, "the trajectory's first pose")
    return {
        "robot_model": reading.model,
        "host": reading.host,
        "duration_s": float(t[-1]),
        "speed": config.speed,
        "n_samples": int(len(t)),
        "start_distance_rad": dist,
        "approach": bool(dist > config.start_tolerance),
        "q_start": q[0].tolist(),
        "q_robot": np.asarray(reading.q).tolist(),
        "limits": report,
    }


def check(drawing: Drawing, franka: Franka, config: DeployConfig) -> dict:
    """:func:`check_reading` on the connected robot, read once; returns the plan, raises
    :class:`DeployRefused`."""
    return check_reading(drawing, Reading.of(franka), config)


def timed_reference(t_plan: np.ndarray, q_plan: np.ndarray, dq_plan: np.ndarray, tau_plan: np.ndarray):
    """``reference(now) -> (q, dq, tau)``: the plan's sample at ``now`` s of the stroke's clock
    (the nearest one; the last after the end), for :class:`robot.arm.tracking.TrackingStream`.
    ``t_plan (N,)`` uniform, s; ``q_plan``, ``dq_plan``, ``tau_plan (N, 7)``."""
    dt, n = float(t_plan[1] - t_plan[0]), len(t_plan)

    def reference(now: float):
        i = min(int(round(now / dt)), n - 1)
        return q_plan[i], dq_plan[i], tau_plan[i]

    return reference


def _move(franka: Franka, q: np.ndarray, factor: float) -> None:
    """A slow position-controlled move; Ctrl-C brakes it with franky's ``JointStopMotion``."""
    franky = _franky()
    robot = franka.robot
    try:
        robot.move(
            franky.JointMotion(franky.JointState(np.asarray(q, float)), relative_dynamics_factor=factor),
            asynchronous=True,
        )
        try:
            while not robot.join_motion(0.05):
                pass
        except KeyboardInterrupt as exc:
            robot.move(franky.JointStopMotion())
            raise DeployInterrupted(
                f"{interruption(exc)} during a travel move; the robot was stopped at {np.round(franka.q, 3).tolist()}",
                {},
                stopped_by(exc),
            ) from None
    except RobotError:
        raise
    except Exception as exc:
        raise RobotError(f"robot {franka.host}: the move to {np.round(q, 3).tolist()} failed: {exc}") from None


def feedforward(franka: Franka, t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(dq, tau)``: reference velocities and M(q)·q̈ from the robot's model along the trajectory."""
    dq = np.gradient(q, t, axis=0)
    ddq = np.gradient(dq, t, axis=0)
    s = franka.robot.state
    model = franka.robot.model
    tau = np.array(
        [model.mass(q[i], s.I_total, s.m_total, s.F_x_Ctotal) @ ddq[i] for i in range(len(q))]
    )  # once per sample before moving (~20 µs each)
    return dq, tau


def execute(
    drawing: Drawing,
    franka: Franka,
    config: DeployConfig,
    stop: threading.Event | None = None,
    on_stream=None,
    on_progress=None,
) -> dict:
    """Approach, stream, return (see the module docstring); returns the measurement.

    Returns ``{"t", "q", "dq"}`` measured (s from the stroke's start, rad, rad/s), the planned
    ``t_plan``/``q_plan``, ``approach_s``, ``stream_s`` and ``errors``.
    Raises :class:`DeployInterrupted` (robot braked and standing) on a stop request or a robot
    error mid-stroke. ``on_progress(t, T)`` is called about twice a second of robot time (a
    progress bar), outside the control cycle's timing.
    """
    plan = check(drawing, franka, config)
    t_plan, q_plan = scaled(drawing, config.speed)
    _set_behaviour(franka, config)
    q_home = franka.q
    t0 = time.perf_counter()
    if plan["approach"]:
        _move(franka, q_plan[0], config.approach_factor)
    approach_s = time.perf_counter() - t0
    reference = timed_reference(t_plan, q_plan, *feedforward(franka, t_plan, q_plan))
    stream = TrackingStream(franka, config, q_plan[0])
    if on_stream:
        on_stream()
    start = time.perf_counter()
    stopped = _follow(stream, reference, float(t_plan[-1]), stop, on_progress)
    rec = _record(stream, t_plan, q_plan, plan, stopped)
    rec.update(approach_s=approach_s, stream_s=time.perf_counter() - start)
    if stopped is not None:
        _brake_and_raise(franka, config, rec, stopped)
    stream.hold(q_plan[-1], config.settle_time)
    end(franka, config.stop_time)
    if config.return_home and np.abs(franka.q - q_home).max() > config.start_tolerance:
        _move(franka, q_home, config.approach_factor)
    rec["total_s"] = time.perf_counter() - t0
    return rec


def _set_behaviour(franka: Franka, config: DeployConfig) -> None:
    """The collision thresholds (N·m per joint, N per Cartesian axis) and a dynamics factor of
    1, set explicitly before any motion."""
    robot = franka.robot
    robot.set_collision_behavior([config.torque_threshold] * 7, [config.force_threshold] * 6)
    robot.relative_dynamics_factor = 1.0


def _follow(stream: TrackingStream, reference, until: float, stop, on_progress) -> Stopped | None:
    """Stream ``reference`` for ``until`` s of the stroke's clock; the :class:`Stopped` that
    ended it early, or None when the stroke was streamed to its end."""
    try:
        stream.follow(
            reference,
            until,
            stop=stop,
            on_progress=None if on_progress is None else lambda now: on_progress(now, until),
        )
    except Stopped as exc:
        return exc
    return None


def _record(stream: TrackingStream, t_plan, q_plan, plan: dict, stopped: Stopped | None) -> dict:
    """The deploy record of the stream so far (:func:`execute`'s return value, without its
    times): measured ``t`` (s), ``q`` (rad), ``dq`` (rad/s), the plan, the stop's reason."""
    m = stream.record()
    return {
        "t": m["t"],
        "clock": m["clock"],
        "q": m["q"],
        "dq": m["dq"],
        "success": m["success"],
        "t_plan": t_plan,
        "q_plan": q_plan,
        "stall": stream.stall,
        "paused": stream.paused,
        "approach_s": None,
        "stream_s": None,
        "robot_s": float(m["t"][-1]) if len(m["t"]) else 0.0,
        "errors": [] if stopped is None else stopped.errors,
        "plan": plan,
        "interrupted": None if stopped is None else stopped.reason,
    }


def _brake_and_raise(franka: Franka, config: DeployConfig, rec: dict, stopped: Stopped) -> None:
    """Brake the arm after ``stopped`` and raise :class:`DeployInterrupted` with ``rec``; a brake
    that fails is added to ``rec["errors"]`` and said in the message."""
    try:
        end(franka, config.stop_time)
        where = f"the robot was braked and stands at {np.round(franka.q, 3).tolist()}"
    except Exception as exc:
        rec["errors"].append(f"ending the motion: {exc}")
        where = f"the robot could not be reached to brake it ({exc}): check it"
    done = float(rec["clock"][-1]) if len(rec["clock"]) else 0.0
    t_end = rec["t_plan"][-1]
    raise DeployInterrupted(f"{stopped.reason} at t = {done:.2f} s of {t_end:.2f} s; {where}", rec, stopped)


__all__ = [
    "DeployConfig",
    "Drawing",
    "check",
    "check_reading",
    "timed_reference",
    "scaled",
    "execute",
    "feedforward",
    "DeployRefused",
    "DeployInterrupted",
    "LIBFRANKA_STIFFNESS",
]
