"""Reading a drawing: SVG (transforms, circles, subpaths) and stroke folders, fitted into the
canvas with y up; the drawing order; bad files refused with a message naming the stroke."""

import numpy as np
import pytest

from kgrl.errors import ConfigError, DemoFileError
from kgrl.task import Task, TaskConfig
from kgrl.task.drawing import (
    DrawingConfig,
    DrawingTask,
    Stroke,
    examples,
    order_strokes,
    read_drawing,
    read_stroke_folder,
    read_svg,
)

CFG = TaskConfig()  # 600 x 500
FIT = DrawingConfig(margin=0.0, min_length=1.0)


def _svg(tmp_path, body: str, name="d.svg") -> str:
    f = tmp_path / name
    f.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 200 200">{body}</svg>')
    return str(f)


def test_a_path_with_a_transform_lands_where_the_fit_puts_it_y_up(tmp_path):
    # bounding box (10, 20)..(50, 80): scale min(600/40, 500/60) = 25/3, centre (30, 50)
    f = _svg(
        tmp_path,
        '<g transform="translate(10,20)"><path id="a" d="M 0 0 L 40 0"/></g><path id="b" d="M 10 60 L 10 80"/>',
    )
    a, b = read_svg(f, CFG, FIT)
    s = 25 / 3
    np.testing.assert_allclose(a.points[0], [300 + s * (10 - 30), 250 - s * (20 - 50)], atol=1e-6)
    np.testing.assert_allclose(a.points[-1], [300 + s * (50 - 30), 500.0], atol=1e-6)
    np.testing.assert_allclose(b.points[[0, -1]], [[133.333333, 166.666667], [133.333333, 0.0]], atol=1e-5)
    assert a.points[0, 1] == pytest.approx(500.0)  # the SVG's top (small y) is the canvas's top
    assert not a.closed and not b.closed
    assert a.length == pytest.approx(40 * s, rel=1e-6)
    assert np.linalg.norm(np.diff(a.points, axis=0), axis=1).max() <= FIT.sample_step + 1e-9


def test_a_circle_is_a_closed_stroke_on_its_circle(tmp_path):
    f = _svg(tmp_path, '<circle id="c" cx="100" cy="100" r="50"/>')
    (c,) = read_svg(f, CFG, DrawingConfig(margin=50.0))
    scale = (500 - 100) / 100  # the bounding box 100 x 100 fills 500 - 2·50 units
    r = np.linalg.norm(c.points - [300, 250], axis=1)
    np.testing.assert_allclose(r, 50 * scale, rtol=2e-3)
    assert c.closed and c.name == "c"
    assert c.length == pytest.approx(2 * np.pi * 50 * scale, rel=2e-3)


def test_each_subpath_is_a_stroke_and_z_closes_it(tmp_path):
    f = _svg(tmp_path, '<path id="p" d="M 10 10 L 90 10 M 10 50 L 90 50 L 50 90 Z"/>')
    a, b = read_svg(f, CFG, FIT)
    assert (a.name, b.name) == ("p", "p#1")
    assert not a.closed and b.closed
    assert np.allclose(a.points[:, 1], a.points[0, 1])  # the first subpath is horizontal


def test_a_rotated_ellipse_keeps_its_rotation(tmp_path):
    f = _svg(tmp_path, '<ellipse id="e" cx="100" cy="100" rx="60" ry="10" transform="rotate(90 100 100)"/>')
    (e,) = read_svg(f, CFG, DrawingConfig(margin=10.0))
    w, h = np.ptp(e.points, axis=0)
    assert h > 5 * w  # rotated by 90°: tall, not wide
    assert e.closed


@pytest.mark.parametrize(
    "body, message",
    [
        ("", "no strokes"),
        ("<g/>", "no strokes"),
        ('<text id="t" x="0" y="10">hi</text><path d="M 0 0 L 100 100"/>', "t is an SVG <text>"),
    ],
)
def test_bad_svgs_are_refused_by_name(tmp_path, body, message):
    with pytest.raises(DemoFileError, match=message):
        read_svg(_svg(tmp_path, body), CFG)


