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


def small(**kw):  # no refinement unless a test asks: most check one iteration's update alone
    # the paper's position state unless a test asks (the phase state has its own tests)
    return RLConfig(
        **{"iterations": 5, "n_cone": 4, "n_local": 2, "max_steps": 30, "refinements": 0, "state": "position", **kw}
    )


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
    ang = np.arccos(
        np.clip((first[:, 1:5] * rl.a[ia][:, None]).sum(-1) / np.linalg.norm(first[:, 1:5], axis=-1) / 4.0, -1, 1)
    )
    assert ang.max() < np.pi / 3 + 0.35  # within the cone (anchor redrawn, so a little slack)


def test_returns_follow_eq10(task, know):
    """A rollout that reaches a later stage earns its discounted rewards plus the
    bootstrapped Q; the same start pointing backwards, given just too few steps to turn round,
    reaches no later stage and is punished."""
    rl = SampledRL(task, know, small(curriculum_iters=0))
    i = int(np.argmin(np.linalg.norm(rl.points - know.start, axis=1)))
    fwd = rl.a[i]
    ro = rl.rollouts(np.array([i]), fwd[None, None])
    assert ro["success"][0, 0] and ro["G"][0, 0] > 0
    tau = int(ro["tau"][0, 0])
    rl.Q[:] = 1000.0
    ro2 = rl.rollouts(np.array([i]), fwd[None, None])
    g1, g2 = rl.gamma1, rl.cfg.gamma2
    assert ro2["G"][0, 0] == pytest.approx(ro["G"][0, 0] + g2 * g1**tau * 1000.0)
    paper = SampledRL(task, know, small(curriculum_iters=0, bootstrap="paper"))
    paper.Q[:] = 1000.0
    ro3 = paper.rollouts(np.array([i]), fwd[None, None])
    assert ro3["G"][0, 0] == pytest.approx(ro["G"][0, 0] + g2 * 1000.0)
    # backwards, with one step more than going forwards took: not enough to turn round
    short = SampledRL(task, know, small(curriculum_iters=0, max_steps=tau + 1))
    back = short.rollouts(np.array([i]), -fwd[None, None])
    assert not back["success"][0, 0] and back["G"][0, 0] == -1000.0
    assert short.rollouts(np.array([i]), fwd[None, None])["success"][0, 0]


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


def test_a_phase_tracker_built_by_the_caller_gives_the_same_run(task, know):
    """``SampledRL(..., pmap=)`` (the run passes the knowledge policy's tracker instead of
    building a second one): the same states and, after iterations, the same actions and Q to
    the bit; a tracker given to the position state is refused."""
    from kgrl.learn.sampled_rl import phase_map

    cfg = small(state="phase", seed=2)
    pmap = phase_map(know, task.config, cfg.phase)
    own, given = SampledRL(task, know, cfg), SampledRL(task, know, cfg, pmap=pmap)
    assert given.pmap is pmap and own.pmap is not pmap
    np.testing.assert_array_equal(own.points, given.points)
    for _ in range(2):
        own.step()
        given.step()
    np.testing.assert_array_equal(own.a, given.a)
    np.testing.assert_array_equal(own.Q, given.Q)
    with pytest.raises(ConfigError, match="a phase tracker was given, and the state is 'position'"):
        SampledRL(task, know, small(state="position"), pmap=pmap)


def test_naive_runs_full_rollouts(task, know):
    rl = SampledRL(task, know, small(method="naive", max_steps=10))
    st = rl.step()
    assert st["pen_steps"] == 10 * st["rollouts"] and st["success_rate"] == 1.0


def _capture(rl):
    """Record what one :meth:`SampledRL.step` drew and earned."""
    seen = {}
    cand, roll = rl.candidates, rl.rollouts

    def candidates(ia):
        first, parent = cand(ia)
        seen.update(ia=ia, first=first, parent=parent)
        return first, parent

    def rollouts(ia, first):
        ro = roll(ia, first)
        seen.update(ro)
        return ro

    rl.candidates, rl.rollouts = candidates, rollouts
    return seen


