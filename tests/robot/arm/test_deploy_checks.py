"""`kgrl deploy`'s decisions before any motion, without a robot: the checks on what was read of
the arm (its limits at the chosen --speed, its distance from the first pose, its errors), the
plan's timing at --speed, the streamed reference's clock, and the confirmation prompt — the
real functions on a real drawing (drawn in simulation) and the Panda's published limits.

The deploy against a (simulated) arm is tests/robot/arm/test_deploy.py's, in the slow tier.
"""

import io
import os
import re

import numpy as np
import pytest

from robot.arm.checks import Reading
from robot.arm.execute import DeployConfig, DeployRefused, Drawing, check_reading, scaled, timed_reference
from robot.commands.deploy import confirm, workspace_box
from robot.control.limits import PANDA_LIMITS
from robot.control.motion import MotionConfig
from robot.jobs.draw import DrawConfig, draw

QUICK = MotionConfig(travel_speed=0.4, down_time=0.3, settle_time=0.1, lift_wait=0.3)


@pytest.fixture(scope="module")
def drawing(task, scene, tmp_path_factory) -> Drawing:
    """~30 units of the flower drawn in simulation: a ~7 s joint trajectory at 1 kHz."""
    out = tmp_path_factory.mktemp("draw")
    draw(task, task.standard.resample(4.0)[:8], out, DrawConfig(motion=QUICK, video=False, rerun=False), progress=False)
    return Drawing.load(out)


def _reading(drawing, dq=None, errors=()) -> Reading:
    """A Panda standing at the drawing's first pose (plus ``dq``, rad per joint)."""
    q = drawing.q[0] + (np.zeros(7) if dq is None else dq)
    return Reading(host="172.16.0.2", model="panda", limits=PANDA_LIMITS, q=q, errors=tuple(errors))


def _derivatives(t, q):
    """|velocity|, |acceleration|, |jerk| maxima per joint by finite differences, (3, 7)."""
    out, x = [], q
    for _ in range(3):
        x = np.diff(x, axis=0) / np.diff(t)[: len(x) - 1, None]
        out.append(np.abs(x).max(axis=0))
    return np.array(out)


def _critical_speed(drawing, margin: float = 0.0) -> tuple[float, str]:
    """The speed at which the drawing first exceeds the Panda's limits (less ``margin``), and
    what: velocity grows with the speed, acceleration with its square, jerk with its cube."""
    d = _derivatives(drawing.t, drawing.q)
    limits = np.array([PANDA_LIMITS.velocity, PANDA_LIMITS.acceleration, PANDA_LIMITS.jerk]) * (1 - margin)
    s = (limits / d) ** (1.0 / np.arange(1, 4))[:, None]
    k, j = np.unravel_index(np.argmin(s), s.shape)
    return float(s[k, j]), f"joint{j + 1} {('velocity', 'acceleration', 'jerk')[k]}"


def test_the_plan_takes_the_drawing_s_time_over_the_speed(drawing):
    d1 = _derivatives(drawing.t, drawing.q)
    for speed in (0.25, 0.5, 1.0):
        plan = check_reading(drawing, _reading(drawing), DeployConfig(speed=speed))
        assert plan["duration_s"] == pytest.approx(drawing.t[-1] / speed, rel=1e-12)
        assert plan["n_samples"] == len(drawing.t) and plan["speed"] == speed
        t, q = scaled(drawing, speed)
        np.testing.assert_allclose(np.diff(t), 0.001 / speed, rtol=1e-6)  # the 1 kHz samples, stretched
        lim = plan["limits"]  # what was checked: the motion as it will be commanded
        for k, name in enumerate(("velocity", "acceleration", "jerk")):
            np.testing.assert_allclose(lim[name]["max_abs"], d1[k] * speed ** (k + 1), rtol=1e-6)


