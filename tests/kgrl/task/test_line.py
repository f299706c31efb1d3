"""The line a policy draws: the learned stop, the corner-keeping smoothing, and the measures of
what else the pen drew (kgrl.task.line)."""

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.task import StandardTrajectory, Task, TaskConfig
from kgrl.task.line import (
    LineConfig,
    NewGroundStop,
    RewardStop,
    SmoothConfig,
    StrokeShape,
    choose_stop,
    corners,
    drawn_path,
    length,
    line_metrics,
    resample,
    smooth_line,
    stroke_shape,
    wobble,
)

CFG = TaskConfig()


def _line(a, b, step=4.0):
    n = int(np.ceil(np.linalg.norm(np.subtract(b, a)) / step))
    return np.linspace(a, b, n + 1)


def _open_task():
    pts = np.vstack([_line((100, 250), (300, 250), 1.0), _line((300, 250), (300, 400), 1.0)[1:]])
    return Task(CFG, StandardTrajectory(pts, closed=False, name="ell"))


def _circle(r=40.0, c=(300.0, 250.0), n=400, laps=1.0):
    t = np.linspace(0, 2 * np.pi * laps, int(n * laps), endpoint=False)
    return np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], 1)


class NoStandard:
    """Stands in for a task's standard trajectory: any read of it fails."""

    def __getattr__(self, name):
        raise AssertionError(f"the standard was read ({name})")


def _blind(task):
    """``task`` with its reward map and config as they are and its standard unreadable."""
    t = object.__new__(type(task))
    t.__dict__.update(task.__dict__)
    t.__dict__["standard"] = NoStandard()
    return t


def test_a_policy_that_wanders_after_the_end_is_cut_where_it_earned_its_last_line_reward():
    """Red if the stop is later (the old rule read any new line cell: a second pass in the
    band paid) or earlier (a step of the stroke is cut)."""
    task = _open_task()
    trace = np.vstack([_line((100, 250), (300, 250)), _line((300, 250), (300, 400))[1:]])
    end = len(trace) - 1
    away = trace[-1] + np.outer(np.arange(1, 25), [4.0, 0.0])  # off the line, to the right
    # the first step away crosses the line's cap round the stroke's end, whose cells the last
    # step of the trace was already paid for: it earns no line reward
    assert choose_stop(task, np.vstack([trace, away]), closed=False) == end
    back = trace[::-1][1:] + [2.5, 0.0]  # back down the band, 2.5 units beside its first pass
    assert choose_stop(task, np.vstack([trace, back]), closed=False) == end
    assert LineConfig(stop="reward").stop == "reward"  # the rule before: the band's second pass pays
    assert choose_stop(task, np.vstack([trace, back]), False, LineConfig(stop="reward")) > end + 20
    short = trace[: end - 5]  # a drawing that ends early stops where it ended
    assert choose_stop(task, short, closed=False) == len(short) - 1


def test_a_closed_stroke_is_not_drawn_twice_round():
    """A circle's policy that goes on round: its drawing stops at the first lap plus the
    overlap (length <= 1.15x), where the old rule drew 2.2 laps."""
    circle = _circle()
    task = Task(CFG, StandardTrajectory(circle, closed=True, name="circle"))
    steps = resample(np.vstack([circle, circle[:1]]), 4.0)  # 4-unit steps, one lap
    laps = np.vstack([steps, steps[1:] + [1.5, 0.0], steps[1:80] - [1.5, 0.0]])  # 2.2 laps in the band
    stop = choose_stop(task, laps, closed=True)
    lap = len(steps) - 1
    assert stop == lap  # back at its start: the lap's last step (red: the last new-ground step, ~2 short)
    useful = choose_stop(task, laps, True, LineConfig(new_ground=NewGroundStop(closing=0)))
    assert lap - 4 <= useful < lap  # the last new-ground step alone ends short of the start
    assert choose_stop(task, laps, True, LineConfig(stop="reward")) > 1.5 * lap

    def replay(pos):  # the lapping drawing, one step at a time (a policy)
        replay.k += 1
        return (laps[min(replay.k, len(laps) - 1)] - laps[replay.k - 1])[None]

    replay.k = 0
    path = drawn_path(task, replay, laps[0], stop, StrokeShape(True), LineConfig(smooth=None))
    m = line_metrics(task.standard, path, CFG.line_halfwidth, CFG.near_halfwidth)
    assert 1.0 < m["length_ratio"] <= 1.15 and m["precision"] == 1.0


