"""Reading a sampled policy between sample points, through a precomputed lookup grid.

The canvas is covered by a grid of side ``resolution``; for each grid cell the ``k``
nearest sample points (to the cell centre) and their inverse-distance weights are stored
once, so reading the policy for thousands of pens is two gathers and a weighted sum.

* ``k = 1`` — nearest sample point (piecewise-constant, invites zigzag);
* ``k = 4`` (default) — inverse-distance average of the 4 nearest, which closed the flower
  in ~150 steps in the prototype of this method.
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

    def __init__(
        self, points: np.ndarray, task_config: TaskConfig, k: int = 4, resolution: float = 2.0, power: float = 1.0
    ):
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
        it would slow down, and a stroke would no longer fit its step budget.
        """
        c = self.cell_of(pos)
        return self._combine(self.w[c], actions[self.idx[c]], length)

    def field(self, actions: np.ndarray, length: float = 0.0, backend: str = "auto") -> np.ndarray:
        """The policy read at every lookup cell, ``(n_cells, 2)``: computed once per policy
        update, then :meth:`read_field` is a single gather per step. ``backend``: 'auto' (the
        compiled :func:`kgrl.learn.kernels.combine` when numba is there, ~9x faster) or
        'numpy' (the reference; the two are tested bit-identical)."""
        return _field(self.w, self.idx, actions, length, backend)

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


def _field(w: np.ndarray, idx: np.ndarray, actions: np.ndarray, length: float, backend: str) -> np.ndarray:
    """``Σ_j w[r, j] · actions[idx[r, j]]`` for every row (renormalised to ``length`` > 0): the
    compiled :func:`kgrl.learn.kernels.combine` ('auto') or the numpy reference ('numpy')."""
    if backend not in ("auto", "numpy"):
        raise ValueError(f"backend must be 'auto' or 'numpy', got {backend!r}")
    if backend == "auto" and combine is not None:
        a = np.ascontiguousarray(actions, dtype=np.float64)
        return combine(w, idx, a, float(length), np.empty((len(w), 2)))
    return PolicyReader._combine(w, actions[idx], length)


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


