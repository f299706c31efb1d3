"""The learned policy driving the simulated arm: closed loop, disturbances, robustness, Rerun."""

import json
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from kgrl.cli import main
from kgrl.task.line import LineConfig
from robot.online.disturb import DisturbConfig, draw_disturbance

pytestmark = pytest.mark.slow  # the whole module: run by CI, not by the fast tier


@pytest.fixture(scope="module")
def run_dir(quick_run):
    return quick_run


@pytest.fixture(scope="module")
def arm(run_dir, scene):
    return _arm_of(run_dir, scene)


def _arm_of(run, scene):
    from robot.control.ik import Controller
    from robot.jobs.draw import DrawConfig
    from robot.online.loop import ClosedLoop, OpenLoop
    from robot.online.policy import load_policy, policy_path

    lp = load_policy(run)
    task = lp.task
    path, _ = policy_path(lp)
    cfg = DrawConfig()
    return {
        "task": task,
        "scene": scene,
        "ctl": Controller(scene, cfg.control),
        "cfg": cfg,
        "closed": ClosedLoop.of(lp, "closed loop"),
        "open": OpenLoop(path),
        "stop": lp.stop,  # the learned stop, policy steps
    }


@pytest.fixture(scope="module")
def phase_arm(tmp_path_factory, scene):
    """A phase-state policy (``--quick``, ~25 s) of a 55-unit square — the size of the house
    drawing's windows, where the closed loop once left the policy's path at a corner."""
    d = tmp_path_factory.mktemp("square")
    corners = np.array([[120, 200], [175, 200], [175, 145], [120, 145], [120, 200]], float)
    pts = np.concatenate([np.linspace(a, b, 28, endpoint=False) for a, b in zip(corners, corners[1:])] + [corners[:1]])
    np.savetxt(d / "square.csv", pts, delimiter=",", header="x,y", comments="")
    assert (
        main(
            [
                "train",
                "--quick",
                "--standard",
                str(d / "square.csv"),
                "--rl-state",
                "phase",
                "--demo-profile",
                "online",
                "--out",
                str(d / "run"),
                "--no-progress",
            ]
        )
        == 0
    )
    return _arm_of(d / "run", scene)


def _draw(arm, which, kind="none", seed=0, figure="ink_fraction_of_reference"):
    from robot.online.loop import Arm, run
    from robot.recording.ink import score_execution

    a = arm
    r = run(
        Arm(a["scene"], a["ctl"], a["cfg"].layout, a["cfg"].motion),
        a["task"],
        a[which],
        DisturbConfig(kind=kind, seed=seed),
    )
    ink = score_execution(a["task"], a["cfg"].layout, r.execution, r.plan, a["scene"].model.opt.timestep)
    return r, ink.figures if figure is None else ink.figures[figure]


def test_under_a_push_the_closed_loop_beats_the_replay(arm):
    """Compared by the share of the stroke inked (``ink_coverage``): the ink *score* of a pushed
    replay can come out above an unpushed one's, the pen smearing the line's near band while
    it is off its command (measured: 1.0005 of the reference where the closed loop's was 0.990
    with more of the stroke inked)."""
    closed = [_draw(arm, "closed", "push", s, None)[1] for s in (0, 1)]
    opened = [_draw(arm, "open", "push", s, "ink_coverage")[1] for s in (0, 1)]
    assert sum(c["ink_coverage"] for c in closed) > sum(opened), (closed, opened)
    # the stroke waits while the pen is pushed off its command (without the gate: ~0.97)
    base = _draw(arm, "closed")[1]
    kept = np.mean([c["ink_fraction_of_reference"] for c in closed])
    assert kept >= 0.975 * base, (closed, base)


def test_a_displaced_start_is_recovered_only_in_closed_loop(arm):
    r, closed = _draw(arm, "closed", "start", 0)
    _, opened = _draw(arm, "open", "start", 0)
    base = _draw(arm, "closed")[1]
    assert closed >= 0.95 * base and opened < 0.5 * base
    d = np.linalg.norm(r.measured_canvas[0] - arm["closed"].start) * arm["cfg"].layout.scale * 1e3
    assert 10 - 1e-6 <= d <= 40 + 1  # the pen really was set down 10-40 mm away
    # ... and the stroke starts where the pen is measured, not where it should have been
    assert np.linalg.norm(r.plan.canvas_path[0] - r.measured_canvas[0]) < 1.0