def test_a_corner_is_kept_by_the_smoothing_and_a_wobble_is_not():
    """A square drawn with a 0.5-unit zigzag: smoothed, its corners stay within half a unit
    of the square's and its wobble drops by more than half. Red if the smoothing ignores
    corners (they round off by units) or does nothing."""
    rng = np.random.default_rng(0)
    sq = np.array([[200, 200], [300, 200], [300, 300], [200, 300], [200, 200]], dtype=float)
    clean = resample(sq, 4.0)
    noisy = clean + rng.normal(0, 0.5, clean.shape) * np.r_[0, np.ones(len(clean) - 2), 0][:, None]
    sm = smooth_line(noisy, sigma=SmoothConfig().sigma)
    for c in sq[1:4]:
        assert np.linalg.norm(sm - c, axis=1).min() < 0.6, c
    assert len(corners(resample(noisy, 1.0))) == 3  # the three inner corners, nothing else
    # the corners themselves add the same to the measure before and after: the zigzag's part halves
    assert wobble(sm) - wobble(clean) < 0.5 * (wobble(noisy) - wobble(clean))
    assert wobble(smooth_line(noisy[1:24])) < 0.5 * wobble(noisy[1:24])  # one side: no corner
    round_off = smooth_line(noisy, sigma=SmoothConfig().sigma, angle=179.0)  # corners not kept: they round off
    assert min(np.linalg.norm(round_off - sq[2], axis=1).min() for _ in (0,)) > 1.0
    cusp = np.vstack([_line((100, 100), (200, 100)), _line((200, 100), (100, 101))[1:]])  # out and back
    kept = smooth_line(cusp, sigma=SmoothConfig().sigma)
    assert kept[:, 0].max() > 199.5  # the cusp's tip stays


def test_precision_stray_and_length_on_constructed_paths():
    task = _open_task()
    std = task.standard
    on = std.resample(1.0)
    m = line_metrics(std, on, 3.0, 10.0)
    assert m["precision"] == 1.0 and m["stray_length"] == 0.0 and m["length_ratio"] == pytest.approx(1.0, abs=1e-6)
    # a loop of known size 30 units above the stroke's middle: 2 x 30 up and down plus 20 across, stray past 10
    mid = np.array([200.0, 250.0])
    loop = np.array([mid, mid + [0, 30], mid + [20, 30], mid + [20, 0]])
    i = int(np.argmin(np.linalg.norm(on - mid, axis=1)))
    j = int(np.argmin(np.linalg.norm(on - (mid + [20, 0]), axis=1)))
    path = np.vstack([on[: i + 1], loop[1:3], on[j:]])
    m = line_metrics(std, path, 3.0, 10.0)
    extra = 30 + 20 + 30 - 20  # the loop replaces 20 units of the stroke
    assert m["drawn_length"] == pytest.approx(std.length() + extra, abs=1.0)
    assert m["off_length"] == pytest.approx(27 + 20 + 27, abs=1.5)  # farther than 3 units
    assert m["stray_length"] == pytest.approx(20 + 20 + 20, abs=1.5)  # farther than 10 units
    assert m["precision"] == pytest.approx(1 - m["off_length"] / m["drawn_length"])
    assert length(path) == pytest.approx(m["drawn_length"], abs=0.5)


def test_wobble_measures_the_tremor_not_the_shape():
    circle = _circle(r=60.0, n=2000)
    assert wobble(circle) < 0.01  # a curve is not a wobble
    rng = np.random.default_rng(1)
    line = np.stack([np.arange(0, 300, 1.0), 250 + rng.normal(0, 0.5, 300)], 1)
    assert 0.3 < wobble(line) < 0.5  # most of a 0.5-unit tremor
    assert np.isnan(wobble(line[:10]))


def test_nothing_that_draws_reads_the_standard():
    """The learned stop and the drawing read the policy's own path and the rewards of its own
    episode: with the standard unreadable they are the same. Red if either reads it."""
    task = _open_task()
    trace = np.vstack([_line((100, 250), (300, 250)), _line((300, 250), (300, 400))[1:]])
    wander = np.vstack([trace, trace[-1] + np.outer(np.arange(1, 25), [4.0, 0.0])])
    blind = _blind(task)
    assert choose_stop(blind, wander, closed=False) == choose_stop(task, wander, closed=False)

    def replay(pos):
        replay.k += 1
        return (wander[min(replay.k, len(wander) - 1)] - wander[replay.k - 1])[None]

    replay.k = 0
    a = drawn_path(task, replay, wander[0], len(trace) - 1, StrokeShape(False), LineConfig())
    replay.k = 0
    b = drawn_path(blind, replay, wander[0], len(trace) - 1, StrokeShape(False), LineConfig())
    np.testing.assert_array_equal(a, b)


