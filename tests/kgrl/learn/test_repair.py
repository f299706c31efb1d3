"""Behaviour cloning refitted on its own drawing (kgrl.learn.repair, DAgger)."""

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn import bc, repair
from kgrl.learn.bc_config import BCConfig, RepairConfig
from kgrl.learn.sampled_rl import RLConfig, SampledRL
from kgrl.task import Task, TaskConfig
from kgrl.task.demos import DemoConfig, generate_demos
from kgrl.task.evaluate import EvalConfig, choose_pen_down, evaluate_policy
from kgrl.task.shapes import standard


@pytest.fixture(scope="module")
def teacher():
    """The cursive 'elle' (it crosses itself) and its knowledge policy over (position, phase):
    the teacher the network is cloned from."""
    tc = TaskConfig()
    task = Task(tc, standard("elle", tc))
    know = extract_knowledge(generate_demos(task.standard, DemoConfig(profile="online", n_demos=6), tc))
    rl = SampledRL(task, know, RLConfig(state="phase"))

    class Sampled:  # what repair.clone reads of a learned policy
        points, actions, reader, policy = rl.points, rl.a, rl.reader, rl.policy
        pen = know.start

    return task, know, Sampled, rl.cfg.action_length


def test_the_network_s_states_are_labelled_with_the_teacher_at_the_pass_it_was_on(teacher):
    """Along a drawing that crosses itself, each state's label is the teacher's move on the
    pass the pen was drawing (its tracked phase), not the other pass's."""
    task, know, s, _ = teacher
    _, paths, phases = repair.draw(task, s.policy, know.start[None], 400)
    assert phases.shape == (1, 400)
    x, y = repair.label(s.reader, s.actions, paths, phases, 0, 4.0, np.random.default_rng(0), [600, 500])
    assert x.shape == (400, 3) and y.shape == (400, 2)
    np.testing.assert_allclose(x[:, :2], paths[0, :400])
    move = np.diff(paths[0], axis=0)
    ok = np.linalg.norm(move, axis=1) > 1.0  # not held at the canvas edge
    cos = (move * y).sum(1)[ok] / (np.linalg.norm(move, axis=1) * np.linalg.norm(y, axis=1))[ok]
    assert cos.min() > 0.999
    # read without the phase (position only), the labels turn away at the crossings
    from kgrl.learn.reader import PolicyReader

    flat = PolicyReader(s.points, task.config).read(s.actions, paths[0, :400], 4.0)
    cos_flat = (move * flat).sum(1)[ok] / (np.linalg.norm(move, axis=1) * np.linalg.norm(flat, axis=1))[ok]
    assert cos_flat.min() < 0.5
    # jittered copies keep the phase and are labelled where they lie
    x2, y2 = repair.label(s.reader, s.actions, paths, phases, 2, 4.0, np.random.default_rng(0), [600, 500])
    assert x2.shape == (1200, 3)
    np.testing.assert_array_equal(x2[400:800, 2], x[:, 2])
    assert np.abs(x2[400:800, :2] - x[:, :2]).max() > 1.0


def test_follow_is_the_share_of_the_teacher_s_drawing_the_network_passes_near():
    t = np.linspace(0, 2 * np.pi, 200)
    loop = np.stack([300 + 50 * np.cos(t), 250 + 50 * np.sin(t)], 1)  # a circle, 314 units
    assert repair.follow(loop, loop, 3.0) == 1.0
    assert repair.follow(loop[::7], loop, 3.0) == 1.0  # sparse points: resampled every unit
    assert repair.follow(loop + [0, 4.0], loop, 3.0) < 0.6  # 4 units off: half of it too far
    assert repair.follow(loop + [0, 2.0], loop, 3.0) == 1.0
    half = loop[:100]  # stops half-way round
    assert repair.follow(half, loop, 3.0) == pytest.approx(0.5, abs=0.02)
    assert repair.follow(loop, half, 3.0) == 1.0  # going on past the teacher's stop costs nothing


