r"""Compiled (numba) kernels of the batch core's step: move, traverse cells, pay once.

One loop over pens does, per pen, what :meth:`kgrl.task.core.BatchCore.step` does with numpy
over all pens at once — the same floating-point operations in the same order, so the
results are bit-identical to the numpy implementation (kept as the reference and the tests'
oracle, ``BatchCore(..., backend="numpy")``):

1. clip the action's length, :math:`a \leftarrow a \min(1, L/\|a\|)`, move, clip to the canvas;
2. the cells the segment passes through, with :func:`kgrl.task.grid.segment_cells_t`'s
   crossing times and slot order (start cell, x crossings, y crossings); a slot without a
   crossing points into the upper half of the reward-id table, which pays nothing;
3. every rewarded cell not yet paid for this pen is marked and its reward added — in slot
   order, from 0.0, as ``np.bincount`` sums. The one-time memory is one *bit* per pen and
   rewarded cell (8× less memory to clear and to miss in cache than numpy's bools).

Why kernels: the numpy version makes ~60 passes over (slots × pens) temporaries per step.
Slots are computed without branches (a data-dependent branch per slot mispredicts half the
time); only "is this cell rewarded" branches, which is rare away from the stroke. The
common grid (``max_step / cell = 2`` crossings per axis) has its own unrolled kernel.
Speeds: ``scripts/bench_core.py``. Actions must be finite (the env and learners ensure it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


def _writable(folder) -> bool:
    """Whether a file can be created in ``folder`` (made if missing)."""
    import os
    import tempfile

    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def numba_cache_dir(package_dir, environ, writable=_writable) -> str | None:
    """Where numba should cache the compiled kernels: None to leave numba's choice (beside the
    source, where it is writable, or ``NUMBA_CACHE_DIR`` when the user set it); else, for a
    read-only install (a system-wide package, another user's), the first writable of
    ``$XDG_CACHE_HOME/kgrl/numba``, ``~/.cache/kgrl/numba`` and a per-user temporary folder;
    "" when none is writable (numba then compiles without caching)."""
    import os
    import tempfile

    if environ.get("NUMBA_CACHE_DIR") or writable(os.path.join(package_dir, "__pycache__")):
        return None
    home = os.path.expanduser("~")
    for base in (
        environ.get("XDG_CACHE_HOME"),
        os.path.join(home, ".cache"),
        os.path.join(tempfile.gettempdir(), f"kgrl-{os.getuid()}"),
    ):
        if base and writable(os.path.join(base, "kgrl", "numba")):
            return os.path.join(base, "kgrl", "numba")
    return ""


def _set_numba_cache() -> bool:
    """Point numba's cache at a writable folder before numba is imported (see
    :func:`numba_cache_dir`), saying so once; returns whether kernels are cached."""
    import os
    import sys

    d = numba_cache_dir(os.path.dirname(os.path.abspath(__file__)), os.environ)
    if d is None:
        return True
    if d:
        os.environ["NUMBA_CACHE_DIR"] = d
        print(f"kgrl: the package folder is read-only; compiled kernels are cached in {d}", file=sys.stderr)
        return True
    print("kgrl: no writable folder for compiled kernels; they are compiled in every process", file=sys.stderr)
    return False


CACHE = _set_numba_cache()
"""Whether the compiled kernels are cached on disk (False: no writable folder anywhere)."""

try:
    import numba
except ImportError:  # a dependency; the numpy reference still works without it
    numba = None

MAX_K = 16
"""Most grid-line crossings per axis the general kernel holds (``max_step / cell`` ≤ 16)."""


class PenGrid(NamedTuple):
    """The canvas, its rewards and the pens' one-time memory, as every kernel here reads them
    (by name: :meth:`kgrl.task.core.BatchCore.kernel_state` builds it)."""

    bound: float  # longest move, units (the action bound)
    hx: float  # canvas width, units
    hy: float  # canvas height, units
    cell: float  # reward cell side, units
    nx: int  # cells along x
    ny: int  # cells along y
    k: int  # most grid-line crossings of a move per axis (max_step / cell)
    ids: np.ndarray  # (2·nx·ny,) int32 reward id of each cell (-1: none; the upper half all -1)
    rewards: np.ndarray  # (n_rewarded,) float64 reward of each rewarded cell
    visited: np.ndarray  # (pens, ceil(n_rewarded / 8)) uint8 one-time memory, one bit a cell


def _jit(**kw):
    return (lambda f: numba.njit(error_model="numpy", nogil=True, **kw)(f)) if numba else (lambda f: f)


@_jit(inline="always")
def _pen_k2(q, pen, ax, ay, g):
    """One pen's step on a grid ``g`` (:class:`PenGrid`) where a move crosses at most 2 lines
    per axis (unrolled); returns its reward."""
    bound, hx, hy, cell, nx, ny = g.bound, g.hx, g.hy, g.cell, g.nx, g.ny
    ids, rewards, visited = g.ids, g.rewards, g.visited
    ncell = nx * ny
    x0, y0 = q[0, pen], q[1, pen]
    # 1. clip the action's length (a zero action: bound / 0 = inf -> 1), move, clip
    scale = min(bound / math.sqrt(ax * ax + ay * ay), 1.0)
    x1 = min(max(x0 + ax * scale, 0.0), hx)
    y1 = min(max(y0 + ay * scale, 0.0), hy)
    # 2. per axis: start index, sign, signed grid lines, inverse move (grid.segment_cells_t)
    ux, uy = x0 / cell, y0 / cell
    stx, sty = math.floor(ux) * 1.0, math.floor(uy) * 1.0
    dx, dy = x1 - x0, y1 - y0
    sx = (1.0 if dx > 0 else 0.0) - (1.0 if dx < 0 else 0.0)
    sy = (1.0 if dy > 0 else 0.0) - (1.0 if dy < 0 else 0.0)
    stx -= 1.0 if (sx < 0) & (ux == stx) else 0.0
    sty -= 1.0 if (sy < 0) & (uy == sty) else 0.0
    ix, iy = 1.0 / abs(dx), 1.0 / abs(dy)
    sbx = (stx + (1.0 if sx > 0 else 0.0)) * cell * sx
    sby = (sty + (1.0 if sy > 0 else 0.0)) * cell * sy
    sqx0, sqx1, sqy0, sqy1 = sx * x0, sx * x1, sy * y0, sy * y1
    bx0 = sbx >= sqx1
    tx0 = (sbx - sqx0) * ix + 4.0 * bx0
    bx1 = sbx + cell >= sqx1
    tx1 = (sbx + cell - sqx0) * ix + 4.0 * bx1
    by0 = sby >= sqy1
    ty0 = (sby - sqy0) * iy + 4.0 * by0
    by1 = sby + cell >= sqy1
    ty1 = (sby + cell - sqy0) * iy + 4.0 * by1
    fs = np.int64(np.int32(min(sty, ny - 1.0) * nx + min(stx, nx - 1.0)))
    isx, isyn = np.int64(np.int32(sx)), np.int64(np.int32(sy * nx))
    # slots: start, x crossings (y first on ties), y crossings; none -> upper half of ids
    c1 = min(max(fs + isyn * ((ty0 <= tx0) + (ty1 <= tx0)) + isx, 0), ncell - 1) + ncell * bx0
    c2 = min(max(fs + isyn * ((ty0 <= tx1) + (ty1 <= tx1)) + 2 * isx, 0), ncell - 1) + ncell * bx1
    c3 = min(max(fs + isx * ((tx0 < ty0) + (tx1 < ty0)) + isyn, 0), ncell - 1) + ncell * by0
    c4 = min(max(fs + isx * ((tx0 < ty1) + (tx1 < ty1)) + 2 * isyn, 0), ncell - 1) + ncell * by1
    # 3. pay each rewarded cell once, in slot order
    acc = 0.0
    for c in (fs, c1, c2, c3, c4):
        rid = ids[c]
        if rid >= 0:
            v, bit = visited[pen, rid >> 3], np.uint8(1 << (rid & 7))
            if not v & bit:
                visited[pen, rid >> 3] = v | bit
                acc += rewards[rid]
    q[0, pen], q[1, pen] = x1, y1
    return acc


@_jit(inline="always")
def _pen_any(q, pen, ax, ay, g, tx, ty, bx, by):
    """One pen's step for any ``g.k`` <= :data:`MAX_K` crossings per axis (the same lines as
    :func:`_pen_k2`, in loops; ``tx, ty, bx, by`` are scratch buffers)."""
    bound, hx, hy, cell, nx, ny, k = g.bound, g.hx, g.hy, g.cell, g.nx, g.ny, g.k
    ids, rewards, visited = g.ids, g.rewards, g.visited
    ncell = nx * ny
    x0, y0 = q[0, pen], q[1, pen]
    scale = min(bound / math.sqrt(ax * ax + ay * ay), 1.0)
    x1 = min(max(x0 + ax * scale, 0.0), hx)
    y1 = min(max(y0 + ay * scale, 0.0), hy)
    ux, uy = x0 / cell, y0 / cell
    stx, sty = math.floor(ux) * 1.0, math.floor(uy) * 1.0
    dx, dy = x1 - x0, y1 - y0
    sx = (1.0 if dx > 0 else 0.0) - (1.0 if dx < 0 else 0.0)
    sy = (1.0 if dy > 0 else 0.0) - (1.0 if dy < 0 else 0.0)
    stx -= 1.0 if (sx < 0) & (ux == stx) else 0.0
    sty -= 1.0 if (sy < 0) & (uy == sty) else 0.0
    ix, iy = 1.0 / abs(dx), 1.0 / abs(dy)
    sbx = (stx + (1.0 if sx > 0 else 0.0)) * cell * sx
    sby = (sty + (1.0 if sy > 0 else 0.0)) * cell * sy
    sqx0, sqx1, sqy0, sqy1 = sx * x0, sx * x1, sy * y0, sy * y1
    for j in range(k):
        sb = sbx + j * cell if j else sbx
        bx[j] = sb >= sqx1
        tx[j] = (sb - sqx0) * ix + 4.0 * bx[j]
        sb = sby + j * cell if j else sby
        by[j] = sb >= sqy1
        ty[j] = (sb - sqy0) * iy + 4.0 * by[j]
    fs = np.int64(np.int32(min(sty, ny - 1.0) * nx + min(stx, nx - 1.0)))
    isx, isyn = np.int64(np.int32(sx)), np.int64(np.int32(sy * nx))
    acc = 0.0
    for slot in range(1 + 2 * k):
        if slot == 0:
            c = fs
        elif slot <= k:  # after x crossing i: the y crossings at or before it
            i, cnt = slot - 1, 0
            for b in range(k):
                cnt += ty[b] <= tx[i]
            c = min(max(fs + isyn * cnt + isx * (i + 1), 0), ncell - 1) + ncell * bx[i]
        else:  # after y crossing i: the x crossings strictly before it
            i, cnt = slot - 1 - k, 0
            for b in range(k):
                cnt += tx[b] < ty[i]
            c = min(max(fs + isx * cnt + isyn * (i + 1), 0), ncell - 1) + ncell * by[i]
        rid = ids[c]
        if rid >= 0:
            v, bit = visited[pen, rid >> 3], np.uint8(1 << (rid & 7))
            if not v & bit:
                visited[pen, rid >> 3] = v | bit
                acc += rewards[rid]
    q[0, pen], q[1, pen] = x1, y1
    return acc


@_jit(inline="always")
def _pen(q, pen, ax, ay, g, tx, ty, bx, by):
    """One pen's step: :func:`_pen_k2` on the common grid (``g.k`` = 2), else :func:`_pen_any`."""
    if g.k == 2:
        return _pen_k2(q, pen, ax, ay, g)
    return _pen_any(q, pen, ax, ay, g, tx, ty, bx, by)


