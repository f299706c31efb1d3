import numpy as np
import pytest

from kgrl.errors import RobotError
from robot.control.motion import MotionConfig, Plan, chaikin, min_jerk, plan_drawing
from robot.scene.mapping import PAPER_TOP, PaperLayout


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


def test_the_online_set_points_have_the_jerk_of_the_motion():
    """The closed loop's 1 kHz set-points from 100 Hz IK results (robot.control.motion.bspline):
    a partition of unity, C² across ticks, and a sampled minimum-jerk move keeps its own jerk
    (a Hermite through the knots with finite-difference velocities had ~100x)."""
    from robot.control.motion import bspline, min_jerk

    dt, n = 0.01, 10
    s = np.arange(1, n + 1) / n
    B = bspline(s, dt)
    assert np.allclose(B[0].sum(axis=0), 1.0) and np.allclose(B[1].sum(axis=0), 0.0)
    T, A = 0.6, 0.1
    q = A * min_jerk(np.clip(np.arange(-0.05, 1.2, dt) / T, 0, 1))
    x = np.concatenate([B[0].T @ q[i - 3 : i + 1] for i in range(3, len(q))])
    h = dt / n
    jerk = np.abs(np.diff(x, 3)).max() / h**3
    acc = np.abs(np.diff(x, 2)).max() / h**2
    assert jerk < 1.2 * 60 * A / T**3 and acc < 1.05 * 5.78 * A / T**2  # the move's own peaks
    # it stays within a tick of the knots
    assert np.abs(x[n - 1 :: n] - q[2:-1]).max() < 1.05 * dt**2 * 5.78 * A / T**2 / 6 + 1e-12
