"""`kgrl deploy` against franky-sim: a libfranka-protocol robot simulator on a loopback address.

Each test starts its own simulator (in a child process, ~1.5 s) and stops it, and talks to the
address it got (127.0.0.1, or the next free one when another simulator — a user's — serves
there). Every read of a child's output has a timeout (tests/conftest.py ``Child``).
"""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

pytest.importorskip("franky", reason="franky-control not installed (pip install 'kgrl[franka]')")
pytest.importorskip("franky_sim", reason="franky-sim not installed (pip install 'kgrl[franka]')")

from kgrl.errors import RobotError
from robot.arm.connection import SimulatedFranka, connect, urdf_limits
from robot.arm.execute import DeployConfig, DeployInterrupted, DeployRefused, Drawing, check, execute
from robot.control.motion import MotionConfig
from robot.jobs.draw import DrawConfig, draw
from robot.scene.build import HOME

pytestmark = pytest.mark.slow  # the whole module: run by CI, not by the fast tier


STALL_S = 0.02
"""The stream's longest stall (s of robot time between two streamed cycles) within which the
stated tracking tolerance holds: beyond it the arm ran on a stale torque (see below)."""

QUICK = MotionConfig(travel_speed=0.4, down_time=0.3, settle_time=0.1, lift_wait=0.3)


@pytest.fixture(scope="module")
def drawing(task, scene, tmp_path_factory):
    """~60 units (3 cm) of the flower, drawn in simulation: a ~4 s joint trajectory."""
    out = tmp_path_factory.mktemp("draw")
    path = task.standard.resample(4.0)[:16]
    draw(task, path, out, DrawConfig(motion=QUICK, video=False, rerun=False), progress=False)
    return out


@pytest.fixture
def sim_host():
    """A simulated FR3 standing at the drawing's home posture."""
    with SimulatedFranka(initial_q=HOME) as host:
        yield host


def _still(franka, dt=0.3, tol=1e-3) -> bool:
    q0 = franka.q
    time.sleep(dt)
    return float(np.abs(franka.q - q0).max()) < tol and not franka.robot.is_in_control


def test_deploys_a_stroke_within_tolerance(drawing, sim_host, tmp_path, busy_core):
    from robot.arm.report import Deployed, write
    from robot.jobs.draw import draw_config_from_dict, read_task
    from robot.recording.rerun_log import read_rrd
    from robot.scene.build import build_scene

    franka = connect(sim_host)
    assert franka.model == "fr3"
    d = Drawing.load(drawing)
    cfg = DeployConfig()
    rec = execute(d, franka, cfg)
    dcfg = draw_config_from_dict(d.score["config"])
    commanded = np.load(drawing / "paths.npz")["commanded"]
    deployed = Deployed(d, build_scene(dcfg.layout, dcfg.pen), read_task(drawing), dcfg.layout, commanded)
    r = write(tmp_path, rec, deployed, cfg, franka)
    # stated tolerance: pen tip within 1 mm RMS / 3 mm max of the plan, joints within 0.01 rad
    # (docs/design.md, "The deploy under load": what was measured, and why the stall matters)
    seen = {k: r.get(k) for k in ("tip_error_mm_rms", "tip_error_mm_max", "joint_error_rad_max", "stream_stall_max_s")}
    if r["stream_stall_max_s"] <= STALL_S:
        assert r["tip_error_mm_rms"] <= 1.0 and r["tip_error_mm_max"] <= 3.0 and r["joint_error_rad_max"] <= 0.01, seen
    else:  # the stream was not scheduled for a while (a VM's host can pause a vCPU whatever its
        # priority): franky-sim ran on a stale torque meanwhile, where a real FR3 would stop with
        # a communication reflex. The arm must still have coasted back onto the plan.
        warnings.warn(f"the stream stalled {r['stream_stall_max_s']:.3f} s: {seen}", stacklevel=1)
        assert r["tip_error_mm_rms"] <= 2.0 and r["tip_error_mm_max"] <= 6.0 and r["joint_error_rad_max"] <= 0.02, seen
    assert r["sample_rate_hz"] >= 500  # the robot's 1 kHz state, a few cycles missed at most
    assert r["ink_ratio"] >= 0.9 and r["inked_fraction"] >= 0.9
    assert abs(rec["clock"][-1] - d.t[-1]) < 0.01  # the drawing's timing, not stop-at-every-waypoint
    assert abs(rec["robot_s"] - rec["paused"] - d.t[-1]) < 0.01  # paused only when the stream stalled
    assert np.abs(franka.q - HOME).max() < 0.02 and _still(franka)  # back home, standing
    saved = json.loads((tmp_path / "deploy.json").read_text())
    assert saved["robot_model"] == "fr3" and "franky-control" in saved["provenance"]["packages"]
    npz = np.load(tmp_path / "deploy_trajectory.npz", allow_pickle=False)
    assert npz["q"].shape == (r["n_samples"], 7) and npz["tip"].shape == (r["n_samples"], 3)
    assert (tmp_path / "deploy.png").stat().st_size > 0
    ents = read_rrd(tmp_path / "deploy.rrd")
    assert {"/world/measured_tip", "/joints/measured/j1", "/tracking/tip_error_mm", "/score"} <= set(ents)
    assert ents["/joints/measured/j1"][0] == r["n_samples"]
    from robot.recording.rerun_log import blueprint_views

    assert blueprint_views(tmp_path / "deploy.rrd") == 5


