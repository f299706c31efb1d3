import numpy as np
import pytest
import torch

from kgrl.knowledge.cones import ConeConfig, project_to_cone, unit
from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn.bc import BCConfig, predict, train_bc
from kgrl.learn.bc_config import MLPNet
from kgrl.learn.ddpg import (
    DDPGConfig,
    actor_policy,
    load_bc_into_actor,
    make_ddpg,
    run_ddpg,
    scaled_env,
    warm_up_critic,
)
from kgrl.learn.reader import PolicyReader
from kgrl.task.demos import generate_demos
from kgrl.task.evaluate import EvalConfig


@pytest.fixture(scope="module")
def know(task):
    return extract_knowledge(generate_demos(task.standard))


@pytest.fixture(scope="module")
def bc_net(task, know):
    a = 4.0 * unit(know.knowledge_action(know.points, 0))
    net, _ = train_bc(
        know.points,
        a,
        PolicyReader(know.points, task.config),
        BCConfig(style="mlp", epochs=50, mlp=MLPNet(epochs=50)),
        task.config,
    )
    return net


def test_initial_actor_reproduces_the_bc_network(task, bc_net, rng):
    model = make_ddpg(scaled_env(task), DDPGConfig(mode="guided"))
    load_bc_into_actor(model, bc_net)
    x = rng.uniform([0, 0], [600, 500], (500, 2))
    np.testing.assert_allclose(actor_policy(model, task.config)(x), predict(bc_net, x, task.config), atol=1e-5)
    for p, q in zip(model.actor.parameters(), model.actor_target.parameters()):
        assert torch.equal(p, q)


def test_project_to_cone(rng):
    a_know = rng.normal(size=(300, 2))
    a = rng.normal(0, 5, size=(300, 2))
    cfg = ConeConfig()
    p = project_to_cone(a, a_know, cfg)
    n = np.linalg.norm(p, axis=1)
    assert n.min() >= cfg.abs_min - 1e-9 and n.max() <= cfg.abs_max + 1e-9
    cos = (p * unit(a_know)).sum(1) / n
    assert np.arccos(np.clip(cos, -1, 1)).max() <= cfg.theta_guide / 2 + 1e-9
    inside = project_to_cone(p, a_know, cfg)
    np.testing.assert_allclose(inside, p, atol=1e-9)  # already in the cone: unchanged


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def _same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b))


def test_warmup_freezes_the_actor_and_updates_the_critic_and_its_target(task, bc_net):
    cfg = DDPGConfig(mode="guided", batch_size=16, learning_starts=0)
    model = make_ddpg(scaled_env(task), cfg)
    load_bc_into_actor(model, bc_net)
    actor, actor_t = _params(model.actor), _params(model.actor_target)
    critic, critic_t = _params(model.critic), _params(model.critic_target)
    warm_up_critic(model, 30)
    assert _same(actor, _params(model.actor)) and _same(actor_t, _params(model.actor_target))
    assert not _same(critic, _params(model.critic))
    # the target follows the critic (SB3 alone would skip this behind policy_delay)
    assert not _same(critic_t, _params(model.critic_target))
    gap0 = sum(float((a - b).abs().sum()) for a, b in zip(critic, critic_t))
    assert gap0 == 0.0  # SB3 starts the target as a copy
    model.learn(20, reset_num_timesteps=False)  # after the warm-up the actor learns
    assert not _same(actor, _params(model.actor))


def test_guided_run_counts_only_the_steps_after_warmup(task, know, bc_net):
    cfg = DDPGConfig(mode="guided", steps=40, eval_every=20, warmup_steps=30, batch_size=16)
    w0 = _params(bc_net)
    r = run_ddpg(task, know, cfg, EvalConfig(n_starts=30), bc_net=bc_net)
    assert [h["step"] for h in r["history"]] == [20, 40]
    assert r["model"].num_timesteps == 70 and r["model"].replay_buffer.size() == 70
    assert _same(w0, _params(bc_net))  # the BC network itself is untouched
    from kgrl.task.evaluate import evaluate_policy

    bc_eval = evaluate_policy(task, lambda p: predict(bc_net, p, task.config), know.start, EvalConfig(n_starts=30))
    assert r["initial"]["mean_return"] == pytest.approx(bc_eval["mean_return"], rel=1e-6)