def test_the_longest_gap_is_the_longest_stretch_of_the_teacher_the_drawing_leaves():
    t = np.linspace(0, 1, 301)
    line = np.stack([100 + 300 * t, np.full_like(t, 250.0)], 1)  # 300 units along x
    assert repair.longest_gap(line, line, 3.0) == 0.0

    def away(*spans):  # the drawing 20 units off the line over these x spans
        p = line.copy()
        for a, b in spans:
            p[(p[:, 0] > a) & (p[:, 0] < b), 1] += 20.0
        return p

    gap = repair.longest_gap(away((200, 240)), line, 3.0)
    assert 30 <= gap <= 40  # the 40 units less what the steep ends pass within the radius
    # two short stretches: the share is that of one of their length, the gap is not
    two = away((200, 220), (300, 320))
    assert repair.longest_gap(two, line, 3.0) < gap / 2 + 2
    assert repair.follow(two, line, 3.0) == pytest.approx(repair.follow(away((200, 240)), line, 3.0), abs=0.03)
    # a tip cut short: the drawing turns 30 units early
    tip = np.concatenate([line[line[:, 0] <= 400], line[::-1]])  # to x = 400 and back
    early = np.concatenate([line[line[:, 0] <= 370], line[line[:, 0] <= 370][::-1]])
    assert repair.longest_gap(early, tip, 3.0) >= 2 * (30 - 3) - 2  # out and back: one stretch
    assert repair.longest_gap(line[:1] + 100, line, 3.0) == pytest.approx(300, abs=1.5)  # nowhere near


@pytest.mark.slow
def test_a_network_that_does_not_follow_its_teacher_is_refitted_on_its_own_states(teacher):
    """A poor first fit (3 iterations) is refitted; every episode is counted; the fit kept is
    the one that follows its teacher most; with ``repair_rounds`` 0 the network is fitted once."""
    task, know, s, L = teacher
    ev = EvalConfig(start_radius=4.0, start_spacing=2.0, steps=300)
    pmap = s.reader.pmap
    drawn = repair.draw(task, s.policy, know.start[None], 300)[1][0]

    def make_policy(net):
        return bc.PhaseNetPolicy(net, pmap, task.config, L)

    cfg = BCConfig(style="fourier", epochs=3, augment=1, repair=RepairConfig(rounds=2, iterations=30))
    net, fit, policy, pen, steps, drawn_kept = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, drawn
    )
    rounds = fit["repair"]["rounds"]
    assert rounds[0]["follow"] < 0.97 and len(rounds) >= 2  # it did not follow: refitted
    kept = max(range(len(rounds)), key=lambda i: (rounds[i]["follow"], rounds[i]["return"]))
    assert fit["repair"]["kept"] == kept
    path = repair.draw(task, policy, np.stack([pen]), 300)[1][0]
    assert repair.follow(path, drawn, 3.0) == pytest.approx(rounds[kept]["follow"])
    # the kept network's drawings are handed on, and the evaluation with them is the one it
    # would draw itself
    again = repair.draw(task, policy, np.stack([pen, know.start]), 300)
    np.testing.assert_array_equal(drawn_kept["paths"], again[1])
    np.testing.assert_array_equal(drawn_kept["returns"], again[0])
    a = evaluate_policy(task, policy, know.start, ev, pen_down=pen, drawn=drawn_kept)
    b = evaluate_policy(task, policy, know.start, ev, pen_down=pen)
    np.testing.assert_array_equal(a.pop("_start_path"), b.pop("_start_path"))
    assert a == b
    n_pen = choose_pen_down(task, policy, know.start, ev)[1]
    # a pen-down search per fit, two drawings per round
    assert steps == len(rounds) * n_pen + 2 * 300 * len(rounds)
    once = BCConfig(style="fourier", epochs=3, augment=1, repair=None)
    net0, fit0, _, pen0, steps0, drawn0 = repair.clone(
        bc, task, s, repair.Student(once, task.config, make_policy), ev, know.start, drawn
    )
    plain, _ = bc.train_bc(s.points, s.actions, s.reader, once, task.config)
    for a, b in zip(net0.parameters(), plain.parameters()):
        np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())
    # a network that follows its teacher (here: its own drawing) is fitted once
    own = repair.draw(task, make_policy(plain), pen0[None], 300)[1][0]
    _, fit1, _, _, steps1, _ = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, own
    )
    assert [r["follow"] for r in fit1["repair"]["rounds"]] == [1.0] and steps1 == n_pen + 2 * 300
    assert "repair" not in fit0 and steps0 == n_pen and drawn0 is None


