"""The checks before any motion, as pure functions of what was read of the robot.

:class:`Reading` is what a deploy reads of the connected arm once, before deciding anything:
its model, its limits, its measured joints and its error flags. The checks take a reading
and the plan (joint positions over time, already scaled by ``--speed``) and raise
:class:`DeployRefused` — the robot untouched — when the robot is in an error state, when the
plan exceeds the robot's position/velocity/acceleration/jerk limits (less ``limit_margin``),
or when the robot stands further than ``start_tolerance`` from where the plan starts and
``approach`` was not given. Both deploys (a recorded drawing, :func:`robot.arm.execute.check`,
and the closed loop, :func:`robot.arm.closed_loop.rehearse`) run them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.errors import RobotError
from robot.control.limits import JointLimits, check_joint_trajectory


class DeployRefused(RobotError):
    """A check failed before any motion: the robot was not commanded."""


@dataclass(frozen=True)
class Reading:
    """What the checks read of the connected robot.

    Attributes:
        host: its FCI address.
        model: ``"fr3"``, ``"panda"`` or what its URDF names.
        limits: its joint limits (rad, rad/s, rad/s², rad/s³).
        q: its measured joint positions ``(7,)``, rad.
        errors: its current error flags (empty when it can move).
    """

    host: str
    model: str
    limits: JointLimits
    q: np.ndarray
    errors: tuple[str, ...] = ()

    @classmethod
    def of(cls, franka) -> Reading:
        """Read a connected :class:`robot.arm.connection.Franka`."""
        return cls(franka.host, franka.model, franka.limits, franka.q, tuple(franka.errors()))


def refuse_errors(reading: Reading) -> None:
    """Refuse a robot that reports errors (a reflex, a stop pressed)."""
    if reading.errors:
        raise DeployRefused(
            f"robot {reading.host} is in an error state ({', '.join(reading.errors)}); clear it "
            "(Desk, or `recover_from_errors`) and retry — robot not moved"
        )


def check_limits(t: np.ndarray, q: np.ndarray, reading: Reading, limit_margin: float, what: str, fix: str) -> dict:
    """The joint trajectory ``q (N, 7)`` at times ``t (N,)`` (s, as it will be commanded)
    against the robot's limits, each velocity/acceleration/jerk limit less ``limit_margin``
    (a fraction). Returns :func:`robot.control.limits.check_joint_trajectory`'s report;
    raises :class:`DeployRefused` naming ``what`` violates them, and saying ``fix``."""
    report = check_joint_trajectory(t, q, reading.limits.scaled(1.0 - limit_margin))
    if not report["ok"]:
        raise DeployRefused(
            f"{what} violates the {reading.model}'s limits: {', '.join(report['violations'][:6])} "
            f"(worst margin {report['worst_margin']:.2f}) — robot not moved; {fix}"
        )
    return report


def start_distance(reading: Reading, q_start: np.ndarray, tolerance: float, approach: bool, where: str) -> float:
    """The largest joint distance (rad) from the robot to ``q_start (7,)``; raises
    :class:`DeployRefused` when it exceeds ``tolerance`` and ``approach`` is off."""
    dist = float(np.abs(np.asarray(q_start) - reading.q).max())
    if dist > tolerance and not approach:
        raise DeployRefused(
            f"the robot is {dist:.3f} rad (largest joint) from {where} (tolerance {tolerance:g} rad); "
            "pass --approach to move there first — robot not moved"
        )
    return dist


__all__ = ["DeployRefused", "Reading", "refuse_errors", "check_limits", "start_distance"]
