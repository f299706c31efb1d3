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
    starts = np.vstack([rng.uniform([0, 0], [600, 500], (n - 14, 2)),
                        task.standard.points[::100], [[0, 0], [600, 500], [600, 0], [300, 250]]])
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