def test_slip_and_lift_cost_the_replay_more(arm):
    base = _draw(arm, "closed")[1]
    for kind in ("slip", "lift"):
        r, closed = _draw(arm, "closed", kind, 0)
        _, opened = _draw(arm, "open", kind, 0)
        assert closed > opened, kind
        assert closed >= 0.975 * base, (kind, closed, base)  # lift: waits for the paper (~0.95 without)
    assert r.waits > 0


def test_disturbances_are_deterministic_given_their_seed(arm):
    for kind in ("push", "start", "slip", "lift"):
        a = draw_disturbance(DisturbConfig(kind=kind, seed=3), 2.0, 10.0)
        assert a == draw_disturbance(DisturbConfig(kind=kind, seed=3), 2.0, 10.0)
        assert a != draw_disturbance(DisturbConfig(kind=kind, seed=4), 2.0, 10.0)
        if kind != "start":
            assert 2.0 + 0.2 * 10 <= a.t0 <= 2.0 + 0.8 * 10  # inside the trace's window
    r1, s1 = _draw(arm, "closed", "push", 5)
    r2, s2 = _draw(arm, "closed", "push", 5)
    assert s1 == s2 and np.array_equal(r1.execution.q, r2.execution.q)
    push = draw_disturbance(DisturbConfig(kind="push", seed=5), 0, 1)
    f = push.force(push.t0 + push.duration / 2)
    assert np.linalg.norm(f) == pytest.approx(30.0) and f[2] == 0.0


@pytest.mark.parametrize("which", ["arm", "phase_arm"])
def test_the_closed_loop_slows_down_in_time_and_keeps_the_policy_s_steps(which, request):
    """Undisturbed, the closed loop's waypoints are the policy's own canvas steps from where
    the pen was set down — for the phase state, with the same tracker from phase 0 (a slowed
    step was shortened: a phase tracker then dithered at a small square's corner, and the
    learned stop, counted in steps, ended the stroke short); the corners' slowdown stretches
    their periods instead."""
    from kgrl.task.core import rollout

    arm = request.getfixturevalue(which)
    r, _ = _draw(arm, "closed", "none")
    cmd = r.plan.canvas_path
    own = rollout(arm["task"], cmd[:1], arm["closed"].policy, len(cmd) - 1, phase0=0)["paths"][0]
    np.testing.assert_allclose(cmd, own, atol=1e-6)
    traced = np.count_nonzero(r.plan.phase == 2)  # the trace's ticks (robot.online.loop._phase)
    cfg, L = arm["cfg"], arm["task"].config.max_step
    period = L * cfg.layout.scale / cfg.motion.draw_speed  # one full-speed step, s
    assert traced * r.plan.dt > 1.1 * r.steps * period  # the turns and the start took longer
    assert r.end_reason == "learned stop" and r.steps == arm["stop"] + LineConfig().overlap  # closed: + the overlap


def test_a_phase_policy_recovers_a_displaced_start_on_the_arm(phase_arm):
    """The phase tracker follows the arm's pen from where it was really set down (10-40 mm
    off): the closed loop inks the square nearly as undisturbed, the replay does not."""
    _, base = _draw(phase_arm, "closed", "none", figure="ink_coverage")
    _, closed = _draw(phase_arm, "closed", "start", 0, figure="ink_coverage")
    _, opened = _draw(phase_arm, "open", "start", 0, figure="ink_coverage")
    assert base >= 0.97 and closed >= 0.95 * base and opened < 0.5 * base, (base, closed, opened)


def test_closed_loop_setpoints_are_continuous_and_within_limits(arm):
    from robot.control.limits import check_joint_trajectory

    r, _ = _draw(arm, "closed", "none")
    sp = r.setpoints
    assert check_joint_trajectory(r.execution.t, sp)["ok"]
    assert np.abs(np.diff(sp, axis=0)).max() < 2.2e-3  # < 2.2 rad/s at 1 kHz: no jumps
    assert check_joint_trajectory(r.execution.t, r.execution.q)["ok"]
    assert r.end_reason == "learned stop" and r.waits == 0  # the stop saved with the policy, not the stroke


