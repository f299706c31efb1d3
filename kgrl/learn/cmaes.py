r"""Beyond the paper: episodic black-box search on the ProMP itself (CMA-ES, ``cma``).

The search variable is the ProMP's mean weight vector :math:`\mu_w` (``n_dims × n_basis`` =
80 numbers), started from the demonstrations' ProMP with step size ``sigma0`` (units: the
normalised basis makes a weight roughly a position). A candidate is scored by drawing its
mean trajectory :math:`\Phi\mu_w` from the demonstrations' start as one episode: the curve
is shifted to start there, resampled every ``max_step`` units of arc length and cut at
``episode_steps`` steps, and its return is counted with the task's one-time rewards — all
candidates of a generation stepped together in the batch core. CMA-ES minimises, so the
fitness is the negated return.

What it is and is not: it optimises *one trajectory* from one start (~hundreds of thousands
of environment steps), where the sampled-state RL learns a *policy over the whole task
space*; it has no mean return over 600 starts.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError
from kgrl.task.core import BatchCore
from kgrl.task.evaluate import stroke_metrics


@dataclass(frozen=True)
class CMAConfig:
    """CMA-ES on the ProMP mean weights."""

    generations: int = 150
    """CMA-ES iterations."""
    popsize: int = 16
    """Candidates per generation."""
    sigma0: float = 2.0
    """Initial step size, units."""
    seed: int = 0
    """Seed of CMA-ES's sampling."""

    def __post_init__(self) -> None:
        require(self, "at_least_one", "generations")
        require(self, "positive", "sigma0")
        require(self, "non_negative", "seed")
        if self.popsize < 2:
            raise ConfigError(f"popsize must be >= 2, got {self.popsize}", field="popsize")


def trajectory_paths(promp, weights: np.ndarray, start: np.ndarray, step: float, n_steps: int) -> np.ndarray:
    """Episodes ``(n, n_steps + 1, 2)`` drawn along the mean trajectories of ``weights
    (n, n_dims, n_basis)``: shifted to ``start``, resampled every ``step`` units (a curve
    shorter than the episode is held at its end)."""
    phi = promp.basis()
    curves = np.einsum("ti,nki->ntk", phi, weights)
    curves = curves - curves[:, :1] + start
    seg = np.linalg.norm(np.diff(curves, axis=1), axis=2)
    s = np.concatenate([np.zeros((len(curves), 1)), np.cumsum(seg, axis=1)], axis=1)
    q = np.arange(n_steps + 1) * step
    out = np.empty((len(curves), n_steps + 1, 2))
    for i in range(len(curves)):  # one interp per candidate (16 per generation)
        qi = np.minimum(q, s[i, -1])
        out[i, :, 0] = np.interp(qi, s[i], curves[i, :, 0])
        out[i, :, 1] = np.interp(qi, s[i], curves[i, :, 1])
    return out


def episode_returns(task, paths: np.ndarray) -> np.ndarray:
    """Returns of drawing ``paths (n, T+1, 2)`` step by step in the batch core
    (:meth:`kgrl.task.core.BatchCore.follow`)."""
    core = BatchCore(task, len(paths))
    core.reset(paths[:, 0])
    return core.follow(paths[:, 1:])


def run_cmaes(task, know, config: CMAConfig = CMAConfig()) -> dict:
    """Optimise; returns the history per generation, the best path and its metrics."""
    import cma

    promp = know.promp
    shape = promp.mu_w.shape
    es = cma.CMAEvolutionStrategy(
        promp.mu_w.ravel(), config.sigma0, {"popsize": config.popsize, "seed": config.seed + 1, "verbose": -9}
    )
    step, T = task.config.max_step, task.config.episode_steps
    history, env_steps = [], 0
    t0 = time.perf_counter()
    best_w, best_r = promp.mu_w.copy(), -np.inf
    init = episode_returns(task, trajectory_paths(promp, promp.mu_w[None], know.start, step, T))[0]
    for g in range(config.generations):
        xs = np.array(es.ask())
        paths = trajectory_paths(promp, xs.reshape(len(xs), *shape), know.start, step, T)
        r = episode_returns(task, paths)
        env_steps += len(xs) * T
        es.tell(list(xs), list(-r))
        i = int(np.argmax(r))
        if r[i] > best_r:
            best_r, best_w = float(r[i]), xs[i].reshape(shape)
        history.append(
            {"generation": g + 1, "env_steps": env_steps, "best_return": best_r, "mean_return": float(r.mean())}
        )
    best_path = trajectory_paths(promp, best_w[None], know.start, step, T)[0]
    metrics = stroke_metrics(task, best_path)
    return {
        "config": asdict(config),
        "initial_return": float(init),
        "history": history,
        "final": {"start_return": best_r, **metrics, "env_steps": env_steps},
        "best_path": best_path,
        "best_weights": best_w,
        "wall_time_s": time.perf_counter() - t0,
    }


__all__ = ["CMAConfig", "run_cmaes", "trajectory_paths", "episode_returns"]
