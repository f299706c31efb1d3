"""The method's equations, one behaviour each, with inputs that tell the right rule from its
near misses (each test names the wrong rule it rules out)."""

import numpy as np
import pytest

from kgrl.knowledge.cones import rotate, unit
from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn.sampled_rl import RLConfig, SampledRL
from kgrl.task.demos import generate_demos


@pytest.fixture(scope="module")
def know(task):
    return extract_knowledge(generate_demos(task.standard))


def small(**kw):
    return RLConfig(
        **{"iterations": 5, "n_cone": 8, "n_local": 3, "max_steps": 30, "refinements": 0, "curriculum_iters": 0, **kw}
    )


def _angle(u, v):
    u, v = unit(u), unit(v)
    return np.arccos(np.clip((u * v).sum(-1), -1, 1))


def test_cones_open_around_the_knowledge_action_not_the_current_one(task, know):
    """Eq. 7-9: the cone's axis is a_know (wrong: the current action a^s)."""
    rl = SampledRL(task, know, small(resample_knowledge=False))
    rl.a = 4.0 * unit(rotate(rl.a_know, np.pi * 0.75))  # current actions far from a_know
    ia = np.arange(0, len(rl.points), 5)
    first, _ = rl.candidates(ia)
    cone = first[:, 1 : 1 + rl.cfg.n_cone]
    to_know = _angle(cone, rl.a_know[ia][:, None])
    assert to_know.max() <= rl.cone.theta_guide / 2 + 1e-9
    assert _angle(cone, rl.a[ia][:, None]).min() > np.pi / 3


def test_bootstrap_reads_the_q_of_the_state_reached(task, know):
    """Eq. 10: G = Σ γ1^t R + γ2 γ1^τ Q_{s'} with s' the state reached (wrong: the start's Q)."""
    rl = SampledRL(task, know, small())
    i = int(np.argmin(np.linalg.norm(rl.points - know.start, axis=1)))
    a = rl.a[i][None, None]
    ro = rl.rollouts(np.array([i]), a)
    hit, tau = int(ro["hit"][0, 0]), int(ro["tau"][0, 0])
    assert ro["success"][0, 0] and hit != i
    rl.Q[:] = 0.0
    rl.Q[hit], rl.Q[i] = 1000.0, 5000.0
    G = rl.rollouts(np.array([i]), a)["G"][0, 0]
    rl.Q[:] = 0.0
    G0 = rl.rollouts(np.array([i]), a)["G"][0, 0]
    assert pytest.approx(G0 + rl.cfg.gamma2 * rl.gamma1**tau * 1000.0) == G
    assert rl.gamma1 != rl.cfg.gamma2  # so a swap of the two would show


def test_library_entry_value_blends_towards_what_its_exploration_earned(task, know):
    """Eq. 12: a local exploration of library entry j moves v_j by α_L towards its return
    (wrong: v_j kept, or replaced)."""
    rl = SampledRL(task, know, small(alpha_l=0.25))
    i = 0
    rl.lib_a[i] = 0.0
    rl.lib_v[i] = -np.inf
    rl.lib_a[i, 0], rl.lib_v[i, 0] = [4.0, 0.0], 100.0
    R = 1 + rl.cfg.n_cone + rl.cfg.n_local
    first = np.zeros((1, R, 2))
    first[0, -rl.cfg.n_local :] = [0.0, 4.0]
    G = np.full((1, R), -1000.0)  # punished: nothing new enters the library
    G[0, -rl.cfg.n_local] = 300.0  # the one exploration of entry 0 earned 300
    parent = np.full((1, rl.cfg.n_local), -1)
    parent[0, 0] = 0
    rl._update_library(np.array([i]), first, G, parent)
    assert rl.lib_v[i, 0] == pytest.approx(0.75 * 100.0 + 0.25 * 300.0)
    # it earned more, so the entry's action moved towards the explored one by α_L too
    np.testing.assert_allclose(rl.lib_a[i, 0], 0.75 * np.array([4.0, 0.0]) + 0.25 * np.array([0.0, 4.0]))


def test_local_explorations_perturb_the_librarys_best_entries(task, know):
    """§4.2: minor local explorations start from the library's best entries once it has any
    (wrong: always from the current action)."""
    rl = SampledRL(task, know, small(local_angle=0.05, local_length=0.1))
    ia = np.arange(0, len(rl.points), 7)
    best = 4.0 * unit(rotate(rl.a[ia], np.pi / 2))  # the library's best: a quarter turn away
    rl.lib_a[ia, 0], rl.lib_v[ia, 0] = best, 10.0
    first, parent = rl.candidates(ia)
    local = first[:, -rl.cfg.n_local :]
    assert (parent[:, 0] == 0).all()
    assert _angle(local[:, 0], best).max() < 0.3  # around the library's entry ...
    assert _angle(local[:, 0], rl.a[ia]).min() > np.pi / 2 - 0.3  # ... not the current action


def test_bc_jitter_samples_are_labelled_where_they_land(task):
    """§4.3's augmentation: a jittered copy is labelled by reading the sampled policy at its
    own position (wrong: the action of the point it was jittered from)."""
    from kgrl.learn.bc import training_data
    from kgrl.learn.bc_config import BCConfig
    from kgrl.learn.reader import PolicyReader

    rng = np.random.default_rng(0)
    pts = rng.uniform([100, 100], [500, 400], (300, 2))
    ang = (pts[:, 0] - 300) / 15.0  # a field that turns fast across the canvas
    acts = 4.0 * np.stack([np.cos(ang), np.sin(ang)], 1)
    reader = PolicyReader(pts, task.config, k=4)
    cfg = BCConfig(style="fourier", augment=1, jitter=6.0, seed=3)
    x, y = training_data(pts, acts, reader, cfg, task.config)
    jit = x[len(pts) :]
    want = reader.read(acts, jit, 4.0) / task.config.max_step
    np.testing.assert_allclose(
        y[len(pts) :], want / np.maximum(np.linalg.norm(want, axis=1, keepdims=True), 1.0) * 0.999
    )
    assert np.abs(y[len(pts) :] - acts / 4.0 * 0.999).max() > 0.5  # not the origin's


def test_the_env_pays_each_cell_once_per_episode(task):
    """The one-time reward: a cell pays on the first pass only, and again after reset
    (wrong: paid on every pass, or never cleared)."""
    from kgrl.task.env import FlowerDrawEnv

    env = FlowerDrawEnv(task=task)
    env.reset(seed=0, options={"start": "standard"})
    r1 = env.step(np.array([0.0, 1.0], np.float32))[1]
    r2 = env.step(np.array([0.0, -1.0], np.float32))[1]  # back over the same cells
    r3 = env.step(np.array([0.0, 1.0], np.float32))[1]
    assert r1 > 0 and r2 == 0.0 and r3 == 0.0
    env.reset(seed=0, options={"start": "standard"})
    assert env.step(np.array([0.0, 1.0], np.float32))[1] == r1
