import numpy as np
import pytest
import torch

from kgrl.knowledge.cones import ConeConfig, project_to_cone, unit
from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn.bc import BCConfig, predict, train_bc
from kgrl.learn.ddpg import (
    DDPGConfig,
    actor_policy,
    load_bc_into_actor,
    make_ddpg,
    run_ddpg,
    scaled_env,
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
    net, _ = train_bc(know.points, a, PolicyReader(know.points, task.config),
                      BCConfig(style="mlp", epochs=50), task.config)
    return net


def test_initial_actor_reproduces_the_bc_network(task, bc_net, rng):
    model = make_ddpg(scaled_env(task), DDPGConfig(mode="guided"))
    load_bc_into_actor(model, bc_net)
    x = rng.uniform([0, 0], [600, 500], (500, 2))
    np.testing.assert_allclose(actor_policy(model, task.config)(x), predict(bc_net, x, task.config),
                               atol=1e-5)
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


def test_guided_run_freezes_the_actor_during_warmup(task, know, bc_net):
    cfg = DDPGConfig(mode="guided", steps=40, eval_every=20, warmup_steps=30, batch_size=16)
    w0 = [p.detach().clone() for p in bc_net.parameters()]
    r = run_ddpg(task, know, cfg, EvalConfig(n_starts=30), bc_net=bc_net)
    assert [h["step"] for h in r["history"]] == [20, 40]
    assert r["initial"]["mean_return"] > 0
    # the BC network itself is untouched; the actor has moved
    assert all(torch.equal(p, q) for p, q in zip(bc_net.parameters(), w0))
    moved = any(not torch.equal(a, b.to(a.dtype)) for a, b in zip(r["model"].actor.mu.parameters(),
                                                                   bc_net.net.parameters()))
    assert moved


def test_naive_run(task, know):
    r = run_ddpg(task, know, DDPGConfig(steps=40, eval_every=20, learning_starts=10, batch_size=16),
                 EvalConfig(n_starts=30))
    assert len(r["history"]) == 2 and np.isfinite(r["final"]["mean_return"])
    with pytest.raises(Exception, match="cloned knowledge network"):
        run_ddpg(task, know, DDPGConfig(mode="guided", steps=10))