@_jit(inline="always")
def _scratch():
    return (np.empty(MAX_K), np.empty(MAX_K), np.empty(MAX_K, dtype=np.int64), np.empty(MAX_K, dtype=np.int64))


def _step(q, a, idx, use_idx, g, out):
    tx, ty, bx, by = _scratch()
    for p in range(a.shape[1]):
        pen = idx[p] if use_idx else p
        out[p] = _pen(q, pen, a[0, p], a[1, p], g, tx, ty, bx, by)


def _rollout_field(q, field, res, lnx, lny, steps, g, rew, paths, record):
    """Whole episodes of a lookup-table policy: at each step a pen takes the action of the
    lookup cell it stands in (``field[iy·lnx + ix]``, cells of side ``res``)."""
    tx, ty, bx, by = _scratch()
    for pen in range(q.shape[1]):
        if record:
            paths[pen, 0, 0], paths[pen, 0, 1] = q[0, pen], q[1, pen]
        for t in range(steps):
            ixl = min(np.int64(q[0, pen] / res), lnx - 1)  # PolicyReader.cell_of
            iyl = min(np.int64(q[1, pen] / res), lny - 1)
            c = iyl * lnx + ixl
            rew[pen, t] = _pen(q, pen, field[c, 0], field[c, 1], g, tx, ty, bx, by)
            if record:
                paths[pen, t + 1, 0], paths[pen, t + 1, 1] = q[0, pen], q[1, pen]