def test_malformed_xml_and_a_missing_file_are_refused(tmp_path):
    f = tmp_path / "bad.svg"
    f.write_text('<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 L 1 1"></svg>')
    with pytest.raises(DemoFileError, match="malformed XML"):
        read_svg(f, CFG)
    with pytest.raises(DemoFileError, match="no such file"):
        read_drawing(tmp_path / "none.svg", CFG)
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(DemoFileError, match="expected an .svg file"):
        read_drawing(tmp_path / "x.txt", CFG)


def test_a_stroke_too_small_is_named(tmp_path):
    f = _svg(tmp_path, '<path id="big" d="M 0 0 L 200 200"/><circle id="speck" cx="50" cy="50" r="0.5"/>')
    with pytest.raises(DemoFileError, match=r"stroke 1 \(speck\) is [\d.]+ units long"):
        read_svg(f, CFG)


def test_a_stroke_folder_reads_one_stroke_per_csv(tmp_path):
    t = np.linspace(0, 2 * np.pi, 80)
    ring = np.column_stack([300 + 80 * np.cos(t), 250 + 80 * np.sin(t)])
    line = np.column_stack([np.linspace(50, 550, 50), np.full(50, 60.0)])
    for name, pts in (("a_ring", ring), ("b_line", line)):
        np.savetxt(tmp_path / f"{name}.csv", pts, delimiter=",", header="x,y", comments="")
    ring_s, line_s = read_stroke_folder(tmp_path, CFG)
    assert (ring_s.name, ring_s.closed, line_s.name, line_s.closed) == ("a_ring", True, "b_line", False)
    np.testing.assert_allclose(line_s.points[[0, -1]], line[[0, -1]])  # in canvas units as given
    (tmp_path / "c_out.csv").write_text("x,y\n10,10\n700,10\n")
    with pytest.raises(DemoFileError, match="c_out.csv.*outside the canvas"):
        read_stroke_folder(tmp_path, CFG)


def test_the_order_is_nearest_next_start_and_never_reverses():
    def s(name, a, b):
        return Stroke(name, np.array([a, b], float), False)

    strokes = [s("far", (500, 400), (550, 400)), s("near", (10, 10), (100, 300)), s("mid", (120, 320), (480, 390))]
    assert order_strokes(strokes, np.array([0.0, 0.0])) == [1, 2, 0]
    assert order_strokes(strokes, np.array([600.0, 500.0])) == [0, 2, 1]


def test_the_drawing_task_pays_a_shared_cell_once():
    a = Task(CFG, read_drawing_line((100, 250), (500, 250)))
    b = Task(CFG, read_drawing_line((300, 50), (300, 450)))
    d = DrawingTask([a, b])
    np.testing.assert_array_equal(d.reward_map, np.maximum(a.reward_map, b.reward_map))
    assert d.reward_map.sum() < a.reward_map.sum() + b.reward_map.sum()  # the crossing


def read_drawing_line(p, q):
    from kgrl.task import StandardTrajectory

    return StandardTrajectory(np.linspace(p, q, 50), closed=False)


def test_the_shipped_flower_has_five_strokes_inside_the_canvas():
    assert "flower" in examples()
    strokes = read_drawing("flower", CFG)
    assert [s.name for s in strokes] == ["petals", "heart", "stem", "leaf-left", "leaf-right"]
    assert [s.closed for s in strokes] == [True, True, False, True, True]
    allp = np.concatenate([s.points for s in strokes])
    assert allp.min() >= 0 and (allp <= [600, 500]).all()


SEEN = '<path id="seen" d="M 10 100 L 190 100"/>'


