
import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn.sampled_rl import RLConfig, SampledRL
from kgrl.task.core import rollout
from kgrl.task.demos import generate_demos


@pytest.fixture(scope="module")
def know(task):
    return extract_knowledge(generate_demos(task.standard))


def small(**kw):
    return RLConfig(**{"iterations": 5, "n_cone": 4, "n_local": 2, "max_steps": 30, **kw})


def test_config_validation():
    with pytest.raises(ConfigError, match="method must be"):
        RLConfig(method="ddpg")
    with pytest.raises(ConfigError, match="alpha_a must be in"):
        RLConfig(alpha_a=2.0)


def test_init_follows_knowledge_and_curriculum(task, know):
    rl = SampledRL(task, know, small())
    np.testing.assert_allclose(np.linalg.norm(rl.a, axis=1), 4.0)
    cos = (rl.a * rl.a_know).sum(1) / np.linalg.norm(rl.a_know, axis=1) / 4.0
    assert cos.min() > 0.999
    first = rl.active_from == 0
    assert 0 < first.sum() < len(rl.points)  # near-demo points first
    naive = SampledRL(task, know, small(method="naive"))
    assert (naive.active_from == 0).all()
    assert np.mean((naive.a * rl.a).sum(1) > 0) < 0.7  # random directions


def test_candidates_shapes_and_cone(task, know):
    rl = SampledRL(task, know, small())
    ia = np.arange(50)
    first, parent = rl.candidates(ia)
    assert first.shape == (50, 1 + 4 + 2, 2) and parent.shape == (50, 2)
    assert (parent == -1).all()  # empty library: locals perturb the current action
    np.testing.assert_array_equal(first[:, 0], rl.a[ia])
    ang = np.arccos(np.clip((first[:, 1:5] * rl.a[ia][:, None]).sum(-1) /
                            np.linalg.norm(first[:, 1:5], axis=-1) / 4.0, -1, 1))
    assert ang.max() < np.pi / 3 + 0.35  # within the cone (anchor redrawn, so a little slack)


def test_returns_follow_eq10(task, know):
    """A rollout that cannot reach a later stage (pointing backwards) is punished; one that
    does gets discounted rewards plus the bootstrapped Q."""
    rl = SampledRL(task, know, small(curriculum_iters=0))
    i = int(np.argmin(np.linalg.norm(rl.points - know.start, axis=1)))
    fwd = rl.a[i]
    ro = rl.rollouts(np.array([i]), np.stack([fwd, -fwd])[None])
    assert ro["success"][0, 0] and ro["G"][0, 0] > 0
    rl.Q[:] = 1000.0
    ro2 = rl.rollouts(np.array([i]), fwd[None, None])
    tau = ro2["tau"][0, 0]
    assert ro2["G"][0, 0] == pytest.approx(ro["G"][0, 0] + 0.9 * 0.9 ** tau * 1000.0)
    paper = SampledRL(task, know, small(curriculum_iters=0, bootstrap="paper"))
    paper.Q[:] = 1000.0
    ro3 = paper.rollouts(np.array([i]), fwd[None, None])
    assert ro3["G"][0, 0] == pytest.approx(ro["G"][0, 0] + 0.9 * 1000.0)


def test_punishment(task, know):
    rl = SampledRL(task, know, small(curriculum_iters=0, max_steps=1))
    # one step of length 0 never leaves the start's Voronoi cell -> punished
    ro = rl.rollouts(np.array([0, 1]), np.zeros((2, 1, 2)))
    np.testing.assert_array_equal(ro["G"], -1000.0)


def test_iterations_improve_the_policy(task, know):
    rl = SampledRL(task, know, RLConfig(iterations=8, seed=1, curriculum_iters=5))
    before = rollout(task, know.start[None], rl.policy, 200)["returns"][0]
    for _ in range(8):
        stats = rl.step()
    after = rollout(task, know.start[None], rl.policy, 200)["returns"][0]
    assert after > 1.5 * before
    assert stats["active"] == len(rl.points) and stats["rollouts"] == 16 * len(rl.points)
    assert np.isfinite(rl.lib_v).any() and rl.lib_v.max() > 0
    # the library is sorted best-first and capped
    v = np.where(np.isfinite(rl.lib_v), rl.lib_v, -1e18)
    assert (np.diff(v, axis=1) <= 0).all()


def test_same_seed_same_run_and_state_round_trip(task, know):
    a = SampledRL(task, know, small(seed=3))
    b = SampledRL(task, know, small(seed=3))
    for _ in range(3):
        a.step()
        b.step()
    np.testing.assert_array_equal(a.a, b.a)
    st = a.state()
    c = SampledRL(task, know, small(seed=99))
    c.load_state(st["arrays"], st["iteration"], st["rng"])
    a.step()
    c.step()
    np.testing.assert_array_equal(a.a, c.a)
    np.testing.assert_array_equal(a.Q, c.Q)


def test_naive_runs_full_rollouts(task, know):
    rl = SampledRL(task, know, small(method="naive", max_steps=10))
    st = rl.step()
    assert st["pen_steps"] == 10 * st["rollouts"] and st["success_rate"] == 1.0
