import numpy as np
import pytest

from kgrl.learn.reader import PolicyReader
from kgrl.task import TaskConfig


@pytest.fixture(scope="module")
def setup():
    rng = np.random.default_rng(7)
    points = rng.uniform([0, 0], [600, 500], (120, 2))
    ang = rng.uniform(0, 2 * np.pi, 120)
    actions = 4.0 * np.stack([np.cos(ang), np.sin(ang)], 1)
    return points, actions, rng.uniform([0, 0], [600, 500], (300, 2))


@pytest.mark.parametrize("k", [1, 4, 7])
def test_read_is_the_inverse_distance_average_of_the_k_nearest(setup, k):
    """Brute force at each lookup cell's centre: weights 1/d over the k nearest sample points."""
    points, actions, pos = setup
    reader = PolicyReader(points, TaskConfig(), k=k, resolution=2.0)
    centre = (np.floor(pos / 2.0) + 0.5) * 2.0
    d = np.linalg.norm(centre[:, None] - points[None], axis=2)
    nearest = np.argsort(d, axis=1)[:, :k]
    w = 1.0 / np.take_along_axis(d, nearest, 1)
    expect = (w[..., None] * actions[nearest]).sum(1) / w.sum(1, keepdims=True)
    np.testing.assert_allclose(reader.read(actions, pos), expect, atol=1e-9)
    np.testing.assert_array_equal(reader.nearest_sample(pos), nearest[:, 0])


def test_renormalised_read_keeps_the_direction_at_the_set_length(setup):
    points, actions, pos = setup
    reader = PolicyReader(points, TaskConfig(), k=4)
    raw = reader.read(actions, pos)
    norm = reader.read(actions, pos, length=4.0)
    np.testing.assert_allclose(np.linalg.norm(norm, axis=1), 4.0)
    cos = (raw * norm).sum(1) / np.linalg.norm(raw, axis=1) / 4.0
    np.testing.assert_allclose(cos, 1.0, atol=1e-12)
    assert np.linalg.norm(raw, axis=1).min() < 3.0  # averaging shortened some: renorm matters


def test_field_equals_read(setup):
    points, actions, pos = setup
    reader = PolicyReader(points, TaskConfig(), k=4)
    np.testing.assert_array_equal(reader.read_field(reader.field(actions, 4.0), pos), reader.read(actions, pos, 4.0))


@pytest.mark.parametrize("k", [1, 4, 7])
@pytest.mark.parametrize("length", [0.0, 4.0])
def test_compiled_field_is_bit_identical_to_the_numpy_reference(setup, k, length):
    points, actions, _ = setup
    a = actions.copy()
    a[:5] = 0.0  # zero actions: the renormalisation leaves them alone
    reader = PolicyReader(points, TaskConfig(), k=k)
    fast = reader.field(a, length)
    np.testing.assert_array_equal(fast, reader.field(a, length, backend="numpy"))
    assert fast.shape == (reader.nx * reader.ny, 2) and np.isfinite(fast).all()


@pytest.mark.parametrize("cell", [2.0, 1.0])
@pytest.mark.slow
def test_field_policy_rollout_in_the_kernel_equals_stepping_it(setup, cell):
    """rollout() runs a FieldPolicy inside the compiled kernel: the same returns, paths and
    coverage as calling it step by step from Python (and as the numpy core)."""
    from kgrl.learn.reader import FieldPolicy
    from kgrl.task import Task, rollout

    points, actions, pos = setup
    task = Task(TaskConfig(cell=cell))
    pol = FieldPolicy(PolicyReader(points, task.config, k=4), actions, 4.0)
    fast = rollout(task, pos, pol, steps=60)
    slow = rollout(task, pos, lambda p: pol(p), steps=60)
    for key in ("returns", "paths", "rewards", "coverage"):
        np.testing.assert_array_equal(fast[key], slow[key])
    assert fast["returns"].max() > 0
