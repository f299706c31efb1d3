r"""Beyond the paper: where the demonstrated stroke lies on the canvas, learned from rewards.

People who copy a drawing draw it beside, smaller and a little turned (the ``offline``
demonstration profile, :class:`kgrl.task.demos.DemoConfig`): every copy carries the same
displacement, so the knowledge's mean lies 10–30 units beside the stroke. The sampled RL
corrects a few units (one exploration's first action); a narrow loop of cursive, whose two
legs run a few units apart, it cannot: the mean's other leg lies on the leg being drawn, and
the phase state's tracker then follows the wrong pass.

Before the knowledge is extracted, the run learns one similarity transform of the
demonstrations from episode returns alone (never the reward map or the standard trajectory):

* the demonstrations' mean :math:`m(u)`: each demonstration resampled every ``spacing`` units
  of its arc length to a common number of points, averaged point by point;
* a transform :math:`T_p(x) = c + e^{\lambda} R(\theta)\,(x - c) + t`, :math:`p = (t_x, t_y,
  \lambda, \theta)`, :math:`c` the mean's centroid (units, units, log-scale, radians);
* its return :math:`J(p)`: one episode drawn along :math:`T_p(m)` from :math:`T_p(m(0))` in
  steps of the task's ``max_step`` (held at its end), ``episode_steps`` steps, the task's
  one-time rewards counted in the batch core (:func:`kgrl.learn.cmaes.episode_returns`);
* the search: every translation on a grid of ``grid_step`` within ``±shift`` (:math:`\lambda
  = \theta = 0`) — the return over translations has many peaks for a stroke that crosses
  itself, a shifted copy meeting it at each crossing — then CMA-ES (``cma``) from the best
  over all four, ``generations`` × ``popsize`` episodes. The identity is a grid point, so
  :math:`J(p^*) \ge J(0)`; of equal returns the smallest translation wins, and CMA-ES's
  candidates replace the best only when they earn strictly more.

Every demonstration is then mapped by :math:`T_{p^*}` (clipped to the canvas) and the
knowledge is extracted from those. The episodes are counted in the run's environment steps
(``metrics.json``: ``env_steps.register``); ``knowledge/registration.json`` records
:math:`p^*`, :math:`J(0)`, :math:`J(p^*)` and the episodes. The paper's setting
(``--preset paper``), naive RL and the knowledge-only policy do not register.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError
from kgrl.learn.cmaes import episode_returns

MAX_GRID = 101**2
"""Most translations the grid may hold (±200 units every 4): each is one episode, all stepped
together (each with its one-time memory of the rewarded cells)."""


@dataclass(frozen=True)
class RegisterConfig:
    """The demonstrations' placement learned from rewards (module doc)."""

    shift: float = 40.0
    """Largest translation of the grid, units (each axis)."""
    grid_step: float = 4.0
    """Spacing of the translation grid, units (also CMA-ES's initial step in translation)."""
    scale_std: float = 0.05
    """CMA-ES's initial step in log-scale λ (0.05: 5 % of the size)."""
    angle_std_deg: float = 3.0
    """CMA-ES's initial step in rotation, degrees."""
    generations: int = 40
    """CMA-ES generations after the grid (0: the grid alone)."""
    popsize: int = 16
    """Candidates per CMA-ES generation."""
    spacing: float = 2.0
    """Arc-length spacing of the demonstrations' mean, units."""

    def __post_init__(self) -> None:
        require(self, "positive", "grid_step", "scale_std", "angle_std_deg", "spacing")
        require(self, "non_negative", "shift", "generations")
        if self.popsize < 2:
            raise ConfigError(f"popsize must be >= 2, got {self.popsize}", field="popsize")
        n = self.grid_axis_size() ** 2
        if n > MAX_GRID:
            raise ConfigError(
                f"shift {self.shift:g} every grid_step {self.grid_step:g} makes {n:,} "
                f"translations (one episode each); at most {MAX_GRID:,}",
                field="shift",
            )

    def grid_axis_size(self) -> int:
        """``len(grid_axis())``, counted without building it."""
        k = self.shift / self.grid_step
        return int(np.floor(2 * k + 1e-9)) + 1 + (abs(k - round(k)) > 1e-9)

    def grid_axis(self) -> np.ndarray:
        """The translations of one axis (units), 0 included: the identity is always a candidate."""
        g = np.arange(-self.shift, self.shift + 1e-9, self.grid_step)
        return np.unique(np.concatenate([g, [0.0]]))


