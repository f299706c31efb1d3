"""Which template stroke each drawn stroke is (kgrl.record.assign), on constructed strokes:
reordered, reversed, an extra dot, a stroke missing, drawn twice, unlike any, a tap."""

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.record.assign import AssignConfig, _pairs, assign_strokes, cost_matrix, direction_distances, resample

WORD = np.column_stack([np.linspace(100, 400, 120), 260 + 30 * np.sin(np.linspace(0, 6 * np.pi, 120))])
_T = np.linspace(0, 2 * np.pi, 60)[:-1]
DOT = np.column_stack([450 + 12 * np.cos(_T), 380 + 12 * np.sin(_T)])  # a small closed loop, CCW
LINE = np.column_stack([np.linspace(80, 480, 80), np.full(80, 150.0)])
TEMPLATE, NAMES, CLOSED = [WORD, DOT, LINE], ["word", "dot", "underline"], [False, True, False]


def _hand(p, seed=0, shift=(0.0, 0.0), sd=1.5):
    """``p`` as a person traces it: a small shift and tremor."""
    return p + np.asarray(shift) + np.random.default_rng(seed).normal(0, sd, p.shape)


def _assign(drawn, **kw):
    return assign_strokes(drawn, TEMPLATE, NAMES, CLOSED, AssignConfig(**kw))


def test_strokes_in_the_template_order_fit():
    a = _assign([_hand(WORD, 1), _hand(DOT, 2), _hand(LINE, 3)])
    assert a.ok and a.template_of.tolist() == [0, 1, 2] and a.drawn_of.tolist() == [0, 1, 2]
    assert not a.reversed.any() and a.missing == [] and a.extra == []


@pytest.mark.parametrize("order", [[2, 1, 0], [1, 0, 2], [2, 0, 1]])
def test_strokes_in_another_order_are_assigned_by_place_and_shape(order):
    drawn = [_hand(TEMPLATE[j], j, shift=(4, -3)) for j in order]
    a = _assign(drawn)
    assert a.ok, a.problems
    assert a.template_of.tolist() == order  # drawn stroke i is template stroke order[i]
    assert [int(a.drawn_of[j]) for j in order] == [0, 1, 2]


def test_the_cost_is_smallest_on_the_diagonal_and_grows_with_distance():
    k = 100
    t = np.stack([resample(p, k, c) for p, c in zip(TEMPLATE, CLOSED)])
    near = cost_matrix(np.stack([resample(_hand(p), k) for p in TEMPLATE]), t)
    assert (np.diag(near) < 5).all() and (near[~np.eye(3, dtype=bool)] > 50).all()
    far = [cost_matrix(np.stack([resample(LINE + [0, dy], k)]), t[2:])[0, 0] for dy in (10, 30)]
    assert far == pytest.approx([10, 30], abs=0.5)  # a straight copy dy units above: dy units off


def test_a_stroke_drawn_backwards_is_recognised_and_flagged():
    a = _assign([_hand(WORD[::-1]), _hand(DOT), _hand(LINE)])
    assert a.template_of.tolist() == [0, 1, 2]  # still recognised as the word
    assert a.reversed.tolist() == [True, False, False] and not a.ok
    assert any("drawn stroke 1 ('word') was drawn backwards" in p for p in a.problems)


def test_a_closed_stroke_drawn_the_other_way_round_from_another_start_is_reversed():
    start_elsewhere = np.roll(DOT, 20, axis=0)
    a = _assign([_hand(WORD), _hand(start_elsewhere), _hand(LINE)])
    assert a.ok, a.problems  # a loop started elsewhere, the same way round: fine
    a = _assign([_hand(WORD), _hand(start_elsewhere[::-1]), _hand(LINE)])
    assert a.reversed.tolist() == [False, True, False]
    fwd, back = direction_distances(resample(DOT[::-1], 100), resample(DOT, 100, True), True)
    assert back < 1 < fwd  # read backwards it is the loop; forwards it is not


def test_a_stray_dot_is_extra():
    tap = np.array([[300.0, 420.0], [300.5, 420.3], [301.0, 420.1]])
    a = _assign([tap, _hand(WORD), _hand(DOT), _hand(LINE)])
    assert a.template_of.tolist() == [-1, 0, 1, 2] and a.extra == [0] and a.missing == []
    assert a.problems == ["drawn stroke 1 is extra: a dot (1 unit long) that is no stroke of the drawing"]


def test_a_missing_stroke_is_named():
    a = _assign([_hand(LINE), _hand(WORD)])
    assert a.template_of.tolist() == [2, 0] and a.missing == [1] and a.extra == []
    assert a.problems == ["'dot' (stroke 2 of 3) is missing: no drawn stroke lies along it"]


def test_a_tap_where_a_small_stroke_is_does_not_stand_for_it():
    tap = np.array([[450.0, 380.0], [451.0, 381.0], [450.5, 380.0]])  # on the dot's centre: 12 units off
    a = _assign([_hand(WORD), tap, _hand(LINE)])
    assert a.missing == [1] and a.extra == [1] and not a.ok  # too small to be the loop
    wide = _assign([_hand(WORD), _hand(DOT) * 1 + (DOT - DOT.mean(0)) * 2, _hand(LINE)])
    assert wide.missing == [1]  # three times its size: not it either