@pytest.mark.parametrize("margin", [0.0, 0.5])
def test_the_limits_are_checked_at_the_chosen_speed(drawing, margin):
    """Just under the speed where the drawing meets the Panda's limits it passes; just over it
    is refused, naming the joint and quantity, before anything moves."""
    crit, what = _critical_speed(drawing, margin)
    assert 0.2 < crit < 1.9, crit  # (the drawing is one a Panda can draw near its own timing)
    ok = check_reading(drawing, _reading(drawing), DeployConfig(speed=0.97 * crit, limit_margin=margin))
    assert ok["limits"]["ok"] and 0 < ok["limits"]["worst_margin"] < 0.1
    fast = DeployConfig(speed=round(1.03 * crit, 3), limit_margin=margin)
    with pytest.raises(DeployRefused, match=rf"at speed {fast.speed:g} violates the panda's limits: .*{what}") as e:
        check_reading(drawing, _reading(drawing), fast)
    assert "robot not moved; lower --speed" in str(e.value)


def test_the_start_pose_within_its_tolerance_or_with_approach(drawing):
    near = check_reading(drawing, _reading(drawing, dq=np.r_[0, 0, 0.015, 0, 0, 0, 0]), DeployConfig())
    assert near["start_distance_rad"] == pytest.approx(0.015) and near["approach"] is False
    far = _reading(drawing, dq=np.r_[0, 0, 0, -0.03, 0, 0, 0.01])
    with pytest.raises(
        DeployRefused, match=r"0\.030 rad \(largest joint\) from the trajectory's first pose.*--approach"
    ):
        check_reading(drawing, far, DeployConfig())
    plan = check_reading(drawing, far, DeployConfig(approach=True))
    assert plan["approach"] is True and plan["start_distance_rad"] == pytest.approx(0.03)
    np.testing.assert_allclose(plan["q_start"], drawing.q[0]) and np.testing.assert_allclose(plan["q_robot"], far.q)
    assert check_reading(drawing, far, DeployConfig(start_tolerance=0.05))["approach"] is False
    # --approach allows the move; a robot already at the first pose makes none
    assert check_reading(drawing, _reading(drawing), DeployConfig(approach=True))["approach"] is False


def test_a_robot_in_an_error_state_is_refused(drawing):
    with pytest.raises(DeployRefused, match=r"robot 172\.16\.0\.2 is in an error state \(joint_velocity_violation\)"):
        check_reading(drawing, _reading(drawing, errors=["joint_velocity_violation"]), DeployConfig())


