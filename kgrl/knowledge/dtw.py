r"""Dynamic time warping of demonstrations (paper §3.1, eq. 1).

The point distance is Euclidean, :math:`\|{}^1P - {}^2P\|` (eq. 1); the cumulative cost
:math:`D_{i,j} = c_{i,j} + \min(D_{i-1,j}, D_{i,j-1}, D_{i-1,j-1})`.
The alignment is written here: it needs the path, which dtaidistance's C code computes
with another point cost. :func:`dtw` runs it compiled (numba: the cost fill and the
backtrack in one loop, ~1 ms for 400 × 400 points instead of ~65 ms); :func:`dtw_numpy`
fills the cost one anti-diagonal at a time in numpy and is the reference, bit-identical
(tested); a test checks both against a brute-force recursion. The medoid's all-pairs costs come from dtaidistance (:func:`cost_matrix`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError
from kgrl.task.kernels import CACHE, numba


def dtw(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """DTW distance and optimal warping path between ``a (n, d)`` and ``b (m, d)``.

    Ties in the backtrack go to the diagonal step, then ``(i-1, j)``, then ``(i, j-1)``.

    Returns:
        ``(cost, path)`` with ``path`` an ``(L, 2)`` int array of index pairs ``(i, j)``
        from ``(0, 0)`` to ``(n-1, m-1)``.
    """
    if _dtw_compiled is None:
        return dtw_numpy(a, b)
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return dtw_numpy(a, b)
    cost, path = _dtw_compiled(a, b)
    return float(cost), path


def _dtw_loops(a, b):
    """:func:`dtw_numpy`'s operations as loops (compiled by numba): the same point costs
    (``sqrt`` of the summed squares, in axis order) and the same minimum per cell."""
    n, m, dim = a.shape[0], b.shape[0], a.shape[1]
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            s = 0.0
            for k in range(dim):
                d = a[i - 1, k] - b[j - 1, k]
                s += d * d
            D[i, j] = math.sqrt(s) + min(min(D[i - 1, j], D[i, j - 1]), D[i - 1, j - 1])
    path = np.empty((n + m, 2), dtype=np.int64)
    path[0, 0], path[0, 1] = n - 1, m - 1
    L = 1
    i, j = n, m
    while i != 1 or j != 1:
        bi, bj = i - 1, j - 1  # diagonal first, as min() over (diag, up, left) picks it
        if D[i - 1, j] < D[bi, bj]:
            bi, bj = i - 1, j
        if D[i, j - 1] < D[bi, bj]:
            bi, bj = i, j - 1
        i, j = bi, bj
        path[L, 0], path[L, 1] = i - 1, j - 1
        L += 1
    return D[n, m], path[:L][::-1].copy()


_dtw_compiled = numba.njit(cache=CACHE, nogil=True)(_dtw_loops) if numba else None


def dtw_numpy(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """:func:`dtw` in numpy: the cumulative cost one anti-diagonal at a time (the reference)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n, m = len(a), len(b)
    c = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for k in range(2, n + m + 1):  # anti-diagonal i + j = k (1-based indices)
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        j = k - i
        D[i, j] = c[i - 1, j - 1] + np.minimum(np.minimum(D[i - 1, j], D[i, j - 1]), D[i - 1, j - 1])
    # backtrack
    path = [(n - 1, m - 1)]
    i, j = n, m
    while (i, j) != (1, 1):
        steps = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(steps, key=lambda ij: D[ij])
        path.append((i - 1, j - 1))
    return float(D[n, m]), np.array(path[::-1])


def cost_matrix(demos: list[np.ndarray]) -> np.ndarray:
    """Symmetric ``(k, k)`` matrix of the DTW costs (eq. 1) between all demonstrations.

    Computed by ``dtaidistance``'s C implementation with ``inner_dist="euclidean"`` — the
    same recursion and point cost as :func:`dtw`, bit-equal results (tested), ~25x faster for
    the 45 pairs of 10 demonstrations; :func:`dtw` is the fallback without its C library.
    (Only costs: dtaidistance's C ``warping_path`` ignores ``inner_dist``, so the alignment
    paths stay :func:`dtw`'s.)
    """
    k = len(demos)
    try:
        from dtaidistance import dtw_ndim

        m = dtw_ndim.distance_matrix(
            [np.ascontiguousarray(d, dtype=np.float64) for d in demos],
            inner_dist="euclidean",
            use_c=True,
            compact=False,
        )
        m = np.triu(np.nan_to_num(np.asarray(m, dtype=np.float64), posinf=0.0), 1)
        return m + m.T
    except Exception:  # dtaidistance or its C library missing
        cost = np.zeros((k, k))
        for i in range(k):
            for j in range(i + 1, k):
                cost[i, j] = cost[j, i] = dtw(demos[i], demos[j])[0]
        return cost