def test_beyond_limits_is_refused_before_motion(drawing, sim_host, tmp_path):
    fast = tmp_path / "fast"
    fast.mkdir()
    for f in ("score.json", "task.json", "paths.npz"):
        (fast / f).write_bytes((drawing / f).read_bytes())
    jt = np.load(drawing / "joint_trajectory.npz")
    np.savez(fast / "joint_trajectory.npz", t=jt["t"] / 6.0, q=jt["q"])  # six times faster
    franka = connect(sim_host)
    q0 = franka.q
    with pytest.raises(DeployRefused, match=r"at speed 1 violates the fr3's limits.*not moved"):
        execute(Drawing.load(fast), franka, DeployConfig())
    assert np.abs(franka.q - q0).max() < 1e-4 and not franka.robot.is_in_control
    # the same drawing at its own speed passes the check
    assert check(Drawing.load(drawing), franka, DeployConfig())["limits"]["ok"]


def test_far_start_needs_approach(drawing, tmp_path):
    away = HOME + np.array([0.3, 0, 0, 0, 0, 0, 0])
    with SimulatedFranka(initial_q=away) as host:
        franka = connect(host)
        with pytest.raises(DeployRefused, match="--approach"):
            check(Drawing.load(drawing), franka, DeployConfig())
        plan = check(Drawing.load(drawing), franka, DeployConfig(approach=True))
        assert plan["approach"] and plan["start_distance_rad"] == pytest.approx(0.3, abs=0.01)