@pytest.mark.parametrize("alpha_a,alpha_q", [(0.5, 0.5), (0.2, 0.7), (0.0, 1.0)])
def test_step_applies_eq11_and_the_q_update(task, know, alpha_a, alpha_q):
    """a ← renorm((1-α_a)a + α_a a_dom) (eq. 11) and Q ← (1-α_Q)Q + α_Q G_dom, point by point."""
    rl = SampledRL(task, know, small(alpha_a=alpha_a, alpha_q=alpha_q, curriculum_iters=0))
    rl.step()  # give Q and the library some values first
    seen = _capture(rl)
    a0, q0 = rl.a.copy(), rl.Q.copy()
    rl.step()
    ia, G, first = seen["ia"], seen["G"], seen["first"]
    best = np.argmax(G, axis=1)
    a_dom = first[np.arange(len(ia)), best]
    blend = (1 - alpha_a) * a0[ia] + alpha_a * a_dom
    expect = 4.0 * blend / np.linalg.norm(blend, axis=1, keepdims=True)
    np.testing.assert_allclose(rl.a[ia], expect, atol=1e-9)
    np.testing.assert_allclose(rl.Q[ia], (1 - alpha_q) * q0[ia] + alpha_q * G.max(axis=1), atol=1e-9)
    assert not np.allclose(rl.Q[ia], q0[ia])  # the update did something


def test_q_target_current_uses_the_current_actions_return(task, know):
    rl = SampledRL(task, know, small(q_target="current", curriculum_iters=0))
    seen = _capture(rl)
    q0 = rl.Q.copy()
    rl.step()
    np.testing.assert_allclose(rl.Q[seen["ia"]], 0.5 * q0[seen["ia"]] + 0.5 * seen["G"][:, 0])


def test_punished_candidates_never_enter_the_library(task, know):
    rl = SampledRL(task, know, small(max_steps=2, curriculum_iters=0))
    seen = _capture(rl)
    for _ in range(3):
        rl.step()
        assert (seen["G"] == -1000.0).any()  # there were punished candidates to keep out
    finite = np.isfinite(rl.lib_v)
    assert finite.any() and (rl.lib_v[finite] > -1000.0).all()


@pytest.mark.parametrize("window", [1, 3])
def test_success_needs_a_stage_within_the_window(task, know, window):
    """Every successful rollout ended in a stage 1..window ahead — also backward ones, which
    first enter the previous stage (S-1 ahead, cyclically)."""
    rl = SampledRL(task, know, small(stage_window=window, curriculum_iters=0))
    ia = np.arange(len(rl.points))
    first = np.stack([rl.a, -rl.a], axis=1)
    ro = rl.rollouts(ia, first)
    st = know.stages
    s0 = np.repeat(rl.stage[ia][:, None], 2, axis=1)
    ahead = st.stage_ahead(s0, rl.stage[np.maximum(ro["hit"], 0)])
    ok = ro["success"]
    assert ok[:, 0].mean() > 0.5
    assert ((ahead[ok] >= 1) & (ahead[ok] <= window)).all()
    assert (ro["hit"][~ok] == -1).all()


def test_cyclic_seam_last_stage_succeeds_into_the_first(task, know):
    st = know.stages
    assert st.cyclic and st.stage_ahead(st.n - 1, 0) == 1 and st.next_stage(st.n - 1) == 0
    rl = SampledRL(task, know, small(curriculum_iters=0))
    last = np.flatnonzero((rl.stage == st.n - 1) & (np.linalg.norm(rl.points - st.means[-1], axis=1) < 10))
    ro = rl.rollouts(last, rl.a[last][:, None])
    assert ro["success"].mean() > 0.8
    hit_stage = rl.stage[ro["hit"][ro["success"]]]
    assert np.isin(hit_stage, [0, 1, 2]).all()  # the first stages, across the seam


@pytest.fixture(scope="module")
def open_know():
    from kgrl.task import StandardTrajectory

    t = np.linspace(0, 1, 400)
    std = StandardTrajectory(np.stack([150 + 300 * t, 250 + 80 * np.sin(2 * np.pi * t)], 1), closed=False, name="s")
    return extract_knowledge(generate_demos(std))


