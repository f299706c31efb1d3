import numpy as np
import pytest

from kgrl.errors import ConfigError, DemoFileError
from kgrl.task import DemoConfig, demo_stats, generate_demos, load_demos, save_demos
from kgrl.task.scoring import reference_score
from kgrl.task.stroke import StandardTrajectory


@pytest.fixture(scope="module")
def demos(task):
    return generate_demos(task.standard)


def test_generator_is_human_like(task, demos):
    assert len(demos) == 10
    lengths = [len(d) for d in demos]
    assert len(set(lengths)) > 5 and min(lengths) >= 300 and max(lengths) <= 480
    speeds = [np.linalg.norm(np.diff(d, axis=0), axis=1) for d in demos]
    assert all(s.std() / s.mean() > 0.1 for s in speeds)  # speed varies along the stroke
    dist = np.concatenate([task.standard.distance(d) for d in demos])
    cfg = task.config
    in_near = np.mean((dist > cfg.line_halfwidth) & (dist <= cfg.near_halfwidth))
    assert in_near > 0.7  # mostly in the near band, off the line


def test_generator_is_seeded(task):
    a = generate_demos(task.standard, DemoConfig(seed=3))
    b = generate_demos(task.standard, DemoConfig(seed=3))
    c = generate_demos(task.standard, DemoConfig(seed=4))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0][:50], c[0][:50])


def test_imitation_earns_clearly_less_than_tracing(task, demos):
    st = demo_stats(task, demos)
    assert st["mean_return"] < 0.3 * reference_score(task)


def test_save_load_round_trip(tmp_path, demos):
    save_demos(demos, tmp_path)
    from_npz = load_demos(tmp_path / "demos.npz")
    from_csv = load_demos(tmp_path / "demo_003.csv")
    from_dir = load_demos(tmp_path)
    assert len(from_npz) == len(from_dir) == 10
    np.testing.assert_array_equal(from_npz[3], demos[3])
    np.testing.assert_allclose(from_csv[0], demos[3], atol=1e-6)
    (tmp_path / "demos.npz").unlink()
    assert len(load_demos(tmp_path)) == 10  # falls back to the CSV files


@pytest.mark.parametrize(
    "content,match",
    [
        ("", "empty file"),
        ("a,b\n1,2\n3,4\n", "line 1: expected the header 'x,y'"),
        ("x,y\n1,2\n", "at least 2 points"),
        ("x,y\n1,2,3\n4,5,6\n", "line 2: expected two numbers"),
        ("x,y\n1,nan\n3,4\n", r"NaN or infinite \(first at line 2\)"),
        ("# a comment\nx,y\n1,2\n\n3,inf\n", r"NaN or infinite \(first at line 5\)"),
        ("x,y\n1,2\n700,4\n", "outside the canvas .* first at line 3"),
        ("x,y\n1,2\n3,-1\n", "outside the canvas"),
        ("x,y\n1,2\nfoo,bar\n", "line 3: expected two numbers 'x,y', got 'foo,bar'"),
        ("x,y\n5,5\n5,5\n5,5\n", "all 3 points are the same"),
    ],
)
def test_bad_csv_names_the_file_and_problem(tmp_path, content, match):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    with pytest.raises(DemoFileError, match=match) as exc:
        load_demos(f)
    assert str(f) in str(exc.value)


def test_binary_and_non_utf8_csv_are_refused_bom_accepted(tmp_path):
    f = tmp_path / "bin.csv"
    f.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(DemoFileError, match="bin.csv: a binary file"):
        load_demos(f)
    g = tmp_path / "latin1.csv"
    g.write_bytes("x,y\n1,2\n3,4 # caf\xe9\n".encode("latin-1"))
    with pytest.raises(DemoFileError, match="latin1.csv: not UTF-8 text"):
        load_demos(g)
    h = tmp_path / "bom.csv"
    h.write_bytes("\ufeffx,y\n1,2\n3,4\n".encode("utf-8"))
    np.testing.assert_array_equal(load_demos(h)[0], [[1, 2], [3, 4]])