def outliers(demos: list[np.ndarray], factor: float = 3.0) -> list[tuple[int, float, float]]:
    """Demonstrations unlike the others: ``(index, its median DTW cost to the others, the
    median of those medians)`` for each whose median cost exceeds ``factor`` times the
    typical one (a different stroke, a reversed one, a slip of the file)."""
    if len(demos) < 3:
        return []
    check_work(demos)
    cost = cost_matrix(demos)
    k = len(demos)
    med = np.array([np.median(np.delete(cost[i], i)) for i in range(k)])  # k <= dozens
    typical = float(np.median(med))
    return [(i, float(med[i]), typical) for i in range(k) if med[i] > factor * typical]


def demo_warnings(demos: list[np.ndarray], source: str | Path = "") -> list[str]:
    """One line per demonstration unlike the others (:func:`kgrl.knowledge.dtw.outliers`),
    naming its file."""
    from kgrl.task.files import demo_sources

    check_work(demos, source)
    names = demo_sources(source) if source else [f"generated demonstration {i}" for i in range(len(demos))]
    return [
        f"{names[i]}: unlike the other demonstrations (median DTW cost {c:.0f} vs a typical "
        f"{t:.0f}): a different or reversed stroke? It pulls the knowledge towards it; "
        "remove it if it is a mistake"
        for i, c, t in outliers(demos)
    ]


MIN_DEMO_POINTS = 5
"""A demonstration has at least this many points (a person's stroke, sampled)."""
FAR_FROM_STROKE = 40.0
"""Demonstrations whose points lie this many units from the stroke on average (median over the
demonstrations) are probably of another stroke: a warning names them."""


def demo_checks(demos: list[np.ndarray], standard, source: str | Path = "") -> list[str]:
    """Input checks of demonstrations against the stroke they should teach, before any
    learning: each has at least :data:`MIN_DEMO_POINTS` points (else a ``DemoFileError``
    naming it); a warning when they lie far from the stroke (median of their mean distance
    above :data:`FAR_FROM_STROKE` units). Only the user's inputs are compared here — the
    knowledge and the learner never see the stroke."""
    from kgrl.errors import DemoFileError
    from kgrl.task.files import demo_sources

    check_work(demos, source)
    names = demo_sources(source) if source else [f"generated demonstration {i}" for i in range(len(demos))]
    for name, d in zip(names, demos):
        if len(d) < MIN_DEMO_POINTS:
            raise DemoFileError(f"{name}: {len(d)} points; a demonstration needs at least {MIN_DEMO_POINTS}")
    where = source or "the demonstrations"
    out = []
    dist = float(np.median([standard.distance(d).mean() for d in demos]))
    if dist > FAR_FROM_STROKE:
        out.append(
            f"{where}: they lie {dist:.0f} units from the stroke {standard.name!r} on "
            "average — placed elsewhere on the canvas?"
        )
    ref = standard.resample(1.0)
    shape = float(np.median([shape_distance(d, ref) for d in demos]))
    if shape > UNLIKE_SHAPE:
        out.append(
            f"{where}: their shape is unlike the stroke {standard.name!r} (mean distance "
            f"{shape:.1f} units once shifted and scaled onto it; copies of it lie within "
            f"~6) — demonstrations of another stroke?"
        )
    return out


UNLIKE_SHAPE = 8.0
""":func:`shape_distance` (units) above which demonstrations are said to be of another
stroke. Measured on the 15 suite strokes and two unseen cursive words, every profile, three
demonstrators: copies of a stroke lie within 6.3 (the paper profile's figure-eight, offset
to either side of its lobes), 269 of the 272 pairs of different strokes beyond 8 (below it:
belle against hello, 6.6; rounded square against circle, 6.8)."""