def test_open_stroke_last_stage_is_terminal_not_punished(task, open_know):
    st = open_know.stages
    assert not st.cyclic and st.stage_ahead(st.n - 1, 0) < 0  # no seam on an open stroke
    rl = SampledRL(task, open_know, small(curriculum_iters=0))
    last = np.flatnonzero(rl.stage == st.n - 1)
    ro = rl.rollouts(last, np.zeros((len(last), 1, 2)))  # stands still: reaches no stage
    assert not ro["success"].any()
    assert (ro["G"] > -1000.0).all() and (ro["G"] >= 0).all()
    other = np.flatnonzero(rl.stage == 0)[:5]  # the same elsewhere is punished
    np.testing.assert_array_equal(rl.rollouts(other, np.zeros((len(other), 1, 2)))["G"], -1000.0)


def test_curriculum_activates_points_from_the_demonstrations_outwards(task, know):
    from scipy.spatial import cKDTree

    rl = SampledRL(task, know, small(curriculum_iters=10))
    dist, _ = cKDTree(np.concatenate(list(know.aligned))).query(rl.points)
    order = np.argsort(dist, kind="stable")
    assert (np.diff(rl.active_from[order]) >= 0).all()  # nearer: never later
    assert rl.active_from.min() == 0 and rl.active_from.max() == 9
    assert dist[rl.active_from == 0].max() <= dist[rl.active_from == 9].min()
    seen = _capture(rl)
    rl.step()
    assert set(seen["ia"]) == set(np.flatnonzero(rl.active_from == 0))


def test_naive_bootstraps_on_the_q_where_the_rollout_ends(task, know):
    from kgrl.task import BatchCore

    rl = SampledRL(task, know, small(method="naive", max_steps=6))
    rl.Q[:] = np.arange(len(rl.points), dtype=float)
    ia = np.array([5, 200, 400])
    first = rl.a[ia][:, None]
    ro = rl.rollouts(ia, first)
    core = BatchCore(task, 3)
    core.reset(rl.points[ia])
    g = np.zeros(3)
    for t in range(6):
        g += rl.gamma1**t * core.step(first[:, 0] if t == 0 else rl.policy(core.pos))
    end = rl.reader.nearest_sample(core.pos)
    np.testing.assert_allclose(ro["G"][:, 0], g + rl.cfg.gamma2 * rl.gamma1**6 * rl.Q[end])
    assert ro["success"].all() and (ro["tau"] == 6).all()


