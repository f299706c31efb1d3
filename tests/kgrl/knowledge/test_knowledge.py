import dataclasses

import numpy as np
import pytest

from kgrl.errors import ConfigError, RunFolderError
from kgrl.knowledge.cones import ConeConfig, cone_actions, unit
from kgrl.knowledge.extract import Knowledge, KnowledgeConfig, extract_knowledge
from kgrl.knowledge.sampling import SamplingConfig, sample_task_space
from kgrl.knowledge.stages import segment_stages
from kgrl.task import TaskConfig
from kgrl.task.core import rollout
from kgrl.task.demos import generate_demos


@pytest.fixture(scope="module")
def demos(task):
    return generate_demos(task.standard)


@pytest.fixture(scope="module")
def know(demos):
    return extract_knowledge(demos)


def test_stages_respect_eq4(know):
    st, cfg = know.stages, know.config
    m = st.mean_traj
    assert st.t_start[0] == 0 and st.t_end[-1] == len(m) - 1
    np.testing.assert_array_equal(st.t_start[1:], st.t_end[:-1] + 1)
    for a, b in zip(st.t_start, st.t_end):
        assert b - a <= cfg.t_thre
        assert np.linalg.norm(m[a : b + 1] - m[a], axis=1).max() <= cfg.l_thre
    np.testing.assert_array_equal(st.times, (st.t_start + st.t_end) // 2)
    assert st.cyclic and 20 <= st.n <= 45


def test_a_new_stage_starts_when_distance_is_exceeded():
    line = np.stack([np.arange(10.0) * 3, np.zeros(10)], 1)
    st = segment_stages(line, line[None], l_thre=7.0, t_thre=100, cyclic=False)
    np.testing.assert_array_equal(st.t_start, [0, 3, 6, 9])
    st = segment_stages(line, line[None], l_thre=1e3, t_thre=4, cyclic=False)
    np.testing.assert_array_equal(st.t_start, [0, 5])


def test_turn_back_ends_a_stage_at_the_turn_of_a_retraced_tip():
    # down a stem 12 units and back up the same line: eq. 4's 20-unit ball holds both legs
    y = np.r_[np.arange(0.0, 13.0), np.arange(11.0, -1.0, -1.0)]
    stem = np.stack([np.zeros_like(y), -y], 1)
    plain = segment_stages(stem, stem[None], l_thre=20.0, t_thre=100, cyclic=False)
    assert plain.n == 1
    st = segment_stages(stem, stem[None], l_thre=20.0, t_thre=100, cyclic=False, turn_back=2.0)
    # the way in is one stage; the way out starts once the mean is back > 2 units (t = 15)
    np.testing.assert_array_equal(st.t_start, [0, 15])
    assert stem[st.t_end[0], 1] == -10.0 and stem[15, 1] == -9.0
    # a straight line never turns back: the rule changes nothing
    line = np.stack([np.arange(30.0), np.zeros(30)], 1)
    for tb in (0.0, 2.0):
        np.testing.assert_array_equal(
            segment_stages(line, line[None], l_thre=7.0, t_thre=100, cyclic=False, turn_back=tb).t_start, [0, 8, 16, 24]
        )
    with pytest.raises(ConfigError, match="turn_back"):
        segment_stages(line, line[None], turn_back=-1.0)
    with pytest.raises(ConfigError, match="turn_back"):
        KnowledgeConfig(turn_back=-1.0)


def test_the_turn_back_rule_reaches_the_stages_and_leaves_the_flower_alone(demos, know):
    # the flower has no turning point within a stage: its stages are eq. 4's to the step
    tb = extract_knowledge(demos, KnowledgeConfig(turn_back=2.0))
    np.testing.assert_array_equal(tb.stages.t_start, know.stages.t_start)
    # one stage for the whole closed stroke by eq. 4; the rule ends it where the mean turns back
    coarse = dict(l_thre=1000.0, t_thre=1000)
    plain = extract_knowledge(demos, KnowledgeConfig(**coarse)).stages
    turned = extract_knowledge(demos, KnowledgeConfig(turn_back=2.0, **coarse)).stages
    assert turned.n > plain.n and set(plain.t_start) < set(turned.t_start)


def test_stage_of_demo_points_follows_time(know):
    st = know.stages
    for rule in ("density", "nearest"):
        s = st.stage_of(st.mean_traj, rule)
        agree = np.mean(np.minimum(st.stage_ahead(st.step_stage, s), st.stage_ahead(s, st.step_stage)) <= 1)
        assert agree > 0.95, rule
    with pytest.raises(ConfigError, match="unknown stage rule"):
        st.stage_of(st.mean_traj[:3], "bogus")


def test_knowledge_policy_leads_around_the_flower(task, know, demos):
    """From the demonstrations' start, following a_know goes round counter-clockwise. With
    the 'ahead' target it stays on the demonstrations' mean (which the paper's profile draws 6
    units beside the line: few rewards); the paper's 'stage' target cuts across it (and so
    across the line: more)."""
    from scipy.spatial import cKDTree

    for k in (know, extract_knowledge(demos, KnowledgeConfig(target="stage"))):
        rng = np.random.default_rng(0)
        out = rollout(task, k.start[None], lambda p, k=k, rng=rng: 4.0 * unit(k.knowledge_action(p, rng)), 200)
        path = out["paths"][0]
        ang = np.unwrap(np.arctan2(path[:, 1] - 250.0, path[:, 0] - 300.0))
        assert ang[-1] - ang[0] > 1.5 * np.pi  # most of a turn, counter-clockwise
        off, _ = cKDTree(k.stages.mean_traj).query(path)
        if k.config.target == "ahead":
            assert off.max() < 4.0, off.max()
        else:
            assert out["returns"][0] > 5000 and off.max() > 8.0


def test_knowledge_action_is_vectorised_and_seeded(know):
    a1 = know.knowledge_action(know.points, 3)
    a2 = know.knowledge_action(know.points, 3)
    a3 = know.knowledge_action(know.points, 4)
    np.testing.assert_array_equal(a1, a2)
    assert a1.shape == know.points.shape and not np.array_equal(a1, a3)
    # the paper's target: conditioning the ProMP point by point (eq. 6), window at the midpoint
    cfg = dataclasses.replace(know.config, target="stage", target_spread=0.0)
    k0 = dataclasses.replace(know, config=cfg)
    i = np.arange(0, len(know.points), 97)
    a = k0.knowledge_action(know.points[i], 0, know.point_stage[i])
    st = know.stages
    for row, j in zip(a, i):
        s = know.point_stage[j]
        nxt = st.next_stage(s)
        c = know.promp.condition(st.times[s], know.points[j], cfg.sigma_y)
        lo, hi = int(np.rint((st.t_start[nxt] + st.t_end[nxt]) / 2)), st.t_end[nxt]
        target = c.mean(np.arange(lo, hi + 1)).mean(axis=0)
        np.testing.assert_allclose(row, target - know.points[j], atol=1e-8)


def test_ahead_target_is_the_conditioned_mean_ahead_of_the_points_own_time(know):
    """target 'ahead' (the default): the ProMP conditioned on the point at its own time t_P
    (its nearest mean point within its stage), the target u units further along the mean
    (the flower is closed: past the end it wraps) — checked against ProMP.condition."""
    assert know.config.target == "ahead" and know.stages.cyclic
    cfg = dataclasses.replace(know.config, ahead_min=9.0, ahead_max=9.0)
    k9 = dataclasses.replace(know, config=cfg)
    i = np.arange(0, len(know.points), 61)
    a = k9.knowledge_action(know.points[i], 0, know.point_stage[i])
    st, mean = know.stages, know.stages.mean_traj
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(mean, axis=0), axis=1))])
    loop = arc[-1] + np.linalg.norm(mean[0] - mean[-1])
    wrapped = 0
    for row, j in zip(a, i):
        s = know.point_stage[j]
        ts = np.arange(st.t_start[s], st.t_end[s] + 1)
        tp = ts[np.argmin(np.linalg.norm(mean[ts] - know.points[j], axis=1))]
        want = arc[tp] + 9.0
        if want > arc[-1]:
            want, wrapped = max(want - loop, 0.0), wrapped + 1
        tau = min(int(np.searchsorted(arc, want)), len(mean) - 1)
        c = know.promp.condition(tp, know.points[j], cfg.sigma_y)
        np.testing.assert_allclose(row, c.mean([tau])[0] - know.points[j], atol=1e-8)
    # u is drawn in [ahead_min, ahead_max] per point: other seeds, other targets
    assert not np.array_equal(
        know.knowledge_action(know.points[i], 0, know.point_stage[i]),
        know.knowledge_action(know.points[i], 1, know.point_stage[i]),
    )


