"""The memory state: the phase tracker, the reading per pass, and loops drawn with it."""

from dataclasses import replace

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.knowledge import phase as ph
from kgrl.knowledge.extract import KnowledgeConfig, extract_knowledge
from kgrl.learn import kernels
from kgrl.learn.reader import PhaseFieldPolicy
from kgrl.learn.rl_config import AutoRule, HistoryConfig, PhaseConfig, TipRule, choose_state
from kgrl.learn.sampled_rl import RLConfig, SampledRL
from kgrl.learn.states import phase_map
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
    return task, know, phase_map(know, tc, PhaseConfig())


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
    task, know, _ = elle
    pm = phase_map(know, task.config, PhaseConfig(heading=20.0, travel=0.5))
    rng = np.random.default_rng(0)
    pos = rng.uniform([0, 0], [600, 500], (3000, 2))
    pos[:1000] = know.stages.mean_traj[rng.integers(0, len(know.stages.mean_traj), 1000)]
    phase = rng.integers(0, know.stages.n, len(pos))
    prev = pos + rng.normal(0, 3, pos.shape)
    prev[::5] = pos[::5]  # some pens did not move: no heading term
    walked = rng.uniform(0, 40, len(pos))
    assert pm.heading > 0 and pm.travel > 0
    k, row, w = pm.track(phase, pos, prev, walked)
    k0, row0, w0 = pm.track(phase, pos, pos, walked)
    kf, _ = pm.track(phase, pos, prev)  # no travel known: the rule is not applied
    assert (k != k0).any()  # the heading term decides some of these
    assert (k != kf).any()  # and the travel rule some
    np.testing.assert_allclose(w[k == phase], walked[k == phase] + np.linalg.norm(pos - prev, axis=1)[k == phase])
    assert (w[k != phase] == 0).all()
    for i in range(0, len(pos), 7):
        kk, rr, ww = kernels.track(phase[i], walked[i], pos[i, 0], pos[i, 1], prev[i, 0], prev[i, 1], pm.tables())
        assert (kk, rr) == (k[i], row[i]) and ww == pytest.approx(w[i])
        kk, rr, ww = kernels.track(phase[i], walked[i], pos[i, 0], pos[i, 1], pos[i, 0], pos[i, 1], pm.tables())
        assert (kk, rr) == (k0[i], row0[i]) and ww == pytest.approx(w0[i])
    assert kernels.PENALTY == ph.PENALTY


