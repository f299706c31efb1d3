"""The memory state: the phase tracker, the reading per pass, and loops drawn with it."""

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.knowledge import phase as ph
from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn import kernels
from kgrl.learn.reader import PhaseFieldPolicy
from kgrl.learn.sampled_rl import RLConfig, SampledRL, phase_map
from kgrl.task import Task, TaskConfig
from kgrl.task.core import rollout
from kgrl.task.demos import DemoConfig, generate_demos
from kgrl.task.evaluate import stroke_metrics
from kgrl.task.shapes import standard


@pytest.fixture(scope="module")
def elle():
    """The cursive 'elle' (it crosses itself 4x), 6 on-line demonstrations, its knowledge."""
    tc = TaskConfig()
    task = Task(tc, standard("elle", tc))
    demos = generate_demos(task.standard, DemoConfig(profile="online", n_demos=6), tc)
    know = extract_knowledge(demos)
    return task, know, phase_map(know, tc, RLConfig(state="phase"))


def _crossing(know):
    """A time step t1 of the ProMP mean and a later t2 (another stage, not adjacent) where the
    mean passes within 3 units of itself: where a loop crosses itself."""
    m, st = know.stages.mean_traj, know.stages.step_stage
    d = np.linalg.norm(m[:, None] - m[None], axis=-1)
    far = np.abs(st[:, None] - st[None]) > 3
    t1, t2 = np.argwhere((d < 3) & far & (np.arange(len(m))[:, None] < np.arange(len(m))[None]))[0]
    return int(t1), int(t2)


def test_tracker_advances_along_the_stroke_one_window_at_a_time(elle):
    task, know, pm = elle
    m, st = know.stages.mean_traj, know.stages.step_stage
    k = np.zeros(1, dtype=np.int64)
    seen = []
    for p in m:
        k, _ = pm.track(k, p[None])
        seen.append(int(k[0]))
    seen = np.array(seen)
    steps = np.diff(seen)
    assert steps.min() >= -pm.back and steps.max() <= pm.ahead  # never past the window
    assert seen[-1] == know.stages.n - 1  # it reached the end
    # it followed the stroke's own stages (within the reading band) all along
    assert np.mean(np.abs(seen - st) <= 1) > 0.95


def test_tracker_keeps_the_pass_at_a_crossing_and_recovers_a_displaced_pen(elle):
    task, know, pm = elle
    t1, t2 = _crossing(know)
    m, st = know.stages.mean_traj, know.stages.step_stage
    x = m[t2][None]  # the crossing, as close to the later pass as it gets
    k, _ = pm.track(np.array([st[t1]]), x)
    assert abs(int(k[0]) - st[t1]) <= pm.ahead  # the first pass: no jump ahead to the later
    k, _ = pm.track(np.array([st[t2]]), x)
    assert abs(int(k[0]) - st[t2]) <= pm.ahead  # the later pass keeps the later stage
    # a pen put down in the middle of the stroke with phase 0 takes the stage of where it is
    mid = len(m) // 2
    k, _ = pm.track(np.array([0]), m[mid][None])
    assert abs(int(k[0]) - st[mid]) <= 1


def test_tracker_numpy_is_the_compiled_kernel(elle):
    task, know, pm = elle
    rng = np.random.default_rng(0)
    pos = rng.uniform([0, 0], [600, 500], (3000, 2))
    pos[:1000] = know.stages.mean_traj[rng.integers(0, len(know.stages.mean_traj), 1000)]
    phase = rng.integers(0, know.stages.n, len(pos))
    k, row = pm.track(phase, pos)
    for i in range(0, len(pos), 97):
        kk, rr = kernels.track(phase[i], pos[i, 0], pos[i, 1], pm.res, pm.nx, pm.ny, *pm.arrays())
        assert (kk, rr) == (k[i], row[i])
    assert kernels.PENALTY == ph.PENALTY


def test_each_pass_gets_its_own_states_and_readings(elle):
    task, know, pm = elle
    pos, stage, origin = ph.phase_states(pm, know.points, know.point_stage, band=1)
    n = len(know.points)
    assert np.array_equal(pos[:n], know.points) and np.array_equal(stage[:n], know.point_stage)
    extra = np.arange(len(pos)) >= n
    assert extra.sum() > 0  # the loops' other passes
    assert np.array_equal(pos[extra], know.points[origin[extra]])
    # every extra state is another pass: more than `band` stages from its point's own
    assert (np.abs(pm.delta(know.point_stage[origin[extra]], stage[extra])) > 1).all()
    # a stroke that never comes back to itself (an open arc) needs none
    tc = TaskConfig()
    arc = Task(tc, standard("s_curve", tc))
    k2 = extract_knowledge(generate_demos(arc.standard, DemoConfig(profile="online", n_demos=4), tc))
    pm2 = phase_map(k2, tc, RLConfig(state="phase"))
    pos2, _, _ = ph.phase_states(pm2, k2.points, k2.point_stage, band=1)
    assert len(pos2) < 1.05 * len(k2.points)