@pytest.fixture
def cli(spawn):
    """``cli(*args, **popen_kw)``: ``python -m kgrl.cli ARGS`` as a child whose every read has a
    timeout (tests/conftest.py ``Child``), killed after the test if it still runs."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return lambda *args, **kw: spawn([sys.executable, "-m", "kgrl.cli", *args], env=env, **kw)


@pytest.fixture
def closed_host():
    """A loopback address where nothing listens on the FCI port, kept so for the test: a socket
    bound to (address, 1337) that never listens, so a connection is refused and no simulator
    (the user's, or another test's) can take the address meanwhile."""
    import socket

    from robot.arm.connection import FCI_PORT

    for last in range(250, 10, -1):
        host = f"127.0.0.{last}"
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            s.bind((host, FCI_PORT))
        except OSError:  # a simulator serves there
            s.close()
            continue
        with s:
            yield host
        return
    pytest.skip("no loopback address 127.0.0.11-250 is free on the FCI port 1337")


def test_dry_run_commands_nothing(drawing, sim_host, tmp_path, cli):
    with connect(sim_host) as franka:
        q0 = franka.q
    p = cli("deploy", str(drawing), "--host", sim_host, "--dry-run", "--out", str(tmp_path))
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert "dry run: nothing commanded" in out and "limits OK" in out
    plan = json.loads((tmp_path / "deploy_plan.json").read_text())
    assert plan["robot_model"] == "fr3" and plan["limits"]["ok"]
    assert not (tmp_path / "deploy.json").exists()
    with connect(sim_host) as franka:  # idle, the simulated joints drift ~1e-4 rad on a busy core
        assert np.abs(franka.q - q0).max() < 2e-3 and not franka.robot.is_in_control


def test_deploy_without_a_terminal_refuses_unless_yes(drawing, sim_host, tmp_path, cli):
    with connect(sim_host) as franka:
        q0 = franka.q
    p = cli("deploy", str(drawing), "--host", sim_host, "--out", str(tmp_path), "--no-rerun", stdin=subprocess.DEVNULL)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2, err
    assert f"about to move the fr3 at {sim_host}:" in out and "pen tip within x [" in out
    assert "no terminal to confirm on: pass --yes" in err and "Traceback" not in err
    assert not (tmp_path / "deploy.json").exists()
    with connect(sim_host) as franka:  # idle, the simulated joints drift ~1e-4 rad on a busy core
        assert np.abs(franka.q - q0).max() < 2e-3 and not franka.robot.is_in_control


def _on_a_terminal(args, answer: bytes | None, timeout: float = 90):
    """Run `kgrl` with a pseudo-terminal as stdin/stdout; answer its prompt with ``answer``
    (None: end of input, Ctrl-D). Returns (exit code, what it printed)."""
    import pty
    import select

    master, slave = pty.openpty()
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    p = subprocess.Popen(
        [sys.executable, "-m", "kgrl.cli", *args], stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True
    )
    os.close(slave)
    seen, answered, t0 = b"", False, time.time()
    while time.time() - t0 < timeout:
        r, _, _ = select.select([master], [], [], 0.2)
        if r:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
        if not answered and b"to move the robot:" in seen:
            os.write(master, b"\x04" if answer is None else answer)
            answered = True
        if p.poll() is not None and not r:
            break
    try:
        rc = p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=30)
        pytest.fail(
            f"kgrl {' '.join(args)} did not end within {timeout + 30:g} s; it printed: {seen.decode(errors='replace')}"
        )
    finally:
        os.close(master)
    return rc, seen.decode(errors="replace")


@pytest.mark.parametrize("answer", [b"no\n", None], ids=["no", "end-of-input"])
def test_deploy_asks_on_a_terminal_and_a_no_moves_nothing(drawing, sim_host, tmp_path, answer):
    with connect(sim_host) as franka:
        q0 = franka.q
    rc, out = _on_a_terminal(["deploy", str(drawing), "--host", sim_host, "--out", str(tmp_path), "--no-rerun"], answer)
    assert rc == 2, out
    assert f"type the host ({sim_host}) or 'yes'" in out and "robot not moved" in out
    assert "Traceback" not in out and not (tmp_path / "deploy.json").exists()
    with connect(sim_host) as franka:  # idle, the simulated joints drift ~1e-4 rad on a busy core
        assert np.abs(franka.q - q0).max() < 2e-3 and not franka.robot.is_in_control


def test_deploy_typing_the_host_moves_the_robot(drawing, sim_host, tmp_path):
    rc, out = _on_a_terminal(
        ["deploy", str(drawing), "--host", sim_host, "--out", str(tmp_path), "--no-rerun", "--no-progress"],
        sim_host.encode() + b"\n",
        timeout=120,
    )
    assert rc == 0, out
    assert "deployed in" in out and (tmp_path / "deploy.json").exists()


def test_closed_port_fails_fast_and_clearly(drawing, cli, closed_host):
    t0 = time.perf_counter()
    with pytest.raises(RobotError, match=rf"robot {re.escape(closed_host)}: cannot connect to the FCI port 1337"):
        connect(closed_host, connect_timeout=2.0)
    assert time.perf_counter() - t0 < 5.0
    p = cli("deploy", str(drawing), "--host", closed_host)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "cannot connect to the FCI port" in err and "Traceback" not in err


def _terminal_sigint():
    """Ctrl-C as in a terminal: a test runner started in the background (``cmd &`` in a
    script) ignores SIGINT, and its children would inherit that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


UDP_CUT = """
import socket, sys
sent, real, limit = [0], socket.socket.sendto, int(sys.argv.pop())
def sendto(self, *a, **k):  # the robot's state stops reaching the client: UDP blocked
    sent[0] += 1
    return real(self, *a, **k) if sent[0] <= limit else 0
socket.socket.sendto = sendto
"""