def test_round_a_closed_strokes_start_the_tracker_moves_on_but_never_steps_back():
    """A closed stroke's last stage lies where its first begins. A pen set down at the start
    (phase 0) keeps stage 0 where the last stage is nearer; a pen on the last stage moves on
    round to stage 0 as the drawing closes; a step back within the stroke still works; the
    compiled kernel agrees. Red if the cyclic step back is allowed again (the pen at the start
    takes the last stage) or the forward wrap is lost."""
    tc = TaskConfig()
    demos = generate_demos(standard("heart", tc), DemoConfig(profile="online", n_demos=6), tc)
    know = extract_knowledge(demos)
    assert know.stages.cyclic
    pm = phase_map(know, tc, PhaseConfig())
    S = know.stages.n
    m, st = know.stages.mean_traj, know.stages.step_stage
    near = m[st == S - 1][-8:]  # the last stage's end: at the start
    last = np.where(pm.ent[pm.cell_of(near)] >= 0, pm.ent_stage[np.maximum(pm.ent[pm.cell_of(near)], 0)], -1)
    assert (last == S - 1).any(axis=1).all() and (last == 0).any(axis=1).all()  # both passes there
    k, _ = pm.track(np.zeros(len(near), dtype=np.int64), near)
    assert (k != S - 1).all() and (k >= 0).all() and (k <= pm.ahead).all()
    k, _ = pm.track(np.full(len(near), S - 1), m[st == 0][:8])
    assert (k == 0).any()  # ahead round the end, where the drawing closes
    mid = np.flatnonzero(st == S // 2)[len(np.flatnonzero(st == S // 2)) // 2]
    k, _ = pm.track(np.array([S // 2 + 1]), m[mid][None])
    assert k[0] == S // 2  # one stage back, within the stroke
    pos = np.vstack([near, m[st == 0][:8], m[::3]])
    for p0 in (0, S - 1, 1):
        kn, rn = pm.track(np.full(len(pos), p0), pos)
        for i in range(len(pos)):
            kk, rr, _ = kernels.track(p0, 0.0, pos[i, 0], pos[i, 1], pos[i, 0], pos[i, 1], pm.tables())
            assert (kk, rr) == (kn[i], rn[i])


def _hairpin(heading, travel=0.0):
    """A phase map of a narrow hairpin: stage 0 runs down x = 100, stage 1 back up x = 112."""
    from types import SimpleNamespace

    down = np.column_stack([np.full(40, 100.0), np.linspace(300, 200, 40)])
    up = np.column_stack([np.full(40, 112.0), np.linspace(200, 300, 40)])
    mean = np.vstack([down, up])
    stages = SimpleNamespace(mean_traj=mean, step_stage=np.repeat([0, 1], 40), n=2, cyclic=False)
    know = SimpleNamespace(stages=stages, stage_of=lambda c: np.zeros(len(c), dtype=np.int64))
    return ph.build_phase_map(know, 300, 400, ph.TrackerRule(radius=15, heading=heading, travel=travel))


def test_the_tracker_moves_past_a_stage_only_after_drawing_its_share_of_it():
    """The travel rule: a pen on the hairpin's down-leg, nearer the up-leg, keeps stage 0 until
    it has drawn ``travel`` of stage 0's 112 units (the rule off: it jumps at once)."""
    pm = _hairpin(0.0, travel=0.5)
    assert pm.stage_len.tolist() == pytest.approx([112, 100])  # the down-leg and the bend
    pen, before = np.array([[110.0, 250.0]]), np.array([[110.0, 254.0]])
    k, _, w = pm.track(np.array([0]), pen, before, np.array([20.0]))
    assert k[0] == 0 and w[0] == pytest.approx(24.0)  # 20 + this 4-unit move
    k, _, w = pm.track(np.array([0]), pen, before, np.array([52.0]))
    assert k[0] == 0 and w[0] == pytest.approx(56.0)  # 4 units short of half of it
    k, _, w = pm.track(np.array([0]), pen, before, np.array([56.0]))
    assert k[0] == 1 and w[0] == 0.0  # half of stage 0 drawn: on to the nearer stage 1
    k, _, _ = _hairpin(0.0).track(np.array([0]), pen, before, np.array([0.0]))
    assert k[0] == 1  # no travel rule
    # a tracker started on the down-leg counts how far into the stage its position is
    assert pm.walked_at(np.array([0, 0]), np.array([[100.0, 290.0], [100.0, 220.0]])) == pytest.approx(
        [10, 80], abs=2.5
    )
    # a pen displaced where its stage has no entry takes the nearest at once (recovery)
    k, _, _ = pm.track(np.array([0]), np.array([[124.0, 250.0]]), np.array([[124.0, 254.0]]), np.array([0.0]))
    assert k[0] == 1


def _stem(turn_back, ahead):
    """A phase map of a retraced stem: the mean goes 100 units down x = 100 and back up
    x = 101, 1 unit apart (the h of 'hello'); stages by eq. 4 with ``turn_back``."""
    from types import SimpleNamespace

    from kgrl.knowledge.stages import segment_stages

    y = np.linspace(300, 200, 41)
    mean = np.vstack([np.column_stack([np.full(41, 100.0), y]), np.column_stack([np.full(40, 101.0), y[::-1][1:]])])
    st = segment_stages(mean, mean[None], l_thre=20.0, t_thre=100, cyclic=False, turn_back=turn_back)
    know = SimpleNamespace(stages=st, stage_of=lambda c: np.zeros(len(c), dtype=np.int64))
    return st, ph.build_phase_map(know, 300, 400, ph.TrackerRule(radius=15, ahead=ahead))


def test_a_retraced_tip_is_two_stages_and_the_tracker_goes_in_before_it_comes_out():
    """With ``turn_back`` 2 and the tracker stage by stage (``phase_ahead`` 1) a pen drawn
    down the stem and back up reaches the way in (the last stage down) before the way out,
    and at the same place it has one phase going down and another coming up. Red if the turn-back rule
    is off (the bottom stage holds both legs, one phase for both) or the tracker may skip the
    way in (ahead 2 jumps from the stage before it to the way out, 1 unit away)."""
    pen = np.vstack(
        [
            np.column_stack([np.full(26, 100.6), np.linspace(300, 200, 26)]),
            np.column_stack([np.full(25, 100.6), np.linspace(204, 300, 25)]),
        ]
    )

    def phases(pm):  # pen[1:]'s phases, starting at the stem's top with phase 0
        k, w, out = np.array([0]), np.zeros(1), []
        for t in range(1, len(pen)):
            k, _, w = pm.track(k, pen[t : t + 1], pen[t - 1 : t], w)
            out.append(int(k[0]))
        return np.array(out)

    down, up = 21, 27  # pen[22] and pen[28]: y = 212 on the way down and on the way up
    st, pm = _stem(2.0, 1)
    assert st.n == 10 and st.t_start[5] == 41  # the way out starts at the bottom (t = 40)
    seen = phases(pm)
    assert np.abs(np.diff(seen)).max() <= 1 and seen[-1] == st.n - 1
    assert set(seen) == set(range(st.n))
    assert np.argmax(seen == 4) < np.argmax(seen == 5)  # in before out
    assert seen[down] != seen[up]
    st0, pm0 = _stem(0.0, 1)
    assert st0.n == 9  # eq. 4 alone: one stage holds the way in and the way out
    seen0 = phases(pm0)
    assert seen0[down] == seen0[up]
    seen2 = phases(_stem(2.0, 2)[1])
    assert 4 not in seen2[: np.argmax(seen2 == 5)]  # the old window skipped the way in


def test_the_heading_keeps_the_pass_the_pen_draws_where_the_other_pass_is_nearer():
    """Demonstrations copied beside the stroke put the mean's up-leg where the pen draws the
    down-leg: a pen 2 units from the up-leg and 10 from the down-leg, moving down, stays on
    the down-leg's stage with the heading term and jumps to the up-leg without it."""
    pen, before = np.array([[110.0, 250.0]]), np.array([[110.0, 254.0]])
    k, _ = _hairpin(20.0).track(np.array([0]), pen, before)
    assert k[0] == 0
    k, _ = _hairpin(0.0).track(np.array([0]), pen, before)
    assert k[0] == 1
    # moving up there, it is the up-leg's stage with the heading too
    k, _ = _hairpin(20.0).track(np.array([0]), pen, np.array([[110.0, 246.0]]))
    assert k[0] == 1
    # the tangent of each entry runs along its pass
    pm = _hairpin(20.0)
    legs = pm.centres()[pm.ent_cell][:, 1] > 220  # away from the bend at y = 200
    assert np.allclose(pm.ent_dir[legs & (pm.ent_stage == 0)], [0, -1], atol=1e-6)
    assert np.allclose(pm.ent_dir[legs & (pm.ent_stage == 1)], [0, 1], atol=1e-6)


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
    pm2 = phase_map(k2, tc, PhaseConfig())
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


@pytest.mark.parametrize("travel,cores", [(0.0, "1"), (0.5, "3")])
def test_phase_rollouts_numpy_is_the_compiled_kernel(elle, trained, monkeypatch, travel, cores):
    """The compiled rollouts, shared out over ``cores`` threads, equal the numpy loop's."""
    import dataclasses

    monkeypatch.setenv("KGRL_CORES", cores)
    task, know, _ = elle
    rl = trained["phase"]
    monkeypatch.setattr(rl, "pmap", dataclasses.replace(rl.pmap, travel=travel))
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


@pytest.mark.parametrize("travel", [0.0, 0.5])
def test_the_compiled_drawing_is_the_stepped_one(elle, trained, monkeypatch, travel):
    import copy
    import dataclasses

    task, know, _ = elle
    pol = copy.copy(trained["phase"].policy)
    pol.pmap = dataclasses.replace(pol.pmap, travel=travel)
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
    with pytest.raises(ConfigError, match="radius"):
        PhaseConfig(radius=0)
    # the phase state's options are there where it may be taken, and nowhere else
    assert RLConfig(state="phase").phase == PhaseConfig() and RLConfig().phase == PhaseConfig()
    assert RLConfig(state="position").phase is None and RLConfig(method="naive").phase is None
    for phase in (
        PhaseConfig(radius=30.0),
        PhaseConfig(heading=20.0),
        PhaseConfig(history=HistoryConfig()),
        PhaseConfig(ahead=3),
    ):
        with pytest.raises(ConfigError, match=r"^phase\.\w+ is read only with the phase state"):
            RLConfig(state="position", phase=phase)
        assert RLConfig(state="phase", phase=phase).phase == phase
        assert RLConfig(state="auto", phase=phase).phase == phase  # read if the rule picks the phase
    assert RLConfig(state="position", phase=PhaseConfig()).phase is None  # its defaults: dropped, nothing lost
    with pytest.raises(ConfigError, match=r"^auto\.distance is read only by the 'auto' state's rule"):
        RLConfig(state="phase", auto=AutoRule(distance=5.0))
    for cls, field in ((AutoRule, "arc"), (TipRule, "arc"), (TipRule, "loop_distance")):
        with pytest.raises(ConfigError, match=field):
            cls(**{field: 0.0})
    with pytest.raises(ConfigError, match="distance"):
        AutoRule(distance=-1.0)


def test_phase_options_without_the_phase_state_are_refused_by_name(tmp_path, capsys):
    from kgrl.cli import main

    f = tmp_path / "c.toml"
    f.write_text("[rl]\nstate = 'position'\n[rl.phase]\nradius = 10.0\n")
    pos = ["--rl-state", "position"]
    for args, said in (
        (pos + ["--rl-phase-heading", "20"], "--rl-phase-heading is read only with the phase state"),
        (pos + ["--bc-phase-n-anchor", "8"], "--bc-phase-n-anchor is read only by the phase state's network"),
        (["--config", str(f)], f"{f}:rl: phase.radius is read only with the phase state"),
        (
            ["--rl-state", "phase", "--rl-auto-distance", "5"],
            "--rl-auto-distance is read only by the 'auto' state's rule",
        ),
    ):
        assert main(["train", *args, "--quick", "--out", str(tmp_path / "run"), "--no-progress"]) == 2
        assert said in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_closest_return_is_zero_for_a_crossing_and_grows_with_a_tips_angle():
    t = np.linspace(0, 2 * np.pi, 400)
    circle = np.stack([100 * np.cos(t), 100 * np.sin(t)], 1)
    assert ph.closest_return(circle[:-1], cyclic=True) == np.inf  # a closed stroke's ends meet
    assert ph.closest_return(circle[:300], cyclic=False) > 29  # its three quarters: none near
    loop = np.stack([t * 20 + 30 * np.sin(t), -30 * np.cos(t)], 1)  # a prolate cycloid's loop
    assert ph.closest_return(loop, cyclic=False) < 1.0  # crosses itself
    for angle in (36.0, 60.0):  # a V tip of that interior angle, legs 100 units
        h = np.radians(angle / 2)
        leg = np.linspace(0, 100, 201)[:, None] * np.array([[np.sin(h), np.cos(h)]])
        tip = np.concatenate([leg[::-1] * [-1, 1], leg[1:]])
        want = 30 * np.sin(h)  # legs 15 units from the vertex, each way
        assert ph.closest_return(tip, cyclic=False) == pytest.approx(want, abs=0.6)


def test_the_auto_state_takes_the_phase_where_the_stroke_comes_back_or_turns_sharply(elle):
    """'auto' (default): the phase state below a closest return of 24 units (loops, cusps,
    corners), the position state for smooth strokes and the naive learner; 0 = the phase
    everywhere. Red if the threshold is ignored or moved past a stroke's class."""
    task, know, _ = elle
    assert RLConfig().state == "auto" and RLConfig().auto.distance == 24.0
    assert choose_state(RLConfig(), know).state == "phase"  # elle crosses itself 4x
    assert choose_state(RLConfig(method="naive"), know).state == "position"  # no stages
    assert choose_state(RLConfig(state="position"), know).state == "position"  # a given state stays
    assert choose_state(RLConfig(auto=AutoRule(distance=0.01)), know).state == "position"  # the rule's threshold
    tc = TaskConfig()
    for name, state, at12 in (
        ("circle", "position", "position"),
        ("s_curve", "position", "position"),
        ("tick", "phase", "position"),
        ("zigzag", "phase", "position"),
        ("star", "phase", "phase"),
    ):  # smooth, open, corners of ~60°, tips of 36°
        demos = generate_demos(standard(name, tc), DemoConfig(profile="online", n_demos=6), tc)
        k = extract_knowledge(demos)
        assert choose_state(RLConfig(), k).state == state, name
        assert choose_state(RLConfig(auto=AutoRule(distance=12.0)), k).state == at12, name
        assert choose_state(RLConfig(auto=AutoRule(distance=0.0)), k).state == "phase", name
        assert choose_state(RLConfig(method="naive"), k).state == "position", name
    assert SampledRL(task, know, RLConfig(iterations=2)).pmap is not None  # SampledRL resolves


def test_each_state_discounts_by_its_own_gamma1(elle):
    """γ1 is the position state's ``gamma1`` (0.97) and the phase state's ``phase_gamma1``
    (0.9): eq. 10's bootstrap of a phase-state rollout is γ2·phase_gamma1^τ·Q (wrong: gamma1)."""
    task, know, _ = elle
    assert choose_state(RLConfig(state="position"), know).gamma1 == 0.97
    assert choose_state(RLConfig(state="phase"), know).gamma1 == 0.9  # elle crosses itself
    assert choose_state(RLConfig(), know).gamma1 == 0.9  # 'auto' takes the phase for elle (a loop)
    # eq. 10 as written (skip_delay off): the delay is τ itself
    rl = SampledRL(
        task,
        know,
        RLConfig(state="phase", iterations=2, refinements=0, curriculum_iters=0, phase=PhaseConfig(skip_delay=False)),
    )
    i = int(np.argmin(np.linalg.norm(rl.points - know.start, axis=1)))
    a = rl.a[i][None, None]
    rl.Q[:] = 0.0
    ro = rl.rollouts(np.array([i]), a)
    assert ro["success"][0, 0]
    rl.Q[:] = 1000.0
    G = rl.rollouts(np.array([i]), a)["G"][0, 0]
    assert pytest.approx(ro["G"][0, 0] + 0.9 * 0.9 ** int(ro["tau"][0, 0]) * 1000.0) == G
    with pytest.raises(ConfigError, match="gamma1 is read by the position state and, with the tip rule"):
        RLConfig(state="phase", phase=PhaseConfig(tip=None), gamma1=0.95)
    RLConfig(state="phase", gamma1=0.95)  # read on a stroke that does not cross itself
    with pytest.raises(ConfigError, match=r"^phase\.gamma1 is read only with the phase state"):
        RLConfig(state="position", phase=PhaseConfig(gamma1=0.95))


def test_a_rollout_that_cuts_across_the_stroke_delays_the_rest_as_if_it_had_drawn_it(elle):
    """``skip_delay``: eq. 10's bootstrap is delayed by max(τ, P/ℓ) steps, P the units of the
    mean between the start state and the state reached. Each state's place along the mean
    agrees with the mean's own length (red if it reads the stage's start alone, or the wrong
    stage); a rollout that reached a state far along in few steps is delayed by P/ℓ, a slow
    one by its τ, a punished one not at all; without the option nothing changes."""
    task, know, _ = elle
    cfg = RLConfig(state="phase", iterations=2, refinements=0, curriculum_iters=0)
    rl = SampledRL(task, know, cfg)
    m, st = know.stages.mean_traj, know.stages.step_stage
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(m, axis=0), axis=1))])
    t = np.arange(3, len(m) - 3, 5)
    np.testing.assert_allclose(rl.pmap.arc_at(st[t], m[t]), along[t], atol=2.5)
    arc = rl.pmap.arc_at(rl.stage, rl.points)
    i = int(np.argmin(np.linalg.norm(rl.points - know.start, axis=1)))
    j = int(np.argmax(np.where(rl.stage == rl.stage[i] + 2, arc, -np.inf)))
    P = arc[j] - arc[i]
    assert P > 20.0
    d = rl._delay(np.array([i]), 3, np.array([1, 200, 1]), np.array([j, j, -1]))
    np.testing.assert_allclose(d, [P / 4.0, 200, 1])
    # eq. 10 with it: the same rollouts (the option draws nothing), the bootstrap delayed
    plain = SampledRL(task, know, replace(cfg, phase=replace(cfg.phase, skip_delay=False)))
    ia = np.flatnonzero(rl.active_from <= 0)
    first, _ = rl.candidates(ia)
    assert np.array_equal(first, plain.candidates(ia)[0])
    rl.Q[:] = plain.Q[:] = 1000.0
    a, b = rl.rollouts(ia, first), plain.rollouts(ia, first)
    assert np.array_equal(a["tau"], b["tau"]) and np.array_equal(a["hit"], b["hit"])
    delay = rl._delay(ia, first.shape[1], a["tau"].ravel(), a["hit"].ravel()).reshape(a["tau"].shape)
    ok = a["success"]
    np.testing.assert_allclose(
        a["G"] - b["G"], np.where(ok, 0.9 * 1000.0 * (0.9**delay - 0.9 ** a["tau"]), 0.0), atol=1e-6
    )
    assert (a["G"] <= b["G"] + 1e-9).all() and (delay[ok] > a["tau"][ok]).any()
    assert np.array_equal(plain._delay(ia, first.shape[1], a["tau"].ravel(), a["hit"].ravel()), a["tau"].ravel())
    with pytest.raises(ConfigError, match=r"^phase\.skip_delay is read only with the phase state"):
        RLConfig(state="position", phase=PhaseConfig(skip_delay=False))