def _follow(q, paths, g, total):
    """Episodes along given polylines: at step ``t`` pen ``p`` is sent to ``paths[p, t]``
    (the action ``paths[p, t] - position``, clipped like any other) and ``total[p]`` sums its
    rewards in step order from 0.0 — :meth:`kgrl.task.core.BatchCore.step` called once per
    step from Python, in one call."""
    tx, ty, bx, by = _scratch()
    for pen in range(q.shape[1]):
        acc = 0.0
        for t in range(paths.shape[1]):
            ax = paths[pen, t, 0] - q[0, pen]
            ay = paths[pen, t, 1] - q[1, pen]
            acc += _pen(q, pen, ax, ay, g, tx, ty, bx, by)
        total[pen] = acc


step = _jit(cache=CACHE)(_step)
"""Advance pens ``idx`` (all when ``use_idx`` is False) by actions ``a (2, m)``.

Args:
    q: ``(2, n)`` float64 pen positions, updated in place.
    g: the :class:`PenGrid`; its ``visited`` one-time memory (one bit per rewarded cell,
        little-endian bit order, as ``np.packbits(..., bitorder="little")``) is updated.
    out: ``(m,)`` float64, this step's rewards.
"""
rollout_field = _jit(cache=CACHE)(_rollout_field)
"""Compiled :func:`_rollout_field`: ``rew (n, steps)`` and, if ``record``, ``paths
(n, steps + 1, 2)`` are written; the other arguments as :data:`step`'s."""

follow = _jit(cache=CACHE)(_follow)
"""Compiled :func:`_follow`: ``paths (n, T, 2)`` float64, ``total (n,)`` written; the other
arguments as :data:`step`'s."""

AVAILABLE = numba is not None
"""Whether the compiled kernels exist (numba installed)."""

__all__ = ["step", "rollout_field", "follow", "AVAILABLE", "MAX_K"]