def arc_mean(demos: list[np.ndarray], spacing: float) -> np.ndarray:
    """The demonstrations' mean ``(M, 2)``: each resampled to ``M`` points evenly spaced in its
    own arc length (``M`` from the mean length over ``spacing``), averaged point by point."""
    lengths = [np.linalg.norm(np.diff(d, axis=0), axis=1) for d in demos]
    m = max(int(np.ceil(np.mean([seg.sum() for seg in lengths]) / spacing)) + 1, 2)
    out = np.zeros((m, 2))
    for d, seg in zip(demos, lengths):  # one per demonstration (a handful)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        q = np.linspace(0.0, s[-1], m)
        out += np.stack([np.interp(q, s, d[:, 0]), np.interp(q, s, d[:, 1])], axis=1)
    return out / len(demos)


def similarity(points: np.ndarray, p: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """:math:`T_p` of ``points (..., 2)`` for one ``p = (tx, ty, λ, θ)``."""
    c, s = np.cos(p[3]), np.sin(p[3])
    R = np.array([[c, -s], [s, c]])
    return centre + np.exp(p[2]) * (points - centre) @ R.T + p[:2]


def candidate_paths(curve: np.ndarray, P: np.ndarray, centre: np.ndarray, step: float, n_steps: int) -> np.ndarray:
    """Episodes ``(n, n_steps + 1, 2)`` along :math:`T_p(\\text{curve})` for each row of ``P
    (n, 4)``. A similarity scales arc length by :math:`e^\\lambda`, so every candidate is the
    one curve read at arc lengths :math:`k\\,\\text{step}/e^{\\lambda}` (held at its end), then
    transformed."""
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.minimum(np.arange(n_steps + 1)[None] * step / np.exp(P[:, 2:3]), s[-1])  # (n, T+1)
    pts = np.stack([np.interp(q, s, curve[:, 0]), np.interp(q, s, curve[:, 1])], axis=-1)
    c, si = np.cos(P[:, 3]), np.sin(P[:, 3])
    R = np.stack([np.stack([c, -si], -1), np.stack([si, c], -1)], -2)  # (n, 2, 2)
    return centre + np.exp(P[:, 2])[:, None, None] * np.einsum("nij,ntj->nti", R, pts - centre) + P[:, None, :2]


def register_demos(
    task, demos: list[np.ndarray], config: RegisterConfig = RegisterConfig(), seed: int = 0
) -> tuple[list[np.ndarray], dict]:
    """The demonstrations mapped by the learned :math:`T_{p^*}`, and what was learned (module
    doc): ``params`` (tx, ty, log_scale, angle_rad), ``centre``, ``return_before`` /
    ``return_after`` (:math:`J(0)`, :math:`J(p^*)`), ``episodes``, ``env_steps``."""
    t0 = time.perf_counter()
    curve = arc_mean(demos, config.spacing)
    centre = curve.mean(axis=0)
    step, T = task.config.max_step, task.config.episode_steps

    def returns(P: np.ndarray) -> np.ndarray:
        return episode_returns(task, candidate_paths(curve, P, centre, step, T))

    g = config.grid_axis()
    grid = np.zeros((len(g) ** 2, 4))
    grid[:, 0], grid[:, 1] = np.repeat(g, len(g)), np.tile(g, len(g))
    r = returns(grid)
    episodes = len(grid)
    before = float(r[np.flatnonzero((grid == 0).all(axis=1))[0]])
    # ties (a plateau: demonstrations far from every rewarded cell earn the same at many
    # shifts) go to the smallest translation, so an uninformative grid leaves them in place
    best = np.lexsort((np.hypot(grid[:, 0], grid[:, 1]), -r))[0]
    best_p, best_r = grid[best].copy(), float(r[best])
    if config.generations:
        import cma  # after the grid: a run imports it on a thread meanwhile (kgrl.experiments.run)

        stds = [config.grid_step, config.grid_step, config.scale_std, np.radians(config.angle_std_deg)]
        es = cma.CMAEvolutionStrategy(
            best_p, 1.0, {"popsize": config.popsize, "seed": seed + 1, "verbose": -9, "CMA_stds": stds}
        )
        for _ in range(config.generations):
            xs = np.asarray(es.ask())
            r = returns(xs)
            episodes += len(xs)
            es.tell(list(xs), list(-r))
            i = int(np.argmax(r))
            if r[i] > best_r:
                best_p, best_r = xs[i].copy(), float(r[i])
    size = np.array([task.config.width, task.config.height])
    out = [np.clip(similarity(np.asarray(d, float), best_p, centre), 0.0, size) for d in demos]
    info = {
        "config": asdict(config),
        "seed": int(seed),
        "params": {
            "tx": float(best_p[0]),
            "ty": float(best_p[1]),
            "log_scale": float(best_p[2]),
            "angle_rad": float(best_p[3]),
        },
        "centre": [float(v) for v in centre],
        "return_before": before,
        "return_after": best_r,
        "episodes": int(episodes),
        "env_steps": int(episodes * T),
        "wall_time_s": time.perf_counter() - t0,
    }
    return out, info


__all__ = ["MAX_GRID", "RegisterConfig", "register_demos", "arc_mean", "similarity", "candidate_paths"]