@pytest.fixture(params=[0, 3], ids=["no-udp", "udp-cut-after-the-handshake"])
def udp_blocked_host(request, spawn):
    """franky-sim whose UDP state packets stop after the first ``param`` (0: none at all), as a
    firewall that drops UDP does: TCP answers, libfranka's state never arrives."""
    from robot.arm.connection import _SERVER

    p = spawn([sys.executable, "-c", UDP_CUT + _SERVER, "0.2", str(request.param)], stdin=subprocess.PIPE)
    host = p.readline(timeout=60).strip()
    if not re.fullmatch(r"127\.\d+\.\d+\.\d+", host):
        pytest.fail(f"the UDP-blocked simulator did not start: {p.said()}")
    return host


def test_a_host_whose_udp_does_not_answer_is_one_line(drawing, udp_blocked_host, tmp_path, cli):
    """TCP answers, UDP does not (a firewall): libfranka's NetworkException, at the handshake or
    at the first read of the joints, is one line saying what failed and what to check; exit 2,
    no plan written."""
    p = cli("deploy", str(drawing), "--host", udp_blocked_host, "--dry-run", "--out", str(tmp_path / "d"))
    out, err = p.communicate(timeout=90)
    assert p.returncode == 2 and "Traceback" not in err, p.said()
    (line,) = err.splitlines()
    assert line.startswith(f"kgrl deploy: error: robot {udp_blocked_host}: ") and "UDP receive: Timeout" in line
    assert "is FCI active in Desk, and does the firewall let UDP from the robot in" in line
    assert not (tmp_path / "d").exists()


def test_ctrl_c_mid_stroke_leaves_the_robot_stopped(drawing, sim_host, tmp_path, cli):
    p = cli(
        "deploy",
        str(drawing),
        "--host",
        sim_host,
        "--out",
        str(tmp_path),
        "--no-rerun",
        "--yes",
        preexec_fn=_terminal_sigint,
    )
    p.wait_for("streaming", timeout=120)  # the stroke streams: interrupt it a second in
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted (Ctrl-C)" in err and "braked" in err
    with connect(sim_host) as franka:
        assert _still(franka) and not franka.errors()
    r = json.loads((tmp_path / "deploy.json").read_text())
    assert r["interrupted"].startswith("interrupted") and r["robot_s"] < 2.5


def test_stop_request_brakes(drawing, sim_host):
    franka = connect(sim_host)
    stop = threading.Event()
    with pytest.raises(DeployInterrupted, match="stopped on request") as info:  # 1 s into the stroke
        execute(
            Drawing.load(drawing),
            franka,
            DeployConfig(),
            stop=stop,
            on_progress=lambda t, total: stop.set() if t >= 0.9 else None,
        )
    assert len(info.value.record["t"]) > 500 and _still(franka)


def test_lost_connection_mid_stroke_is_reported(drawing):
    sim = SimulatedFranka(initial_q=HOME)
    with sim as host:
        franka = connect(host)
        t0 = time.perf_counter()
        with pytest.raises(DeployInterrupted, match="robot error mid-stroke") as info:  # 1 s into it
            execute(
                Drawing.load(drawing),
                franka,
                DeployConfig(),
                on_progress=lambda t, total: sim.kill() if t >= 0.9 else None,
            )
        assert time.perf_counter() - t0 < 10
        assert "could not be reached" in str(info.value) and info.value.record["errors"]
        assert 0.5 < info.value.record["robot_s"] < 2.0


@pytest.fixture
def busy_core():
    """A process burning one of the machine's cores for the test's duration (a workstation is
    not always idle); stopped afterwards."""
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    yield burner
    burner.kill()
    burner.wait(timeout=10)


