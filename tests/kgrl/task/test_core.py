import numpy as np
import pytest

from kgrl.task.core import BatchCore, clip_actions, rollout
from kgrl.task.env import FlowerDrawEnv
from kgrl.task.scoring import polyline_return, reference_score


def test_clip_actions_bounds_length(rng):
    a = rng.normal(0, 10, (1000, 2))
    c = clip_actions(a, 4.0)
    n = np.linalg.norm(c, axis=1)
    assert n.max() < 4.0
    short = np.linalg.norm(a, axis=1) < 3.9
    np.testing.assert_array_equal(c[short], a[short])


def test_env_and_core_give_identical_returns(task, rng):
    n = 40
    starts = np.vstack(
        [
            rng.uniform([0, 0], [600, 500], (n - 14, 2)),
            task.standard.points[::100],
            [[0, 0], [600, 500], [600, 0], [300, 250]],
        ]
    )
    acts = rng.uniform(-4, 4, (n, 200, 2))
    acts[:8] = np.round(acts[:8])  # grid-aligned and zero components
    acts[-14:-4] = np.round(acts[-14:-4] / 2) * 2  # axis moves from points on the flower
    acts[-4:, :, 0] = 0.0  # pure vertical moves, some along the canvas edge
    core = BatchCore(task, n)
    core.reset(starts)
    ret_core = np.zeros(n)
    for t in range(200):
        ret_core += core.step(acts[:, t])
    env = FlowerDrawEnv(task=task)
    ret_env = []
    for i in range(n):
        env.reset(options={"start": starts[i]})
        ret_env.append(sum(env.step(acts[i, t] / task.config.max_step)[1] for t in range(200)))
    np.testing.assert_array_equal(ret_core, np.array(ret_env))
    assert ret_core.max() > 100  # the comparison includes rewarded paths


def test_rewards_are_one_time(task):
    core = BatchCore(task, 1)
    p = task.standard.points[0]
    core.reset(p[None])
    r1 = core.step(np.array([[0.0, 3.0]]))[0]
    r2 = core.step(np.array([[0.0, -3.0]]))[0]
    assert r1 >= 100 and r2 == 0.0


def test_memory_is_per_pen(task):
    core = BatchCore(task, 2)
    p = task.standard.points[0]
    core.reset(np.array([p, p]))
    r = core.step(np.array([[0.0, 3.0], [0.0, 3.0]]))
    assert r[0] == r[1] > 0


def test_step_subset_keeps_others(task):
    core = BatchCore(task, 3)
    core.reset(np.array([[10.0, 10], [20, 20], [30, 30]]))
    core.step(np.array([[1.0, 0], [1.0, 0]]), idx=np.array([0, 2]))
    np.testing.assert_allclose(core.pos, [[11, 10], [20, 20], [31, 30]])


def test_border_clips_and_pays_nothing_outside(task):
    core = BatchCore(task, 1)
    core.reset(np.array([[599.0, 1.0]]))
    r = core.step(np.array([[3.0, -3.0]]))
    np.testing.assert_allclose(core.pos, [[600.0, 0.0]])
    assert r[0] == 0.0


def test_tracing_the_standard_matches_polyline_return(task):
    pts = task.standard.resample(task.config.max_step)
    steps = np.diff(pts, axis=0)
    core = BatchCore(task, 1)
    core.reset(pts[:1])
    total = sum(core.step(s[None])[0] for s in steps)
    assert total == pytest.approx(polyline_return(task, pts))
    assert total == pytest.approx(reference_score(task))
    assert core.coverage()[0] > 0.99


def test_rollout_shapes(task):
    out = rollout(task, np.full((5, 2), 300.0), lambda p: np.ones_like(p), steps=7)
    assert out["paths"].shape == (5, 8, 2) and out["rewards"].shape == (5, 7)
    assert out["returns"].shape == (5,) and out["coverage"].shape == (5,)


