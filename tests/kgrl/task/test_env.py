import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import kgrl  # noqa: F401  registers the env
from kgrl.task.env import FlowerDrawEnv


@pytest.mark.slow
def test_check_env_without_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("kgrl/FlowerDraw-v0", render_mode="rgb_array")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_registered_with_time_limit():
    env = gym.make("kgrl/FlowerDraw-v0")
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert not term
    assert trunc and env.unwrapped.task.config.episode_steps == 200  # the flower's budget


@pytest.mark.slow
def test_seeding_is_reproducible():
    a, b = FlowerDrawEnv(), FlowerDrawEnv()
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(0)
    for _ in range(50):
        act = rng.uniform(-1, 1, 2).astype(np.float32)
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1] == rb[1]
    assert not np.array_equal(FlowerDrawEnv().reset(seed=8)[0], oa)


def test_spaces_and_start_options():
    env = FlowerDrawEnv()
    obs, _ = env.reset(options={"start": "standard"})
    np.testing.assert_allclose(obs, env.task.start, atol=1e-4)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, _ = env.reset(options={"start": (1000.0, -5.0)})
    np.testing.assert_array_equal(obs, [600.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        env.reset(options={"start": (np.nan, 1.0)})


def test_invalid_action_raises():
    env = FlowerDrawEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape \\(2,\\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.inf, 0.0]))


def test_action_is_scaled_and_length_clipped():
    env = FlowerDrawEnv()
    env.reset(options={"start": (300.0, 100.0)})
    obs, *_ = env.step(np.array([1.0, 1.0], np.float32))
    assert np.linalg.norm(obs - [300.0, 100.0]) == pytest.approx(4.0, abs=1e-4)


def test_render_shows_map_and_path():
    env = FlowerDrawEnv(render_mode="rgb_array")
    env.reset(options={"start": (50.0, 50.0)})
    for _ in range(20):
        env.step(np.array([1.0, 0.0], np.float32))
    img = env.render()
    assert img.shape == (500, 600, 3) and img.dtype == np.uint8
    assert (img == 20).all(axis=2).sum() > 500  # black line pixels
    row = 500 - 1 - 50
    assert tuple(img[row, 100]) == (31, 119, 180)  # the pen path (blue)
    with pytest.raises(ValueError, match="render_mode"):
        FlowerDrawEnv(render_mode="human")
