import json

import numpy as np
import pytest

from kgrl.errors import RobotError
from robot.jobs.draw import DrawConfig, draw
from robot.recording.rerun_log import blueprint_views, read_rrd
from robot.scene.mapping import PaperLayout


@pytest.fixture(scope="module")
def drawing(task, scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("draw")
    path = task.standard.resample(4.0)[:25]  # ~100 units (5 cm) of the flower
    score = draw(task, path, out, DrawConfig(fps=10), progress=False)
    return out, score


@pytest.mark.slow
def test_ink_follows_the_commanded_path(drawing):
    _, s = drawing
    assert s["speeds_tried"] == [{"draw_speed": 0.05, "joint_limits_ok": True}]  # no slow-down
    assert s["ink_ratio"] >= 0.95
    assert s["inked_fraction"] >= 0.99
    assert s["rms_error_mm"] <= 0.5
    assert 0.3 < s["force_mean_n"] < 5.0
    assert s["joint_limits_ok"] and s["realtime_factor"] > 1


def test_files(drawing):
    out, s = drawing
    for f in ("score.json", "drawing.png", "drawing.mp4", "run.rrd", "joint_trajectory.npz", "joint_trajectory.csv"):
        assert (out / f).stat().st_size > 0, f
    saved = json.loads((out / "score.json").read_text())
    for k in (
        "canvas_score",
        "ink_score",
        "ink_ratio",
        "rms_error_mm",
        "max_error_mm",
        "inked_fraction",
        "realtime_factor",
    ):
        assert k in saved
    jt = np.load(out / "joint_trajectory.npz", allow_pickle=False)
    assert jt["q"].shape[1] == 7 and np.allclose(np.diff(jt["t"]), 0.001)
    # executed joints move continuously: no teleporting qpos
    assert np.abs(np.diff(jt["q"], axis=0)).max() < 0.01
    header = (out / "joint_trajectory.csv").read_text().splitlines()[0]
    assert header == "t,q1,q2,q3,q4,q5,q6,q7"


def test_png_shows_ink(drawing):
    import imageio.v3 as iio

    out, _ = drawing
    img = iio.imread(out / "drawing.png")
    blue = (img[..., 2] > 90) & (img[..., 0] < 80) & (img[..., 1] < 80)
    assert blue.sum() > 150


def test_worksheet_shows_the_standard_under_the_ink(drawing):
    import imageio.v3 as iio

    out, _ = drawing
    img = iio.imread(out / "drawing.png").astype(int)
    r, b = img[..., 0], img[..., 2]
    guide = (r >= 170) & (r <= 240) & (b - r >= 15)  # the faint print (lit: light blue-grey)
    ink = (r < 80) & (b - r > 80)
    assert guide.sum() > 500 and ink.sum() > 100  # only 1/6 of the flower is inked: the rest shows


def test_rerun_recording_reads_back(drawing):
    out, s = drawing
    ents = read_rrd(out / "run.rrd")
    for e in (
        "/world/robot/panda_link7",
        "/joints/q/j1",
        "/joints/target/j7",
        "/pen/force",
        "/world/ink",
        "/canvas/ink",
        "/canvas/reward_map",
        "/score",
    ):
        assert e in ents, e
    n_phys = int(round(s["sim_time_s"] / 0.001))
    assert ents["/pen/force"][0] == n_phys and "sim_time" in ents["/pen/force"][2]
    assert ents["/joints/q/j1"][0] == n_phys // 10
    assert ents["/canvas/reward_map"][1]  # static
    assert "/world/robot/panda_link0/panda_link0_0" in ents  # meshes named after their geoms
    assert ents["/tracking/error_mm"][0] == n_phys // 10
    assert blueprint_views(out / "run.rrd") == 7  # 3D, canvas, score, 3 time series, events


def test_unreachable_layout_is_an_error(task, scene, tmp_path):
    cfg = DrawConfig(layout=PaperLayout(center=(1.5, 0.0)), video=False, rerun=False)
    with pytest.raises(RobotError, match="not reachable"):
        draw(task, task.standard.resample(4.0)[:5], tmp_path, cfg, progress=False)


@pytest.mark.slow
def test_a_sharp_corner_is_drawn_slower_within_the_limits(tmp_path, scene):
    """A star's corner at the default 5 cm/s breaks joint limits; the drawing slows down until
    every executed joint keeps them (and says so), and a gentle stroke keeps its speed."""
    from kgrl.task import Task, TaskConfig
    from kgrl.task.shapes import standard

    star = Task(TaskConfig(), standard("star", TaskConfig()))
    s = draw(
        star,
        star.standard.resample(4.0)[20:50],
        tmp_path / "star",
        DrawConfig(video=False, rerun=False),
        progress=False,
    )
    tried = s["speeds_tried"]
    assert not tried[0]["joint_limits_ok"] and tried[-1]["joint_limits_ok"] and s["joint_limits_ok"]
    assert s["draw_speed_used"] == pytest.approx(tried[-1]["draw_speed"]) and s["draw_speed_used"] < 0.05
    assert s["ink_ratio"] >= 0.95
    with pytest.raises(Exception, match="slowdown must be decreasing"):
        from robot.control.motion import MotionConfig

        MotionConfig(slowdown=(0.5, 0.7))