def _recording(teacher):
    """``(task, know, sampled, eval config, seen, make_policy)``: ``make_policy`` records every
    network it is handed in ``seen`` (which fit a clone kept)."""
    task, know, s, L = teacher
    seen = []

    def make_policy(net):
        seen.append(net)
        return bc.PhaseNetPolicy(net, s.reader.pmap, task.config, L)

    return task, know, s, EvalConfig(start_radius=4.0, start_spacing=2.0, steps=120), seen, make_policy


def test_the_fit_that_follows_most_is_kept_and_a_fit_that_follows_stops_the_rounds(teacher, monkeypatch):
    """Scripted follow shares: the second of three fits follows most and is the one returned
    (its own network and pen-down point); a share at the threshold ends the rounds."""
    task, know, s, ev, seen, make_policy = _recording(teacher)

    cfg = BCConfig(
        style="fourier", epochs=3, augment=0, repair=RepairConfig(rounds=2, iterations=3, start=False)
    )  # one drawing a round (the demos' start: the test below)
    shares = iter([0.5, 0.9, 0.6])
    monkeypatch.setattr(repair, "follow", lambda *a, shares=shares: next(shares))
    net, fit, policy, pen, _, drawn = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert [r["follow"] for r in fit["repair"]["rounds"]] == [0.5, 0.9, 0.6]
    assert fit["repair"]["kept"] == 1 and net is seen[1] and policy.net is seen[1]
    assert np.array_equal(pen, choose_pen_down(task, make_policy(seen[1]), know.start, ev)[0])
    # the drawings handed on are the kept fit's, not the last one's
    np.testing.assert_array_equal(drawn["paths"], repair.draw(task, policy, np.stack([pen, know.start]), 120)[1])
    shares = iter([0.5, 0.97, 0.1])
    monkeypatch.setattr(repair, "follow", lambda *a: next(shares))
    _, fit, _, _, _, _ = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert [r["follow"] for r in fit["repair"]["rounds"]] == [0.5, 0.97] and fit["repair"]["kept"] == 1


