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
