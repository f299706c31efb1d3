import itertools

import numpy as np
import pytest

from kgrl.knowledge.dtw import align_demos, dtw, medoid_index


def brute_dtw(a, b):
    """Textbook recursion over the full cost matrix."""
    n, m = len(a), len(b)
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0
    for i, j in itertools.product(range(1, n + 1), range(1, m + 1)):
        D[i, j] = np.linalg.norm(a[i - 1] - b[j - 1]) + min(D[i - 1, j], D[i, j - 1], D[i - 1, j - 1])
    return D[n, m]


@pytest.mark.parametrize("n,m", [(1, 1), (1, 5), (7, 3), (12, 12), (20, 9)])
def test_dtw_matches_brute_force(rng, n, m):
    a, b = rng.normal(size=(n, 2)), rng.normal(size=(m, 2))
    cost, path = dtw(a, b)
    assert cost == pytest.approx(brute_dtw(a, b))
    # the path is a valid warping path and its cost is the DTW cost
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(axis=1) >= 1)
    assert np.linalg.norm(a[path[:, 0]] - b[path[:, 1]], axis=1).sum() == pytest.approx(cost)


@pytest.mark.parametrize("n,m", [(1, 1), (1, 6), (6, 1), (9, 7), (300, 410)])
def test_compiled_dtw_is_the_numpy_reference_to_the_bit(rng, n, m):
    from kgrl.knowledge.dtw import _dtw_compiled, dtw_numpy

    if _dtw_compiled is None:
        pytest.skip("numba not installed")
    a, b = rng.normal(size=(n, 2)) * 50, rng.normal(size=(m, 2)) * 50
    (c1, p1), (c2, p2) = dtw(a, b), dtw_numpy(a, b)
    assert c1 == c2 and np.array_equal(p1, p2)
    # ties (repeated points, zero cost everywhere on the path): the same path is chosen
    a = np.array([[0, 0], [1, 0], [1, 0], [2, 0], [2, 0]], float)
    b = np.array([[0, 0], [0, 0], [1, 0], [2, 0]], float)
    (c1, p1), (c2, p2) = dtw(a, b), dtw_numpy(a, b)
    assert c1 == c2 == 0.0 and np.array_equal(p1, p2)


def test_dtw_of_time_warped_copy_is_small(rng):
    t = np.linspace(0, 1, 200)
    a = np.stack([np.cos(6 * t), np.sin(6 * t)], 1)
    warp = t**1.5
    b = np.stack([np.cos(6 * warp), np.sin(6 * warp)], 1)
    assert dtw(a, b)[0] < 0.1 * np.linalg.norm(a - b, axis=1).sum()


def test_medoid_and_alignment(rng):
    t = [np.linspace(0, 1, n) ** p for n, p in [(80, 1.0), (120, 1.3), (60, 0.8), (100, 1.1)]]
    demos = [np.stack([np.cos(5 * x), np.sin(5 * x)], 1) + rng.normal(0, 0.01, (len(x), 2)) for x in t]
    odd = demos + [demos[0][::-1].copy()]  # a reversed demo is never the medoid
    assert medoid_index(odd) != 4
    aligned, ref = align_demos(demos, n_points=50)
    assert aligned.shape == (4, 50, 2)
    # after alignment the demos agree point by point
    assert np.abs(aligned - aligned.mean(axis=0)).max() < 0.15
    np.testing.assert_allclose(aligned[:, 0], np.tile(demos[0][0], (4, 1)), atol=0.05)


def test_cost_matrix_equals_our_dtw_to_the_bit():
    from kgrl.knowledge.dtw import cost_matrix, dtw
    from kgrl.task import StandardTrajectory, generate_demos

    demos = generate_demos(StandardTrajectory.flower())[:5]
    m = cost_matrix(demos)
    for i in range(5):
        assert m[i, i] == 0
        for j in range(i + 1, 5):
            assert m[i, j] == m[j, i] == dtw(demos[i], demos[j])[0]


@pytest.mark.slow
def test_a_demonstration_unlike_the_others_is_named(tmp_path, capsys):
    """A reversed demo among good ones: flagged by DTW cost, the warning names its file."""
    from kgrl.cli import main
    from kgrl.knowledge.dtw import outliers
    from kgrl.task import StandardTrajectory, generate_demos, save_demos

    demos = generate_demos(StandardTrajectory.flower())[:6]
    assert outliers(demos) == []
    odd = generate_demos(StandardTrajectory.flower())[6][::-1] * [0.5, 0.5] + [150, 120]
    found = outliers(demos + [odd])
    assert [i for i, _, _ in found] == [6] and found[0][1] > 3 * found[0][2]
    save_demos(demos + [odd], tmp_path / "d")
    (tmp_path / "d" / "demos.npz").unlink()  # read the CSV files
    assert (
        main(
            [
                "train",
                "--demos",
                str(tmp_path / "d"),
                "--out",
                str(tmp_path / "r"),
                "--no-progress",
                "--rl-iterations",
                "1",
                "--rl-n-cone",
                "2",
                "--rl-n-local",
                "1",
                "--bc-epochs",
                "5",
                "--eval-n-starts",
                "10",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "demo_006.csv: unlike the other demonstrations" in err
