import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.task import StandardTrajectory, Task, TaskConfig, flower_curve


def test_config_validation():
    with pytest.raises(ConfigError, match="line_halfwidth <= near_halfwidth"):
        TaskConfig(line_halfwidth=12.0)
    with pytest.raises(ConfigError, match="cell must be > 0"):
        TaskConfig(cell=0)


def test_reward_bands_follow_distance(task):
    cfg = task.config
    centers = task.cell_centers().reshape(-1, 2)
    d = task.standard.distance(centers)
    r = task.reward_map.ravel()
    assert np.all(r[d <= cfg.line_halfwidth - 0.1] == cfg.r_line)
    assert np.all(r[(d > cfg.line_halfwidth + 0.1) & (d <= cfg.near_halfwidth - 0.1)] == cfg.r_near)
    assert np.all(r[(d > cfg.near_halfwidth + 0.1) & (d <= cfg.far_halfwidth - 0.1)] == cfg.r_far)
    assert np.all(r[d > cfg.far_halfwidth + 0.1] == 0)
    assert task.reward_map.shape == (cfg.ny, cfg.nx)


@pytest.mark.parametrize("shape", ["flower", "star", "hello"])
def test_the_reward_map_equals_the_one_from_unbounded_distances(shape):
    """The map's distance search stops past the far band; every cell's band is still the one
    the full distance gives, and the bounded distance is inf exactly beyond the bound."""
    from kgrl.task.shapes import standard

    st = standard(shape)
    task = Task(TaskConfig(), st)
    cfg = task.config
    d = st.distance(task.cell_centers())
    want = np.zeros((cfg.ny, cfg.nx))
    for band, r in ((cfg.far_halfwidth, cfg.r_far), (cfg.near_halfwidth, cfg.r_near), (cfg.line_halfwidth, cfg.r_line)):
        want[d <= band] = r
    np.testing.assert_array_equal(task.reward_map, want)
    bounded = st.distance(task.cell_centers(), upper=10.0)
    np.testing.assert_array_equal(bounded[d < 10.0], d[d < 10.0])
    assert np.isinf(bounded[d > 10.0]).all() and (d > 10.0).any()


def test_reward_ids_index_rewarded_cells(task):
    flat = task.reward_map.ravel()
    ids = task.reward_ids
    assert np.all((ids >= 0) == (flat > 0))
    np.testing.assert_array_equal(task.rewards[ids[ids >= 0]], flat[flat > 0])


def test_flower_is_drawable_in_an_episode_with_margin(task):
    cfg = task.config
    budget = cfg.episode_steps * cfg.max_step
    assert task.standard.length() < budget / 1.25
    pts = task.standard.points
    assert pts.min() > cfg.far_halfwidth and pts[:, 0].max() < cfg.width - cfg.far_halfwidth


def test_flower_is_counter_clockwise_and_closed():
    pts = flower_curve()
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    assert area > 0
    s = StandardTrajectory.flower()
    assert s.closed and np.allclose(s.resample(4.0)[-1], s.points[0])


def test_user_polyline_file_open_stroke(tmp_path):
    f = tmp_path / "line.csv"
    f.write_text("x,y\n100,100\n300,200\n500,100\n")
    std = StandardTrajectory.from_file(f)
    assert not std.closed and std.name == "line"
    t = Task(TaskConfig(), std)
    assert t.reward_map[50, 50] == 100  # the point (100, 100) lies on the stroke
    assert np.isclose(std.length(), 2 * np.hypot(200, 100))


def test_closed_polyline_is_inferred(tmp_path):
    f = tmp_path / "square.csv"
    f.write_text("x,y\n100,100\n200,100\n200,200\n100,200\n100,100\n")
    std = StandardTrajectory.from_file(f)
    assert std.closed and len(std.points) == 4
    assert np.isclose(std.length(), 400)


def test_standard_off_canvas_is_rejected():
    with pytest.raises(ConfigError, match="leaves the canvas"):
        Task(TaskConfig(), StandardTrajectory(np.array([[0.0, 0.0], [700.0, 10.0]]), closed=False))
