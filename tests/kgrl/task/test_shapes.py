import numpy as np
import pytest

from kgrl.cli import main
from kgrl.errors import ConfigError, DemoFileError
from kgrl.task import DemoConfig, Task, generate_demos, validate_trajectory
from kgrl.task.shapes import SHAPES, shape_points, standard


@pytest.mark.parametrize("name", list(SHAPES))
def test_every_shape_is_a_valid_stroke_on_the_canvas(name):
    std = standard(name)
    assert std.closed == SHAPES[name][1] and std.name == name
    seg = np.linalg.norm(np.diff(std.polyline(), axis=0), axis=1)
    assert seg.max() <= 1.5 + 1e-9  # densely sampled
    task = Task(standard=std)  # on the canvas, rasterised
    assert task.line_cells.size > 50
    assert 150 < std.length() < 2400  # the cursive words are ~2,000 units
    for profile in ("paper", "online", "offline"):  # every profile draws it on the canvas
        for d in generate_demos(std, DemoConfig(profile=profile)):
            validate_trajectory(d, f"{name}/{profile}")


def test_suite_has_the_characters_the_issue_names():
    lengths = {n: standard(n).length() for n in SHAPES}
    assert lengths["spiral"] > 1.8 * lengths["flower"] and lengths["tick"] < 0.4 * lengths["flower"]
    assert sum(SHAPES[n][1] for n in SHAPES) == 6 and len(SHAPES) >= 10
    fig8 = standard("figure_eight").points  # crosses itself: passes the centre twice
    near = np.linalg.norm(fig8 - [300, 250], axis=1) < 2
    assert np.diff(np.flatnonzero(near)).max() > 100
    np.testing.assert_allclose(standard("flower").points, Task().standard.points)


def test_unknown_shape_lists_the_valid_ones(capsys):
    with pytest.raises(ConfigError, match="unknown shape 'hart'.*heart"):
        shape_points("hart")
    with pytest.raises(DemoFileError, match="neither a suite shape .*heart"):
        standard("hart")
    assert main(["env", "--standard", "hart"]) == 2
    assert "heart" in capsys.readouterr().err


@pytest.mark.slow
def test_standard_name_works_where_a_file_does(tmp_path, capsys):
    assert main(["env", "--standard", "star", "--json"]) == 0
    assert '"name": "star"' in capsys.readouterr().out
    assert main(["shapes", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "shapes.png").stat().st_size > 10_000
    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--standard",
                "s_curve",
                "--out",
                str(out),
                "--no-progress",
                "--rl-iterations",
                "2",
                "--rl-n-cone",
                "2",
                "--rl-n-local",
                "1",
                "--bc-epochs",
                "5",
                "--eval-n-starts",
                "10",
            ]
        )
        == 0
    )
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["task"]["standard"]["name"] == "s_curve" and not m["task"]["standard"]["closed"]


def test_demo_profiles_deviate_as_documented():
    std = standard("circle")
    centre = std.points.mean(axis=0)
    online = generate_demos(std, DemoConfig(profile="online"))
    assert np.mean([std.distance(d).mean() for d in online]) < 2.0  # on the stroke
    off = generate_demos(std, DemoConfig(profile="offline", shift=15.0, scale=0.93))
    shifts = np.array([d.mean(axis=0) - centre for d in off])
    assert 12.0 < np.linalg.norm(shifts.mean(axis=0)) < 18.0  # one systematic direction
    assert (shifts @ shifts.mean(axis=0) > 0).all()
    radius = np.array([np.linalg.norm(d - d.mean(axis=0), axis=1).mean() for d in off])
    np.testing.assert_allclose(radius / 90.0, 0.93, atol=0.03)  # drawn ~7 % smaller
    starts = [np.linalg.norm(d[0] - std.points[0]) for d in off]
    assert min(starts) > 3.0  # started beside the stroke's start
    paper = generate_demos(std, DemoConfig())  # the paper's profile: 6 units off the line
    assert abs(np.mean([std.distance(d).mean() for d in paper]) - 6.0) < 0.5
    with pytest.raises(ConfigError, match="profile must be one of"):
        DemoConfig(profile="sloppy")


@pytest.mark.slow
def test_episode_budget_follows_the_stroke_and_evaluation_follows_the_env():
    """max(200, ceil(1.3 L / 4)): the flower keeps the paper's 200; the long spiral gets
    its own, and the evaluation uses the env's budget unless told otherwise."""
    from kgrl.task import EvalConfig, TaskConfig, evaluate_policy
    from kgrl.task.env import FlowerDrawEnv

    assert Task().config.episode_steps == 200
    spiral = Task(standard=standard("spiral"))
    L = spiral.standard.length()
    assert spiral.config.episode_steps == int(np.ceil(1.3 * L / 4.0)) > 350
    assert TaskConfig().steps_for(100.0) == 200 and TaskConfig(episode_steps=90).steps_for(1e4) == 90
    assert Task(TaskConfig(episode_steps=123), standard("spiral")).config.episode_steps == 123
    env = FlowerDrawEnv(task=spiral)
    env.reset(seed=0)
    steps = 0
    while not env.step(env.action_space.sample())[3]:
        steps += 1
    assert steps + 1 == spiral.config.episode_steps
    ev = evaluate_policy(spiral, lambda p: np.tile([4.0, 0.0], (len(p), 1)), spiral.start, EvalConfig(n_starts=5))
    assert len(ev["_start_path"]) == spiral.config.episode_steps + 1
    short = evaluate_policy(
        spiral, lambda p: np.tile([4.0, 0.0], (len(p), 1)), spiral.start, EvalConfig(n_starts=5, steps=50)
    )
    assert len(short["_start_path"]) == 51


@pytest.mark.slow
def test_a_stroke_too_long_for_any_sensible_budget_is_refused(tmp_path, capsys):
    t = np.linspace(0, 60 * np.pi, 20000)
    f = tmp_path / "scribble.csv"
    pts = np.stack([300 + 200 * np.cos(t), 250 + 200 * np.sin(1.01 * t)], 1)
    f.write_text("x,y\n" + "\n".join(f"{x:.3f},{y:.3f}" for x, y in pts))
    assert main(["env", "--standard", str(f)]) == 2
    err = capsys.readouterr().err
    assert "units long" in err and "--task-episode-steps" in err
    assert main(["env", "--standard", str(f), "--task-episode-steps", "5000"]) == 0


def test_cursive_words_are_one_stroke_of_script_glyphs_crossing_themselves():
    from kgrl.errors import ConfigError
    from kgrl.task.shapes import WORD_WIDTH, cursive

    for word in ("bell", "belle", "lel", "hello"):
        p = standard(word).points
        assert abs((p[:, 0].max() - p[:, 0].min()) - WORD_WIDTH) < 1e-6
        assert 1500 < standard(word).length() < 2400
        # its loops cross: two parts of the stroke far apart along it meet within a unit
        from scipy.spatial import cKDTree

        pairs = cKDTree(p).query_pairs(1.0, output_type="ndarray")
        assert (np.abs(pairs[:, 0] - pairs[:, 1]) > 40).any()
    with pytest.raises(ConfigError, match="pen lift"):
        cursive("l l")  # a space is a pen lift: not one stroke
