r"""Which reward cells a straight pen segment passes through.

A segment :math:`p(t) = p_0 + t\,d,\ t \in [0, 1]` visits its *start cell* (the cell that
:math:`p_0 + \epsilon d` lies in, so a pen on a cell border belongs to the cell it moves
into) and then one new cell each time it crosses a vertical (x) or horizontal (y) grid line
at some :math:`t < 1`. When it crosses both at the same :math:`t` (through a grid corner)
the y crossing is taken first — the classic Amanatides–Woo DDA tie rule — so the cell beside
the corner is visited too. A segment ending exactly on a grid line does not enter the cell
beyond it; the next step starts there. Indices are clipped to the grid, so a pen on the
canvas' right or top edge reads the last column or row.

Two implementations with the same semantics:

* :func:`traverse_segment` — a scalar DDA loop, any segment length (used by the gymnasium
  env and for scoring polylines);
* :func:`segment_cells` — vectorised over many segments of bounded length (the batch core).
"""

from __future__ import annotations

import math

import numpy as np


def _start_index(x0: float, dx: float, cell: float) -> int:
    """Index of the cell the segment enters first along one axis (see module doc)."""
    if dx < 0:
        return math.ceil(x0 / cell) - 1
    return math.floor(x0 / cell)


def _crossing_time(x0: float, x1: float, cell: float, start: int, j: int) -> float:
    r"""Time of the ``j``-th grid-line crossing (0-based) along one axis, inf if none.

    With :math:`s = \mathrm{sign}(x_1 - x_0)` and :math:`b_j` the ``j``-th grid line ahead,
    the line is crossed iff :math:`s b_j < s x_1` (strictly between the end points, an exact
    test); :math:`t_j = (s b_j - s x_0) / |x_1 - x_0|` only orders the crossings.
    :func:`segment_cells_t` evaluates the same expressions in the same order, so the two
    implementations agree bit for bit.
    """
    if x1 == x0:
        return math.inf
    s = 1.0 if x1 > x0 else -1.0
    sb = s * ((start + (s > 0)) * cell) + j * cell
    if not sb < s * x1:
        return math.inf
    return (sb - s * x0) * (1.0 / abs(x1 - x0))


def traverse_segment(p0, p1, cell: float, nx: int, ny: int) -> list[int]:
    """Flat indices ``j*nx + i`` of the cells the segment ``p0 → p1`` passes through, in order.

    Args:
        p0, p1: start and end point ``(2,)`` in units.
        cell: cell side in units.
        nx, ny: grid size (columns, rows).
    """
    x0, y0 = float(p0[0]), float(p0[1])
    dx, dy = float(p1[0]) - x0, float(p1[1]) - y0
    x1, y1 = float(p1[0]), float(p1[1])
    sx = (dx > 0) - (dx < 0)
    sy = (dy > 0) - (dy < 0)
    ix0, iy0 = _start_index(x0, dx, cell), _start_index(y0, dy, cell)
    kx = ky = 0  # crossings made so far along each axis
    out = [_flat(ix0, iy0, nx, ny)]
    while True:
        tx = _crossing_time(x0, x1, cell, ix0, kx)
        ty = _crossing_time(y0, y1, cell, iy0, ky)
        if tx == ty == math.inf:
            break
        if tx < ty:  # on a tie the y crossing goes first
            kx += 1
        else:
            ky += 1
        out.append(_flat(ix0 + sx * kx, iy0 + sy * ky, nx, ny))
    return out


def _flat(ix: int, iy: int, nx: int, ny: int) -> int:
    return min(max(iy, 0), ny - 1) * nx + min(max(ix, 0), nx - 1)


def max_crossings(max_len: float, cell: float) -> int:
    """Most grid lines one axis of a segment *shorter* than ``max_len`` can cross.

    An open interval of length < L holds at most ceil(L / cell) multiples of ``cell``; the
    batch core keeps segments strictly shorter than ``max_step`` (see
    :func:`kgrl.task.core.clip_actions`).
    """
    return max(int(math.ceil(max_len / cell)), 1)


def segment_cells(p0: np.ndarray, p1: np.ndarray, cell: float, nx: int, ny: int, max_len: float) -> np.ndarray:
    """Cells visited by many segments at once, same semantics as :func:`traverse_segment`.

    Args:
        p0, p1: ``(n, 2)`` start and end points; every segment must be strictly shorter
            than ``max_len`` (the batch core guarantees it by clipping actions).
        cell, nx, ny: the grid.
        max_len: bound on ``|p1 - p0|``, sets how many crossings are considered per axis.

    Returns:
        ``(n, 1 + 2k)`` int64 flat cell indices, ``-1`` where a slot is unused. Within a
        row the valid cells are distinct.
    """
    q0 = np.ascontiguousarray(np.asarray(p0, dtype=np.float64).T)
    q1 = np.ascontiguousarray(np.asarray(p1, dtype=np.float64).T)
    flat = segment_cells_t(q0, q1, cell, nx, ny, max_len).T.astype(np.int64)
    flat[flat >= nx * ny] = -1
    return flat


