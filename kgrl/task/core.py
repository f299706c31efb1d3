r"""The vectorised batch core: thousands of pens stepping at once with one-time rewards.

Same reward semantics as :class:`kgrl.task.env.FlowerDrawEnv` (a test checks they agree):

1. an action :math:`a` is clipped to length ``max_step``: :math:`a \leftarrow a\,\min(1,
   L/\|a\|)`;
2. the pen moves to :math:`\mathrm{clip}(p + a)` inside the canvas (border: clip, so the
   drawn segment never leaves the canvas and nothing outside is ever rewarded);
3. the step earns the reward of every cell its segment passes through
   (:mod:`kgrl.task.grid`) that this pen has not been paid for earlier in its episode.

Each pen carries its own one-time memory: a ``(n_pens, n_rewarded)`` boolean array over the
cells that pay anything (cells of reward 0 need no memory), ~6 k columns for the flower.
"""

from __future__ import annotations

import numpy as np

from kgrl.errors import ConfigError
from kgrl.task import kernels
from kgrl.task.grid import max_crossings, segment_cells_t
from kgrl.task.policy import for_drawing
from kgrl.task.reward import Task

BACKENDS = ("numba", "numpy")
"""``numba``: the compiled kernel (:mod:`kgrl.task.kernels`, default); ``numpy``: the
vectorised reference implementation — bit-identical results (tested)."""


def default_backend() -> str:
    """``KGRL_CORE_BACKEND`` if set, else numba when it is installed, else numpy."""
    import os

    b = os.environ.get("KGRL_CORE_BACKEND")
    if b:
        if b not in BACKENDS:
            raise ConfigError(f"KGRL_CORE_BACKEND must be one of {BACKENDS}, got {b!r}")
        return b
    return "numba" if kernels.AVAILABLE else "numpy"


SHRINK = 1.0 - 1e-9
"""Actions are clipped to length ``max_step * SHRINK``: strictly below the bound, so one axis
of a step never crosses more than ``ceil(max_step / cell)`` grid lines (:mod:`kgrl.task.grid`)."""