def test_a_stroke_drawn_twice_and_one_unlike_any_are_extra():
    a = _assign([_hand(WORD), _hand(DOT), _hand(LINE, 4), _hand(LINE, 5)])
    assert sorted(a.template_of.tolist()) == [-1, 0, 1, 2] and len(a.extra) == 1
    assert "lies along 'underline'" in a.problems[0] and "already is" in a.problems[0]
    scribble = np.column_stack([np.linspace(60, 160, 40), np.linspace(470, 490, 40)])
    a = _assign([_hand(WORD), _hand(DOT), scribble])
    assert a.missing == [2] and a.extra == [2]
    assert "drawn stroke 3 is unlike every stroke of the drawing" in a.problems[1]


def test_a_stroke_far_from_its_template_is_not_it():
    a = _assign([_hand(WORD), _hand(DOT), _hand(LINE, shift=(0, -45))])  # 45 units below
    assert a.missing == [2] and a.extra == [2]
    assert _assign([_hand(WORD), _hand(DOT), _hand(LINE, shift=(0, -45))], max_distance=60).ok


def test_resampling_makes_a_long_stroke_cost_what_a_short_one_does():
    dense = np.column_stack([np.interp(np.linspace(0, 119, 20_000), np.arange(120), WORD[:, k]) for k in range(2)])
    a = _assign([dense, _hand(DOT), _hand(LINE)])
    assert a.ok and a.cost.shape == (3, 3) and a.cost[0, 0] < 1
    assert resample(dense, 100).shape == (100, 2) and resample(np.array([[1.0, 2.0]]), 5).tolist() == [[1, 2]] * 5


def test_no_drawn_strokes_miss_every_template_stroke():
    a = assign_strokes([], TEMPLATE, NAMES, CLOSED)
    assert a.missing == [0, 1, 2] and a.template_of.shape == (0,) and len(a.problems) == 3


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"max_distance": 0}, "max_distance must be > 0"),
        ({"n_points": 3}, "n_points must be an integer in 8..1000"),
        ({"size_ratio": 0.5}, "size_ratio must be >= 1"),
        ({"reversed_ratio": float("nan")}, "reversed_ratio must be > 0"),
    ],
)
def test_bad_thresholds_are_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        AssignConfig(**kw)


def test_a_stroke_cut_short_costs_what_its_missing_part_does():
    """The cost is symmetric (the larger of the two mean nearest distances): a drawn stroke
    along only the first leg of an L lies on the template, but the template's other leg lies
    far from it. Red if only the drawn stroke's distance to the template is counted."""
    ell = np.vstack([np.linspace([100, 100], [200, 100], 50), np.linspace([200, 100], [200, 200], 50)[1:]])
    leg = np.linspace([100, 100], [200, 100], 50)
    a, b = resample(leg, 100)[None], resample(ell, 100)[None]
    assert cost_matrix(a, b) == pytest.approx(cost_matrix(b, a))
    assert cost_matrix(a, b)[0, 0] > 20  # the missing leg, on average ~50 units away


def test_as_many_strokes_as_allowed_are_paired_before_the_least_cost():
    """Drawn a may be template 0 or 1, drawn b only 0: a→1 and b→0 pair both, though a→0
    alone costs less. Red if a cheaper single pair wins over two."""
    cost = np.array([[0.0, 30.0], [30.0, 99.0]])
    allowed = np.array([[True, True], [True, False]])
    template_of, drawn_of = _pairs(cost, allowed, gate=40.0)
    assert template_of.tolist() == [1, 0] and drawn_of.tolist() == [1, 0]


def test_a_closed_stroke_is_resampled_without_repeating_its_start():
    """A closed square read at 4 points gives its 4 corners, evenly spaced round the loop."""
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    np.testing.assert_allclose(resample(sq, 4, closed=True), sq, atol=1e-9)
    np.testing.assert_allclose(resample(sq, 4), [[0, 0], [10, 0], [10, 10], [0, 10]], atol=1e-9)  # open: its ends


def test_a_stroke_is_backwards_only_when_backwards_fits_clearly_better():
    """A hairpin (out along y 200, back along y 202) traced 1.2 units off each leg toward the
    other: read backwards it fits a little better (0.8 against 1.2 units), not twice as well,
    so it is not flagged. Red with a plain comparison."""
    out, back = np.linspace([100.0, 0.0], [300.0, 0.0], 100), np.linspace([300.0, 0.0], [100.0, 0.0], 100)
    hairpin = np.vstack([out + [0, 200], back + [0, 202]])
    drawn = np.vstack([out + [0, 201.2], back + [0, 200.8]])
    fwd, bwd = direction_distances(resample(drawn, 100), resample(hairpin, 100), False)
    assert bwd < fwd < 2 * bwd
    assert not assign_strokes([drawn], [hairpin]).reversed[0]
