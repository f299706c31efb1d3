import numpy as np
import pytest

from kgrl.task.core import clip_actions
from kgrl.task.grid import segment_cells, traverse_segment

NX, NY, C = 300, 250, 2.0


def dense_cells(p0, p1, n=4001):
    """Brute force: cells of many points strictly inside the segment."""
    t = (np.arange(n) + 0.5) / n
    p = p0 + t[:, None] * (p1 - p0)
    ix = np.clip(np.floor(p[:, 0] / C), 0, NX - 1).astype(int)
    iy = np.clip(np.floor(p[:, 1] / C), 0, NY - 1).astype(int)
    return set((iy * NX + ix).tolist())


def random_segments(rng, n):
    p0 = rng.uniform([0, 0], [600, 500], (n, 2))
    p1 = np.clip(p0 + clip_actions(rng.normal(0, 3, (n, 2)), 4.0), 0, [600, 500])
    return p0, p1


def test_vectorised_matches_scalar_on_random_segments(rng):
    p0, p1 = random_segments(rng, 3000)
    vec = segment_cells(p0, p1, C, NX, NY, 4.0)
    for a, b, row in zip(p0, p1, vec):
        assert sorted(row[row >= 0].tolist()) == sorted(traverse_segment(a, b, C, NX, NY))


EDGE = [
    ((1.0, 1.0), (1.0, 3.5)),  # vertical, inside a column
    ((2.0, 2.0), (2.0, 5.9)),  # vertical along a grid line
    ((1.0, 1.0), (3.9, 3.9)),  # diagonal through a corner
    ((2.0, 2.0), (5.9, 5.9)),  # diagonal from a corner
    ((4.0, 4.0), (0.1, 0.1)),  # diagonal backwards
    ((1.0, 1.0), (4.0, 1.0)),  # ends exactly on a grid line
    ((600.0, 500.0), (600.0, 496.5)),  # along the right edge
    ((600.0, 500.0), (597.0, 497.0)),  # from the top-right corner
    ((598.5, 3.0), (600.0, 3.0)),  # onto the right edge
    ((0.0, 0.0), (0.0, 0.0)),  # no move
    ((10.0, 10.0), (10.0, 10.0)),  # no move on a corner
    ((3.0, 3.0), (3.0 - 3.9, 3.0)),  # leftwards to x < 0 would be clipped; here raw
]


@pytest.mark.parametrize("p0,p1", EDGE[:-1])
def test_edge_cases_agree_and_cover_the_segment(p0, p1):
    p0, p1 = np.array(p0), np.array(p1)
    scalar = traverse_segment(p0, p1, C, NX, NY)
    vec = segment_cells(p0[None], p1[None], C, NX, NY, 4.0)[0]
    assert sorted(vec[vec >= 0].tolist()) == sorted(scalar)
    assert len(set(scalar)) == len(scalar)  # no cell twice
    if np.any(p0 != p1):
        assert dense_cells(p0, p1) <= set(scalar)  # no cell skipped


def test_no_cell_skipped_nor_extra_on_random_segments(rng):
    p0, p1 = random_segments(rng, 300)
    for a, b in zip(p0, p1):
        cells = traverse_segment(a, b, C, NX, NY)
        assert set(cells) == dense_cells(a, b) | {cells[0]}
        assert len(set(cells)) == len(cells)


def test_long_segment_scalar_visits_every_cell_once():
    cells = traverse_segment(np.array([0.5, 0.5]), np.array([300.5, 200.3]), C, NX, NY)
    assert len(cells) == len(set(cells))
    assert dense_cells(np.array([0.5, 0.5]), np.array([300.5, 200.3]), 200001) <= set(cells)