def clip_actions(actions: np.ndarray, max_step: float) -> np.ndarray:
    """Scale each action ``(..., 2)`` down to length ``max_step`` (times :data:`SHRINK`)."""
    a = np.asarray(actions, dtype=np.float64)
    bound = max_step * SHRINK
    norm = np.sqrt(a[..., 0] ** 2 + a[..., 1] ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(norm > bound, bound / norm, 1.0)
    return a * scale[..., None]


def move(task: Task, pos: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """End points ``(n, 2)`` of the clipped actions from ``pos``, clipped to the canvas."""
    cfg = task.config
    return np.clip(pos + clip_actions(actions, cfg.max_step), 0.0, [cfg.width, cfg.height])


class BatchCore:
    """``n`` independent pens on one task.

    Positions are kept as ``(2, n)`` (row 0 = x, row 1 = y) so every vector operation runs
    on contiguous rows; :attr:`pos` shows them as the usual ``(n, 2)``.

    Attributes:
        visited: ``(n, n_rewarded)`` bool, the cells each pen has been paid for.
    """

    def __init__(self, task: Task, n: int, backend: str | None = None):
        self.task = task
        self.n = int(n)
        self.backend = default_backend() if backend is None else backend
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.backend == "numba" and not kernels.AVAILABLE:
            raise ConfigError("backend 'numba' needs numba (pip install numba); use 'numpy'")
        cfg = task.config
        self._k = max_crossings(cfg.max_step, cfg.cell)
        if self.backend == "numba" and self._k > kernels.MAX_K:
            raise ConfigError(
                f"max_step / cell = {cfg.max_step / cfg.cell:g} exceeds the numba "
                f"kernel's {kernels.MAX_K} crossings per axis; use backend 'numpy'"
            )
        # reward id of each cell; indices >= nx*ny are unused slots -> -1 (no reward)
        self._ids = np.concatenate([task.reward_ids, np.full(task.reward_ids.size, -1)]).astype(np.int32)
        self._grid = (cfg.cell, cfg.nx, cfg.ny, cfg.max_step)
        self._hi = np.array([[cfg.width], [cfg.height]])
        self._bound = cfg.max_step * SHRINK
        self._q = np.zeros((2, self.n))
        R = task.rewards.size
        if self.backend == "numba":  # one bit per cell: 8x less memory to clear and to miss
            self._memory = np.zeros((self.n, (R + 7) // 8), dtype=np.uint8)
        else:
            self._memory = np.zeros((self.n, R), dtype=bool)
        self._dirty = False  # fresh np.zeros pages need no clearing (saves a ~70 MB memset)

    @property
    def visited(self) -> np.ndarray:
        """``(n, n_rewarded)`` bool: the cells each pen has been paid for (a copy for the
        numba backend, which keeps them as bits)."""
        if self.backend == "numba":
            R = self.task.rewards.size
            return np.unpackbits(self._memory, axis=1, count=R, bitorder="little").view(bool)
        return self._memory

    @property
    def pos(self) -> np.ndarray:
        """``(n, 2)`` pen positions in units (a view)."""
        return self._q.T

    def reset(self, starts: np.ndarray, memory: np.ndarray | None = None) -> None:
        """Put the pens at ``starts`` ``(n, 2)`` and forget every reward — or, with
        ``memory`` (:meth:`memory_of` of an ``(n, n_rewarded)`` bool), start each pen as if it
        had already been paid for those cells (a drawing already under way)."""
        starts = np.asarray(starts, dtype=np.float64)
        if starts.shape != (self.n, 2):
            raise ValueError(f"starts must have shape ({self.n}, 2), got {starts.shape}")
        self._q = np.ascontiguousarray(np.clip(starts.T, 0.0, self._hi))  # (2, n), own memory
        if memory is not None:
            if memory.shape != self._memory.shape or memory.dtype != self._memory.dtype:
                raise ValueError(
                    f"memory must be {self._memory.dtype} {self._memory.shape} "
                    f"(memory_of), got {memory.dtype} {memory.shape}"
                )
            self._memory[:] = memory
            self._dirty = True
        elif self._dirty:
            self._memory[:] = 0
            self._dirty = False

    def memory_of(self, paid: np.ndarray) -> np.ndarray:
        """``paid (k, n_rewarded)`` bool in this core's layout of the one-time memory (bits
        for the numba backend), for :meth:`reset`."""
        paid = np.asarray(paid, dtype=bool)
        if self.backend == "numba":
            return np.packbits(paid, axis=1, bitorder="little")
        return paid.copy()

    def step(self, actions: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """Move pens and collect one-time rewards.

        Args:
            actions: ``(n, 2)``, or ``(len(idx), 2)`` when ``idx`` is given.
            idx: optional int indices of the pens to move; the others stay put.

        Returns:
            rewards ``(n,)`` or ``(len(idx),)``.
        """
        self._dirty = True
        a = np.ascontiguousarray(np.asarray(actions, dtype=np.float64).T)  # (2, m)
        if self.backend == "numba":
            out = np.empty(a.shape[1])
            sel = np.zeros(0, np.int64) if idx is None else np.ascontiguousarray(idx, dtype=np.int64)
            if idx is None and a.shape[1] != self.n:
                raise ValueError(f"actions must have shape ({self.n}, 2), got {actions.shape}")
            q, grid = self.kernel_state()
            kernels.step(q, a, sel, idx is not None, grid, out)
            return out
        q0 = self._q if idx is None else self._q[:, idx]
        norm = np.sqrt(a[0] * a[0] + a[1] * a[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.minimum(1.0, self._bound / norm)  # = clip_actions, in this layout
        q1 = q0 + a * scale
        np.clip(q1, 0.0, self._hi, out=q1)
        rewards = self._collect(q0, q1, idx)
        if idx is None:
            self._q = q1
        else:
            self._q[:, idx] = q1
        return rewards

    def _collect(self, q0: np.ndarray, q1: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        cell, nx, ny, max_len = self._grid
        cells = segment_cells_t(q0, q1, cell, nx, ny, max_len)
        ids = self._ids[cells]  # (slots, m)
        c_i, r_i = np.nonzero(ids >= 0)
        rid = ids[c_i, r_i]
        pen = r_i if idx is None else idx[r_i]
        new = ~self._memory[pen, rid]
        self._memory[pen, rid] = True  # cells within one segment are distinct
        return np.bincount(r_i, weights=self.task.rewards[rid] * new, minlength=q0.shape[1])

    def follow(self, paths: np.ndarray) -> np.ndarray:
        """Send each pen along ``paths (n, T, 2)``: at step ``t`` the action is ``paths[:, t]``
        minus the pen's position (clipped as every action is). Returns each pen's summed
        rewards ``(n,)`` — :meth:`step` once per step, in one compiled call with numba."""
        paths = np.asarray(paths, dtype=np.float64)
        if paths.ndim != 3 or paths.shape[0] != self.n or paths.shape[2] != 2:
            raise ValueError(f"paths must have shape ({self.n}, T, 2), got {paths.shape}")
        if self.backend == "numba":
            total = np.empty(self.n)
            q, grid = self.kernel_state()
            kernels.follow(q, np.ascontiguousarray(paths), grid, total)
            return total
        total = np.zeros(self.n)
        for t in range(paths.shape[1]):
            total += self.step(paths[:, t] - self.pos)
        return total

    def kernel_state(self) -> tuple:
        """``(q, grid)`` for a compiled kernel (numba backend): the ``(2, n)`` positions it
        moves in place, and the :class:`kgrl.task.kernels.PenGrid` every kernel of
        :mod:`kgrl.task.kernels` reads. The one-time memory counts as touched from here on."""
        self._dirty = True
        cfg = self.task.config
        return self._q, kernels.PenGrid(
            bound=float(self._bound),
            hx=float(cfg.width),
            hy=float(cfg.height),
            cell=float(cfg.cell),
            nx=int(cfg.nx),
            ny=int(cfg.ny),
            k=int(self._k),
            ids=self._ids,
            rewards=self.task.rewards,
            visited=self._memory,
        )

    def run_field(
        self,
        field: np.ndarray,
        resolution: float,
        nx: int,
        ny: int,
        steps: int,
        record: bool = True,
        coverage: bool = True,
    ) -> dict:
        """:func:`rollout` of a lookup-table policy from the current positions, in the kernel."""
        rew = np.empty((self.n, steps))
        paths = np.empty((self.n, steps + 1, 2) if record else (0, 0, 2))
        q, grid = self.kernel_state()
        kernels.rollout_field(
            q,
            np.ascontiguousarray(field, dtype=np.float64),
            float(resolution),
            int(nx),
            int(ny),
            int(steps),
            grid,
            rew,
            paths,
            record,
        )
        return self.result(rew, paths, record, coverage)

    def result(self, rew: np.ndarray, paths: np.ndarray, record: bool, coverage: bool) -> dict:
        """:func:`rollout`'s dict from the episodes' rewards ``(n, steps)`` and paths."""
        out = {"returns": rew.sum(axis=1)}
        if coverage:
            out["coverage"] = self.coverage()
        if record:
            out["paths"], out["rewards"] = paths, rew
        return out

    def coverage(self) -> np.ndarray:
        """Fraction of the standard trajectory each pen has drawn, ``(n,)`` (:meth:`Task.coverage_of`)."""
        return self.task.coverage_of(self.visited)


def first_paid(task: Task, path: np.ndarray) -> np.ndarray:
    """``(n_rewarded,)`` the step at which a drawing along ``path (steps + 1, 2)`` is first paid
    for each rewarded cell (step ``t`` moves ``path[t] -> path[t + 1]``; inf: never) — the
    cells the batch core pays, in one vectorised pass over the segments."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    out = np.full(task.rewards.size, np.inf)
    if len(path) < 2:
        return out
    cfg = task.config
    cells = segment_cells_t(
        np.ascontiguousarray(path[:-1].T), np.ascontiguousarray(path[1:].T), cfg.cell, cfg.nx, cfg.ny, cfg.max_step
    )  # (slots, steps)
    ids = np.concatenate([task.reward_ids, np.full(task.reward_ids.size, -1)])[cells]
    slot, step = np.nonzero(ids >= 0)
    np.minimum.at(out, ids[slot, step], step.astype(np.float64))
    return out


def rollout(
    task: Task,
    starts: np.ndarray,
    policy,
    steps: int | None = None,
    record: bool = True,
    coverage: bool = True,
    phase0=None,
) -> dict:
    """Run ``policy(pos (n,2)) -> actions (n,2)`` from ``starts`` for ``steps`` steps.

    A policy that is a lookup table over a regular grid (:class:`kgrl.learn.reader.FieldPolicy`)
    says so with an attribute ``lookup = (field (cells, 2), resolution, nx, ny)``: the whole
    rollout then runs in the compiled kernel (:func:`kgrl.task.kernels.rollout_field`), with
    the same results as stepping it from Python. A policy with memory
    (:class:`kgrl.learn.reader.Tracked`) is called once per step and may run the whole
    drawing itself (its ``run(core, steps, record)``, the compiled kernel); a policy with a
    ``tracked(phase0)`` method gets a new tracker for this call, its pens starting with
    ``phase0`` (None: the phase of where each pen starts).

    Returns a dict with ``returns (n,)``, ``coverage (n,)`` (if ``coverage``) and, if
    ``record``, ``paths (n, steps+1, 2)`` and ``rewards (n, steps)``.
    """
    steps = task.config.episode_steps if steps is None else int(steps)
    policy = for_drawing(policy, phase0)  # a policy with memory: a tracker per drawing
    core = BatchCore(task, len(starts))
    core.reset(starts)
    lookup = getattr(policy, "lookup", None)
    if lookup is not None and core.backend == "numba":
        return core.run_field(*lookup, steps, record, coverage)
    ran = policy.run(core, steps, record) if hasattr(policy, "run") else None
    if ran is not None:  # a policy with memory that runs its own compiled drawing
        return core.result(ran[0], ran[1], record, coverage)
    paths = [core.pos.copy()]
    rewards = []
    for _ in range(steps):
        rewards.append(core.step(policy(core.pos)))
        if record:
            paths.append(core.pos.copy())
    rew = np.stack(rewards, axis=1)
    out = {"returns": rew.sum(axis=1)}
    if coverage:
        out["coverage"] = core.coverage()
    if record:
        out["paths"] = np.stack(paths, axis=1)
        out["rewards"] = rew
    return out


__all__ = ["BatchCore", "clip_actions", "move", "rollout", "first_paid", "BACKENDS", "default_backend"]
