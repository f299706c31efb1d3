r"""Time stages of the demonstrated stroke (paper §3.1, eq. 4–5).

Traverse the ProMP mean :math:`Y_{mean}(t)`; a stage starting at :math:`t_{start}` grows
while every point stays within ``l_thre`` of :math:`Y(t_{start})` and
:math:`t - t_{start} \le t_{thre}` (eq. 4); the first point that breaks either starts the
next stage. With ``turn_back`` :math:`\delta > 0` (our addition) a stage also ends where the
mean has come back more than :math:`\delta` towards :math:`Y(t_{start})` from the farthest it
had gone, i.e. at a turning point: a tip, a cusp or a loop tighter than ``l_thre``. Without
it the way into a retraced tip and the way out lie in one stage (eq. 4's 20-unit ball holds
both), and a state of that stage cannot tell them apart. Each stage gets a Gaussian
:math:`\theta_{T_s} = \{\mu_{T_s}, \Sigma_{T_s}\}` over all aligned demonstration points of
its time range, and the time :math:`t_s =
\mathrm{int}((t_{end} + t_{start}) / 2)` (eq. 5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kgrl.errors import ConfigError


@dataclass(frozen=True)
class TimeStages:
    """Stages ``0..S-1`` of a timeline of ``N`` steps.

    Attributes:
        t_start, t_end: ``(S,)`` int, first and last step of each stage (inclusive).
        means: ``(S, 2)`` stage Gaussian means, units.
        covs: ``(S, 2, 2)`` stage Gaussian covariances (with ``cov_reg`` added), units².
        mean_traj: ``(N, 2)`` the ProMP mean the stages were cut from.
        cyclic: the stroke is closed, so the stage after the last is stage 0.
        rule: how :meth:`stage_of` assigns a point: ``"density"`` (paper: highest Gaussian
            log-density) or ``"nearest"`` (stage of the nearest mean-trajectory point).
    """

    t_start: np.ndarray
    t_end: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    mean_traj: np.ndarray
    cyclic: bool
    rule: str = "density"

    @property
    def n(self) -> int:
        return len(self.t_start)

    @property
    def times(self) -> np.ndarray:
        """Eq. 5: the time of each stage, ``int((t_end + t_start) / 2)``, ``(S,)``."""
        return (self.t_end + self.t_start) // 2

    def next_stage(self, s: np.ndarray, k: int = 1) -> np.ndarray:
        """The stage ``k`` after ``s`` (cyclic for a closed stroke, else capped at the last)."""
        s = np.asarray(s) + k
        return s % self.n if self.cyclic else np.minimum(s, self.n - 1)

    def stage_ahead(self, s_from: np.ndarray, s_to: np.ndarray) -> np.ndarray:
        """How many stages ``s_to`` lies ahead of ``s_from`` (cyclic: in ``[0, S)``)."""
        d = np.asarray(s_to) - np.asarray(s_from)
        return d % self.n if self.cyclic else d

    def log_density(self, points: np.ndarray) -> np.ndarray:
        """Stage Gaussian log-densities at ``points (n, 2)``, ``(n, S)``."""
        p = np.asarray(points, dtype=np.float64)
        inv = np.linalg.inv(self.covs)
        _, logdet = np.linalg.slogdet(self.covs)
        diff = p[:, None, :] - self.means[None]
        maha = np.einsum("nsi,sij,nsj->ns", diff, inv, diff)
        return -0.5 * (maha + logdet[None] + 2 * np.log(2 * np.pi))

    def stage_of(self, points: np.ndarray, rule: str | None = None) -> np.ndarray:
        """The time stage of each point ``(n, 2)`` → ``(n,)`` int (see ``rule``)."""
        rule = rule or self.rule
        if rule == "density":
            return np.argmax(self.log_density(points), axis=1)
        if rule == "nearest":
            _, i = cKDTree(self.mean_traj).query(np.asarray(points).reshape(-1, 2))
            return self.step_stage[i]
        raise ConfigError(f"unknown stage rule {rule!r}; expected 'density' or 'nearest'")

    @property
    def step_stage(self) -> np.ndarray:
        """Stage of every time step, ``(N,)``."""
        out = np.empty(len(self.mean_traj), dtype=np.int64)
        for s, (a, b) in enumerate(zip(self.t_start, self.t_end)):
            out[a : b + 1] = s
        return out


def segment_stages(
    mean_traj: np.ndarray,
    aligned: np.ndarray,
    l_thre: float = 20.0,
    t_thre: int = 20,
    cov_reg: float = 25.0,
    cyclic: bool = True,
    rule: str = "density",
    turn_back: float = 0.0,
) -> TimeStages:
    """Cut ``mean_traj (N, 2)`` into stages (eq. 4) and fit one Gaussian per stage.

    Args:
        mean_traj: ProMP mean, ``(N, 2)``.
        aligned: aligned demonstrations ``(n_demos, N, 2)`` (the stage Gaussians' data).
        l_thre: largest distance from the stage's first point, units.
        t_thre: largest stage duration :math:`t_{end} - t_{start}`, steps.
        cov_reg: added to each stage covariance (units², i.e. ``5²``): stage Gaussians are
            thin, and their long axes otherwise reach across the canvas and mislabel points
            far from the demonstrations (docs/design.md).
        cyclic: closed stroke (the stage after the last is the first).
        rule: default rule of :meth:`TimeStages.stage_of`.
        turn_back: a stage also ends where the mean comes back more than this many units
            towards the stage's first point from the farthest it reached (module doc; 0 =
            off, the paper's eq. 4).
    """
    if l_thre <= 0 or t_thre < 1:
        raise ConfigError(f"need l_thre > 0 and t_thre >= 1, got {l_thre}, {t_thre}")
    if not turn_back >= 0:
        raise ConfigError(f"turn_back must be >= 0, got {turn_back}", field="turn_back")
    n = len(mean_traj)
    starts, ends = [0], []
    far = 0.0  # farthest the current stage has gone from its first point
    for t in range(1, n):
        s = starts[-1]
        d = float(np.linalg.norm(mean_traj[t] - mean_traj[s]))
        back = turn_back > 0 and far - d > turn_back
        if d > l_thre or t - s > t_thre or back:
            ends.append(t - 1)
            starts.append(t)
            far = 0.0
        else:
            far = max(far, d)
    ends.append(n - 1)
    t_start, t_end = np.array(starts), np.array(ends)
    means, covs = [], []
    for a, b in zip(t_start, t_end):
        pts = aligned[:, a : b + 1].reshape(-1, 2)
        means.append(pts.mean(axis=0))
        c = np.cov(pts.T) if len(pts) > 1 else np.zeros((2, 2))
        covs.append(c + cov_reg * np.eye(2))
    return TimeStages(t_start, t_end, np.array(means), np.array(covs), np.asarray(mean_traj), cyclic, rule)


__all__ = ["TimeStages", "segment_stages"]
