"""Reading a drawing: SVG (transforms, circles, subpaths) and stroke folders, fitted into the
canvas with y up; the drawing order; bad files refused with a message naming the stroke."""

import numpy as np
import pytest

from kgrl.errors import DemoFileError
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