@pytest.mark.parametrize(
    "hidden",
    [
        '<path id="h" visibility="hidden" d="M 10 10 L 190 10"/>',
        '<path id="h" style="fill:none; visibility: collapse" d="M 10 10 L 190 10"/>',
        '<g visibility="hidden"><g><path id="h" d="M 10 10 L 190 10"/></g></g>',
        '<path id="h" display="none" d="M 10 10 L 190 10"/>',
        '<path id="h" style="display:none" d="M 10 10 L 190 10"/>',
        '<g style="display: none"><path id="h" d="M 10 10 L 190 10"/></g>',
        '<style>.off { display: none }</style><path id="h" class="off" d="M 10 10 L 190 10"/>',
        '<style>#h { visibility: hidden }</style><path id="h" d="M 10 10 L 190 10"/>',
        '<symbol id="s"><path id="h" d="M 10 10 L 190 10"/></symbol>',
        '<g><symbol id="s"><g><circle id="h" cx="50" cy="50" r="40"/></g></symbol></g>',
        '<defs><path id="h" d="M 10 10 L 190 10"/></defs>',
        '<marker id="m"><path id="h" d="M 10 10 L 190 10"/></marker>',
        '<mask id="k"><rect id="h" x="10" y="10" width="100" height="100"/></mask>',
        '<clipPath id="c"><path id="h" d="M 10 10 L 190 10"/></clipPath>',
        '<pattern id="p"><path id="h" d="M 10 10 L 190 10"/></pattern>',
        '<g display="none"><text id="t" x="0" y="10">hidden text</text></g>',
    ],
)
def test_only_what_a_viewer_draws_becomes_a_stroke(tmp_path, hidden):
    """Hidden shapes (visibility, display, by attribute, style, CSS or a group) and the shapes
    of containers never drawn where they stand (an unused symbol, defs, marker, mask, ...)
    are no strokes."""
    assert [s.name for s in read_svg(_svg(tmp_path, hidden + SEEN), CFG, FIT)] == ["seen"]


def test_a_visible_child_of_a_hidden_group_and_a_used_symbol_are_drawn(tmp_path):
    f = _svg(
        tmp_path,
        '<g visibility="hidden"><path id="back" visibility="visible" d="M 10 20 L 190 20"/></g>'
        '<symbol id="s"><path id="used" d="M 10 10 L 190 10"/></symbol><use href="#s" y="150"/>' + SEEN,
    )
    back, used, seen = read_svg(f, CFG, FIT)
    assert (back.name, used.name, seen.name) == ("back", "used", "seen")
    # placed by the use 150 SVG units below its symbol: under the stroke at y 100 (canvas y is up)
    assert used.points[0, 1] < seen.points[0, 1] < back.points[0, 1]
    np.testing.assert_allclose(np.ptp(used.points[:, 0]), np.ptp(seen.points[:, 0]))


@pytest.mark.parametrize(
    "text, message",
    [
        ('<?xml version="1.0"?><html><body><p>hi</p></body></html>', r"not an SVG file \(its root element is <html>"),
        ('<svg xmlns="http://example.com/other"><path d="M 0 0 L 9 9"/></svg>', "not an SVG file"),
        ("", "malformed XML"),
    ],
)
def test_a_file_that_is_not_svg_is_refused_in_one_line(tmp_path, text, message):
    f = tmp_path / "x.svg"
    f.write_text(text)
    with pytest.raises(DemoFileError, match=message) as e:
        read_svg(f, CFG)
    assert "\n" not in str(e.value)


def _zigzag(n: int) -> str:
    return '<polyline id="zig" points="' + " ".join(f"{(i % 2) * 200},{i * 200 / n}" for i in range(n)) + '"/>'


BOUNDED = {
    "elements": (
        "".join(f'<path d="M {i % 200} 0 L {i % 200} 10"/>' for i in range(10_001)),
        "more than 10,000 elements",
    ),
    "path data": (
        '<path id="p" d="M 0 0' + " L 9 9 L 0 0" * 100_000 + '"/>',
        "more than 1,000,000 characters of path data",
    ),
    "use copies": (
        '<defs><path id="u0" d="M 0 0 L 100 100"/>'
        + "".join(f'<g id="u{i}"><use href="#u{i - 1}"/><use href="#u{i - 1}"/></g>' for i in range(1, 60))
        + '</defs><use href="#u59"/>',
        "more than 10,000 elements once its <use> copies are made",
    ),
    "a use of itself": (
        '<g id="g"><path d="M 0 0 L 100 100"/><use href="#g"/></g>',
        "a <use> copies an element that contains it",
    ),
    "nesting": ("<g>" * 150 + '<path d="M 0 0 L 100 100"/>' + "</g>" * 150, "nested more than 100 deep"),
    "strokes": ("".join(f'<path d="M {i * 3} 0 L {i * 3} 190"/>' for i in range(51)), "more than 50 strokes"),
    "subpaths": (
        '<path id="p" d="' + " ".join(f"M {i % 190} 0 L {i % 190} 9" for i in range(60)) + '"/>',
        "more than 50 strokes",
    ),
    "segments": (_zigzag(20_002), "more than 20,000 segments"),
    "points": (
        _zigzag(5_000),
        r"zig\) is 2,100,000 units long on the canvas: at --drawing-sample-step 2 that is 1,050,000 points",
    ),
}


