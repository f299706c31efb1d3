"""Demonstration files read once, and the check that flags one unlike the others.

The page asks for the session's state after every stroke; reading every CSV again each time
(a Python parse per line) and comparing every pair at full length made a server with three
long strokes deaf for minutes (DTW is quadratic in points, and dtaidistance holds the GIL).
Here a file is parsed again only when its size or time changes, and the comparison runs on
copies resampled to :data:`COMPARE_POINTS` points along their arc length.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COMPARE_POINTS = 200
"""Points each demonstration is resampled to for :func:`unlike_others` (and its preview on
the page): DTW of 200 x 200 points is ~0.1 ms in C, so even 50 demonstrations (1,225 pairs)
are compared in well under a second, and a stroke of any length keeps its shape at 200
points (at most ~5 units apart on a 1,000-unit stroke)."""


class DemoCache:
    """``(n, 2)`` points of demonstration files, parsed once per version of each file."""

    def __init__(self, config):
        self.config = config
        self.seen: dict[Path, tuple[tuple[int, int], np.ndarray, np.ndarray]] = {}

    def get(self, path: Path) -> tuple[np.ndarray, np.ndarray]:
        """``(points (n, 2), resampled (COMPARE_POINTS, 2))`` of the file ``path``."""
        from kgrl.record.assign import resample
        from kgrl.task import load_demos

        st = path.stat()
        key = (st.st_mtime_ns, st.st_size)
        hit = self.seen.get(path)
        if hit is None or hit[0] != key:
            pts = load_demos(path, self.config)[0]
            hit = (key, pts, resample(pts, COMPARE_POINTS))
            self.seen[path] = hit
        return hit[1], hit[2]

    def forget_missing(self, keep: set[Path]) -> None:
        """Drop the files not in ``keep`` (taken back, discarded)."""
        for p in [p for p in self.seen if p not in keep]:
            del self.seen[p]


def unlike_others(resampled: list[np.ndarray], factor: float = 3.0) -> list[int]:
    """Indices of the demonstrations unlike the others (:func:`kgrl.knowledge.dtw.outliers`
    on the resampled copies: median DTW cost above ``factor`` times the typical one)."""
    from kgrl.knowledge.dtw import outliers

    return [i for i, _, _ in outliers(resampled, factor)]


__all__ = ["DemoCache", "unlike_others", "COMPARE_POINTS"]