def test_line_options_out_of_range_or_unread_are_refused_by_name():
    """Each rule's options: out of range, one line naming the field; given for a rule that
    does not run (a 'new_ground' option with the 'reward' stop), refused by name."""
    for cls, field, value in (
        (LineConfig, "stop", "never"),
        (LineConfig, "overlap", -1),
        (NewGroundStop, "ground", 0.0),
        (NewGroundStop, "closing", -1),
        (RewardStop, "tolerance", 1.5),
        (SmoothConfig, "sigma", 0.0),
        (SmoothConfig, "corner", 0.0),
        (SmoothConfig, "corner_near", -1.0),
    ):
        with pytest.raises(ConfigError, match=f"^{field} "):
            cls(**{field: value})
    with pytest.raises(ConfigError, match="corner must be <= 180"):
        SmoothConfig(corner=200.0)
    with pytest.raises(ConfigError, match=r"new_ground.ground is read only by the 'new_ground' stop \(here 'reward'\)"):
        LineConfig(stop="reward", new_ground=NewGroundStop(ground=3.0))
    with pytest.raises(ConfigError, match="reward.tolerance is read only by the 'reward' stop"):
        LineConfig(reward=RewardStop(0.05))
    assert LineConfig(stop="reward").new_ground is None and LineConfig().reward is None


def test_the_corners_kept_are_the_strokes_own_not_the_policys_kinks():
    """A 12-unit-radius dot drawn in 4-unit steps that zigzag ±1 unit: every vertex turns
    more than the corner angle, so by its own turns the drawing is all corners and stays
    jagged; by the stroke's shape (the demonstrations' mean: a circle, no corner) it is
    smoothed. A square's mean keeps its four corners. Red if the mean's corners are not
    read (the dot stays jagged) or a curve's turn counts as a corner (the dot has some)."""
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = 300 + 12 * np.column_stack([np.cos(t), np.sin(t)])
    drawn = resample(np.vstack([circle, circle[:1]]), 4.0)
    drawn = drawn + 1.0 * (-1) ** np.arange(len(drawn))[:, None] * (drawn - 300) / 12
    shape = stroke_shape(circle, closed=True)
    assert shape.closed and len(shape.corners) == 0
    assert len(corners(resample(drawn, 1.0))) >= 5  # the policy's kinks, by their turns alone
    own = smooth_line(drawn, keep=None)
    by_shape = smooth_line(drawn, keep=shape.corners)
    assert wobble(by_shape) < 0.5 * wobble(own)
    assert length(by_shape) < length(own)
    assert (
        stroke_shape(circle, True, LineConfig(smooth=SmoothConfig(corner_near=0.0))).corners is None
    )  # the drawing's own corners
    tiny = 300 + 7 * np.column_stack([np.cos(t), np.sin(t)])  # turns 49° between 6-unit chords, evenly
    assert len(corners(resample(np.vstack([tiny, tiny[:1]]), 1.0))) > 0
    assert len(stroke_shape(tiny, closed=True).corners) == 0  # a curve's turn is spread, not a corner
    sq = np.array([[200, 200], [300, 200], [300, 300], [200, 300]], dtype=float)
    sq_shape = stroke_shape(sq, closed=True)
    assert len(sq_shape.corners) == 4
    assert np.linalg.norm(sq_shape.corners[:, None] - sq[None], axis=-1).min(axis=0).max() < 1.0


def test_the_ink_runs_from_where_the_pen_reaches_the_line_to_where_it_leaves_it():
    """An approach from a pen-down point 12 units beside a straight stroke and a last step
    turning 4 units off its end: the ink starts and ends on the line's cells (within their
    2-unit grain of the 3-unit line). Red without the trim of either end (the hook or the
    last step is drawn)."""
    task = Task(CFG, StandardTrajectory(_line((100, 250), (300, 250), 1.0), closed=False, name="dash"))
    trace = _line((100, 250), (300, 250))
    path = np.vstack([_line((100, 262), (100, 250))[:-1], trace, trace[-1] + [[0.0, 4.0]]])

    def replay(pos):
        replay.k += 1
        return (path[min(replay.k, len(path) - 1)] - path[replay.k - 1])[None]

    def measured(line):
        replay.k = 0
        drawn = drawn_path(task, replay, path[0], len(path) - 1, StrokeShape(False), line)
        return drawn, line_metrics(task.standard, drawn, CFG.line_halfwidth, CFG.near_halfwidth)

    for smooth in (None, SmoothConfig()):
        drawn, m = measured(LineConfig(smooth=smooth))
        assert m["precision"] > 0.99 and m["off_length"] < 1.5, smooth  # the cells' grain: ~0.7 unit an end
        assert np.linalg.norm(drawn[0] - [100, 250]) < 3.6 and np.linalg.norm(drawn[-1] - [300, 250]) < 3.6
    _, raw = measured(LineConfig(trim=False))
    assert raw["off_length"] > 8.0  # the hook and the overshoot