def test_round_a_closed_strokes_seam_the_skip_is_the_short_way_round():
    """On a closed stroke a state just past the seam is a few units ahead of one just before
    it, and a state read a little behind the start skips nothing (red if P is taken modulo
    the stroke's length alone: a whole turn, ~150 steps of delay)."""
    tc = TaskConfig()
    task = Task(tc, standard("heart", tc))
    know = extract_knowledge(generate_demos(task.standard, DemoConfig(profile="online", n_demos=6), tc))
    rl = SampledRL(task, know, RLConfig(state="phase", iterations=2, refinements=0))
    arc, total = rl.pmap.arc_at(rl.stage, rl.points), float(rl.pmap.stage_len.sum())
    i = int(np.argmax(np.where(rl.stage == know.stages.n - 1, arc, -np.inf)))  # just before the seam
    j = int(np.argmin(np.where(rl.stage == 0, arc, np.inf)))  # just past it
    d = rl._delay(np.array([i]), 2, np.array([3, 3]), np.array([j, i]))
    np.testing.assert_allclose(d, [max(3.0, (arc[j] + total - arc[i]) / 4.0), 3.0])
    assert d[0] < 10
    k = int(np.argmin(np.abs(arc - (arc[i] - 2.0))))  # 2 units behind: no skip, τ alone
    assert rl._delay(np.array([i]), 1, np.array([3]), np.array([k]))[0] == 3.0


