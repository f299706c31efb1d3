import mujoco
import numpy as np
import pytest

from robot.scene.build import PREFIX
from robot.scene.mapping import PAPER_TOP, PaperLayout


def test_layout_round_trip(rng):
    lay = PaperLayout(center=(0.45, 0.05), width=0.3, yaw=0.3)
    uv = rng.uniform([0, 0], [600, 500], (100, 2))
    w = lay.canvas_to_world(uv)
    assert np.allclose(w[:, 2], PAPER_TOP)
    np.testing.assert_allclose(lay.world_to_canvas(w), uv, atol=1e-9)
    assert lay.scale == pytest.approx(0.0005) and lay.height == pytest.approx(0.25)
    d = np.linalg.norm(lay.canvas_to_world([[0, 0]]) - lay.canvas_to_world([[600, 0]]))
    assert d == pytest.approx(0.3)


def _signed_area(xy: np.ndarray) -> float:
    """Shoelace area of a closed polygon ``(n, 2)``: > 0 when it runs counter-clockwise in a
    frame whose first axis turns onto its second by +90°."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2])
def test_canvas_axes_map_to_the_documented_directions(yaw):
    """robot.scene.mapping: canvas x (right) → the base frame's +x (away from the robot) and
    canvas y (up) → +y (the robot's left), both turned by the yaw about z; the canvas centre
    lands on ``center``. A mirrored y (in both directions, so a round trip still passes)
    sends canvas +y to the robot's right."""
    lay = PaperLayout(center=(0.45, 0.05), width=0.3, yaw=yaw)
    c = np.array([300.0, 250.0])
    o, ex, ey = lay.canvas_to_world([c, c + [100, 0], c + [0, 100]])[:, :2]
    np.testing.assert_allclose(o, (0.45, 0.05), atol=1e-12)
    np.testing.assert_allclose((ex - o) / (100 * lay.scale), (np.cos(yaw), np.sin(yaw)), atol=1e-12)
    np.testing.assert_allclose((ey - o) / (100 * lay.scale), (-np.sin(yaw), np.cos(yaw)), atol=1e-12)
    # and back: a step to the robot's left (+y, yaw 0) is a step up the canvas
    step = np.array([-np.sin(yaw), np.cos(yaw), 0.0]) * 0.01
    np.testing.assert_allclose(lay.world_to_canvas(lay.canvas_to_world([c])[0] + step)[0] - c, (0, 20), atol=1e-9)


def test_a_counter_clockwise_stroke_is_counter_clockwise_seen_from_above(task):
    """The flower is drawn counter-clockwise on the canvas (x right, y up); on the paper, seen
    from above (the base frame's z up, x then y counter-clockwise), it turns the same way: the
    mapping is a rotation and a scale, never a mirror."""
    uv = task.standard.points
    assert task.standard.closed and _signed_area(uv) > 0
    for yaw in (0.0, 0.7, np.pi):
        lay = PaperLayout(yaw=yaw)
        world = lay.canvas_to_world(uv)[:, :2]
        assert _signed_area(world) == pytest.approx(_signed_area(uv) * lay.scale**2, rel=1e-9)
        assert _signed_area(lay.world_to_canvas(world)) == pytest.approx(_signed_area(uv), rel=1e-9)


def test_scene_physics_setup(scene):
    m = scene.model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.nu == 7 and len(scene.arm_qpos) == 7
    for i in range(1, 8):
        assert m.body_gravcomp[m.body(f"{PREFIX}link{i}").id] == 1.0
    j = m.joint(PREFIX + "pen_slide")
    assert j.type == mujoco.mjtJoint.mjJNT_SLIDE and m.jnt_stiffness[j.id] == 300.0
    assert m.jnt_range[j.id][0] == pytest.approx(-0.008)
    colliding = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    assert sorted(colliding) == sorted([scene.tip_geom, scene.paper_geom])
    np.testing.assert_allclose(scene.servo_lag(), 0.1)


def test_pen_rests_on_its_stop_and_arm_holds_home(scene):
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = scene.home_qpos()
    d.ctrl[:] = scene.home_qpos()[scene.arm_qpos]
    for _ in range(1000):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[scene.pen_qpos]) < 2e-4  # preloaded against the stop at 0
    np.testing.assert_allclose(d.qpos[scene.arm_qpos], scene.home_qpos()[scene.arm_qpos], atol=1e-4)


def test_building_the_scene_writes_no_mujoco_log(tmp_path, monkeypatch, scene):
    """MuJoCo writes warnings (e.g. an attach with an empty prefix) to MUJOCO_LOG.TXT."""
    from robot.scene.build import build_scene

    monkeypatch.chdir(tmp_path)
    build_scene()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