@pytest.mark.parametrize("method,cores", [("guided", "1"), ("guided", "3"), ("naive", "2")])
def test_compiled_rollouts_are_bit_identical_to_the_numpy_reference(task, know, open_know, monkeypatch, method, cores):
    """Whole iterations with the compiled exploration kernel — its rollouts shared out over
    ``cores`` threads (:func:`kgrl.learn.kernels.run_split`) — and with the numpy loop."""
    monkeypatch.setenv("KGRL_CORES", cores)
    for knowledge in (know, open_know):
        runs = {}
        for backend in ("numba", "numpy"):
            monkeypatch.setenv("KGRL_CORE_BACKEND", backend)
            rl = SampledRL(task, knowledge, small(method=method, seed=5, curriculum_iters=2))
            stats = [rl.step() for _ in range(3)]
            runs[backend] = (rl, stats)
        (a, sa), (b, sb) = runs["numba"], runs["numpy"]
        assert sa == sb
        for name in ("a", "Q", "lib_a", "lib_v"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_refine_adds_points_on_the_drawing_with_the_current_readings(task, know):
    rl = SampledRL(task, know, small(seed=2))
    for _ in range(2):
        rl.step()
    n0, a0, q0, pol0 = len(rl.points), rl.a.copy(), rl.Q.copy(), rl.policy
    path = rollout(task, know.start[None], pol0, coverage=False)["paths"][0]
    reader0 = rl.reader
    added = rl.refine()
    new = rl.points[n0:]
    assert added == len(new) > 20
    np.testing.assert_array_equal(rl.points[:n0], know.points)  # appended, never moved
    np.testing.assert_array_equal(rl.a[:n0], a0)
    # each new point is a position of the drawing, with no older point within the spacing
    assert (np.min(np.linalg.norm(new[:, None] - path[None], axis=-1), axis=1) == 0).all()
    old_d = np.min(np.linalg.norm(new[:, None] - know.points[None], axis=-1), axis=1)
    assert (old_d >= rl.cfg.refine_spacing).all()
    squares = np.floor(new / rl.cfg.refine_spacing)
    assert len(np.unique(squares, axis=0)) == len(new)  # at most one per square
    # and every position of the drawing now has a point within a square's diagonal
    d_all = np.min(np.linalg.norm(path[:, None] - rl.points[None], axis=-1), axis=1)
    assert d_all.max() < rl.cfg.refine_spacing * np.sqrt(2)
    np.testing.assert_allclose(rl.a[n0:], pol0(new))  # the policy's reading there
    c = reader0.cell_of(new)
    np.testing.assert_allclose(rl.Q[n0:], (reader0.w[c] * q0[reader0.idx[c]]).sum(1))
    np.testing.assert_array_equal(rl.stage[n0:], know.stage_of(new))
    assert not np.isfinite(rl.lib_v[n0:]).any() and (rl.active_from[n0:] == 2).all()
    assert len(rl.reader.points) == len(rl.points) and rl.policy.field.shape == pol0.field.shape
    assert rl.policy is not pol0  # the field is read again over the new points


def test_refinements_are_spread_evenly_over_the_run():
    assert RLConfig(iterations=100).refine_at == {20, 40, 60, 80}
    assert RLConfig(iterations=20).refine_at == {4, 8, 12, 16}
    assert RLConfig(iterations=4, refinements=3).refine_at == {1, 2, 3}
    assert RLConfig(iterations=3, refinements=9).refine_at == {1, 2}  # never before the first
    assert RLConfig(refinements=0).refine_at == RLConfig(method="naive").refine_at == set()
    with pytest.raises(ConfigError, match="refinements"):
        RLConfig(refinements=-1)


@pytest.mark.parametrize("method", ["guided", "naive"])
def test_refinement_schedule_and_resume(task, know, method):
    rl = SampledRL(task, know, small(method=method, refinements=2, seed=4))  # before 1 and 3
    refined = [rl.step()["refined"] for _ in range(5)]
    if method == "naive":  # its pen never starts at the demonstrations' start
        assert refined == [0] * 5 and len(rl.points) == len(know.points)
        return
    assert refined[0] == refined[2] == refined[4] == 0 and refined[1] > 0
    assert len(rl.points) == len(know.points) + sum(refined)
    st = rl.state()
    back = SampledRL(task, know, small(method=method, refinements=2, seed=99))
    back.load_state(st["arrays"], st["iteration"], st["rng"])
    np.testing.assert_array_equal(back.points, rl.points)
    np.testing.assert_array_equal(back.active_from, rl.active_from)
    rl.step()
    back.step()
    np.testing.assert_array_equal(back.a, rl.a)
    bad = {**st["arrays"], "points": st["arrays"]["points"][:-1]}
    with pytest.raises(ConfigError, match="does not match"):
        back.load_state(bad, st["iteration"], st["rng"])
    no_stage = {k: v for k, v in st["arrays"].items() if k != "stage"}
    with pytest.raises(ConfigError, match="stage: missing"):
        back.load_state(no_stage, st["iteration"], st["rng"])
    moved = {**st["arrays"], "points": st["arrays"]["points"] + 1.0}
    with pytest.raises(ConfigError, match="sample points differ"):
        back.load_state(moved, st["iteration"], st["rng"])


def test_no_refinement_keeps_the_papers_sampled_states(task, know):
    a = SampledRL(task, know, small(seed=5, refinements=0))
    b = SampledRL(task, know, small(seed=5, iterations=100, refinements=1))  # before 50
    for _ in range(4):
        assert a.step()["refined"] == 0 and b.step()["refined"] == 0
    np.testing.assert_array_equal(a.a, b.a)
    assert len(a.points) == len(know.points)