def test_draw_closed_loop_writes_blueprint_events_and_scores(run_dir, tmp_path, capsys):
    from robot.recording.rerun_log import blueprint_views, read_rrd

    out = tmp_path / "cl"
    assert (
        main(
            [
                "draw",
                "--policy",
                str(run_dir),
                "--closed-loop",
                "--disturb",
                "push",
                "--out",
                str(out),
                "--no-video",
                "--no-progress",
            ]
        )
        == 0
    )
    s = json.loads((out / "score.json").read_text())
    assert s["closed_loop"] and s["disturbance"]["kind"] == "push" and s["policy_steps"] > 100
    assert 0.85 < s["ink_fraction_of_reference"] <= 1.05 and s["setpoint_limits_ok"]
    ents = read_rrd(out / "run.rrd")
    assert {"/events/disturbance", "/tracking/error_mm", "/score"} <= set(ents)
    assert ents["/events/disturbance"][0] == 2  # start and end of the push, on sim_time
    assert blueprint_views(out / "run.rrd") == 7
    assert "closed loop:" in capsys.readouterr().out


def test_robustness_report(run_dir, tmp_path):
    out = tmp_path / "rob"
    assert (
        main(
            [
                "robustness",
                "--policy",
                str(run_dir),
                "--out",
                str(out),
                "--trials",
                "1",
                "--disturb",
                "push",
                "--no-progress",
            ]
        )
        == 0
    )
    r = json.loads((out / "robustness.json").read_text())
    cells = r["summary"]
    assert set(cells) == {"none", "push"}
    assert set(cells["push"]) == {"closed_loop", "open_loop_replay", "promp_mean"}
    cl = cells["push"]["closed_loop"]
    assert cl["kept"] == pytest.approx(cl["ink_fraction_mean"] / cells["none"]["closed_loop"]["ink_fraction_mean"])
    assert [v["kind"] for v in r["verdicts"]] == ["push", "start"] and r["verdicts"][1]["verdict"] == "not measured"
    md = (out / "robustness.md").read_text()
    assert "| push | closed_loop |" in md and (out / "robustness.png").stat().st_size > 0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--closed-loop", "--disturb", "wobble"], "unknown disturbance 'wobble'; choose from none, push"),
        (
            ["--closed-loop", "--disturb", "push", "--disturb-push-force", "500"],
            "--disturb-push-force must be in [0, 100]",
        ),
        (["--closed-loop", "--style", "mlp"], "no BC network bc_mlp.pt"),
        (["--closed-loop", "--loop-read-at", "nose"], "--loop-read-at must be waypoint, measured"),
        (["--closed-loop", "--loop-smooth-time", "0.01"], "--loop-smooth-time (0.01 s) must be at least twice"),
        (["--connect", "garbage"], "--connect 'garbage': expected a viewer URL"),
        (
            ["--save", "/nonexistent/dir/x.rrd"],
            "--save /nonexistent/dir/x.rrd: expected an .rrd file in an existing folder",
        ),
        (["--serve", "not-an-ip"], "--serve 'not-an-ip': expected an IP address"),
        (["--serve", "127.0.0.1", "--serve-port", "70000"], "--serve-port must be in 1..65535"),
    ],
)
def test_bad_live_options(run_dir, tmp_path, capsys, extra, message):
    assert main(["draw", "--policy", str(run_dir), "--out", str(tmp_path / "x"), "--no-video", *extra]) == 2
    assert message in capsys.readouterr().err


UNREAD = [  # (source, options) -> the message naming each option and what would read it
    (["--policy"], ["--serve-port", "9000"], "--serve-port (the port of --serve)"),
    (["--policy"], ["--fps", "5"], "--fps (the video's, and --no-video draws none)"),
    (["--policy"], ["--no-rerun", "--save", "{tmp}/x.rrd"], "--save (a Rerun sink, and --no-rerun"),
    (["--policy"], ["--disturb-seed", "3"], "--disturb-seed (read with --disturb KIND)"),
    (["--policy"], ["--disturb", "none", "--disturb-push-force", "5"], "--disturb-push-force (read with"),
    (["--policy"], ["--loop-gate-mm", "3"], "--loop-gate-mm (read by --closed-loop or a --disturb run)"),
    (["--demos-mean"], ["--style", "fourier"], "--style (the network of a --policy run)"),
    (["--policy"], ["--demos", "{tmp}"], "--demos (read by --knowledge and --demos-mean)"),
    (["--demos-mean"], ["--seed", "2"], "--seed (the knowledge policy's, --knowledge)"),
]


