"""The demonstrations' placement learned from rewards (kgrl.learn.register)."""

import json

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.experiments.presets import paper
from kgrl.experiments.run import RunConfig
from kgrl.learn.register import (
    RegisterConfig,
    arc_mean,
    candidate_paths,
    register_demos,
    similarity,
)
from kgrl.learn.rl_config import RLConfig
from kgrl.task import Task, TaskConfig
from kgrl.task.shapes import standard


def test_a_candidate_path_steps_along_its_transformed_curve():
    curve = np.stack([np.linspace(100, 300, 201), np.full(201, 200.0)], axis=1)  # 200 units long
    centre = curve.mean(axis=0)
    P = np.array([[0, 0, 0, 0], [10, -5, np.log(1.5), np.pi / 2]], float)
    paths = candidate_paths(curve, P, centre, 4.0, 30)
    # the first point is the transformed curve's start, every step is 4 units (arc length
    # scaled with the curve), and the points lie on the transformed curve
    np.testing.assert_allclose(paths[:, 0], [similarity(curve[0], p, centre) for p in P])
    np.testing.assert_allclose(np.linalg.norm(np.diff(paths, axis=1), axis=2), 4.0, atol=1e-9)
    np.testing.assert_allclose(paths[1, :, 0], centre[0] + 10, atol=1e-9)  # turned upright
    np.testing.assert_allclose(paths[1, -1, 1], paths[1, 0, 1] + 120, atol=1e-9)
    held = candidate_paths(curve, P[:1], centre, 4.0, 80)[0]  # longer than the curve: held at its end
    np.testing.assert_allclose(held[-1], curve[-1])


def test_arc_mean_averages_demonstrations_by_arc_length_not_by_sample():
    line = np.stack([np.linspace(0, 100, 11), np.zeros(11)], axis=1)
    slow_start = np.stack([np.r_[np.linspace(0, 10, 50), np.linspace(11, 100, 10)], np.full(60, 2.0)], axis=1)
    m = arc_mean([line, slow_start], spacing=5.0)
    np.testing.assert_allclose(m[:, 0], np.linspace(0, 100, len(m)), atol=1e-9)
    np.testing.assert_allclose(m[:, 1], 1.0)


@pytest.fixture(scope="module")
def s_task():
    return Task(TaskConfig(), standard("s_curve"))


def _copies(task, shift, scale, angle, n=4, seed=0):
    rng = np.random.default_rng(seed)
    pts = task.standard.resample(2.0)
    c = pts.mean(axis=0)
    p = np.array([*shift, np.log(scale), np.radians(angle)])
    return [similarity(pts, p, c) + rng.normal(0, 0.3, pts.shape) for _ in range(n)]


def test_copies_drawn_beside_the_stroke_are_moved_onto_it(s_task):
    demos = _copies(s_task, (13.0, -9.0), 0.93, 3.0)
    before = np.mean([s_task.standard.distance(d).mean() for d in demos])
    out, info = register_demos(s_task, demos, RegisterConfig(generations=25), seed=0)
    after = np.mean([s_task.standard.distance(d).mean() for d in out])
    assert before > 8 and after < 1.5, (before, after)
    assert info["return_after"] > 1.5 * info["return_before"]
    T = s_task.config.episode_steps
    assert info["episodes"] == 21 * 21 + 25 * 16 and info["env_steps"] == info["episodes"] * T
    assert abs(info["params"]["log_scale"] - np.log(1 / 0.93)) < 0.03


def test_demonstrations_on_the_stroke_stay_where_they_are(s_task):
    demos = _copies(s_task, (0.0, 0.0), 1.0, 0.0, seed=1)
    out, info = register_demos(s_task, demos, RegisterConfig(generations=10), seed=0)
    moved = max(np.abs(o - d).max() for o, d in zip(out, demos))
    assert moved < 2.0, (moved, info["params"])
    assert info["return_after"] >= info["return_before"]


def test_registration_options_are_refused_where_nothing_reads_them():
    with pytest.raises(ConfigError, match="register.shift .*method is 'naive'"):
        RunConfig(method="naive", rl=RLConfig(method="naive"), register=RegisterConfig(shift=20.0))
    assert RunConfig(method="naive").register is None  # its defaults: dropped
    assert paper(RunConfig()).register is None and RunConfig().register == RegisterConfig()
    with pytest.raises(ConfigError, match="grid_step"):
        RegisterConfig(grid_step=0.0)
    for shift, step in [(40, 4), (10, 4), (0, 4), (39.9, 4), (7.5, 2.5), (1, 0.3)]:  # counted = built
        c = RegisterConfig(shift=shift, grid_step=step)
        assert c.grid_axis_size() == len(c.grid_axis()) and 0.0 in c.grid_axis()
    RegisterConfig(shift=200.0)
    with pytest.raises(ConfigError, match="shift 201 every grid_step 4 makes 10,404 translations"):
        RegisterConfig(shift=201.0)


def test_a_config_from_before_the_registration_does_not_register():
    old = RunConfig().to_dict()
    del old["register"], old["version"]  # a whole config.json of before versioning, without it
    assert RunConfig.from_dict(json.loads(json.dumps(old))).register is None
    assert RunConfig.from_dict({"rl": {"iterations": 500}}).register is not None  # a short TOML


def test_a_grid_with_no_best_shift_leaves_the_demonstrations_in_place(s_task):
    """Strokes drawn 100+ units from the stroke earn nothing at every shift of the grid: the
    tie goes to the identity (argmax alone took the grid's first corner, a (-40, -40) shift)."""
    rng = np.random.default_rng(2)
    line = np.stack([np.linspace(40, 100, 31), np.full(31, 460.0)], axis=1)
    far = [line + rng.normal(0, 0.3, line.shape) for _ in range(3)]
    out, info = register_demos(s_task, far, RegisterConfig(generations=0), seed=0)
    assert info["return_after"] == info["return_before"]
    assert (info["params"]["tx"], info["params"]["ty"]) == (0.0, 0.0)
    np.testing.assert_array_equal(out[0], far[0])