def test_a_state_whose_every_exploration_is_punished_takes_its_knowledge_action_again(elle):
    """``rescue``: around a point of the stroke the learned actions are set to pull the pen
    into a circle (as the words' b-spikes came to). Every exploration there (one action, then
    the current policy) is caught and punished; with the rescue those states take their
    knowledge action, without it eq. 11 keeps the circle. Red if the rescue is off, resets
    states that reached a later stage, or is read by the position state."""
    task, know, _ = elle
    cfg = RLConfig(state="phase", iterations=2, refinements=0, curriculum_iters=0, max_steps=30)
    m = know.stages.mean_traj
    c = m[len(m) // 2]

    def trapped(config):
        rl = SampledRL(task, know, config)
        r = rl.points - c
        near = np.linalg.norm(r, axis=1) < 25.0
        inward = -r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-9)
        swirl = np.stack([-r[:, 1], r[:, 0]], 1) / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-9)
        a = rl.a.copy()
        a[near] = 4.0 * (0.8 * inward[near] + 0.6 * swirl[near])
        rl.a = a
        return rl, near

    rl, near = trapped(cfg)
    before = rl.a.copy()
    stats = rl.step()
    know_a = 4.0 * rl.a_know / np.linalg.norm(rl.a_know, axis=1, keepdims=True)
    reset = np.isclose(rl.a, know_a).all(axis=1)
    stuck = np.isclose(rl.Q, -500.0)  # Q 0 → α_Q·(−R_punish): every exploration punished
    assert stats["rescued"] == stuck.sum() > 0 and stuck[near].mean() > 0.5
    assert reset[stuck].all()
    # near the circle, a state that reached a later stage keeps its own (blended) action
    assert np.array_equal(reset[near], stuck[near])
    off, _ = trapped(replace(cfg, phase=replace(cfg.phase, rescue=False)))
    off.step()
    caught = np.isclose(off.Q, -500.0) & near
    assert caught.sum() == (stuck & near).sum()  # the same explorations, caught the same
    np.testing.assert_allclose(off.a[caught], before[caught])  # eq. 11 alone keeps the circle
    with pytest.raises(ConfigError, match=r"^phase\.rescue is read only with the phase state"):
        RLConfig(state="position", phase=PhaseConfig(rescue=False))
    # a rollout is punished by what it reached, not by its return: with r_punish 0 rollouts
    # that reached a later stage and earned nothing (G 0) rescue no state
    zero = SampledRL(task, know, replace(cfg, r_punish=0.0))
    real = zero.rollouts

    def earned_nothing(ia, first):
        ro = real(ia, first)
        return {
            **ro,
            "G": np.zeros_like(ro["G"]),
            "success": np.ones_like(ro["success"]),
            "punished": np.zeros_like(ro["punished"]),
        }

    zero.rollouts = earned_nothing
    assert zero.step()["rescued"] == 0