def _v_demos(rng, interior_deg=30.0):
    """Eight noisy copies of a V of ``interior_deg`` whose vertex is at (300, 400)."""
    half = np.radians(interior_deg / 2)
    t = np.linspace(0, 1, 200)[:, None]
    leg = lambda sign: np.array([300.0, 400.0]) + t * [sign * np.sin(half) * 200, -np.cos(half) * 200]
    v = np.concatenate([leg(-1)[::-1], leg(1)[1:]])
    return [v + rng.normal(0, 0.3, v.shape) + rng.normal(0, 1.0, 2) for _ in range(8)]


def test_the_ahead_target_leads_into_a_sharp_tip_the_stage_target_cuts():
    """At a 30° tip the next stage lies on the far leg: the knowledge policy with the paper's
    'stage' target turns >12 units short of the vertex; with 'ahead' it goes into the tip
    (within 7 units; the demonstrations' mean itself passes ~3 from it). Both then draw the
    other leg to its end."""
    demos = _v_demos(np.random.default_rng(0))
    vertex = np.array([300.0, 400.0])
    closest = {}
    for target in ("stage", "ahead"):
        know = extract_knowledge(demos, KnowledgeConfig(target=target))
        rng, p, path = np.random.default_rng(1), know.start.copy(), [know.start.copy()]
        for _ in range(110):
            p = p + 4.0 * unit(know.knowledge_action(p[None], rng)[0])
            path.append(p)
        path = np.array(path)
        closest[target] = np.linalg.norm(path - vertex, axis=1).min()
        assert path[-1, 1] < 230 and path[-1, 0] > 330, (target, path[-1])  # down the right leg
    assert closest["ahead"] < 7.0 and closest["stage"] > 12.0, closest
    # at an open stroke's end the 'ahead' target goes on along the mean's last direction
    end = know.stages.mean_traj[-1]
    a = know.knowledge_action(end[None], 0, np.array([know.stages.n - 1]))[0]
    leg = np.array([np.sin(np.radians(15)), -np.cos(np.radians(15))])
    assert np.linalg.norm(a) > 3.0 and unit(a) @ leg > 0.97, a