def _coverage(task, know, policy):
    path = rollout(task, know.start[None], policy, phase0=0)["paths"][0]
    return stroke_metrics(task, path)["coverage"]


@pytest.fixture(scope="module")
def trained(elle):
    task, know, _ = elle
    out = {}
    for state in ("position", "phase"):
        rl = SampledRL(task, know, RLConfig(state=state, iterations=30, refinements=2))
        for _ in range(30):
            rl.step()
        out[state] = rl
    return out


@pytest.mark.slow
def test_a_loop_that_crosses_itself_is_drawn_with_the_phase_state_only(elle, trained):
    task, know, _ = elle
    position = _coverage(task, know, trained["position"].policy)
    phase = _coverage(task, know, trained["phase"].policy)
    assert position < 0.5  # the paper's state goes straight on at the crossing
    assert phase > 0.8


def test_phase_rollouts_numpy_is_the_compiled_kernel(elle, trained, monkeypatch):
    task, know, _ = elle
    rl = trained["phase"]
    ia = np.arange(0, len(rl.points), 7)
    state = rl.rng.bit_generator.state
    first, _ = rl.candidates(ia)
    rl.rng.bit_generator.state = state
    a = rl.rollouts(ia, first)
    monkeypatch.setenv("KGRL_CORE_BACKEND", "numpy")
    b = rl.rollouts(ia, first)
    for key in ("G", "tau", "hit", "success"):
        assert np.array_equal(a[key], b[key]), key
    assert a["pen_steps"] == b["pen_steps"]


def test_the_compiled_drawing_is_the_stepped_one(elle, trained, monkeypatch):
    task, know, _ = elle
    pol = trained["phase"].policy
    starts = np.vstack([know.start, np.random.default_rng(1).uniform([0, 0], [600, 500], (20, 2))])
    a = rollout(task, starts, pol)
    monkeypatch.setenv("KGRL_CORE_BACKEND", "numpy")
    b = rollout(task, starts, pol)
    assert np.array_equal(a["paths"], b["paths"]) and np.array_equal(a["returns"], b["returns"])


def test_refinement_adds_states_with_the_tracked_phase(elle, trained):
    rl = trained["phase"]
    n_first = len(ph.phase_states(rl.pmap, rl.know.points, rl.know.point_stage, 1)[0])
    assert len(rl.points) > n_first  # two refinements added states
    new = np.arange(n_first, len(rl.points))
    # a refined state's stage is the one the tracker gives its position (as drawn), give or
    # take the window
    k, _ = rl.pmap.track(rl.stage[new], rl.points[new])
    assert (np.abs(rl.pmap.delta(k, rl.stage[new])) <= rl.pmap.ahead).all()


def test_phase_state_options_are_checked():
    with pytest.raises(ConfigError, match="state must be one of"):
        RLConfig(state="memory")
    with pytest.raises(ConfigError, match="naive learner"):
        RLConfig(state="phase", method="naive")
    with pytest.raises(ConfigError, match="phase_radius"):
        RLConfig(phase_radius=0)


def test_knowledge_only_policy_over_the_phase(elle):
    task, know, pm = elle
    from kgrl.learn.reader import PhaseReader

    pos, stage, origin = ph.phase_states(pm, know.points, know.point_stage, 1)
    a = 4.0 * ph_unit(know.knowledge_action(pos, 0, stage))
    reader = PhaseReader(pos, stage, np.arange(len(pos)) < len(know.points), pm)
    pol = PhaseFieldPolicy(reader, a, 4.0)
    assert pol.field.shape == (pm.n_cells + len(pm.ent_stage), 2)
    assert np.allclose(np.linalg.norm(pol.field, axis=1), 4.0)


def ph_unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_the_env_offers_the_phase_observation(elle):
    from gymnasium.utils.env_checker import check_env

    from kgrl.task.env import FlowerDrawEnv

    task, know, pm = elle
    env = FlowerDrawEnv(task=task, phase_map=pm)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0, options={"start": "standard"})
    assert obs.shape == (3,) and 0 < obs[2] < 1
    phis = [obs[2]]
    m = know.stages.mean_traj
    j = 0
    while j < len(m) - 1:  # follow the knowledge's mean, 4 units a step: the phase moves on
        while j < len(m) - 1 and np.linalg.norm(m[j] - obs[:2]) < task.config.max_step:
            j += 1
        a = (m[j] - obs[:2]) / task.config.max_step
        obs, *_ = env.step(np.clip(a, -1, 1).astype(np.float32))
        phis.append(obs[2])
    steps = np.diff(phis) * know.stages.n
    assert phis[-1] > 0.8 and steps.min() > -1.01 and steps.max() < 2.01, (steps.min(), steps.max())
    assert FlowerDrawEnv(task=task).observation_space.shape == (2,)  # the default unchanged