def test_the_phase_state_learns_a_tip_with_the_longer_horizon_and_a_loop_with_its_own(elle):
    """The tip rule: a phase-state stroke that does not cross itself (the star: tips, closest
    return ~10 units) learns with ``gamma1``, one that does (elle) with ``phase_gamma1``; the
    choice is a record of its own. Red if the rule is ignored (the star at 0.9) or inverted."""
    _, know, _ = elle
    tc = TaskConfig()
    star = extract_knowledge(generate_demos(standard("star", tc), DemoConfig(profile="online", n_demos=6), tc))
    for cfg in (RLConfig(), RLConfig(state="phase")):
        for k, want in ((know, 0.9), (star, 0.97)):
            choice = choose_state(cfg, k)
            assert choice.state == "phase" and choice.gamma1 == want
            assert (choice.closest_return < 3.0) == (want == 0.9)
            assert choose_state(cfg, k) == choice  # the same knowledge, the same choice

    # what decides it: the threshold, the option, a given gamma1
    def gamma1(k, **kw):
        return choose_state(RLConfig(**kw), k).gamma1

    assert gamma1(star, phase=PhaseConfig(tip=TipRule(loop_distance=20.0))) == 0.9  # the star's tips count as loops
    assert gamma1(star, phase=PhaseConfig(tip=None)) == 0.9  # before the rule
    assert gamma1(star, state="phase", gamma1=0.95) == 0.95
    assert gamma1(know, state="phase", gamma1=0.95) == 0.9
    assert gamma1(know, state="phase", phase=PhaseConfig(gamma1=0.8)) == 0.8
    assert choose_state(RLConfig(state="position"), star).to_dict() == {
        "given": "position",
        "state": "position",
        "gamma1": 0.97,
    }
    with pytest.raises(ConfigError, match=r"^phase\.tip is read only with the phase state"):
        RLConfig(state="position", phase=PhaseConfig(tip=None))
    # what kgrl train prints of it, for every kind of choice (a given state too)
    from kgrl.experiments.training import state_message

    assert state_message(choose_state(RLConfig(auto=AutoRule(distance=0.0)), star)) == (
        "state 'phase' (auto; the demonstrations' mean comes back within "
        f"{choose_state(RLConfig(), star).closest_return:.1f} units of itself; "
        "γ1 0.97: it does not cross itself (below 3))"
    )
    assert state_message(choose_state(RLConfig(), star)).endswith(
        "the phase below 24; γ1 0.97: it does not cross itself (below 3))"
    )
    assert state_message(choose_state(RLConfig(method="naive"), star)) == (
        "state 'position' (auto: the naive learner has no stages; γ1 0.97)"
    )
    assert "γ1 0.9: it crosses itself" in state_message(choose_state(RLConfig(state="phase"), know))
    assert state_message(choose_state(RLConfig(state="position"), star)) == "state 'position' (γ1 0.97)"
    assert (
        state_message(choose_state(RLConfig(state="phase", phase=PhaseConfig(tip=None)), star))
        == "state 'phase' (γ1 0.9)"
    )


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


