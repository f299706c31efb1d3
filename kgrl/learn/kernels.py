r"""Compiled (numba) kernel of sampled-state RL's exploration rollouts (§4.2, eq. 10).

:meth:`kgrl.learn.sampled_rl.SampledRL.rollouts` steps all candidate rollouts of an
iteration together: the candidate action first, then the current sampled policy read from
its lookup field, until the pen stands in the Voronoi cell of a sample point 1..``window``
stages ahead. This kernel runs each rollout to its end in one loop, with the batch core's
per-pen step (:mod:`kgrl.task.kernels`) — the same operations in the same order as the numpy
loop it replaces (kept as the reference, ``backend="numpy"``; tested bit-identical).
"""

from __future__ import annotations

import numpy as np

from kgrl.task import kernels as core_kernels

numba = core_kernels.numba


def _explore(q, first, field, nearest, res, lnx, lny, stage, s0, terminal, gpow, window,
             n_stages, cyclic, guided, max_steps, bound, hx, hy, cell, nx, ny, k, ids, rewards,
             visited, G, tau, hit):
    r"""Run the rollouts; fills ``G`` (discounted rewards, eq. 10's sum), ``tau``, ``hit``
    (guided: the sample point of the later stage reached) and returns the pen-steps taken.

    Args:
        q: ``(2, M)`` start positions (updated to the end positions).
        first: ``(M, 2)`` first actions; ``field``: ``(cells, 2)`` the policy per lookup cell.
        nearest: ``(cells,)`` nearest sample point of each lookup cell (grid ``res``,
            ``lnx`` × ``lny``); ``stage``: ``(n_samples,)``; ``s0``, ``terminal``: ``(M,)``.
        gpow: ``(max_steps,)`` :math:`\gamma_1^t`.
    """
    tx, ty, bx, by = core_kernels._scratch()
    steps = 0
    for p in range(q.shape[1]):
        for t in range(max_steps):
            if t == 0:
                ax, ay = first[p, 0], first[p, 1]
            else:  # PolicyReader.cell_of, then the field's action
                c = min(np.int64(q[1, p] / res), lny - 1) * lnx + min(np.int64(q[0, p] / res), lnx - 1)
                ax, ay = field[c, 0], field[c, 1]
            if k == 2:
                r = core_kernels._pen_k2(q, p, ax, ay, bound, hx, hy, cell, nx, ny, ids, rewards,
                                         visited)
            else:
                r = core_kernels._pen_any(q, p, ax, ay, bound, hx, hy, cell, nx, ny, k, ids,
                                          rewards, visited, tx, ty, bx, by)
            G[p] += gpow[t] * r
            steps += 1
            if guided:
                c = min(np.int64(q[1, p] / res), lny - 1) * lnx + min(np.int64(q[0, p] / res), lnx - 1)
                j = nearest[c]
                d = stage[j] - s0[p]
                ahead = d % n_stages if cyclic else d
                if ahead >= 1 and ahead <= window and not terminal[p]:
                    tau[p], hit[p] = t + 1, j
                    break
    return steps


explore = numba.njit(cache=True, error_model="numpy", nogil=True)(_explore) if numba else None
"""Compiled :func:`_explore` (None without numba)."""


def _combine(w, idx, actions, length, out):
    """:meth:`kgrl.learn.reader.PolicyReader.field` in one pass: ``out[c] = Σ_j w[c, j] ·
    actions[idx[c, j]]`` (summed in order j = 0, 1, …, as numpy's einsum does), renormalised
    to ``length`` when > 0 — the numpy expressions' operations in their order (tested
    bit-identical)."""
    for c in range(w.shape[0]):
        x = w[c, 0] * actions[idx[c, 0], 0]
        y = w[c, 0] * actions[idx[c, 0], 1]
        for j in range(1, w.shape[1]):
            x = x + w[c, j] * actions[idx[c, j], 0]
            y = y + w[c, j] * actions[idx[c, j], 1]
        if length > 0:
            n = np.sqrt(x ** 2 + y ** 2)
            if n > 1e-12:
                f = length / n
                x, y = x * f, y * f
        out[c, 0], out[c, 1] = x, y
    return out


combine = numba.njit(cache=True, error_model="numpy", nogil=True)(_combine) if numba else None
"""Compiled :func:`_combine` (None without numba)."""

__all__ = ["explore", "combine"]