def test_an_open_stroke_gets_no_overlap_and_a_closed_one_does():
    """``overlap`` steps are drawn past the stop of a closed stroke only (its seam). Red if an
    open stroke is drawn past its stop."""
    task = _open_task()
    trace = np.vstack([_line((100, 250), (300, 250)), _line((300, 250), (300, 400))[1:]])
    longer = np.vstack([trace, trace[-1] + np.outer(np.arange(1, 10), [0.0, 4.0])])  # on past the end

    def replay(pos):
        replay.k += 1
        return (longer[min(replay.k, len(longer) - 1)] - longer[replay.k - 1])[None]

    line = LineConfig(smooth=None, trim=False, overlap=3)
    stop = len(trace) - 1
    replay.k = 0
    open_ = drawn_path(task, replay, longer[0], stop, StrokeShape(False), line)
    replay.k = 0
    closed = drawn_path(task, replay, longer[0], stop, StrokeShape(True), line)
    np.testing.assert_allclose(open_[-1], trace[-1])
    np.testing.assert_allclose(closed[-1], longer[stop + 3])


def test_an_empty_drawing_has_no_precision():
    """Nothing drawn (a pen that never moved) is no precise drawing: precision 0, not 1."""
    std = _open_task().standard
    m = line_metrics(std, std.points[:1], 3.0, 10.0)
    assert m["precision"] == 0.0 and m["drawn_length"] == 0.0


def test_a_drawings_wobble_weighs_its_pieces_by_length():
    """Two pieces of ink, 30 units with a 1-unit tremor and 300 steady units: the drawing's
    wobble is the length-weighted RMS of theirs, not their plain mean."""
    rng = np.random.default_rng(2)
    shaky = np.stack([np.arange(100, 130, 1.0), 200 + rng.normal(0, 1.0, 30)], 1)
    steady = np.stack([np.arange(100, 400, 1.0), np.full(300, 300.0)], 1)
    std = StandardTrajectory(np.vstack([steady, shaky]), closed=False, name="two")
    m = line_metrics(std, [shaky, steady], 3.0, 10.0)
    pieces = [resample(shaky, 1.0), resample(steady, 1.0)]  # as the measures read them
    v, w = np.array([wobble(q) for q in pieces]), np.array([length(q) for q in pieces])
    assert m["wobble"] == pytest.approx(np.sqrt((v**2 * w).sum() / w.sum()))
    assert m["wobble"] < 0.5 * np.sqrt((v**2).mean())


def test_a_kink_beside_the_strokes_corner_is_smoothed_not_kept():
    """Only the drawing's corners within ``near`` units of one of the stroke's own are kept:
    a 90° kink 9 units along from the stroke's corner is smoothed with near 6, kept with 12."""
    p = np.vstack([_line((100, 100), (200, 100), 1.0), _line((200, 100), (200, 200), 1.0)[1:]])  # corner at (200, 100)
    stroke_corner = np.array([[191.0, 100.0]])  # the mean's corner, 9 units before the drawing's
    kept = smooth_line(p, keep=stroke_corner, near=12.0)
    smoothed = smooth_line(p, keep=stroke_corner, near=6.0)
    assert np.linalg.norm(kept - [200, 100], axis=1).min() < 0.3
    assert np.linalg.norm(smoothed - [200, 100], axis=1).min() > 0.5


def test_a_small_closed_strokes_stop_is_never_in_its_first_half():
    """A dot whose drawing passes back near its first point early (a hook at step 2) closes
    where it comes round, not at the hook: the closing step is searched in the stroke's
    second half only. Red without that bound."""
    t = np.linspace(0, 2 * np.pi, 13)
    ring = np.column_stack([300 + 8 * np.cos(t), 250 + 8 * np.sin(t)])
    task = Task(CFG, StandardTrajectory(resample(ring, 1.0), closed=True, name="dot"))
    ring[-1] += [0.0, 0.3]  # comes round to 0.3 units of its start
    path = np.vstack([ring[:2], ring[:1], ring[1:], ring[1:3]])  # step 2 back at the start exactly
    stop = choose_stop(task, path, closed=True, config=LineConfig(new_ground=NewGroundStop(ground=2.0, closing=12)))
    assert stop >= (len(path) - 1) // 2, stop
