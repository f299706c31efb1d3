r"""Compiled (numba) kernel of sampled-state RL's exploration rollouts (§4.2, eq. 10).

:meth:`kgrl.learn.sampled_rl.SampledRL.rollouts` steps all candidate rollouts of an
iteration together: the candidate action first, then the current sampled policy read from
its lookup field, until the pen stands in the Voronoi cell of a sample point 1..``window``
stages ahead. This kernel runs each rollout to its end in one loop, with the batch core's
per-pen step (:mod:`kgrl.task.kernels`) — the same operations in the same order as the numpy
loop it replaces (kept as the reference, ``backend="numpy"``; tested bit-identical).
"""

from __future__ import annotations

import threading
from typing import NamedTuple

import numpy as np

from kgrl.learn.threads import free_cores
from kgrl.task import kernels as core_kernels

numba = core_kernels.numba


class Lookup(NamedTuple):
    """The policy read from its lookup field: ``field[c]`` the action of lookup cell ``c``
    (side ``res``, ``lnx`` × ``lny`` cells; with the phase state a tracker row), ``nearest[c]``
    the sample point it reads nearest."""

    field: np.ndarray  # (cells, 2) float64
    nearest: np.ndarray  # (cells,) int
    res: float
    lnx: int
    lny: int


class Rollouts(NamedTuple):
    """An iteration's exploration rollouts, one entry each: their first actions and start
    states, and what the kernels write (discounted return, steps, state reached)."""

    first: np.ndarray  # (M, 2) first actions
    s0: np.ndarray  # (M,) start states' stages
    terminal: np.ndarray  # (M,) bool: the start is in the last stage of an open stroke
    G: np.ndarray  # (M,) float64, eq. 10's discounted rewards (written)
    tau: np.ndarray  # (M,) int64, steps to the later stage (written)
    hit: np.ndarray  # (M,) int, the sample point of the later stage reached, -1 none (written)


def _explore(start, stride, q, lk, ro, stage, gpow, window, n_stages, cyclic, guided, max_steps, g):
    r"""Run the rollouts ``start, start + stride, …`` of ``ro`` (:class:`Rollouts`): the first
    action, then the policy of :class:`Lookup` ``lk``, with the batch core's per-pen step on
    ``g`` (:class:`kgrl.task.kernels.PenGrid`); fills ``ro.G`` (eq. 10's sum), ``ro.tau``,
    ``ro.hit`` (guided: the sample point of the later stage reached) and returns the
    pen-steps taken. Rollouts share nothing (each pen has its own row of the one-time
    memory), so threads may run interleaved ones at once (:func:`run_split`).

    Args:
        q: ``(2, M)`` start positions (updated to the end positions).
        stage: ``(n_samples,)`` each sample point's stage.
        gpow: ``(max_steps,)`` :math:`\gamma_1^t`.
    """
    tx, ty, bx, by = core_kernels._scratch()
    field, nearest, res, lnx, lny = lk.field, lk.nearest, lk.res, lk.lnx, lk.lny
    steps = 0
    for p in range(start, q.shape[1], stride):
        for t in range(max_steps):
            if t == 0:
                ax, ay = ro.first[p, 0], ro.first[p, 1]
            else:  # PolicyReader.cell_of, then the field's action
                c = min(np.int64(q[1, p] / res), lny - 1) * lnx + min(np.int64(q[0, p] / res), lnx - 1)
                ax, ay = field[c, 0], field[c, 1]
            r = core_kernels._pen(q, p, ax, ay, g, tx, ty, bx, by)
            ro.G[p] += gpow[t] * r
            steps += 1
            if guided:
                c = min(np.int64(q[1, p] / res), lny - 1) * lnx + min(np.int64(q[0, p] / res), lnx - 1)
                j = nearest[c]
                d = stage[j] - ro.s0[p]
                ahead = d % n_stages if cyclic else d
                if ahead >= 1 and ahead <= window and not ro.terminal[p]:
                    ro.tau[p], ro.hit[p] = t + 1, j
                    break
    return steps


explore = numba.njit(cache=core_kernels.CACHE, error_model="numpy", nogil=True)(_explore) if numba else None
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
            n = np.sqrt(x**2 + y**2)
            if n > 1e-12:
                f = length / n
                x, y = x * f, y * f
        out[c, 0], out[c, 1] = x, y
    return out


combine = numba.njit(cache=core_kernels.CACHE, error_model="numpy", nogil=True)(_combine) if numba else None
"""Compiled :func:`_combine` (None without numba)."""


