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

import numpy as np

from kgrl.learn.threads import cores
from kgrl.task import kernels as core_kernels

numba = core_kernels.numba


def _explore(
    start,
    stride,
    q,
    first,
    field,
    nearest,
    res,
    lnx,
    lny,
    stage,
    s0,
    terminal,
    gpow,
    window,
    n_stages,
    cyclic,
    guided,
    max_steps,
    bound,
    hx,
    hy,
    cell,
    nx,
    ny,
    k,
    ids,
    rewards,
    visited,
    G,
    tau,
    hit,
):
    r"""Run the rollouts ``start, start + stride, …``; fills ``G`` (discounted rewards, eq.
    10's sum), ``tau``, ``hit`` (guided: the sample point of the later stage reached) and
    returns the pen-steps taken. Rollouts share nothing (each pen has its own row of the
    one-time memory), so threads may run interleaved ones at once (:func:`run_split`).

    Args:
        q: ``(2, M)`` start positions (updated to the end positions).
        first: ``(M, 2)`` first actions; ``field``: ``(cells, 2)`` the policy per lookup cell.
        nearest: ``(cells,)`` nearest sample point of each lookup cell (grid ``res``,
            ``lnx`` × ``lny``); ``stage``: ``(n_samples,)``; ``s0``, ``terminal``: ``(M,)``.
        gpow: ``(max_steps,)`` :math:`\gamma_1^t`.
    """
    tx, ty, bx, by = core_kernels._scratch()
    steps = 0
    for p in range(start, q.shape[1], stride):
        for t in range(max_steps):
            if t == 0:
                ax, ay = first[p, 0], first[p, 1]
            else:  # PolicyReader.cell_of, then the field's action
                c = min(np.int64(q[1, p] / res), lny - 1) * lnx + min(np.int64(q[0, p] / res), lnx - 1)
                ax, ay = field[c, 0], field[c, 1]
            r = core_kernels._pen(q, p, ax, ay, bound, hx, hy, cell, nx, ny, k, ids, rewards, visited, tx, ty, bx, by)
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


def _track(
    phase,
    walked,
    x,
    y,
    px,
    py,
    res,
    lnx,
    lny,
    ent,
    ent_stage,
    ent_dist,
    far_stage,
    n_stages,
    cyclic,
    ahead,
    back,
    ent_dir,
    heading,
    stage_len,
    travel,
):
    """:meth:`kgrl.knowledge.phase.PhaseMap.track` for one pen at ``(x, y)`` that was at
    ``(px, py)`` and had drawn ``walked`` units in its phase: ``(phase', row, walked')`` — the
    same comparisons in the same order (first minimum of ``d + heading·against +
    PENALTY·outside``)."""
    c = min(np.int64(y / res), lny - 1) * lnx + min(np.int64(x / res), lnx - 1)
    best, best_cost = -1, np.inf
    mx, my = x - px, y - py
    mn = np.sqrt(mx * mx + my * my)
    moved = heading > 0 and mn > 1e-9
    if moved:
        mx, my = mx / mn, my / mn
    half = n_stages // 2
    for m in range(ent.shape[1]):
        e = ent[c, m]
        if e < 0:
            break
        d = ent_stage[e] - phase
        if cyclic:
            d = (d + half) % n_stages - half
        cost = ent_dist[e]
        # in the window, and never a step back from the first stage round to the last
        outside = d < -back or d > ahead or (d < 0 and ent_stage[e] > phase)
        if not outside and travel > 0 and d > 0:  # the stages it would move past
            span = 0.0
            for i in range(d):
                span += stage_len[(phase + i) % n_stages]
            outside = walked < travel * span
        if outside:
            cost = cost + PENALTY
        if moved:
            cost = cost + heading * (0.5 * (1.0 - (mx * ent_dir[e, 0] + my * ent_dir[e, 1])))
        if cost < best_cost:
            best, best_cost = e, cost
    new, row = far_stage[c], c
    if best >= 0:
        new, row = ent_stage[best], lnx * lny + best
    return new, row, (walked + mn if new == phase else 0.0)