class PhaseReader:
    r"""Reading a sampled policy over the memory state (position, phase).

    Rows ``0..n_cells-1`` are the lookup cells of a far position (no stage of the stroke
    within the tracker's radius): the ``k`` nearest of the states made from the sample points
    themselves (``primary``), as :class:`PolicyReader` reads them. Row ``n_cells + e`` is the
    tracker's entry ``e`` = (cell, stage :math:`j`): the ``k`` nearest, to the cell centre, of
    the states whose stage lies within ``band`` stages of :math:`j` (cyclic for a closed
    stroke) — the pass of the stroke the pen is drawing, not another one that comes close.
    :meth:`kgrl.knowledge.phase.PhaseMap.track` gives every pen its row.

    Attributes:
        idx, w: ``(rows, k)`` states and inverse-distance weights (rows sum to 1).
        nearest: ``(rows,)`` the nearest state of each row (its Q bootstraps a rollout).
    """

    def __init__(
        self,
        states: np.ndarray,
        stage: np.ndarray,
        primary: np.ndarray,
        pmap,
        k: int = 4,
        band: int = 1,
        power: float = 1.0,
    ):
        self.points = np.asarray(states, dtype=np.float64)
        self.stage = np.asarray(stage, dtype=np.int64)
        self.pmap, self.band = pmap, int(band)
        self.res, self.nx, self.ny = pmap.res, pmap.nx, pmap.ny
        self.k = int(min(k, len(self.points)))
        centres = pmap.centres()
        n_cells, E = len(centres), len(pmap.ent_stage)
        idx = np.zeros((n_cells + E, self.k), dtype=np.int64)
        dist = np.ones((n_cells + E, self.k))
        prim = np.flatnonzero(primary)
        d, i = cKDTree(self.points[prim]).query(centres, k=self.k)
        idx[:n_cells] = prim[i.reshape(n_cells, self.k)]
        dist[:n_cells] = d.reshape(n_cells, self.k)
        for j in np.unique(pmap.ent_stage):  # one tree per stage band: ~S small queries
            rows = np.flatnonzero(pmap.ent_stage == j)
            pool = np.flatnonzero(np.abs(pmap.delta(j, self.stage)) <= self.band)
            if len(pool) == 0:  # no state of this pass: read the nearest states of any stage
                pool = prim
            kk = min(self.k, len(pool))
            d, i = cKDTree(self.points[pool]).query(centres[pmap.ent_cell[rows]], k=kk)
            d, i = d.reshape(len(rows), kk), i.reshape(len(rows), kk)
            if kk < self.k:  # pad with the nearest again, at zero weight
                i = np.concatenate([i, np.repeat(i[:, :1], self.k - kk, 1)], 1)
                d = np.concatenate([d, np.full((len(rows), self.k - kk), np.inf)], 1)
            idx[n_cells + rows], dist[n_cells + rows] = pool[i], d
        w = 1.0 / np.maximum(dist, 1e-6) ** power
        self.idx = idx
        self.w = w / w.sum(axis=1, keepdims=True)
        self.nearest = idx[:, 0]

    def rows(self, phase: np.ndarray, pos: np.ndarray, prev: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(phase', row)`` of pens at ``pos`` that had ``phase`` (and were at ``prev``; the
        tracker)."""
        return self.pmap.track(phase, pos, prev)

    def read(self, values: np.ndarray, phase: np.ndarray, pos: np.ndarray, length: float = 0.0) -> np.ndarray:
        """``values (n_states, d)`` read at the tracked rows of ``(phase, pos)``."""
        _, r = self.rows(phase, pos)
        return PolicyReader._combine(self.w[r], values[self.idx[r]], length)

    def field(self, actions: np.ndarray, length: float = 0.0, backend: str = "auto") -> np.ndarray:
        """The policy at every row, ``(rows, 2)`` (:meth:`PolicyReader.field`)."""
        return _field(self.w, self.idx, actions, length, backend)


class PhaseFieldPolicy:
    """A sampled policy over (position, phase) as a table of rows (:class:`PhaseReader`).

    It is not itself a ``policy(pos)``: a drawing carries each pen's phase, so
    :meth:`tracked` makes one for a set of pens from their first phases."""

    def __init__(self, reader: PhaseReader, actions: np.ndarray, length: float = 0.0):
        self.reader, self.pmap = reader, reader.pmap
        self.field = np.ascontiguousarray(reader.field(actions, length))

    def act(
        self, phase: np.ndarray, pos: np.ndarray, prev: np.ndarray | None, walked: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(actions, phase', walked')`` of pens at ``pos`` that had ``phase``, were at
        ``prev`` and had drawn ``walked`` units in it (:meth:`PhaseMap.track`)."""
        new, row, walked = self.pmap.track(phase, pos, prev, walked)
        return self.field[row], new, walked

    def tracked(self, phase0=None) -> Tracked:
        """A ``policy(pos)`` for pens starting with ``phase0`` (an int for all, an array per
        pen, or None: each pen's :meth:`PhaseMap.initial` phase at its first position)."""
        return Tracked(self, phase0)


class Tracked:
    """A phase policy with its pens' phases: ``policy(pos (n, 2)) -> actions (n, 2)``, each
    call one step of the drawing (the tracker moves on). Make a new one per drawing.

    ``inner`` has ``act(phase, pos, prev, walked) -> (actions, phase', walked')`` and ``pmap``
    (``walked``: units drawn since the phase last changed, the tracker's travel rule); when it
    also has a
    ``field`` (a :class:`PhaseFieldPolicy`), :func:`kgrl.task.core.rollout` runs the whole
    drawing in the compiled kernel (:meth:`run`).
    """

    def __init__(self, inner, phase0=None):
        self.inner, self.pmap = inner, inner.pmap
        self.phase0 = phase0
        self.phase = None
        self.walked: np.ndarray | None = None  # units drawn since each phase last changed
        self.prev: np.ndarray | None = None  # the pens' positions at the last call
        self.history: list[np.ndarray] = []

    def _start(self, pos: np.ndarray) -> np.ndarray:
        n = len(pos)
        if self.phase0 is None:
            return self.pmap.initial(pos)
        return np.broadcast_to(np.asarray(self.phase0, dtype=np.int64), (n,)).copy()

    def __call__(self, pos: np.ndarray) -> np.ndarray:
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        if self.phase is None:
            self.phase = self._start(pos)
            self.walked = self.pmap.walked_at(self.phase, pos)
        prev = self.prev if self.prev is not None and len(self.prev) == len(pos) else None
        a, self.phase, self.walked = self.inner.act(self.phase, pos, prev, self.walked)
        self.prev = pos.copy()
        self.history.append(self.phase.copy())
        return a

    def peek(self, pos: np.ndarray) -> np.ndarray:
        """The actions at ``pos`` without moving the tracker on (a preview)."""
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        if self.phase is None:
            phase = self._start(pos)
            walked = self.pmap.walked_at(phase, pos)
        else:
            phase = np.broadcast_to(self.phase, (len(pos),))
            walked = np.broadcast_to(self.walked, (len(pos),))
        prev = self.prev if self.prev is not None and len(self.prev) == len(pos) else None
        return self.inner.act(phase, pos, prev, walked)[0]

    def run(self, core, steps: int, record: bool):
        """The whole drawing of ``core``'s pens in the compiled kernel, or None when it cannot
        (no table, or the numpy backend): ``(rewards (n, steps), paths, phases (n, steps))``."""
        from kgrl.learn.kernels import rollout_phase

        field = getattr(self.inner, "field", None)
        if field is None or rollout_phase is None or core.backend != "numba" or self.phase is not None:
            return None
        n = core.n
        rew = np.empty((n, steps))
        paths = np.empty((n, steps + 1, 2) if record else (0, 0, 2))
        phases = np.empty((n, steps), dtype=np.int64)
        phase0 = np.ascontiguousarray(self._start(core.pos.copy()))
        walked0 = self.pmap.walked_at(phase0, core.pos.copy())
        walked = walked0.copy()
        q, grid = core.kernel_state()
        pm = self.pmap
        rollout_phase(q, field, pm.tables(), phase0, walked0, int(steps), grid, rew, paths, phases, walked, record)
        self.phase = phases[:, -1].copy() if steps else phase0
        self.walked = walked
        if steps:
            self.prev = paths[:, -2].copy() if record else None
        self.history = list(phases.T.copy())
        return rew, paths, phases


__all__ = ["PolicyReader", "FieldPolicy", "PhaseReader", "PhaseFieldPolicy", "Tracked"]