def test_closed_loop_on_the_arm(quick_run, sim_host, tmp_path, busy_core, cli):
    """The BC network drives the (simulated) FR3 from its reported joints, for a few seconds,
    with one of the machine's two cores burnt: the closed loop's IK step between two ticks is
    then preempted for up to ~0.25 s of wall time about once a run, and the drawing pauses
    (robot.arm.tracking) instead of its reference jumping ahead and tripping the watchdog."""
    p = cli(
        "deploy",
        "--policy",
        str(quick_run),
        "--closed-loop",
        "--host",
        sim_host,
        "--out",
        str(tmp_path),
        "--loop-max-time-factor",
        "0.25",
        "--no-rerun",
        "--yes",
    )
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "closed loop rehearsed in simulation" in out and "policy steps" in out
    r = json.loads((tmp_path / "deploy.json").read_text())
    assert r["tip_error_mm_rms"] <= 1.0 and r["sample_rate_hz"] >= 500 and not r["errors"]
    assert r["ink_score"] > 0.1 * r["canvas_score"] > 0  # it drew part of the stroke in 2 s
    assert r["command_success_rate_min"] == 1.0 and 0 < r["stream_stall_max_s"] < 0.05
    if os.geteuid() == 0:  # CI: root may raise the priority (elsewhere: an rtprio limit)
        assert r["checks"]["scheduler"] == "SCHED_RR priority 20"
    with connect(sim_host) as franka:
        assert np.abs(franka.q - HOME).max() < 0.02 and _still(franka)


def test_a_drawing_run_deploys_in_closed_loop_with_its_pen_lift(drawing_run, sim_host, tmp_path, cli):
    """``kgrl deploy --policy DRAWING_RUN --closed-loop``: every stroke's policy drives the
    arm from its learned pen-down point, in the drawing's order, the pen lifted between
    them — rehearsed in simulation first, then on the (simulated) FR3."""
    p = cli(
        "deploy",
        "--policy",
        str(drawing_run),
        "--closed-loop",
        "--host",
        sim_host,
        "--out",
        str(tmp_path),
        "--no-rerun",
        "--yes",
    )
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert "closed loop rehearsed in simulation (2 strokes," in out
    r = json.loads((tmp_path / "deploy.json").read_text())
    assert r["n_strokes"] == 2 and not r["errors"]  # the measured pen left the paper once between
    assert r["ink_ratio"] >= 0.8 and r["tip_error_mm_rms"] <= 1.5, r
    with connect(sim_host) as franka:
        assert np.abs(franka.q - HOME).max() < 0.02 and _still(franka)


def test_closed_loop_deploy_options_are_checked(quick_run, drawing, cli):
    p = cli("deploy", str(drawing), "--policy", str(quick_run), "--closed-loop", "--host", "127.0.0.3")
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "not both" in err
    p = cli("deploy", "--policy", str(quick_run), "--host", "127.0.0.3")
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "--policy deploys closed loop" in err


def test_urdf_limits_and_bad_options(tmp_path):
    urdf = (
        '<robot name="panda">'
        + "".join(
            f'<joint name="panda_joint{k}" type="revolute"><limit lower="-{k}.5" upper="{k}.25"/></joint>'
            for k in range(1, 8)
        )
        + "</robot>"
    )
    name, lo, hi = urdf_limits(urdf)
    assert name == "panda" and lo[2] == -3.5 and hi[6] == 7.25
    with pytest.raises(RobotError, match="all seven joints"):
        urdf_limits('<robot name="x"></robot>')
    from kgrl.errors import ConfigError, RunFolderError

    with pytest.raises(ConfigError, match="speed must be in"):
        DeployConfig(speed=3)
    with pytest.raises(RunFolderError, match="not a `kgrl draw` folder"):
        Drawing.load(tmp_path)


def test_franka_sim_command_serves_until_sigterm(cli):
    """It serves on the first free loopback address (127.0.0.1, or the next one when another
    simulator serves there) and says which; the test talks to that one, not to 127.0.0.1."""
    p = cli("franka-sim")
    line = p.wait_for("franky-sim: an FR3 at ", timeout=60)
    m = re.fullmatch(r"franky-sim: an FR3 at (127\.\d+\.\d+\.\d+) \(kgrl deploy --host \1\); Ctrl-C stops it\n", line)
    assert m, line
    host = m.group(1)
    with connect(host) as franka:
        assert franka.model == "fr3"
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0 and "stopped" in out and "Traceback" not in err, p.said()
    time.sleep(0.5)
    with pytest.raises(RobotError):
        connect(host, connect_timeout=1.0)  # nothing left listening