def _explore_phase(
    start,
    stride,
    q,
    first,
    field,
    nearest,
    res,
    lnx,
    lny,
    ent,
    ent_stage,
    ent_dist,
    far_stage,
    n_stages,
    cyclic,
    ahead,
    back,
    ent_dir,
    heading,
    stage_len,
    travel,
    s0,
    w0,
    terminal,
    gpow,
    window,
    max_steps,
    bound,
    hx,
    hy,
    cell,
    nx,
    ny,
    k,
    ids,
    rewards,
    visited,
    G,
    tau,
    hit,
):
    r""":func:`_explore` over the memory state: each rollout starts with its state's phase
    ``s0`` (and ``w0`` units of it drawn); after every move the tracker (:func:`_track`) gives
    the pen its phase and the row it reads next; the rollout succeeds when the phase is
    1..``window`` stages ahead of ``s0`` (``hit``: the row's nearest state). Returns the
    pen-steps taken (of the rollouts ``start, start + stride, …``, as :func:`_explore`)."""
    tx, ty, bx, by = core_kernels._scratch()
    steps = 0
    for p in range(start, q.shape[1], stride):
        ph = s0[p]
        w = w0[p]
        row = 0
        for t in range(max_steps):
            if t == 0:
                ax, ay = first[p, 0], first[p, 1]
            else:
                ax, ay = field[row, 0], field[row, 1]
            px, py = q[0, p], q[1, p]
            r = core_kernels._pen(q, p, ax, ay, bound, hx, hy, cell, nx, ny, k, ids, rewards, visited, tx, ty, bx, by)
            G[p] += gpow[t] * r
            steps += 1
            ph, row, w = track(
                ph,
                w,
                q[0, p],
                q[1, p],
                px,
                py,
                res,
                lnx,
                lny,
                ent,
                ent_stage,
                ent_dist,
                far_stage,
                n_stages,
                cyclic,
                ahead,
                back,
                ent_dir,
                heading,
                stage_len,
                travel,
            )
            d = ph - s0[p]
            ahead_s = d % n_stages if cyclic else d
            if ahead_s >= 1 and ahead_s <= window and not terminal[p]:
                tau[p], hit[p] = t + 1, nearest[row]
                break
    return steps


def _rollout_phase(
    q,
    field,
    res,
    lnx,
    lny,
    ent,
    ent_stage,
    ent_dist,
    far_stage,
    n_stages,
    cyclic,
    ahead,
    back,
    ent_dir,
    heading,
    stage_len,
    travel,
    phase0,
    walked0,
    steps,
    bound,
    hx,
    hy,
    cell,
    nx,
    ny,
    k,
    ids,
    rewards,
    visited,
    rew,
    paths,
    phases,
    walked,
    record,
):
    """Whole drawings of a phase policy: at each step the tracker updates the pen's phase at
    its position (and its last move) and the pen takes its row's action
    (:class:`kgrl.learn.reader.Tracked`); ``walked`` gets each pen's travel at the end."""
    tx, ty, bx, by = core_kernels._scratch()
    for p in range(q.shape[1]):
        ph = phase0[p]
        w = walked0[p]
        px, py = q[0, p], q[1, p]
        if record:
            paths[p, 0, 0], paths[p, 0, 1] = q[0, p], q[1, p]
        for t in range(steps):
            ph, row, w = track(
                ph,
                w,
                q[0, p],
                q[1, p],
                px,
                py,
                res,
                lnx,
                lny,
                ent,
                ent_stage,
                ent_dist,
                far_stage,
                n_stages,
                cyclic,
                ahead,
                back,
                ent_dir,
                heading,
                stage_len,
                travel,
            )
            px, py = q[0, p], q[1, p]
            phases[p, t] = ph
            rew[p, t] = core_kernels._pen(
                q,
                p,
                field[row, 0],
                field[row, 1],
                bound,
                hx,
                hy,
                cell,
                nx,
                ny,
                k,
                ids,
                rewards,
                visited,
                tx,
                ty,
                bx,
                by,
            )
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
    n = cores()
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


__all__ = ["explore", "combine", "track", "explore_phase", "rollout_phase", "run_split"]
