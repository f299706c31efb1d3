"""Demonstration files read once, and the check that flags one unlike the others.

The page asks for the session's state after every stroke. Reading every CSV again each time
(a Python parse per line) and comparing every pair at full length made a server with three
long strokes deaf for minutes: DTW is quadratic in points, and dtaidistance's matrix holds the
GIL, so no other request — nor Ctrl-C — got a turn. Here a file is parsed again only when its
size or time changes; the comparison runs on copies resampled to :data:`COMPARE_POINTS` points
along their arc length, in numba's DTW (which lets the other threads run), and each pair's
cost is computed once.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

COMPARE_POINTS = 200
"""Points each demonstration is resampled to for :func:`unlike_others` and for the page: a
stroke of any length keeps its shape at 200 points (at most ~5 units apart on a 1,000-unit
stroke), one pair's DTW is 40,000 cells (~0.1 ms), and a new demonstration among 50 costs
50 pairs."""
UNLIKE_FACTOR = 3.0
"""A demonstration whose median DTW cost to the others exceeds this many times the typical
median is unlike them (:func:`kgrl.knowledge.dtw.outliers`'s factor)."""


class DemoCache:
    """``(n, 2)`` points of demonstration files, parsed once per version of each file, and
    the DTW cost of each pair of them, computed once. Safe to share between threads."""

    def __init__(self, config):
        self.config = config
        self.lock = threading.Lock()
        self.seen: dict[Path, tuple[tuple[int, int], np.ndarray, np.ndarray]] = {}
        self.pairs: dict[tuple, float] = {}

    def get(self, path: Path) -> tuple[np.ndarray, np.ndarray]:
        """``(points (n, 2), resampled (COMPARE_POINTS, 2))`` of the file ``path``."""
        from kgrl.record.assign import resample
        from kgrl.task import load_demos

        st = path.stat()
        key = (st.st_mtime_ns, st.st_size)
        with self.lock:
            hit = self.seen.get(path)
        if hit is None or hit[0] != key:
            pts = load_demos(path, self.config)[0]
            hit = (key, pts, resample(pts, COMPARE_POINTS))
            with self.lock:
                self.seen[path] = hit
        return hit[1], hit[2]

    def forget_missing(self, keep: set[Path]) -> None:
        """Drop the files not in ``keep`` (taken back, discarded) and their pairs."""
        with self.lock:
            for p in [p for p in self.seen if p not in keep]:
                del self.seen[p]
            for k in [k for k in self.pairs if k[0] not in keep or k[2] not in keep]:
                del self.pairs[k]

    def unlike_others(self, paths: list[Path]) -> list[int]:
        """Indices of the files in ``paths`` (read by :meth:`get`) whose demonstrations are
        unlike the others (:func:`unlike_in` on their resampled copies); fewer than 3: none."""
        from kgrl.knowledge.dtw import dtw

        if len(paths) < 3:
            return []
        with self.lock:  # the versions read by the caller's snapshot (a file may go meanwhile)
            hits = [self.seen.get(p) for p in paths]
        if any(h is None for h in hits):
            return []  # one went while we looked: the next state flags them
        got = [(p, h[0], h[2]) for p, h in zip(paths, hits)]
        cost = np.zeros((len(got), len(got)))
        for i, (pa, ka, a) in enumerate(got):
            for j in range(i + 1, len(got)):  # a pair's cost once, ever: a new file adds k pairs
                pb, kb, b = got[j]
                key = (pa, ka, pb, kb)
                with self.lock:
                    c = self.pairs.get(key)
                if c is None:
                    c = dtw(a, b)[0]
                    with self.lock:
                        self.pairs[key] = c
                cost[i, j] = cost[j, i] = c
        return unlike_in(cost)


def unlike_in(cost: np.ndarray, factor: float = UNLIKE_FACTOR) -> list[int]:
    """Rows of a symmetric DTW cost matrix ``(k, k)`` whose median cost to the others exceeds
    ``factor`` times the median of those medians — :func:`kgrl.knowledge.dtw.outliers`'s rule
    (a test checks that the two agree)."""
    k = len(cost)
    if k < 3:
        return []
    med = np.array([np.median(np.delete(cost[i], i)) for i in range(k)])
    typical = float(np.median(med))
    return [i for i in range(k) if med[i] > factor * typical]


def unlike_others(resampled: list[np.ndarray], factor: float = UNLIKE_FACTOR) -> list[int]:
    """Indices of the demonstrations unlike the others (:func:`kgrl.knowledge.dtw.outliers`)."""
    from kgrl.knowledge.dtw import outliers

    return [i for i, _, _ in outliers(resampled, factor)]


__all__ = ["DemoCache", "unlike_in", "unlike_others", "COMPARE_POINTS", "UNLIKE_FACTOR"]
