"""Reading a sampled policy between sample points, through a precomputed lookup grid.

The canvas is covered by a grid of side ``resolution``; for each grid cell the ``k``
nearest sample points (to the cell centre) and their inverse-distance weights are stored
once, so reading the policy for thousands of pens is two gathers and a weighted sum.

* ``k = 1`` — nearest sample point (piecewise-constant, invites zigzag);
* ``k = 4`` (default) — inverse-distance average of the 4 nearest, which closed the flower
  in ~150 steps in the prototype (``../shared/rl-notes.md``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from kgrl.learn.kernels import combine
from kgrl.task import TaskConfig


class PolicyReader:
    """Lookup of sample-point indices and weights for any position on the canvas.

    Attributes:
        idx: ``(n_cells, k)`` int, the k nearest sample points of each lookup cell.
        w: ``(n_cells, k)`` inverse-distance weights, rows sum to 1.
        nearest: ``(n_cells,)`` int, the single nearest sample point (for stage lookups).
    """

    def __init__(self, points: np.ndarray, task_config: TaskConfig, k: int = 4,
                 resolution: float = 2.0, power: float = 1.0):
        self.points = np.asarray(points, dtype=np.float64)
        self.k = int(min(k, len(self.points)))
        self.res = float(resolution)
        self.nx = int(np.ceil(task_config.width / resolution))
        self.ny = int(np.ceil(task_config.height / resolution))
        xs = (np.arange(self.nx) + 0.5) * resolution
        ys = (np.arange(self.ny) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys)
        centers = np.stack([gx.ravel(), gy.ravel()], 1)
        d, i = cKDTree(self.points).query(centers, k=self.k)
        d, i = d.reshape(len(centers), self.k), i.reshape(len(centers), self.k)
        w = 1.0 / np.maximum(d, 1e-6) ** power
        self.idx = i
        self.w = w / w.sum(axis=1, keepdims=True)
        self.nearest = i[:, 0]

    def cell_of(self, pos: np.ndarray) -> np.ndarray:
        """Lookup cell of positions ``(n, 2)`` → ``(n,)``."""
        ix = np.minimum((pos[:, 0] / self.res).astype(np.int64), self.nx - 1)
        iy = np.minimum((pos[:, 1] / self.res).astype(np.int64), self.ny - 1)
        return iy * self.nx + ix

    def nearest_sample(self, pos: np.ndarray) -> np.ndarray:
        """Index of the nearest sample point (of the lookup cell's centre), ``(n,)``."""
        return self.nearest[self.cell_of(pos)]

    def read(self, actions: np.ndarray, pos: np.ndarray, length: float = 0.0) -> np.ndarray:
        """The sampled policy ``actions (n_samples, 2)`` read at ``pos (n, 2)`` → ``(n, 2)``.

        ``length > 0`` renormalises the result to that length: where neighbouring actions
        point different ways their average is shorter than each of them, and a pen reading
        it would slow down (measured: the 200-step flower then no longer closes).
        """
        c = self.cell_of(pos)
        return self._combine(self.w[c], actions[self.idx[c]], length)

    def field(self, actions: np.ndarray, length: float = 0.0, backend: str = "auto") -> np.ndarray:
        """The policy read at every lookup cell, ``(n_cells, 2)``: computed once per policy
        update, then :meth:`read_field` is a single gather per step. ``backend``: 'auto' (the
        compiled :func:`kgrl.learn.kernels.combine` when numba is there, ~9x faster) or
        'numpy' (the reference; the two are tested bit-identical)."""
        if backend not in ("auto", "numpy"):
            raise ValueError(f"backend must be 'auto' or 'numpy', got {backend!r}")
        if backend == "auto" and combine is not None:
            a = np.ascontiguousarray(actions, dtype=np.float64)
            return combine(self.w, self.idx, a, float(length), np.empty((len(self.w), 2)))
        return self._combine(self.w, actions[self.idx], length)

    def read_field(self, field: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Actions ``(n, 2)`` at ``pos`` from a precomputed :meth:`field`."""
        return field[self.cell_of(pos)]

    @staticmethod
    def _combine(w: np.ndarray, a: np.ndarray, length: float) -> np.ndarray:
        out = np.einsum("nk,nkd->nd", w, a)
        if length > 0:
            n = np.sqrt(out[:, 0] ** 2 + out[:, 1] ** 2)[:, None]
            out = np.where(n > 1e-12, out * (length / np.maximum(n, 1e-12)), out)
        return out


class FieldPolicy:
    """A sampled policy read through a :class:`PolicyReader`'s lookup grid, as a policy
    ``pos (n, 2) -> actions (n, 2)``.

    Its :attr:`lookup` lets :func:`kgrl.task.core.rollout` run whole episodes in the compiled
    kernel (the per-iteration evaluation of the RL is then ~20x faster).
    """

    def __init__(self, reader: PolicyReader, actions: np.ndarray, length: float = 0.0):
        self.reader = reader
        self.field = np.ascontiguousarray(reader.field(actions, length))
        self.lookup = (self.field, reader.res, reader.nx, reader.ny)

    def __call__(self, pos: np.ndarray) -> np.ndarray:
        return self.reader.read_field(self.field, pos)


__all__ = ["PolicyReader", "FieldPolicy"]