def test_knowledge_target_options_are_checked():
    with pytest.raises(ConfigError, match="target must be one of"):
        KnowledgeConfig(target="next")
    with pytest.raises(ConfigError, match="lookahead is read by the 'stage' target only"):
        KnowledgeConfig(lookahead=2)
    with pytest.raises(ConfigError, match="ahead_min is read by the 'ahead' target only"):
        KnowledgeConfig(target="stage", ahead_min=3.0)
    with pytest.raises(ConfigError, match="ahead_max must be >= ahead_min"):
        KnowledgeConfig(ahead_min=5.0, ahead_max=4.0)
    with pytest.raises(ConfigError, match="ahead_min"):
        KnowledgeConfig(ahead_min=0.0)


def test_sampling_density():
    cfg = TaskConfig()
    demo = np.stack([np.full(120, 312.0), np.linspace(300, 320, 120)], 1)  # 120 pts in one area
    few = np.array([[60.0, 60.0], [61.0, 61.0]])
    pts, dens = sample_task_space(cfg, [demo, few], SamplingConfig(band=0))  # the paper's rule
    assert dens.sum() == 122 and dens.shape == (20, 24)
    assert len(pts) == (24 * 20 - 2) + 9 + 4
    assert ((pts >= 0) & (pts <= [600, 500])).all()
    in_area = (pts[:, 0] // 25 == 12) & (pts[:, 1] // 25 == 12)
    assert in_area.sum() == 9
    assert np.any(np.all(np.isclose(pts, [12.5, 12.5]), axis=1))  # empty area: its centre


def test_every_sample_point_has_a_stage(know):
    assert know.point_stage.shape == (len(know.points),)
    assert know.point_stage.min() >= 0 and know.point_stage.max() < know.stages.n


def test_cones(rng):
    a_know = rng.normal(size=(500, 2))
    cfg = ConeConfig()
    a = cone_actions(a_know, 10, rng, cfg)
    assert a.shape == (500, 10, 2)
    length = np.linalg.norm(a, axis=-1)
    assert length.min() >= cfg.abs_min - 1e-9 and length.max() <= cfg.abs_max + 1e-9
    cosang = np.einsum("nkd,nd->nk", a / length[..., None], unit(a_know))
    assert np.arccos(np.clip(cosang, -1, 1)).max() <= cfg.theta_guide / 2 + 1e-9
    assert np.arccos(np.clip(cosang, -1, 1)).max() > 0.9 * cfg.theta_guide / 2


def test_save_load_round_trip(tmp_path, know):
    know.save(tmp_path)
    k2 = Knowledge.load(tmp_path)
    np.testing.assert_array_equal(k2.points, know.points)
    np.testing.assert_allclose(
        k2.knowledge_action(know.points, 1), know.knowledge_action(know.points, 1), rtol=1e-10
    )  # BLAS may sum in another order
    with pytest.raises(RunFolderError, match="missing knowledge.npz"):
        Knowledge.load(tmp_path / "nope")
    # knowledge saved before the target rule existed keeps the paper's target
    import json

    meta = json.loads((tmp_path / "knowledge.json").read_text())
    del meta["config"]["target"], meta["config"]["ahead_min"], meta["config"]["ahead_max"]
    (tmp_path / "knowledge.json").write_text(json.dumps(meta))
    assert Knowledge.load(tmp_path).config.target == "stage"


class _Guarded:
    """A task whose reward map and standard trajectory cannot be read — only its rewards
    (``reward_ids``/``rewards``, what the batch core pays out) and its canvas."""

    FORBIDDEN = {
        "standard",
        "reward_map",
        "line_cells",
        "coverage_points",
        "coverage_matrix",
        "start",
        "coverage_of",
        "cell_centers",
        "describe",
    }

    def __init__(self, task):
        self._task = task

    def __getattr__(self, name):
        if name in self.FORBIDDEN:
            raise AssertionError(f"read task.{name}: only rewards may reach the learner")
        return getattr(self._task, name)


def test_knowledge_and_learner_never_read_the_reward_map_or_standard(task, demos, monkeypatch):
    """Extraction sees only the demonstrations (building a Task or reading a standard
    trajectory fails the test); the RL only the rewards of its rollouts."""
    from kgrl.learn.sampled_rl import RLConfig, SampledRL
    from kgrl.task.reward import Task
    from kgrl.task.stroke import StandardTrajectory

    def forbidden(*a, **k):
        raise AssertionError("knowledge extraction touched the standard trajectory / reward map")

    with monkeypatch.context() as m:
        for name in ("polyline", "resample", "distance", "length", "flower", "from_file"):
            m.setattr(StandardTrajectory, name, forbidden)
        m.setattr(Task, "__post_init__", forbidden)
        know = extract_knowledge(demos)
        rl = SampledRL(_Guarded(task), know, RLConfig(iterations=2, n_cone=3, n_local=2, max_steps=20))
        rl.step()
        rl.step()
    assert rl.last_stats["success_rate"] > 0 and np.isfinite(rl.Q).all()
