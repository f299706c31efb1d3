import numpy as np

from robot.control.ik import Controller
from robot.control.limits import PANDA_LIMITS, check_joint_trajectory
from robot.scene.mapping import PAPER_TOP


def test_ik_converges_and_keeps_the_pen_vertical(scene):
    ctl = Controller(scene)
    ctl.reset(scene.home_qpos())
    target = scene.layout.canvas_to_world([[450.0, 400.0]], PAPER_TOP)[0]
    errs = []
    for _ in range(200):
        q = ctl.ik_step(target, 0.01)
        errs.append(np.linalg.norm(ctl.configuration.data.site_xpos[scene.pen_site] - target))
    assert errs[-1] < 5e-4 and errs[-1] < errs[0] / 100
    axis = ctl.configuration.data.site_xmat[scene.pen_site].reshape(3, 3)[:, 2]
    assert axis[2] < -0.999
    lo, hi = np.array(PANDA_LIMITS.q_min), np.array(PANDA_LIMITS.q_max)
    assert np.all((q[:7] >= lo) & (q[:7] <= hi))
    assert q[scene.pen_qpos] == 0.0  # the pen's slide is frozen in the IK


def test_ik_respects_velocity_limits(scene):
    ctl = Controller(scene)
    ctl.reset(scene.home_qpos())
    far = np.array([0.3, -0.3, 0.1])
    qs = [ctl.ik_step(far, 0.01)[:7].copy() for _ in range(30)]
    v = np.abs(np.diff(qs, axis=0)) / 0.01
    assert np.all(v <= np.array(PANDA_LIMITS.velocity) * 0.8 * 1.01)


def test_limit_check_reports_violations():
    t = np.arange(0, 1, 0.001)
    q = np.tile([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0], (len(t), 1))
    q[:, 0] = 0.1 * np.sin(2 * np.pi * t)
    ok = check_joint_trajectory(t, q)
    assert ok["ok"] and ok["worst_margin"] > 0
    q[:, 1] = 0.5 * np.sin(2 * np.pi * 3 * t)  # 9.4 rad/s: far beyond 2.175
    bad = check_joint_trajectory(t, q)
    assert not bad["ok"] and "joint2 velocity" in bad["violations"]
    assert bad["worst_margin_per_joint"][1] < 0


def test_an_impossible_ik_target_is_a_clear_error(scene):
    import numpy as np
    import pytest

    from kgrl.errors import RobotError
    from robot.control.ik import Controller

    ctl = Controller(scene)
    ctl.reset(scene.home_qpos())
    with pytest.raises(RobotError, match="the IK found no joint velocity within the limits"):
        for _ in range(5):
            ctl.ik_step(np.array([1.7e7, 2.6e6, -0.001]), 0.01)