@pytest.mark.parametrize("source, extra, message", UNREAD, ids=[e[0] for _, e, _ in UNREAD])
def test_options_nothing_reads_are_refused(run_dir, tmp_path, capsys, source, extra, message):
    """An option given where nothing reads it is refused before any work, naming it."""
    src = [*source, str(run_dir)] if source == ["--policy"] else source
    extra = [e.replace("{tmp}", str(tmp_path)) for e in extra]
    assert main(["draw", *src, "--out", str(tmp_path / "x"), "--no-video", *extra]) == 2
    err = capsys.readouterr().err
    assert "given where nothing reads it: " in err and message in err, err
    assert not (tmp_path / "x").exists()


def test_options_are_read_where_they_act(run_dir, tmp_path, monkeypatch):
    """The same options where they act pass the check (each one's effect is tested elsewhere)."""
    from kgrl.cli import make_parser
    from robot.commands.options import unread_options

    p = make_parser()
    for argv in (
        ["--policy", str(run_dir), "--serve", "--serve-port", "9000", "--fps", "5"],
        ["--policy", str(run_dir), "--disturb", "push", "--disturb-seed", "3", "--loop-gate-mm", "3"],
        ["--policy", str(run_dir), "--closed-loop", "--loop-gate-mm", "3", "--style", "fourier"],
        ["--knowledge", "--demos", str(tmp_path), "--seed", "2"],
        ["--demos-mean", "--demos", str(tmp_path), "--no-rerun"],
    ):
        assert unread_options(p.parse_args(["draw", *argv, "--out", str(tmp_path / "x")])) == [], argv


def test_closed_loop_needs_a_policy_and_viewer_a_display(tmp_path, capsys, monkeypatch, scene):
    assert main(["draw", "--demos-mean", "--closed-loop", "--out", str(tmp_path / "x")]) == 2
    assert "--closed-loop drives the arm with a learned policy" in capsys.readouterr().err
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["draw", "--demos-mean", "--viewer", "--out", str(tmp_path / "y")]) == 2
    assert "--viewer needs a display" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()  # refused before any work


def _listening(port: int) -> list[str]:
    """Local addresses listening on ``port`` (IPv4, from /proc/net/tcp)."""
    out = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        ip, p = local.split(":")
        if int(p, 16) == port and state == "0A":
            out.append(socket.inet_ntoa(bytes.fromhex(ip)[::-1]))
    return out


@pytest.mark.skipif(not os.path.exists("/proc/net/tcp"), reason="needs Linux /proc/net/tcp")
def test_served_recording_binds_to_localhost_only(tmp_path):
    from robot.recording.rerun_log import recording

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rec = recording(tmp_path / "a.rrd", serve=("127.0.0.1", port))
    try:
        assert _listening(port) == ["127.0.0.1"]
    finally:
        rec.disconnect()
    deadline = time.monotonic() + 10.0  # the server shuts down in the background
    while _listening(port) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _listening(port) == []  # disconnecting released the port
    rec = recording(tmp_path / "b.rrd")  # nothing listens by default
    assert _listening(port) == [] and _listening(9876) == []
    rec.disconnect()


def test_connect_to_a_listening_viewer_keeps_the_file(tmp_path):
    import rerun as rr

    from robot.recording.rerun_log import read_rrd, recording

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    viewer = recording(None, serve=("127.0.0.1", port))  # stands in for `rerun` listening
    try:
        rec = recording(tmp_path / "c.rrd", connect=f"rerun+http://127.0.0.1:{port}/proxy")
        rec.log("score", rr.TextDocument("hello"), static=True)
        rec.flush()
        rec.disconnect()
    finally:
        viewer.disconnect()
    assert "/score" in read_rrd(tmp_path / "c.rrd")  # the file sink alongside the stream