@pytest.mark.parametrize("case", BOUNDED, ids=list(BOUNDED))
def test_the_work_an_svg_asks_for_is_refused_before_it_is_done(tmp_path, case):
    body, message = BOUNDED[case]
    with pytest.raises(DemoFileError, match=message):
        read_svg(_svg(tmp_path, body), CFG)


def test_a_file_too_large_is_refused_by_its_size(tmp_path):
    f = tmp_path / "big.svg"
    with open(f, "w") as out:
        out.write('<svg xmlns="http://www.w3.org/2000/svg">')
        out.truncate(20_000_001)  # never read: refused by its size
    with pytest.raises(DemoFileError, match="20.0 MB, more than the 20 MB"):
        read_svg(f, CFG)


@pytest.mark.parametrize("unit", [1e-6, 1e7])
def test_the_svg_units_cost_nothing(tmp_path, unit):
    """The same drawing in a viewBox of 200 or 2e9 (or 2e-4) units gives the same strokes:
    curves are sampled on the canvas, not per SVG unit (at 2e9, that was 56 GiB)."""
    body = '<path id="a" d="M 10 60 C 30 20 50 100 90 50"/><circle id="c" cx="50" cy="20" r="10"/>'
    ref = read_svg(_svg(tmp_path, body, "ref.svg"), CFG)
    big = tmp_path / "big.svg"
    big.write_text(
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {200 * unit:g} {200 * unit:g}">'
        f'<g transform="scale({unit:g})">{body}</g></svg>'
    )
    for a, b in zip(ref, read_svg(big, CFG)):
        assert a.points.shape == b.points.shape and a.closed == b.closed
        np.testing.assert_allclose(a.points, b.points, atol=1e-6)


def test_a_sample_step_below_the_minimum_is_refused():
    with pytest.raises(ConfigError, match=r"sample_step must be >= 0.1 units, got 1e-07"):
        DrawingConfig(sample_step=1e-7)
    assert DrawingConfig(sample_step=0.1).sample_step == 0.1


def test_a_stroke_folder_is_bounded_and_read_only_inside(tmp_path):
    d = tmp_path / "strokes"
    d.mkdir()
    for k in range(51):  # not valid CSVs: refused by their count before any is read
        (d / f"s{k:02d}.csv").write_text("not a csv")
    with pytest.raises(DemoFileError, match="51 stroke CSV files, more than 50"):
        read_stroke_folder(d, CFG)
    for f in d.iterdir():
        f.unlink()
    outside = tmp_path / "elsewhere.csv"
    outside.write_text("x,y\n50,50\n550,50\n")
    (d / "link.csv").symlink_to(outside)
    with pytest.raises(DemoFileError, match="link.csv leads outside the folder"):
        read_stroke_folder(d, CFG)
    (d / "link.csv").unlink()
    zig = np.column_stack([np.tile([10.0, 590.0], 2000), np.linspace(10, 490, 4000)])
    np.savetxt(d / "zig.csv", zig, delimiter=",", header="x,y", comments="")
    with pytest.raises(
        DemoFileError, match=r"zig.csv is 2,3\d\d,\d{3} units long on the canvas: at --drawing-sample-step 2"
    ):
        read_stroke_folder(d, CFG)


def test_a_name_from_an_id_is_one_printable_line_and_a_safe_folder():
    from kgrl.experiments.drawing import stroke_folders
    from kgrl.task.drawing import safe_name, stroke_name

    assert stroke_name("a\nb\tc\x00d") == "a b c d"
    assert len(stroke_name("x" * 500)) == 64
    strokes = [Stroke(n, np.zeros((2, 2)), False) for n in ("../outside", "..", "/etc/passwd", "a/../../b", "y" * 300)]
    for folder in stroke_folders(strokes):
        assert "/" not in folder and ".." not in folder and len(folder) <= 67, folder  # NN_ + 64
    assert safe_name("../outside") == "outside" and safe_name("..") == "stroke"