def test_bad_npz(tmp_path):
    f = tmp_path / "bad.npz"
    np.savez(f, good=np.ones((5, 2)), bad=np.ones((5, 3)))
    with pytest.raises(DemoFileError, match=r"bad.npz\[bad\].*shape \(5, 3\)"):
        load_demos(f)
    g = tmp_path / "obj.npz"
    np.savez(g, a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(DemoFileError, match="obj.npz"):
        load_demos(g)
    e = tmp_path / "empty.npz"
    e.write_bytes(b"")
    with pytest.raises(DemoFileError, match="empty file"):
        load_demos(e)


def test_missing_and_unknown(tmp_path):
    with pytest.raises(DemoFileError, match="no such file"):
        load_demos(tmp_path / "nope.csv")
    (tmp_path / "x.txt").write_text("x,y\n")
    with pytest.raises(DemoFileError, match="unknown extension"):
        load_demos(tmp_path / "x.txt")
    with pytest.raises(DemoFileError, match="neither demos.npz nor"):
        load_demos(tmp_path)


def test_demonstrations_of_another_stroke_or_too_short_are_caught():
    import pytest

    from kgrl.errors import DemoFileError
    from kgrl.knowledge.dtw import demo_checks
    from kgrl.task.demos import DemoConfig, generate_demos
    from kgrl.task.shapes import standard

    heart, flower = standard("heart"), standard("flower")
    for prof in ("paper", "online", "offline"):  # copies of the stroke: no word
        assert demo_checks(generate_demos(heart, DemoConfig(profile=prof)), heart) == []
    w = demo_checks(generate_demos(flower, DemoConfig()), heart, "flower_demos")
    assert len(w) == 1 and "flower_demos: their shape is unlike the stroke 'heart'" in w[0]
    moved = [d * 0.3 + 400 for d in generate_demos(heart, DemoConfig(profile="online"))]
    assert any("units from the stroke 'heart'" in x for x in demo_checks(moved, heart))
    with pytest.raises(DemoFileError, match="3 points; a demonstration needs at least 5"):
        demo_checks([np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])] * 3, heart)


def test_the_shape_check_reads_the_drawn_line_not_where_the_hand_was_slow():
    """A long cursive word's own demonstrations are not 'another stroke' (they were, at 10.6
    units, when the timed samples were centred as they came: dense where the hand lingers)."""
    from kgrl.knowledge.dtw import UNLIKE_SHAPE, demo_checks, shape_distance
    from kgrl.task.demos import DemoConfig, generate_demos
    from kgrl.task.shapes import standard

    lel = standard("lel")
    for prof in ("paper", "online", "offline"):
        assert demo_checks(generate_demos(lel, DemoConfig(profile=prof, seed=7, n_demos=4)), lel) == []
    # one line, sampled evenly or 20x denser on its first fifth: the same shape
    ref = lel.resample(1.0)
    even = ref[::3]
    k = len(even) // 5
    t = np.linspace(0, 1, 20 * k, endpoint=False)[:, None]
    slow = np.vstack([even[i] + t * (even[i + 1] - even[i]) for i in range(k)] + [even[k:]])
    assert abs(shape_distance(slow, ref) - shape_distance(even, ref)) < 0.2
    assert shape_distance(slow, ref) < 0.25 * UNLIKE_SHAPE


def _hairpin(gap: float = 10.0, leg: float = 80.0) -> np.ndarray:
    """Down a right leg, a half turn of radius gap/2, up a left leg ``gap`` units away: a
    narrow loop whose right-hand normal points inside it (the paper profile's offset side)."""
    down = np.stack([np.full(81, gap), np.linspace(leg, 0, 81)], 1)
    a = np.linspace(0, np.pi, 41)[1:-1]
    turn = np.stack([gap / 2 + gap / 2 * np.cos(a), -gap / 2 * np.sin(a)], 1)
    up = np.stack([np.zeros(81), np.linspace(0, leg, 81)], 1)
    return np.concatenate([down, turn, up]) + [300.0, 200.0]