def test_sigterm_mid_stroke_brakes_and_saves(drawing, sim_host, tmp_path, cli):
    """SIGTERM (a process manager's stop) is handled as Ctrl-C: braked, measured, said."""
    p = cli("deploy", str(drawing), "--host", sim_host, "--out", str(tmp_path), "--no-rerun", "--yes")
    p.wait_for("streaming", timeout=120)
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert "terminated (SIGTERM)" in err and "Traceback" not in err
    with connect(sim_host) as franka:
        assert _still(franka) and not franka.errors()
    r = json.loads((tmp_path / "deploy.json").read_text())
    assert r["interrupted"].startswith("terminated") and r["robot_s"] < 2.5


def test_scene_options_on_a_recorded_drawing_are_refused(drawing, cli):
    """--pen-*, --motion-*, --ik-*, --paper-*, --loop-* act on a closed-loop deploy only; a
    drawing folder keeps its own — given with one, they would be accepted and ignored."""
    p = cli("deploy", str(drawing), "--host", "127.0.0.3", "--pen-length", "0.12", "--motion-draw-speed", "0.03")
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "--pen-length, --motion-draw-speed: a recorded drawing" in err, err
    assert "Traceback" not in err
    p = cli("deploy", str(drawing), "--host", "127.0.0.3", "--style", "fourier")
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "--style: picks the network of a --policy RUN --closed-loop" in err, err


@pytest.mark.parametrize(
    "host,match",
    [
        ("", "--host '': give the robot's FCI address"),
        ("localhost:99999", "give the address alone"),
        ("rob ot", "not a host name"),
        ("::1", "--host ::1: an IPv6 address; libfranka reaches the robot over IPv4 only"),
    ],
)
def test_a_host_that_is_not_an_address_is_refused(drawing, host, match, cli):
    p = cli("deploy", str(drawing), "--host", host, "--dry-run")
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and match in err and "Traceback" not in err, err


def test_dry_run_checks_what_the_deploy_needs(drawing, tmp_path, cli):
    """A folder the real deploy would refuse (no paths.npz) is refused by --dry-run too."""
    import shutil

    copy = tmp_path / "d"
    shutil.copytree(drawing, copy)
    (copy / "paths.npz").unlink()
    p = cli("deploy", str(copy), "--host", "127.0.0.3", "--dry-run")
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "paths.npz" in err and "Traceback" not in err, err


@pytest.fixture(scope="module")
def two_strokes(task, scene, tmp_path_factory):
    """Two short pieces of the flower drawn as a drawing of two strokes (a pen lift between)."""
    from robot.jobs.drawing import draw_paths

    out = tmp_path_factory.mktemp("two_strokes")
    pts = task.standard.resample(4.0)
    draw_paths(
        [task, task], [pts[:12], pts[60:72]], out, DrawConfig(motion=QUICK, video=False, rerun=False), progress=False
    )
    return out


def test_a_drawing_of_two_strokes_deploys_with_its_pen_lift(two_strokes, sim_host, tmp_path, cli):
    """The pen lift through the real-time stream. No core is burnt here: deploying under load is
    test_closed_loop_on_the_arm's, and a burnt core made this one trip the watchdog once in CI
    (0.051 rad while the stream's own loop never stalled over 20 ms; docs/design.md, "The
    deploy under load")."""
    sim = json.loads((two_strokes / "score.json").read_text())
    assert sim["n_strokes"] == 2 and sim["travel_ink_points"] == 0
    p = cli("deploy", str(two_strokes), "--host", sim_host, "--out", str(tmp_path), "--no-rerun", "--yes")
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    r = json.loads((tmp_path / "deploy.json").read_text())
    assert r["n_strokes"] == 2  # the measured pen left the paper between the strokes, once
    assert r["ink_ratio"] >= 0.9 and r["tip_error_mm_rms"] <= 1.0, r
    assert (tmp_path / "deploy.png").is_file()


def test_the_watchdog_brakes_and_records(drawing, sim_host, tmp_path, cli):
    """A tracking error over --max-tracking-error stops the stream: braked, standing, exit 1,
    and deploy.json says why."""
    p = cli(
        "deploy",
        str(drawing),
        "--host",
        sim_host,
        "--out",
        str(tmp_path),
        "--no-rerun",
        "--yes",
        "--max-tracking-error",
        "0.0002",
    )
    out, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    assert "watchdog: tracking error" in err and "the robot was braked" in err and "Traceback" not in err
    r = json.loads((tmp_path / "deploy.json").read_text())
    assert r["interrupted"].startswith("watchdog: tracking error") and r["errors"]
    assert r["robot_s"] < 1.0  # tripped at once, not after the stroke
    with connect(sim_host) as franka:
        assert _still(franka)


