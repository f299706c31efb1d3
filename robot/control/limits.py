"""The Franka Emika Panda's published joint limits, and a check of a joint trajectory.

Values: Franka's robot and interface specifications (joint space, per joint 1..7).
A trajectory sampled at 1 kHz is differentiated by finite differences (velocity, then
acceleration and jerk); the *margin* of a quantity is ``1 - max|x| / limit`` (position:
the distance to the nearer bound over the range), so a negative margin is a violation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointLimits:
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    velocity: tuple[float, ...]  # rad/s
    acceleration: tuple[float, ...]  # rad/s²
    jerk: tuple[float, ...]  # rad/s³

    def scaled(self, k: float) -> JointLimits:
        """The same positions, with velocity, acceleration and jerk limits times ``k``."""
        f = lambda v: tuple(float(x) * k for x in v)
        return JointLimits(self.q_min, self.q_max, f(self.velocity), f(self.acceleration), f(self.jerk))


PANDA_LIMITS = JointLimits(
    q_min=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
    q_max=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    velocity=(2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100),
    acceleration=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
    jerk=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),
)


def check_joint_trajectory(t: np.ndarray, q: np.ndarray, limits: JointLimits = PANDA_LIMITS) -> dict:
    """Worst value and margin per joint for position, velocity, acceleration and jerk.

    Args:
        t: ``(N,)`` uniformly spaced times, s.
        q: ``(N, 7)`` joint positions, rad.

    Returns:
        ``{"ok": bool, "worst_margin": float, "<quantity>": {"max_abs": [7], "limit": [7],
        "margin": [7]}, "violations": [...]}``.
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    dt = float(np.median(np.diff(t)))
    lo, hi = np.array(limits.q_min), np.array(limits.q_max)
    out: dict = {"dt": dt}
    pos_margin = np.minimum(q.min(0) - lo, hi - q.max(0)) / (hi - lo)
    out["position"] = {"min": q.min(0).tolist(), "max": q.max(0).tolist(), "margin": pos_margin.tolist()}
    deriv = q
    margins = [pos_margin]
    for name, lim in (("velocity", limits.velocity), ("acceleration", limits.acceleration), ("jerk", limits.jerk)):
        deriv = np.diff(deriv, axis=0) / dt
        mx = np.abs(deriv).max(axis=0) if len(deriv) else np.zeros(7)
        margin = 1.0 - mx / np.array(lim)
        out[name] = {"max_abs": mx.tolist(), "limit": list(lim), "margin": margin.tolist()}
        margins.append(margin)
    allm = np.stack(margins)
    names = ("position", "velocity", "acceleration", "jerk")
    out["violations"] = [f"joint{j + 1} {names[i]}" for i, j in zip(*np.nonzero(allm < 0))]
    out["worst_margin_per_joint"] = allm.min(axis=0).tolist()
    out["worst_margin"] = float(allm.min())
    out["ok"] = not out["violations"]
    return out


__all__ = ["JointLimits", "PANDA_LIMITS", "check_joint_trajectory"]