def test_room_is_the_distance_along_the_normal_to_the_rest_of_the_stroke():
    from kgrl.task.demos import room

    poly = _hairpin(gap=10.0)
    on_right_leg = np.array([[310.0, 240.0], [310.0, 260.0]])
    inward, outward = np.array([[-1.0, 0.0]] * 2), np.array([[1.0, 0.0]] * 2)
    np.testing.assert_allclose(room(poly, on_right_leg, inward, reach=100.0), 10.0)
    assert np.isinf(room(poly, on_right_leg, outward, reach=100.0)).all()  # nothing that way
    assert np.isinf(room(poly, on_right_leg, inward, reach=9.0)).all()  # beyond reach
    assert np.isinf(room(poly, on_right_leg, inward, reach=100.0, skip=11.0)).all()
    # from the turn's bottom the ray goes up between the legs: the far end of the U
    np.testing.assert_allclose(room(poly, np.array([[305.0, 195.0]]), np.array([[0.0, 1.0]]), reach=100.0), np.inf)


def test_the_offset_eases_where_room_is_short_with_a_bounded_slope():
    from kgrl.task.demos import slope_limited

    s = np.arange(9.0)
    f = np.array([6, 6, 6, 6, 0.5, 6, 6, 6, 6])
    np.testing.assert_allclose(slope_limited(s, f, 0.5), [2.5, 2, 1.5, 1, 0.5, 1, 1.5, 2, 2.5])
    free = np.full(9, 6.0)
    assert slope_limited(s, free, 0.5) is not free and np.array_equal(slope_limited(s, free, 0.5), free)


def test_paper_demonstrations_keep_a_narrow_loop_open():
    """The plain 6-unit offset folds a 10-unit-wide hairpin: its two legs cross and its turn
    (radius 5) passes beyond its centre; capped at half the room's half (2.5 units), the legs
    keep a 5-unit gap and the turn stays a turn."""
    std = StandardTrajectory(_hairpin(gap=10.0), closed=False, name="hairpin")
    still = dict(deviation=0.0, tremor=0.0, speed_variation=0.0, n_demos=1)

    def legs(config):
        d = generate_demos(std, config)[0]
        mid = np.abs(d[:, 1] - 240.0) < 10.0
        half = len(d) // 2
        return d[:half][mid[:half], 0].mean(), d[half:][mid[half:], 0].mean(), d[:, 1].min()

    right, left, bottom = legs(DemoConfig(**still))
    assert right - left == pytest.approx(5.0, abs=0.05)  # 310 - 2.5 and 300 + 2.5
    assert 195.0 + 2.4 < bottom < 200.0 - 1.0  # the turn's centre is at y = 200
    right, left, bottom = legs(DemoConfig(**still, offset_room=1e9))  # the plain offset
    assert right - left == pytest.approx(-2.0, abs=0.05)  # crossed: the loop folded
    assert bottom > 200.0


def test_the_flower_has_room_everywhere_its_paper_demonstrations_are_unchanged():
    flower = StandardTrajectory.flower()
    for seed in range(3):
        capped = generate_demos(flower, DemoConfig(seed=seed))
        plain = generate_demos(flower, DemoConfig(seed=seed, offset_room=1e9))
        assert all(np.array_equal(a, b) for a, b in zip(capped, plain))


@pytest.mark.parametrize(
    "profile, field, value, reader",
    [
        ("online", "shift", 3.0, "offline"),
        ("paper", "rotate_deg", 1.0, "offline"),
        ("online", "offset", 3.0, "paper"),
        ("offline", "offset_room", 0.3, "paper"),
    ],
)
def test_a_field_another_profile_reads_is_refused(profile, field, value, reader):
    with pytest.raises(ConfigError, match=f"{field} is read by the '{reader}' profile only"):
        DemoConfig(profile=profile, **{field: value})