def test_a_stall_of_the_stream_pauses_the_drawing_instead_of_jumping(sim_host):
    """A 0.15 s stall of the streaming loop mid-motion (joint 7 at 0.4 rad/s): the reference's
    clock pauses, so the arm resumes where it was instead of chasing a reference 0.06 rad
    ahead (which the 0.05 rad watchdog would stop)."""
    from robot.arm.tracking import Stopped, TrackingStream, end

    cfg = DeployConfig()
    stalled = []

    def reference(clock):
        if clock >= 0.3 and not stalled:  # one stall, as a preempted process makes
            stalled.append(clock)
            time.sleep(0.15)
        q = HOME.copy()
        q[6] += 0.4 * min(clock, 0.6)
        dq = np.zeros(7)
        dq[6] = 0.4 if clock < 0.6 else 0.0
        return q, dq, np.zeros(7)

    with connect(sim_host) as franka:
        stream = TrackingStream(franka, cfg, HOME)
        try:
            stream.follow(reference, 0.9)
        except Stopped as exc:  # pragma: no cover - the failure this test guards against
            pytest.fail(f"the stall tripped the stream: {exc.reason}")
        finally:
            end(franka, cfg.stop_time)
        m = stream.record()
    gap = np.diff(m["t"])[1:].argmax() + 1  # the stall (the first interval is the motion's start)
    stall = m["t"][gap + 1] - m["t"][gap]
    assert stall > 0.05 and stream.stall == pytest.approx(stall)  # robot time went on
    jump = np.abs(m["q_ref"][gap + 1] - m["q_ref"][gap]).max()
    assert jump < 0.005  # the reference resumed where it paused (it would jump 0.4 rad/s × the stall)
    assert stream.paused >= stall - cfg.max_reference_step - 1e-9  # (and the motion's start-up)
    assert m["clock"][-1] >= 0.9 - 1e-9 and m["t"][-1] > m["clock"][-1] + 0.04
    assert (
        np.abs(m["q_ref"] - m["q"]).max() < cfg.max_tracking_error
    )  # the arm coasted on the stale velocity, within the watchdog


def test_a_priority_not_permitted_is_said_and_changes_nothing(monkeypatch):
    from robot.arm.connection import realtime_priority

    def refuse(*a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    msg = realtime_priority(20)
    assert msg.startswith("normal scheduling: SCHED_RR 20 not permitted (Operation not permitted)")
    assert "realtime group" in msg and realtime_priority(0) == "normal scheduling (priority 0)"
    with pytest.raises(Exception, match="priority must be an integer in 0..99"):
        DeployConfig(priority=100)


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_RR needs root or an rtprio limit")
def test_the_priority_lasts_for_the_motion_only():
    """Inside ``realtime`` the thread and a thread it starts (franky's control thread) run at
    SCHED_RR; after it, both are back at normal scheduling — the report is not written at
    real-time priority. The heap made before is frozen for the block (the collector's full
    passes over it stalled the stream) and thawed after it."""
    import threading

    from robot.arm.connection import realtime

    seen, go, done = {}, threading.Event(), threading.Event()

    def worker():
        seen["tid"] = threading.get_native_id()
        seen["inside"] = os.sched_getscheduler(0)
        go.set()
        done.wait(10)

    import gc

    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    frozen = gc.get_freeze_count()
    kept = [[i] for i in range(1000)]  # objects made before the motion
    with realtime(20) as words:
        assert words == "SCHED_RR priority 20" and os.sched_getscheduler(0) == os.SCHED_RR
        # the heap from before is out of the collector's reach during the motion
        assert gc.get_freeze_count() >= frozen + len(kept)
        t = threading.Thread(target=worker)
        t.start()
        go.wait(10)
    try:
        assert seen["inside"] == os.SCHED_RR  # it inherited the priority
        assert os.sched_getscheduler(0) == os.SCHED_OTHER
        assert os.sched_getscheduler(seen["tid"]) == os.SCHED_OTHER  # and lost it with the block
        assert gc.get_freeze_count() == 0  # collected again afterwards
    finally:
        done.set()
        t.join()