def _hard_actions(rng, n, steps):
    """Random moves plus the hard cases: grid-aligned, zero, axis-parallel, along the edges,
    longer than the bound (clipped), tiny."""
    a = rng.uniform(-5, 5, (n, steps, 2))
    a[: n // 8] = np.round(a[: n // 8])
    a[n // 8 : n // 4] = np.round(a[n // 8 : n // 4] / 2) * 2
    a[n // 4 : n // 4 + 20, :, 0] = 0.0
    a[n // 4 + 20 : n // 4 + 40] = 0.0
    a[n // 4 + 40 : n // 4 + 60] *= 1e-7
    a[n // 4 + 60 : n // 4 + 80] *= 10
    return a


@pytest.mark.parametrize("cell,max_step", [(2.0, 4.0), (2.0, 3.0), (1.0, 4.0), (2.5, 4.0)])
@pytest.mark.slow
def test_numba_kernel_is_bit_identical_to_numpy(rng, cell, max_step):
    """The compiled core against its numpy reference: rewards, positions and one-time memory
    equal to the bit, for whole batches and for subsets of pens."""
    from kgrl.task import Task, TaskConfig

    task = Task(TaskConfig(cell=cell, max_step=max_step))
    n, steps = 400, 60
    starts = np.vstack(
        [
            rng.uniform([0, 0], [600, 500], (n - 8, 2)),
            [[0, 0], [600, 500], [600, 0], [0, 500], [300, 250], [2, 2], [598, 4], [4, 498]],
        ]
    )
    starts[:40] = np.round(starts[:40] / cell) * cell  # on grid lines and corners
    acts = _hard_actions(rng, n, steps)
    cores = [BatchCore(task, n, backend=b) for b in ("numba", "numpy")]
    for c in cores:
        c.reset(starts)
    for t in range(steps):
        idx = None if t % 3 else np.sort(rng.choice(n, n // 2, replace=False))
        a = acts[:, t] if idx is None else acts[idx, t]
        r = [c.step(a, idx=idx) for c in cores]
        np.testing.assert_array_equal(r[0], r[1])
        np.testing.assert_array_equal(cores[0].pos, cores[1].pos)
    np.testing.assert_array_equal(cores[0].visited, cores[1].visited)
    assert cores[0].visited.sum() > 1000


@pytest.mark.parametrize("cell,max_step", [(2.0, 4.0), (2.0, 3.0), (2.5, 4.0)])
def test_following_paths_in_one_call_equals_stepping_them(rng, cell, max_step):
    """:meth:`BatchCore.follow` (one compiled call) against stepping the same paths from Python
    with either backend: returns, end positions and one-time memory equal to the bit. The paths
    include jumps longer than a step (clipped) and points off the canvas (clamped)."""
    from kgrl.task import Task, TaskConfig

    task = Task(TaskConfig(cell=cell, max_step=max_step))
    n, T = 24, 80
    std = task.standard.resample(max_step * 0.9)[: T + 1]
    paths = std[None] + rng.normal(0, 3.0, (n, T + 1, 2))
    paths[:4, 40:] += rng.normal(0, 40.0, (4, T - 39, 2))  # jumps far beyond a step
    paths[4:6, 10:20] = [-5.0, 510.0]  # off the canvas
    results = []
    for backend in ("numba", "numpy"):
        stepped = BatchCore(task, n, backend=backend)
        stepped.reset(paths[:, 0])
        total = np.zeros(n)
        for t in range(T):
            total += stepped.step(paths[:, t + 1] - stepped.pos)
        followed = BatchCore(task, n, backend=backend)
        followed.reset(paths[:, 0])
        results.append((total, stepped, followed.follow(paths[:, 1:]), followed))
    for total, stepped, got, followed in results:
        np.testing.assert_array_equal(got, total)
        np.testing.assert_array_equal(followed.pos, stepped.pos)
        np.testing.assert_array_equal(followed.visited, stepped.visited)
    np.testing.assert_array_equal(results[0][2], results[1][2])
    assert results[0][2].min() > 0 and len(np.unique(results[0][2])) > n // 2
    with pytest.raises(ValueError, match=r"paths must have shape \(24, T, 2\)"):
        results[0][3].follow(paths[:5, 1:])


def test_unknown_backend(task):
    from kgrl.errors import ConfigError

    with pytest.raises(ConfigError, match="backend must be one of"):
        BatchCore(task, 2, backend="cuda")


def test_a_read_only_install_caches_kernels_in_a_writable_folder(tmp_path):
    """A system-wide install: the package folder is read-only, so numba's own cache beside
    the source fails ("no locator available"); kgrl points it at the user's cache, or a
    temporary folder, or compiles without caching — never a traceback."""
    import os

    from kgrl.task.kernels import numba_cache_dir

    pkg = str(tmp_path / "site" / "kgrl" / "task")
    ok = {str(tmp_path / "xdg" / "kgrl" / "numba")}
    writable = lambda d: str(d) in ok
    assert numba_cache_dir(pkg, {"XDG_CACHE_HOME": str(tmp_path / "xdg")}, writable) == str(
        tmp_path / "xdg" / "kgrl" / "numba"
    )
    assert numba_cache_dir(pkg, {}, lambda d: False) == ""  # nowhere: no cache
    assert numba_cache_dir(pkg, {"NUMBA_CACHE_DIR": "/x"}, lambda d: False) is None  # the user's
    assert numba_cache_dir(pkg, {}, lambda d: True) is None  # beside the source: numba's own
    tmp_only = os.path.join(__import__("tempfile").gettempdir(), f"kgrl-{os.getuid()}", "kgrl", "numba")
    assert numba_cache_dir(pkg, {}, lambda d: str(d) == tmp_only) == tmp_only
