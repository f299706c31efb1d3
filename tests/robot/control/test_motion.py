import numpy as np
import pytest

from kgrl.errors import RobotError
from robot.scene.mapping import PAPER_TOP, PaperLayout
from robot.control.motion import MotionConfig, Plan, chaikin, min_jerk, plan_drawing


def test_min_jerk_and_chaikin():
    assert min_jerk(np.array([0.0]))[0] == 0 and min_jerk(np.array([1.0]))[0] == 1
    p = np.array([[0.0, 0], [4, 0], [4, 4]])
    c = chaikin(p, 2)
    np.testing.assert_array_equal(c[0], p[0])
    np.testing.assert_array_equal(c[-1], p[-1])
    assert len(c) > len(p)


def test_plan_phases_and_speed():
    cfg = MotionConfig()
    lay = PaperLayout()
    path = np.stack([np.linspace(250, 350, 26), np.full(26, 250.0)], 1)  # 100 units = 5 cm
    plan = plan_drawing(path, lay, np.array([0.55, 0.0, 0.5]), cfg)
    order = [Plan.PHASES[p] for p in np.unique(plan.phase)]
    assert order == list(Plan.PHASES[:5])  # a single stroke: no travel between strokes
    assert np.all(np.diff(plan.phase) >= 0)  # phases in order
    steps = np.linalg.norm(np.diff(plan.targets, axis=0), axis=1)
    assert steps.max() < 0.25 * cfg.control_dt * 1.9  # no jumps: below ~peak travel speed
    tr = plan.targets[plan.phase == Plan.PHASES.index("trace")]
    np.testing.assert_allclose(tr[:, 2], PAPER_TOP - cfg.press_depth)
    v = np.linalg.norm(np.diff(tr, axis=0), axis=1) / cfg.control_dt
    assert v.max() == pytest.approx(cfg.draw_speed, rel=0.05)
    np.testing.assert_allclose(lay.world_to_canvas(tr[-1:]), path[-1:], atol=1e-6)


def test_bad_path():
    with pytest.raises(RobotError, match="finite"):
        plan_drawing(np.array([[1.0, np.nan], [2, 2]]), PaperLayout(), np.zeros(3))