def shape_distance(demo: np.ndarray, stroke: np.ndarray, spacing: float = 1.0) -> float:
    """How unlike two curves are in shape, units: the demo resampled every ``spacing`` units
    of its arc length (as ``stroke`` should be), both centred on their centroids, the demo
    scaled to the stroke's RMS radius, then the larger of the two mean nearest-point
    distances (a symmetric Chamfer distance). A copy shifted, scaled or drawn beside the
    stroke scores low; another shape high.

    The resampling makes the centroid and the radius those of the drawn line, not of where
    the hand was slow: a demonstration's points are timed samples, dense where the hand
    lingers (a word's loops), which moved the centroid of a long cursive word by several
    units and raised a false "another stroke" warning.
    """
    from scipy.spatial import cKDTree

    from kgrl.task.stroke import StandardTrajectory

    demo = np.asarray(demo, dtype=np.float64)
    if len(demo) > 1 and np.ptp(demo, axis=0).max() > 0:
        demo = StandardTrajectory(demo, closed=False).resample(spacing)
    d = demo - np.mean(demo, axis=0)
    s = np.asarray(stroke, dtype=np.float64) - np.mean(stroke, axis=0)
    rd = np.sqrt((d**2).sum(1).mean())
    if rd > 0:
        d = d * (np.sqrt((s**2).sum(1).mean()) / rd)
    return float(max(cKDTree(s).query(d)[0].mean(), cKDTree(d).query(s)[0].mean()))


def medoid_index(demos: list[np.ndarray]) -> int:
    """Index of the demonstration with the least total DTW cost to all others."""
    return int(np.argmin(cost_matrix(demos).sum(axis=1)))


def check_work(demos: list[np.ndarray], source: str | Path = "") -> None:
    """Refuse demonstrations whose alignment would take more DTW cells than
    :data:`kgrl.task.demos.MAX_DTW_CELLS` (all pairs for the medoid, then each against it), in
    one line naming them and the estimate — before the work starts, not after minutes of it."""
    from kgrl.task.demos import MAX_DTW_CELLS

    n = np.array([len(d) for d in demos], dtype=np.float64)
    cells = (n.sum() ** 2 - (n**2).sum()) / 2 + n.max(initial=0.0) * n.sum()
    if cells > MAX_DTW_CELLS:
        where = f"{source}: " if source else ""
        raise ConfigError(
            f"{where}{len(demos)} demonstrations of {int(n.min())}-{int(n.max())} points: aligning them compares "
            f"{cells:.1e} pairs of points, more than a minute's work here ({MAX_DTW_CELLS:.0e}); use fewer "
            "demonstrations, or record them at a lower rate (a few hundred points a stroke is plenty)"
        )


def align_demos(
    demos: list[np.ndarray], n_points: int | None = None, reference: int | str = "medoid"
) -> tuple[np.ndarray, int]:
    """Warp every demonstration onto one timeline of ``n_points`` (paper's :math:`Y^{DTW}(N)`).

    Each demonstration is DTW-aligned to the reference; the points matched to reference
    index ``i`` are averaged, giving a trajectory on the reference's timeline, which is then
    linearly resampled to ``n_points`` (default: the reference's length).

    Args:
        demos: list of ``(n_i, 2)`` arrays.
        n_points: length ``N`` of the common timeline.
        reference: ``"medoid"`` (the demonstration with the least total DTW cost to the
            others — a real human trajectory, robust to one odd demo) or an index.

    Returns:
        ``(aligned (n_demos, N, 2), reference_index)``.
    """
    if len(demos) < 1:
        raise ConfigError("align_demos needs at least one demonstration")
    check_work(demos)
    ref = medoid_index(demos) if reference == "medoid" else int(reference)
    if not 0 <= ref < len(demos):
        raise ConfigError(f"reference index {ref} out of range for {len(demos)} demos")
    r = demos[ref]
    n_ref = len(r)
    out = []
    for d in demos:
        _, path = dtw(r, d)
        sums = np.zeros((n_ref, d.shape[1]))
        counts = np.zeros(n_ref)
        np.add.at(sums, path[:, 0], d[path[:, 1]])
        np.add.at(counts, path[:, 0], 1)
        out.append(sums / counts[:, None])
    aligned = np.stack(out)
    n = n_ref if n_points is None else int(n_points)
    if n != n_ref:
        src = np.linspace(0.0, 1.0, n_ref)
        dst = np.linspace(0.0, 1.0, n)
        aligned = np.stack([np.stack([np.interp(dst, src, a[:, k]) for k in range(a.shape[1])], 1) for a in aligned])
    return aligned, ref


__all__ = ["dtw", "cost_matrix", "outliers", "demo_warnings", "medoid_index", "align_demos"]
