"""Sampled states over the task space (paper §4.1).

The canvas is cut into ``area × area`` squares (25 units in the paper). The number of
demonstration points in a square sets how many sample points it gets, on a regular
``m × m`` pattern at the centres of an ``m × m`` split of the square:

| demonstration points in the area | m | sample points |
|---|---|---|
| 0 | 1 | 1 (the centre, as in the paper) |
| 1 – 50 | 2 | 4 (as in the paper) |
| 51 – 200 | 3 | 9 (our choice: denser where demonstrations are dense) |
| > 200 | 4 | 16 |

and, our addition, every area within ``band`` of a demonstration point gets at least the
``band_pattern`` pattern (3 × 3): people's copies of a stroke lie up to ~15–20 units beside it
(shifted, drawn smaller), so the stroke itself may run through areas the demonstrations
never touch, where a paper-density sample (1 point per area) cannot follow a line. ``band``
= 0 is the paper's sampling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kgrl.config import at_most, require
from kgrl.errors import ConfigError
from kgrl.task import TaskConfig

MIN_AREA = 2.0
"""Smallest sampling area side, units: one reward cell (a finer grid samples no new place)."""


@dataclass(frozen=True)
class SamplingConfig:
    """Task-space sampling (§4.1)."""

    area: float = 25.0
    """Side of a sampling area in units (paper: 25)."""
    thresholds: tuple[float, ...] = (0, 50, 200)
    """Upper bounds of demonstration points per area for pattern sizes m = 1, 2, 3; above
    the last, m = len(thresholds) + 1."""
    band: float = 25.0
    """Areas whose centre lies within band + area/2 units of a demonstration point get at
    least the band_pattern pattern (one area: where a copied stroke's original may lie; 0 =
    the paper's sampling, by density alone)."""
    band_pattern: int = 3
    """Smallest pattern size m (m × m points per area) inside the band."""

    def __post_init__(self) -> None:
        require(self, "positive", "area")
        require(self, "non_negative", "band")
        require(self, "at_least_one", "band_pattern")
        if self.area < MIN_AREA:
            raise ConfigError(f"area must be >= {MIN_AREA:g} units (one reward cell), got {self.area!r}", field="area")
        at_most(self, 20, "band_pattern", why=" (m × m points an area)")
        if not self.thresholds or list(self.thresholds) != sorted(self.thresholds) or len(self.thresholds) > 20:
            raise ConfigError(
                f"thresholds must be an increasing list of 1 to 20 counts, got {list(self.thresholds)}",
                field="thresholds",
            )


def demo_density(task_config: TaskConfig, demos: list[np.ndarray], area: float) -> np.ndarray:
    """Demonstration points per area, ``(ny_areas, nx_areas)`` int (row 0 at the bottom)."""
    nxa = int(np.ceil(task_config.width / area))
    nya = int(np.ceil(task_config.height / area))
    pts = np.concatenate(demos)
    ix = np.clip((pts[:, 0] // area).astype(int), 0, nxa - 1)
    iy = np.clip((pts[:, 1] // area).astype(int), 0, nya - 1)
    return np.bincount(iy * nxa + ix, minlength=nxa * nya).reshape(nya, nxa)


def sample_task_space(
    task_config: TaskConfig, demos: list[np.ndarray], config: SamplingConfig = SamplingConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """Sample points ``(n, 2)`` over the canvas, denser where the demonstrations are.

    Returns:
        ``(points, density)``; points are ordered area by area (row-major from the bottom
        left), all inside the canvas.
    """
    a = config.area
    density = demo_density(task_config, demos, a)
    m = 1 + np.searchsorted(np.asarray(config.thresholds), density, side="left")
    if config.band > 0:  # the band around the demonstrations: at least band_pattern
        ny, nx = density.shape
        cy, cx = np.mgrid[0:ny, 0:nx]
        centres = np.stack([(cx.ravel() + 0.5) * a, (cy.ravel() + 0.5) * a], 1)
        d, _ = cKDTree(np.concatenate(demos)).query(centres)
        near = (d <= config.band + a / 2).reshape(ny, nx)
        m = np.where(near, np.maximum(m, config.band_pattern), m)
    out = []
    for size in np.unique(m):  # a handful of pattern sizes, each fully vectorised
        iy, ix = np.nonzero(m == size)
        offs = (np.arange(size) + 0.5) / size * a
        ox, oy = np.meshgrid(offs, offs)
        pts = np.stack([ix[:, None] * a + ox.ravel()[None], iy[:, None] * a + oy.ravel()[None]], -1)
        out.append((iy * density.shape[1] + ix, pts.reshape(-1, 2), size * size))
    order = np.concatenate([np.repeat(k, n) for k, _, n in out])
    pts = np.concatenate([p for _, p, _ in out])
    pts = pts[np.argsort(order, kind="stable")]
    pts = np.clip(pts, 0.0, [task_config.width, task_config.height])
    return pts, density


__all__ = ["SamplingConfig", "sample_task_space", "demo_density"]
