"""The arm an online drawing (:func:`robot.online.loop.run`) runs on.

Two implementations: :class:`robot.online.sim.SimExecutor` (MuJoCo physics, the pen's
contacts as ink) and :class:`robot.arm.closed_loop.RobotExecutor` (a connected Franka, the
pen measured by forward kinematics of its joints). Both end in one
:class:`robot.control.ik.Execution`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from robot.control.ik import Execution
from robot.online.disturb import Disturbance


class Executor(Protocol):
    """One control tick at a time: an IK step to the tick's pen target, then the arm."""

    dist: Disturbance
    """The disturbance applied (the real arm: none, but its sheet offset is read)."""
    last_contact: float
    """Time of the last pen-paper contact, s."""
    ticks: dict[str, list]
    """Per tick at least ``target`` (3,), ``phase`` and ``q`` (the IK solution, rad)."""

    @property
    def time(self) -> float:
        """Time since the start, s (the simulation's, or the robot's clock)."""

    def tick(self, target: np.ndarray, dt: float, phase: int) -> None:
        """Move the pen site toward ``target`` (world, m) over one tick of ``dt`` s."""

    def site(self) -> np.ndarray:
        """The pen site now, world frame, m."""

    def site_canvas(self) -> np.ndarray:
        """The pen site in the sheet's frame, canvas units."""

    def finish(self, wall: float) -> Execution:
        """What happened; ``wall`` is the wall time the ticks took, s."""


__all__ = ["Executor"]