def test_guided_exploration_is_projected_into_the_knowledge_cone(task, know, rng):
    """SB3's noisy action, at the pen's current position, lands in the cone around a_know."""
    a_know = lambda pos: unit(know.knowledge_action(pos, 0))
    cfg = DDPGConfig(mode="guided", noise_sigma=1.0)
    model = make_ddpg(scaled_env(task), cfg, cone_fn=a_know)
    cone = ConeConfig()
    for _ in range(50):
        pos = rng.uniform([20, 20], [580, 480], (1, 2))
        model._last_obs = ((pos - [300, 250]) / [300, 250]).astype(np.float32)
        action, buffer_action = model._sample_action(0, model.action_noise, 1)
        a = buffer_action[0].astype(float) * 4.0
        np.testing.assert_allclose(action, buffer_action)
        n = np.linalg.norm(a)
        assert cone.abs_min - 1e-5 <= n <= cone.abs_max + 1e-5
        cos = a @ a_know(pos)[0] / n
        assert np.arccos(np.clip(cos, -1, 1)) <= cone.theta_guide / 2 + 1e-5
    naive = make_ddpg(scaled_env(task), DDPGConfig(noise_sigma=1.0))
    outside = 0
    for _ in range(50):
        pos = rng.uniform([20, 20], [580, 480], (1, 2))
        naive._last_obs = ((pos - [300, 250]) / [300, 250]).astype(np.float32)
        a = naive._sample_action(0, naive.action_noise, 1)[1][0] * 4.0
        outside += np.arccos(np.clip(a @ a_know(pos)[0] / np.linalg.norm(a), -1, 1)) > np.pi / 3
    assert outside > 5  # without the cone, exploration goes every way


def test_speedups_learn_the_same_weights_to_the_bit(task):
    cfg = DDPGConfig(steps=80, learning_starts=10, batch_size=16)
    models = []
    for ref in (False, True):  # one after the other: SB3 seeds numpy's global generator
        models.append(make_ddpg(scaled_env(task), cfg, reference=ref))
        models[-1].learn(80)
    assert type(models[0].policy) is not type(models[1].policy)
    for part in ("actor", "critic", "critic_target"):
        assert _same(_params(getattr(models[0], part)), _params(getattr(models[1], part)))
    assert not _same(_params(models[0].actor), _params(make_ddpg(scaled_env(task), cfg).actor))


def test_naive_run_learns_from_its_own_experience(task, know, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's default log folder goes here
    cfg = DDPGConfig(steps=60, eval_every=20, learning_starts=10, batch_size=16)
    fresh = make_ddpg(scaled_env(task), cfg)  # same seed: the run's initial networks
    r = run_ddpg(task, know, cfg, EvalConfig(n_starts=30))
    assert [h["step"] for h in r["history"]] == [20, 40, 60]
    assert r["model"].replay_buffer.size() == 60
    assert _same(_params(fresh.actor), _params(make_ddpg(scaled_env(task), cfg).actor))
    assert not _same(_params(fresh.actor), _params(r["model"].actor))  # it learned
    x = np.random.default_rng(0).uniform([0, 0], [600, 500], (200, 2))
    assert not np.allclose(actor_policy(fresh, task.config)(x), r["policy"](x))
    assert not list(tmp_path.glob("SB3-*"))  # no empty SB3-<time> log folders left behind
    with pytest.raises(Exception, match="cloned knowledge network"):
        run_ddpg(task, know, DDPGConfig(mode="guided", steps=10))


def test_guided_exploration_uses_the_runs_cone(task, know, rng):
    """A narrower cone (the run's ConeConfig) is the one the exploration is projected into."""
    a_know = lambda pos: unit(know.knowledge_action(pos, 0))
    narrow = ConeConfig(theta_guide=0.2, abs_min=3.5, abs_max=3.8)
    model = make_ddpg(scaled_env(task), DDPGConfig(mode="guided", noise_sigma=1.0), cone_fn=a_know, cone=narrow)
    worst = 0.0
    for _ in range(50):
        pos = rng.uniform([20, 20], [580, 480], (1, 2))
        model._last_obs = ((pos - [300, 250]) / [300, 250]).astype(np.float32)
        _, buffer_action = model._sample_action(0, model.action_noise, 1)
        a = buffer_action[0].astype(float) * 4.0
        n = np.linalg.norm(a)
        assert 3.5 - 1e-5 <= n <= 3.8 + 1e-5
        worst = max(worst, np.arccos(np.clip(a @ a_know(pos)[0] / n, -1, 1)))
    assert worst <= 0.1 + 1e-5
