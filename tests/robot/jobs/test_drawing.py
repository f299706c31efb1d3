"""A drawing of several strokes on the simulated arm: pen lifts, travel in the air, one folder."""

import json

import numpy as np
import pytest

from robot.control.ik import Controller
from robot.control.limits import check_joint_trajectory
from robot.control.motion import MotionConfig, Plan, plan_strokes
from robot.scene.mapping import PaperLayout


def test_the_pen_touches_the_paper_only_on_its_strokes(scene):
    """Two strokes: ink during each trace, no contact at all while travelling between them."""
    lay = PaperLayout()
    a = np.column_stack([np.linspace(150, 300, 40), np.full(40, 150.0)])
    b = np.column_stack([np.full(40, 420.0), np.linspace(120, 380, 40)])
    motion = MotionConfig()
    ctl = Controller(scene)
    plan = plan_strokes([a, b], lay, ctl.home_tip(), motion)
    names = [Plan.PHASES[k] for k in plan.phase[np.r_[0, np.flatnonzero(np.diff(plan.phase)) + 1]]]
    assert names == ["approach", "down", "trace", "up", "travel", "down", "trace", "up", "return"]
    assert set(np.unique(plan.stroke)) == {-1, 0, 1}
    exe = ctl.execute(plan)
    sub = len(exe.t) // len(plan.phase)
    owner = np.repeat(plan.stroke, sub)
    phase = np.repeat(plan.phase, sub)
    touching = exe.force > 0
    assert touching[owner == 0].any() and touching[owner == 1].any()
    assert not touching[owner == -1].any()  # approach, travel and return: in the air
    # the pen is lifted by `lift` over the paper on the way between the strokes
    travel = phase == Plan.PHASES.index("travel")
    assert travel.sum() > 0
    assert check_joint_trajectory(exe.t, exe.q)["ok"]
    ink = exe.ink.array()
    uv = lay.world_to_canvas(ink[:, 1:4])
    near_a = np.abs(uv[:, 1] - 150) < 3
    near_b = np.abs(uv[:, 0] - 420) < 3
    assert (near_a | near_b).all()  # every ink point lies on one of the two strokes


def test_strokes_are_drawn_nearest_pen_down_first_from_home_never_reversed(scene, task, tmp_path):
    """Three strokes whose nearest-first order from the pen's home, canvas (409, 250), is not
    the file's: stroke 2 starts 54 units from home; stroke 0 *ends* 10 units from home (a rule
    that reversed strokes would take it first) but starts 340 away; from stroke 2's end
    (200, 400), stroke 1 starts 28 away and stroke 0 316. So: 2, 1, 0, each in its own
    direction."""
    from robot.jobs.draw import DrawConfig
    from robot.jobs.drawing import draw_paths, stroke_order

    paths = [
        np.linspace((100, 100), (400, 255), 12),
        np.linspace((180, 420), (550, 60), 12),
        np.linspace((430, 200), (200, 400), 12),
    ]
    config = DrawConfig(video=False, rerun=False)
    assert stroke_order([task] * 3, paths, config) == [2, 1, 0]
    s = draw_paths([task] * 3, paths, tmp_path, config, progress=False)
    assert s["order"] == [2, 1, 0] and [x["stroke"] for x in s["strokes"]] == ["stroke 2", "stroke 1", "stroke 0"]
    drawn = np.load(tmp_path / "paths.npz")
    for j, k in enumerate([2, 1, 0]):  # the j-th stroke drawn is file stroke k, from its first point
        c = drawn[f"commanded_{j}"]
        assert np.abs(c[0] - paths[k][0]).max() < 1.0 and np.abs(c[-1] - paths[k][-1]).max() < 1.0, (j, c[[0, -1]])
    ink = drawn["ink"]  # the ink as laid, stroke by stroke: it starts where stroke 2 starts
    assert np.linalg.norm(ink[0] - paths[2][0]) < 3.0 and np.linalg.norm(ink[-1] - paths[0][-1]) < 3.0


