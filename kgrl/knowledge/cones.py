r"""Exploration cones around the knowledge policy (paper §3.2, eq. 7–9).

:math:`a_{exp} = l_{guide}\,T(\varepsilon_\theta\theta_{guide})\,v_a` with :math:`v_a` the
unit direction of the knowledge action, :math:`\varepsilon_\theta \sim U[-0.5, 0.5]`
(eq. 7), :math:`l_{guide} = \varepsilon_l(abs_{max} - abs_{min}) + abs_{min}`,
:math:`\varepsilon_l \sim U[0, 1]` (eq. 8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.config import read_by
from kgrl.errors import ConfigError


@dataclass(frozen=True)
class ConeConfig:
    """The exploration range (§3.2)."""

    theta_guide: float = read_by(2 * np.pi / 3, "guided", why="by guided RL")
    """Full opening angle of the cone, radians (paper: 2π/3)."""
    abs_min: float = read_by(2.0, "guided", "naive", why="by the RL learners")
    """Shortest exploration action, units (paper: 2)."""
    abs_max: float = read_by(4.0, "guided", "naive", why="by the RL learners")
    """Longest exploration action, units (paper: 4)."""

    def __post_init__(self) -> None:
        if not 0 <= self.theta_guide <= 2 * np.pi:
            raise ConfigError(f"theta_guide must be in [0, 2π], got {self.theta_guide}")
        if not 0 <= self.abs_min <= self.abs_max:
            raise ConfigError(f"need 0 <= abs_min <= abs_max, got {self.abs_min}, {self.abs_max}")


def rotate(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate vectors ``(..., 2)`` by ``angle`` (broadcast, radians) — eq. 7's T."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def unit(v: np.ndarray) -> np.ndarray:
    """Unit vectors of ``(..., 2)``; a zero vector maps to (1, 0)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), np.array([1.0, 0.0]))


def cone_actions(a_know: np.ndarray, k: int, rng: np.random.Generator, config: ConeConfig = ConeConfig()) -> np.ndarray:
    """``k`` exploration actions in the cone around each knowledge action.

    Args:
        a_know: ``(n, 2)`` knowledge actions (only their directions matter).
        k: explorations per point.
        rng: the random generator.

    Returns:
        ``(n, k, 2)`` actions in units.
    """
    v = unit(np.asarray(a_know, dtype=np.float64))
    eps_t = rng.uniform(-0.5, 0.5, (len(v), k))
    eps_l = rng.uniform(0.0, 1.0, (len(v), k))
    length = eps_l * (config.abs_max - config.abs_min) + config.abs_min  # eq. 8
    return length[..., None] * rotate(v[:, None, :], eps_t * config.theta_guide)  # eq. 9


def project_to_cone(a: np.ndarray, a_know: np.ndarray, config: ConeConfig = ConeConfig()) -> np.ndarray:
    """The nearest action of each cone: ``a (n, 2)``'s angle to ``a_know`` clipped to
    ±θ_guide/2 and its length to [abs_min, abs_max] (units). Used to restrict a learner's
    exploration (the guided DDPG of experiment 3) to the knowledge cone."""
    v = unit(np.asarray(a_know, dtype=np.float64))
    a = np.asarray(a, dtype=np.float64)
    ang = np.arctan2(v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0], (v * a).sum(1))
    ang = np.clip(ang, -config.theta_guide / 2, config.theta_guide / 2)
    length = np.clip(np.linalg.norm(a, axis=1), config.abs_min, config.abs_max)
    return length[:, None] * rotate(v, ang)


__all__ = ["ConeConfig", "cone_actions", "project_to_cone", "rotate", "unit"]