def test_with_repair_start_the_drawing_from_the_demos_start_must_follow_too(teacher, monkeypatch):
    """Scripted shares (pen-down drawing, demos'-start drawing) per round: with
    ``repair_start`` a fit whose pen-down drawing follows is still refitted while its
    demos'-start drawing does not, the rounds stop once both follow, and the fit kept is the
    one whose two drawings follow most on average (``repair_keep`` 'mean'; 'worse': the one
    whose worse drawing does); without it only the pen-down drawing counts."""
    task, know, s, ev, seen, make_policy = _recording(teacher)

    cfg = BCConfig(style="fourier", epochs=3, augment=0, repair=RepairConfig(rounds=3, iterations=3))
    assert cfg.repair.start  # the default
    shares = iter([0.99, 0.2, 0.9, 0.8, 0.98, 0.97])
    monkeypatch.setattr(repair, "follow", lambda *a: next(shares))
    net, fit, *_ = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, know.start[None]
    )
    rounds = fit["repair"]["rounds"]
    assert [(r["follow"], r["follow_from_demos_start"]) for r in rounds] == [(0.99, 0.2), (0.9, 0.8), (0.98, 0.97)]
    assert fit["repair"]["kept"] == 2 and net is seen[2]
    shares = iter([0.95, 0.2, 0.5, 0.9, 0.6, 0.1, 0.7, 0.3])  # never both: the best worse one
    monkeypatch.setattr(repair, "follow", lambda *a: next(shares))
    seen.clear()
    net, fit, *_ = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert len(fit["repair"]["rounds"]) == 4 and fit["repair"]["kept"] == 1 and net is seen[1]
    # hebe off-line seed 8's rounds: a fit that follows from its pen-down point and stalls
    # from the demos' start against two that stall from both
    for keep, kept in (("mean", 1), ("worse", 2)):
        shares = iter([0.634, 0.634, 0.995, 0.634, 0.635, 0.636])
        monkeypatch.setattr(repair, "follow", lambda *a, shares=shares: next(shares))
        seen.clear()
        two = BCConfig(style="fourier", epochs=3, augment=0, repair=RepairConfig(rounds=2, iterations=3, keep=keep))
        net, fit, *_ = repair.clone(
            bc, task, s, repair.Student(two, task.config, make_policy), ev, know.start, know.start[None]
        )
        assert len(fit["repair"]["rounds"]) == 3 and fit["repair"]["kept"] == kept and net is seen[kept], keep
    shares = iter([0.99, 0.2])  # without repair_start: the pen-down drawing alone, fitted once
    monkeypatch.setattr(repair, "follow", lambda *a: next(shares))
    off = BCConfig(style="fourier", epochs=3, augment=0, repair=RepairConfig(start=False))
    _, fit, *_ = repair.clone(
        bc, task, s, repair.Student(off, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert [r["follow"] for r in fit["repair"]["rounds"]] == [0.99]
    assert "follow_from_demos_start" not in fit["repair"]["rounds"][0]


def test_a_fit_that_skips_a_long_stretch_is_refitted_though_its_share_follows(teacher, monkeypatch):
    """Scripted (share, gap) per round: a share above ``repair_follow`` with a gap over
    ``repair_gap`` refits; the rounds stop once both hold; ``repair_gap`` 0 reads the share
    alone; the gaps are recorded per round."""
    task, know, s, ev, seen, make_policy = _recording(teacher)
    cfg = BCConfig(style="fourier", epochs=3, augment=0, repair=RepairConfig(rounds=3, iterations=3, start=False))
    assert cfg.repair.gap == 20.0  # the default
    monkeypatch.setattr(repair, "follow", lambda *a: 0.99)
    gaps = iter([35.0, 21.0, 12.0, 50.0])
    monkeypatch.setattr(repair, "longest_gap", lambda *a: next(gaps))
    _, fit, *_ = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert [r["gap"] for r in fit["repair"]["rounds"]] == [35.0, 21.0, 12.0]
    gaps = iter([20.0])  # at the threshold: follows
    _, fit, *_ = repair.clone(
        bc, task, s, repair.Student(cfg, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert len(fit["repair"]["rounds"]) == 1
    off = BCConfig(style="fourier", epochs=3, augment=0, repair=RepairConfig(start=False, gap=0.0))
    monkeypatch.setattr(repair, "longest_gap", lambda *a: pytest.fail("read with gap 0"))
    _, fit, *_ = repair.clone(
        bc, task, s, repair.Student(off, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert [r["gap"] for r in fit["repair"]["rounds"]] == [0.0]
    # with repair_start the worse of the two drawings' gaps counts
    both = BCConfig(style="fourier", epochs=3, augment=0, repair=RepairConfig(rounds=1, iterations=3))
    gaps = iter([5.0, 30.0, 5.0, 6.0])
    monkeypatch.setattr(repair, "longest_gap", lambda *a: next(gaps))
    _, fit, *_ = repair.clone(
        bc, task, s, repair.Student(both, task.config, make_policy), ev, know.start, know.start[None]
    )
    assert [(r["gap"], r["gap_from_demos_start"]) for r in fit["repair"]["rounds"]] == [(5.0, 30.0), (5.0, 6.0)]


def test_repair_options_are_checked():
    with pytest.raises(ConfigError, match="follow must be in"):
        RepairConfig(follow=1.5)
    with pytest.raises(ConfigError, match="iterations"):
        RepairConfig(iterations=0)
    with pytest.raises(ConfigError, match="rounds"):
        RepairConfig(rounds=0)  # off is --no-bc-repair (repair None), not 0 rounds
    with pytest.raises(ConfigError, match="^keep must be one of"):
        RepairConfig(keep="best")
    with pytest.raises(ConfigError, match="^keep is read with start only"):
        RepairConfig(keep="worse", start=False)
    with pytest.raises(ConfigError, match="gap"):
        RepairConfig(gap=-1.0)