def test_the_streamed_reference_runs_on_the_scaled_clock(drawing):
    """At speed 0.5 the reference reaches sample k at 2 t_k, with half the speed-1 velocity."""
    t, q = scaled(drawing, 0.5)
    dq = np.gradient(q, t, axis=0)
    tau = np.zeros_like(q)
    ref = timed_reference(t, q, dq, tau)
    k = len(t) // 3
    qk, dqk, _ = ref(2 * drawing.t[k])
    np.testing.assert_array_equal(qk, drawing.q[k])
    np.testing.assert_allclose(dqk, np.gradient(drawing.q, drawing.t, axis=0)[k] / 2, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(ref(t[-1] + 5.0)[0], drawing.q[-1])  # holds the last pose after the end
    np.testing.assert_array_equal(ref(0.0)[0], drawing.q[0])


def _plan(drawing, scene):
    plan = check_reading(drawing, _reading(drawing), DeployConfig(speed=0.5))
    plan["pen_box_m"] = workspace_box(scene, drawing.q)
    return plan


def test_the_pen_box_holds_the_paper_the_drawing_touches(drawing, scene):
    """The box the prompt shows is the pen tip's over the commanded joints (robot base frame):
    it contains the stroke's paper points and reaches down to the paper's surface."""
    from robot.scene.mapping import PAPER_TOP, PaperLayout

    lo, hi = map(np.array, workspace_box(scene, drawing.q))
    commanded = np.load(drawing.folder / "paths.npz")["commanded"]
    lay = PaperLayout(canvas_width=600, canvas_height=500)
    on_paper = lay.canvas_to_world(commanded)
    assert (on_paper[:, :2] >= lo[:2] - 1e-3).all() and (on_paper[:, :2] <= hi[:2] + 1e-3).all()
    assert lo[2] <= PAPER_TOP + 1e-3 < hi[2]  # down on the paper, and lifted above it


class _Terminal:
    """A real pseudo-terminal's end (``isatty()`` true), for what confirm() asks of stdin."""

    def __enter__(self):
        master, slave = os.openpty()
        self.fds = (master, slave)
        self.file = os.fdopen(slave, "r", closefd=False)
        return self.file

    def __exit__(self, *exc):
        self.file.close()
        for fd in self.fds:
            os.close(fd)


@pytest.mark.parametrize("answer", ["yes", "172.16.0.2", "  yes \n"])
def test_typing_the_host_or_yes_on_a_terminal_goes_ahead(drawing, scene, answer, capsys):
    plan, asked = _plan(drawing, scene), []
    with _Terminal() as tty:
        confirm(plan, yes=False, ask=lambda prompt: asked.append(prompt) or answer, stdin=tty)
    assert asked == ["type the host (172.16.0.2) or 'yes' to move the robot: "]
    out = capsys.readouterr().out
    lo, hi = plan["pen_box_m"]
    assert out.startswith("about to move the panda at 172.16.0.2:\n")
    assert f"stroke {drawing.t[-1] / 0.5:.1f} s at speed 0.5; approach 0.000 rad" in out
    assert f"pen tip within x [{lo[0]:.3f}, {hi[0]:.3f}] y [{lo[1]:.3f}, {hi[1]:.3f}]" in out


@pytest.mark.parametrize(
    "answer,said",
    [("no", "not confirmed ('no')"), ("", "not confirmed ('')"), ("127.0.0.1", "not confirmed ('127.0.0.1')")],
)
def test_any_other_answer_moves_nothing(drawing, scene, answer, said):
    with _Terminal() as tty, pytest.raises(DeployRefused, match=re.escape(f"{said} — robot not moved")):
        confirm(_plan(drawing, scene), yes=False, ask=lambda prompt: answer, stdin=tty)


@pytest.mark.parametrize("stop", [EOFError, KeyboardInterrupt])
def test_end_of_input_or_ctrl_c_at_the_prompt_moves_nothing(drawing, scene, stop):
    def ask(prompt):
        raise stop

    with _Terminal() as tty, pytest.raises(DeployRefused, match=r"not confirmed \(end of input\) — robot not moved"):
        confirm(_plan(drawing, scene), yes=False, ask=ask, stdin=tty)


def test_without_a_terminal_only_yes_goes_ahead(drawing, scene, capsys):
    plan = _plan(drawing, scene)
    never = lambda prompt: pytest.fail("asked without a terminal")
    with pytest.raises(DeployRefused, match="no terminal to confirm on: pass --yes"):
        confirm(plan, yes=False, ask=never, stdin=io.StringIO("yes\n"))
    confirm(plan, yes=True, ask=never, stdin=io.StringIO(""))
    assert capsys.readouterr().out.rstrip().endswith("--yes: going ahead")


def test_the_approach_distance_is_shown_when_approaching(drawing, scene, capsys):
    far = _reading(drawing, dq=np.r_[0.2, 0, 0, 0, 0, 0, 0])
    plan = check_reading(drawing, far, DeployConfig(approach=True))
    plan["pen_box_m"] = workspace_box(scene, drawing.q)
    confirm(plan, yes=True)
    assert "approach 0.200 rad (largest joint) first" in capsys.readouterr().out


def test_a_stop_gives_its_exit_status_by_its_type():
    """A deploy's exit status comes from the stop's type, not its words: Ctrl-C 130, SIGTERM
    (``kgrl.cli.Terminated``) 143, any other stop (a watchdog, a robot error) 1."""
    from kgrl.cli import Terminated
    from robot.arm.execute import DeployInterrupted
    from robot.arm.tracking import Stopped, StoppedByCtrlC, StoppedBySigterm, stopped_by

    ctrl_c, sigterm = stopped_by(KeyboardInterrupt()), stopped_by(Terminated())
    assert type(ctrl_c) is StoppedByCtrlC and ctrl_c.reason == "interrupted (Ctrl-C)"
    assert type(sigterm) is StoppedBySigterm and sigterm.reason == "terminated (SIGTERM)"
    assert DeployInterrupted("interrupted (Ctrl-C) at t = 1.00 s", {}, ctrl_c).exit_code == 130
    assert DeployInterrupted("terminated (SIGTERM) at t = 1.00 s", {}, sigterm).exit_code == 143
    assert DeployInterrupted("robot error mid-stroke: Ctrl-C? SIGTERM?", {}, Stopped("robot error")).exit_code == 1
    assert DeployInterrupted("a travel move failed", {}).exit_code == 1