def segment_cells_t(
    q0: np.ndarray, q1: np.ndarray, cell: float, nx: int, ny: int, max_len: float, offset: int | None = None
) -> np.ndarray:
    """:func:`segment_cells` in the batch core's layout, tuned for speed.

    Args:
        q0, q1: ``(2, n)`` start and end points (row 0 = x, row 1 = y).
        offset: added to the index of unused slots (default ``nx*ny``), so they land in
            ``[nx*ny, 2*nx*ny)`` — the batch core maps that range to "no reward".

    Returns:
        ``(1 + 2k, n)`` int32 flat cell indices: the start cell, the cell after each of the
        ``k`` x crossings, then after each of the ``k`` y crossings.

    Written without ``np.where`` on data-dependent masks (branchy, ~8× slower than
    arithmetic here): an invalid crossing gets ``t + 4`` (≥ 4, after every valid one, which
    has ``t < 1``), or NaN when its axis does not move, which compares False and so counts
    as later than every crossing in the ``<=`` / ``<`` tests of :func:`_cells_after`.
    """
    k = max_crossings(max_len, cell)
    offset = nx * ny if offset is None else offset
    start, s, t, bad = _crossings(q0, q1, cell, k)
    np.minimum(start, [[nx - 1], [ny - 1]], out=start)  # only a pen resting on the top/right edge
    fs = (start[1] * nx + start[0]).astype(np.int32)  # exact: small integers
    sx = s[0].astype(np.int32)
    syn = (s[1] * nx).astype(np.int32)
    out = np.empty((1 + 2 * k, q0.shape[1]), dtype=np.int32)
    out[0] = fs
    tx, ty = t[:, 0], t[:, 1]
    # after x crossing a: the y crossings at or before it (y first on ties)
    _cells_after(out[1 : 1 + k], tx, ty, (sx, syn), fs, np.less_equal)
    # after y crossing b: the x crossings strictly before it
    _cells_after(out[1 + k :], ty, tx, (syn, sx), fs, np.less)
    np.clip(out[1:], 0, nx * ny - 1, out=out[1:])  # invalid slots may point anywhere
    bad_rows = np.concatenate([bad[:, 0], bad[:, 1]])  # slot order: x crossings, then y
    out[1:] += np.int32(offset) * bad_rows
    return out


def _crossings(q0: np.ndarray, q1: np.ndarray, cell: float, k: int):
    """Per axis of the segments ``q0 → q1`` (``(2, n)``): the start cell index ``(2, n)``
    (float), the direction sign ``(2, n)``, and the times ``t (k, 2, n)`` of the first ``k``
    grid-line crossings with ``bad (k, 2, n)`` where there is no such crossing (see
    :func:`segment_cells_t` for how ``t`` orders them; :func:`_crossing_time`'s arithmetic)."""
    n = q0.shape[1]
    u = q0 / cell
    start = np.floor(u)
    d = q1 - q0
    s = np.sign(d)
    start -= (s < 0) & (u == start)  # ceil(u) - 1 when moving left
    with np.errstate(divide="ignore"):
        ainv = np.abs(d)
        np.divide(1.0, ainv, out=ainv)  # inf where the axis does not move
    sb0 = start + (s > 0)
    sb0 *= cell
    sb0 *= s
    sq0, sq1 = s * q0, s * q1
    t = np.empty((k, 2, n))  # crossing times
    bad = np.empty((k, 2, n), dtype=bool)  # no such crossing
    with np.errstate(invalid="ignore"):
        for j in range(k):
            sb = sb0 + j * cell if j else sb0
            np.greater_equal(sb, sq1, out=bad[j])
            np.subtract(sb, sq0, out=t[j])
            t[j] *= ainv
            t[j] += 4.0 * bad[j]
    return start, s, t, bad


def _cells_after(rows: np.ndarray, own: np.ndarray, other: np.ndarray, steps: tuple, fs: np.ndarray, before) -> None:
    """Fills ``rows (k, n)``: the flat cell after each crossing ``a`` of one axis (times
    ``own (k, n)``) — the start cell ``fs`` moved ``a + 1`` cells along that axis and one cell
    along the other for each of its crossings (times ``other``) that come ``before(other,
    own)`` it. ``steps``: ``(own axis, other axis)`` flat-index steps per cell, signed
    ``(n,)`` int32."""
    own_step, other_step = steps
    k = len(own)
    cnt = np.empty(own.shape[1], dtype=np.int8)
    for a in range(k):
        before(other[0], own[a], out=cnt, casting="unsafe")
        for b in range(1, k):
            cnt += before(other[b], own[a])
        np.multiply(other_step, cnt, out=rows[a])
        rows[a] += fs
        rows[a] += own_step * (a + 1)


__all__ = ["traverse_segment", "segment_cells", "segment_cells_t", "max_crossings"]