def test_explorations_start_on_what_the_drawing_painted_before_their_stage(elle):
    """``rl.history``: an exploration from a state of stage k starts with the cells the current
    drawing was paid for before stage k - lag. Moves do not depend on rewards, so every
    rollout earns at most what it earns on a fresh canvas, and the late states earn less."""
    from kgrl.learn.history import progress

    task, know, _ = elle
    rl = SampledRL(task, know, RLConfig(state="phase", phase=PhaseConfig(history=HistoryConfig()), iterations=3))
    rl._draw_history()
    P = rl._painted
    S = know.stages.n
    assert P.shape == (S, task.rewards.size) and not P[:2].any()  # nothing before stage lag + 1
    assert (P[:-1] <= P[1:]).all()  # the rows grow with the stage
    assert P[-1].sum() > P[S // 2].sum() > 0
    ia = np.flatnonzero(rl.active_from <= 0)
    first, _ = rl.candidates(ia)
    with_history = rl.rollouts(ia, first)["G"]
    rl._painted = None
    fresh = rl.rollouts(ia, first)["G"]
    assert (with_history <= fresh + 1e-9).all()
    late = rl.stage[ia] > S // 2
    assert (with_history[late] < fresh[late] - 1e-9).any()
    # the drawing's progress never goes back, and a closed stroke's is unwrapped past S - 1
    assert (np.diff(progress(rl.pmap, np.array([0, 1, 3, 2, 4]))) >= 0).all()


def test_an_iteration_draws_the_policy_once_for_refinement_and_history_and_counts_it(elle, monkeypatch):
    """Refinement and the history share one drawing of the current policy per iteration, and
    its steps are in the iteration's ``pen_steps`` (red if it is drawn twice or not counted)."""
    import kgrl.learn.sampled_rl as srl

    task, know, _ = elle
    cfg = RLConfig(
        state="phase", phase=PhaseConfig(history=HistoryConfig()), iterations=4, refinements=1, n_cone=2, n_local=1
    )
    assert cfg.refine_at == {2}
    rl = SampledRL(task, know, cfg)
    rl.step()
    rl.step()
    drawn, explored = [], []
    real_rollout, real_rollouts = srl.rollout, rl.rollouts

    def counted(*a, **k):
        out = real_rollout(*a, **k)
        drawn.append(len(out["paths"][0]) - 1)
        return out

    def explorations(*a, **k):
        out = real_rollouts(*a, **k)
        explored.append(out["pen_steps"])
        return out

    monkeypatch.setattr(srl, "rollout", counted)
    monkeypatch.setattr(rl, "rollouts", explorations)
    stats = rl.step()
    assert stats["refined"] > 0 and len(drawn) == 1 and drawn[0] > 10
    assert stats["pen_steps"] == explored[0] + drawn[0]
    drawn.clear(), explored.clear()
    assert rl.step()["pen_steps"] == explored[0] + drawn[0] and len(drawn) == 1  # history alone


def test_a_core_started_with_paid_cells_pays_nothing_for_them(elle):
    from kgrl.task.core import BatchCore

    task, know, _ = elle
    for backend in ("numpy", "numba"):
        core = BatchCore(task, 2, backend=backend)
        start = np.repeat(know.start[None], 2, axis=0)
        paid = np.zeros((2, task.rewards.size), dtype=bool)
        paid[1] = True
        core.reset(start, core.memory_of(paid))
        r = np.zeros(2)
        for _ in range(20):
            r += core.step(np.repeat(know.stages.mean_traj[5][None] - know.start[None], 2, axis=0))
        assert r[0] > 0 and r[1] == 0
        with pytest.raises(ValueError, match="memory must be"):
            core.reset(start, np.zeros((3, 3), dtype=bool))


def test_a_small_closed_stroke_keeps_the_position_state_under_the_circle_cap():
    """A closed stroke comes back within its own diameter without crossing: the 'auto' rule's
    distance is at most L / 2π for it (``circle_cap``). A 12-unit-radius dot: position with
    the cap, phase without it (its far side is 23 units away, under 24). Red if the cap is
    dropped or taken for open strokes too (the same dot's open three quarters then lose it)."""
    tc = TaskConfig()
    big = standard("circle", tc)
    centre = big.points.mean(0)
    pts = centre + (big.points - centre) * (12.0 / np.linalg.norm(big.points - centre, axis=1).mean())
    dot = replace(big, points=pts, name="dot")
    k = extract_knowledge(generate_demos(dot, DemoConfig(profile="online", n_demos=5), tc))
    assert k.stages.cyclic
    capped = choose_state(RLConfig(), k)
    assert capped.state == "position" and capped.to_dict()["auto_distance"] == pytest.approx(12.0, abs=0.6)
    assert choose_state(RLConfig(auto=AutoRule(circle_cap=False)), k).state == "phase"
    arc = replace(dot, points=pts[: 3 * len(pts) // 4], closed=False)
    k = extract_knowledge(
        generate_demos(arc, DemoConfig(profile="online", n_demos=5), tc), KnowledgeConfig(closed="no")
    )
    assert not k.stages.cyclic and choose_state(RLConfig(), k).state == "phase"  # open: no cap