def _track(phase, walked, x, y, px, py, tb):
    """:meth:`kgrl.knowledge.phase.PhaseMap.track` for one pen at ``(x, y)`` that was at
    ``(px, py)`` and had drawn ``walked`` units in its phase, on the tracker's tables ``tb``
    (:class:`kgrl.knowledge.phase.TrackerTables`): ``(phase', row, walked')`` — the same
    comparisons in the same order (first minimum of ``d + heading·against +
    PENALTY·outside``)."""
    res, lnx, lny, ent, n_stages = tb.res, tb.lnx, tb.lny, tb.ent, tb.n_stages
    c = min(np.int64(y / res), lny - 1) * lnx + min(np.int64(x / res), lnx - 1)
    best, best_cost = -1, np.inf
    mx, my = x - px, y - py
    mn = np.sqrt(mx * mx + my * my)
    moved = tb.heading > 0 and mn > 1e-9
    if moved:
        mx, my = mx / mn, my / mn
    half = n_stages // 2
    for m in range(ent.shape[1]):
        e = ent[c, m]
        if e < 0:
            break
        d = tb.ent_stage[e] - phase
        if tb.cyclic:
            d = (d + half) % n_stages - half
        cost = tb.ent_dist[e]
        # in the window, and never a step back from the first stage round to the last
        outside = d < -tb.back or d > tb.ahead or (d < 0 and tb.ent_stage[e] > phase)
        if not outside and tb.travel > 0 and d > 0:  # the stages it would move past
            span = 0.0
            for i in range(d):
                span += tb.stage_len[(phase + i) % n_stages]
            outside = walked < tb.travel * span
        if outside:
            cost = cost + PENALTY
        if moved:
            cost = cost + tb.heading * (0.5 * (1.0 - (mx * tb.ent_dir[e, 0] + my * tb.ent_dir[e, 1])))
        if cost < best_cost:
            best, best_cost = e, cost
    new, row = tb.far_stage[c], c
    if best >= 0:
        new, row = tb.ent_stage[best], lnx * lny + best
    return new, row, (walked + mn if new == phase else 0.0)


def _explore_phase(start, stride, q, field, nearest, tb, ro, w0, gpow, window, max_steps, g):
    r""":func:`_explore` over the memory state: each rollout of ``ro`` starts with its state's
    phase ``ro.s0`` (and ``w0`` units of it drawn); after every move the tracker
    (:func:`_track`, tables ``tb``) gives the pen its phase and the row of ``field`` it reads
    next; the rollout succeeds when the phase is 1..``window`` stages ahead of ``s0``
    (``hit``: the row's ``nearest`` state). Returns the pen-steps taken (of the rollouts
    ``start, start + stride, …``, as :func:`_explore`)."""
    tx, ty, bx, by = core_kernels._scratch()
    n_stages, cyclic = tb.n_stages, tb.cyclic
    steps = 0
    for p in range(start, q.shape[1], stride):
        ph = ro.s0[p]
        w = w0[p]
        row = 0
        for t in range(max_steps):
            if t == 0:
                ax, ay = ro.first[p, 0], ro.first[p, 1]
            else:
                ax, ay = field[row, 0], field[row, 1]
            px, py = q[0, p], q[1, p]
            r = core_kernels._pen(q, p, ax, ay, g, tx, ty, bx, by)
            ro.G[p] += gpow[t] * r
            steps += 1
            ph, row, w = track(ph, w, q[0, p], q[1, p], px, py, tb)
            d = ph - ro.s0[p]
            ahead_s = d % n_stages if cyclic else d
            if ahead_s >= 1 and ahead_s <= window and not ro.terminal[p]:
                ro.tau[p], ro.hit[p] = t + 1, nearest[row]
                break
    return steps


def _rollout_phase(q, field, tb, phase0, walked0, steps, g, rew, paths, phases, walked, record):
    """Whole drawings of a phase policy: at each step the tracker (tables ``tb``) updates the
    pen's phase at its position (and its last move) and the pen takes its row's action of
    ``field`` (:class:`kgrl.learn.reader.Tracked`); ``walked`` gets each pen's travel at the
    end."""
    tx, ty, bx, by = core_kernels._scratch()
    for p in range(q.shape[1]):
        ph = phase0[p]
        w = walked0[p]
        px, py = q[0, p], q[1, p]
        if record:
            paths[p, 0, 0], paths[p, 0, 1] = q[0, p], q[1, p]
        for t in range(steps):
            ph, row, w = track(ph, w, q[0, p], q[1, p], px, py, tb)
            px, py = q[0, p], q[1, p]
            phases[p, t] = ph
            rew[p, t] = core_kernels._pen(q, p, field[row, 0], field[row, 1], g, tx, ty, bx, by)
            if record:
                paths[p, t + 1, 0], paths[p, t + 1, 1] = q[0, p], q[1, p]
        walked[p] = w


PENALTY = 1e9  # kgrl.knowledge.phase.PENALTY (tested equal)
_jit = (lambda f: numba.njit(cache=core_kernels.CACHE, error_model="numpy", nogil=True)(f)) if numba else None
track = _jit(_track) if numba else None
"""Compiled :func:`_track` (None without numba)."""
explore_phase = _jit(_explore_phase) if numba else None
"""Compiled :func:`_explore_phase` (None without numba)."""
rollout_phase = _jit(_rollout_phase) if numba else None
"""Compiled :func:`_rollout_phase` (None without numba)."""


def run_split(kernel, *args) -> int:
    """``kernel(i, n, *args)`` for ``i = 0 … n-1`` at once, ``n`` =
    :func:`kgrl.learn.threads.cores`: thread ``i`` runs the rollouts ``i, i + n, …`` (the
    compiled kernels release the GIL; interleaved, so long and short rollouts share out
    evenly), the calling thread the first share. Returns the pen-steps of all. The rollouts
    share nothing, so the result is the same for every ``n`` (tested bit-identical)."""
    n = free_cores()
    if n <= 1:
        return int(kernel(0, 1, *args))
    steps, errors = [0] * n, []

    def work(i: int) -> None:
        try:
            steps[i] = kernel(i, n, *args)
        except BaseException as e:  # re-raised on the calling thread
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,), daemon=True) for i in range(1, n)]
    for t in threads:
        t.start()
    work(0)
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return int(sum(steps))


__all__ = ["Lookup", "Rollouts", "explore", "combine", "track", "explore_phase", "rollout_phase", "run_split"]