@pytest.mark.slow
def test_a_drawing_run_is_drawn_end_to_end(drawing_run, tmp_path, capsys):
    from kgrl.cli import main

    out = tmp_path / "draw"
    assert main(["draw", "--policy", str(drawing_run), "--out", str(out), "--no-video", "--no-progress"]) == 0
    s = json.loads((out / "score.json").read_text())
    assert s["n_strokes"] == 2 and sorted(s["order"]) == [0, 1]
    assert {x["folder"] for x in s["strokes"]} == {"00_wave", "01_dot"}
    for x in s["strokes"]:
        assert x["ink_coverage"] >= 0.9, x
    assert s["travel_ink_points"] == 0 and s["joint_limits_ok"]
    assert 0.9 <= s["ink_fraction_of_reference"] <= 1.2
    for f in ("drawing.png", "run.rrd", "joint_trajectory.npz", "tasks.json", "paths.npz"):
        assert (out / f).is_file(), f
    printed = capsys.readouterr().out
    assert "0 ink points while travelling" in printed


@pytest.mark.parametrize("opt", [["--loop-gate-mm", "3"], ["--steps", "100"], ["--disturb", "push"]])
def test_options_that_do_not_act_on_a_drawing_are_refused(tmp_path, capsys, opt):
    from kgrl.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "drawing.json").write_text("{}")
    assert main(["draw", "--policy", str(run), "--out", str(tmp_path / "d"), *opt]) == 2
    assert "not for a drawing of several strokes" in capsys.readouterr().err


def test_online_strokes_lift_the_pen_between_them(scene, task):
    """run_strokes (the closed loop's driver) with two open-loop sources: each stroke owns its
    ticks from pen-down to pen-up, the pen never touches the paper in between."""
    from robot.online.loop import Arm, OpenLoop, run_strokes

    arm = Arm(scene, Controller(scene), PaperLayout(), MotionConfig())
    pts = task.standard.resample(4.0)
    r, traces = run_strokes(arm, [(task, OpenLoop(pts[:10])), (task, OpenLoop(pts[50:60]))])
    assert len(traces) == 2 and r.plan.paths is not None and len(r.plan.paths) == 2
    sub = len(r.execution.t) // len(r.plan.phase)
    owner = np.repeat(r.plan.stroke, sub)
    touching = r.execution.force > 0
    assert touching[owner == 0].any() and touching[owner == 1].any()
    assert not touching[owner == -1].any()
    travel = r.plan.phase == Plan.PHASES.index("travel")
    assert travel.any() and (r.plan.stroke[travel] == -1).all()


@pytest.mark.slow
def test_a_drawing_run_is_drawn_in_closed_loop(drawing_run, tmp_path):
    from kgrl.cli import main

    out = tmp_path / "closed"
    assert (
        main(
            [
                "draw",
                "--policy",
                str(drawing_run),
                "--out",
                str(out),
                "--closed-loop",
                "--no-video",
                "--no-rerun",
                "--no-progress",
            ]
        )
        == 0
    )
    s = json.loads((out / "score.json").read_text())
    assert s["closed_loop"] and s["travel_ink_points"] == 0 and s["joint_limits_ok"]
    assert min(x["ink_coverage"] for x in s["strokes"]) >= 0.9, s["strokes"]
    assert len(s["policy_steps"]) == 2 and min(s["policy_steps"]) > 10


@pytest.mark.parametrize("how", ["a name", "a link"])
def test_a_drawing_json_never_leads_the_drawing_outside_its_run(tmp_path, capsys, how):
    """A stroke folder of drawing.json is a folder of the drawing run: ``../../other_run`` (a
    finished run elsewhere) or a link leading there is refused in one line, nothing drawn."""
    from kgrl.cli import main

    other = tmp_path / "other_run"
    other.mkdir()
    for f in ("config.json", "metrics.json"):
        (other / f).write_text("{}")
    run = tmp_path / "drawings" / "run"
    run.mkdir(parents=True)
    folder = "../../other_run" if how == "a name" else "00_x"
    if how == "a link":
        (run / "00_x").symlink_to(other)
    (run / "drawing.json").write_text(json.dumps({"strokes": [{"name": "x", "folder": folder}], "order": [0]}))
    out = tmp_path / "d"
    assert main(["draw", "--policy", str(run), "--out", str(out), "--no-video", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    said = "is not a folder of the drawing run" if how == "a name" else "leads outside the drawing run"
    assert len(err.splitlines()) == 1 and f"stroke 0's folder {folder!r} {said}" in err, err
    assert not out.exists()
