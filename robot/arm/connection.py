"""The connection to a Franka arm through libfranka, via franky (``pip install kgrl[franka]``).

:func:`connect` reaches the robot's FCI at ``host``, and returns a :class:`Franka`: the
franky ``Robot`` plus what the deployment checks need, read from the connected robot itself —
its model (``panda`` or ``fr3``, from the URDF the robot serves), its joint position limits
(from that URDF) and its velocity/acceleration/jerk limits (franky's per-robot values).

A TCP probe of libfranka's command port (1337) with ``connect_timeout`` runs first, so a wrong
address or a powered-off robot fails within seconds with a message, not after libfranka's own
timeouts. Every failure is a :class:`kgrl.errors.RobotError` naming the host: franky's own
exceptions (``NetworkException``, ``IncompatibleVersionException``, ...) at connect or while
reading the robot become one line saying what failed and what to check (:func:`explain`).

IPv4 only: libfranka receives the robot's 1 kHz state on a UDP socket bound to ``0.0.0.0``
(``src/network.cpp``, every release), so an IPv6 address can carry the TCP commands but never
the state; franky passes the host to libfranka unchanged, and franky-sim serves on 127.x.y.z.
An IPv6 ``--host`` is refused by name, and a host name is resolved to its IPv4 address.

:class:`SimulatedFranka` starts ``franky-sim`` (libfranka's protocol on the first free loopback
address — 127.0.0.1, or 127.0.0.2 when another simulator serves there — MuJoCo and an FR3 inside) in a child process, for tests, benchmarks and a dry run of the whole deployment
without hardware. The simulated arm is mounted ``mount_height`` above its floor: franky-sim's
FR3 carries a gripper whose fingers reach further than our pen, and would otherwise hit the
floor where the pen meets the paper.
"""

from __future__ import annotations

import functools
import os
import re
import select
import socket
import subprocess
import sys
import tempfile
import threading
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from kgrl.errors import RobotError
from robot.control.limits import JointLimits

FCI_PORT = 1337  # libfranka's command port


def _franky():
    try:
        import franky
    except ImportError:
        raise RobotError("deploying needs franky: pip install 'kgrl[franka]' (franky-control)") from None
    return franky


def check_host(host: str) -> None:
    """Refuse a ``--host`` that is not an IPv4 address or host name: empty, with a port (FCI's
    is fixed, 1337), an IPv6 address (libfranka is IPv4 only, module doc), or with characters
    no host name has."""
    import ipaddress

    if not host or not host.strip():
        raise RobotError("--host '': give the robot's FCI address (franky-sim: 127.0.0.1)")
    try:
        ip = ipaddress.ip_address(host.strip("[]").split("%")[0])
    except ValueError:
        ip = None
    if (ip is not None and ip.version == 6) or host.startswith("[") or host.count(":") > 1:
        mapped = f" ({ip.ipv4_mapped})" if ip is not None and ip.ipv4_mapped else ""
        raise RobotError(
            f"--host {host}: an IPv6 address; libfranka reaches the robot over IPv4 only (it receives "
            f"the robot's state on an IPv4 UDP socket): give its IPv4 address{mapped} (franky-sim: 127.0.0.1)"
        )
    if re.fullmatch(r"[^:]+:\d*", host):
        raise RobotError(f"--host {host}: give the address alone; libfranka always uses the FCI port {FCI_PORT}")
    if not re.fullmatch(r"[A-Za-z0-9.\-_]+", host):
        raise RobotError(f"--host {host!r}: not a host name or IPv4 address")


def resolve(host: str) -> str:
    """``host``'s IPv4 address (itself when it is one); raises :class:`RobotError` when the name
    has none."""
    check_host(host)
    try:
        infos = socket.getaddrinfo(host, FCI_PORT, socket.AF_INET, socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise RobotError(
            f"robot {host}: the name has no IPv4 address ({exc.strerror}); libfranka is IPv4 only: "
            "give the robot's address (e.g. 172.16.0.2)"
        ) from None
    return infos[0][4][0]


def probe(host: str, timeout: float = 3.0) -> str:
    """Raise :class:`RobotError` unless ``host`` accepts a TCP connection on the FCI port;
    returns the IPv4 address it answered on."""
    address = resolve(host)
    try:
        with socket.create_connection((address, FCI_PORT), timeout=timeout):
            pass
    except TimeoutError:
        raise RobotError(
            f"robot {host}: no answer on the FCI port {FCI_PORT} within {timeout:g} s "
            "(wrong address, robot off, or not on this network)"
        ) from None
    except OSError as exc:
        raise RobotError(
            f"robot {host}: cannot connect to the FCI port {FCI_PORT} ({exc.strerror or exc}); "
            "is FCI enabled in Desk and the address right?"
        ) from None
    return address


@functools.cache
def franky_exceptions() -> tuple[type[BaseException], ...]:
    """Every exception type franky defines (``franky.Exception`` and its subclasses, and the
    ones beside it: ``TorqueSignalTimeoutException``, ``DeskError``, ...); empty without franky."""
    try:
        import franky
    except ImportError:
        return ()
    found = [getattr(franky, n) for n in dir(franky) if n.endswith(("Exception", "Error"))]
    return tuple(c for c in found if isinstance(c, type) and issubclass(c, BaseException))


def explain(host: str, exc: BaseException, doing: str) -> str:
    """One line for a franky exception raised while ``doing``: what failed (libfranka's words)
    and what to check."""
    name, text = type(exc).__name__, (str(exc).strip() or type(exc).__name__)
    if name == "NetworkException" and "UDP" in text:
        hint = (
            "the robot's state does not reach this machine over UDP: is FCI active in Desk, and does "
            "the firewall let UDP from the robot in (libfranka listens on a random port)?"
        )
    elif name == "NetworkException":
        hint = "is the robot on, FCI active in Desk, and no other program connected to it?"
    elif name == "IncompatibleVersionException":
        hint = "franky's libfranka does not match the robot's system version: install the franky built for it"
    elif name == "RealtimeException":
        hint = "--realtime needs a PREEMPT_RT kernel and libfranka's realtime group; without --realtime it runs on any kernel"
    elif name == "ProtocolException":
        hint = "the robot answered what libfranka did not expect: check its system version against franky's libfranka"
    else:
        hint = "check the robot in Desk: joints unlocked, FCI active, no error"
    return f"robot {host}: {doing} failed: {text} ({name}); {hint}"


@contextmanager
def talking_to(host: str, doing: str):
    """Turn a franky exception raised inside the block into one :class:`RobotError` line
    (:func:`explain`)."""
    try:
        yield
    except franky_exceptions() as exc:
        raise RobotError(explain(host, exc, doing)) from None


def urdf_limits(urdf: str) -> tuple[str, np.ndarray, np.ndarray]:
    """``(model name, q_min (7,), q_max (7,))`` from a Franka URDF's seven arm joints."""
    m = re.search(r'<robot\s+name="([^"]+)"', urdf)
    name = m.group(1) if m else "unknown"
    lo, hi = np.full(7, np.nan), np.full(7, np.nan)
    for j in re.finditer(r'<joint\s+name="[^"]*joint(\d)"[^>]*type="revolute".*?</joint>', urdf, re.S):
        k = int(j.group(1)) - 1
        lim = re.search(r'<limit[^>]*lower="([-\d.eE+]+)"[^>]*upper="([-\d.eE+]+)"', j.group(0))
        if 0 <= k < 7 and lim:
            lo[k], hi[k] = float(lim.group(1)), float(lim.group(2))
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise RobotError(f"the robot's URDF ({name}) does not give limits for all seven joints")
    return name, lo, hi


@dataclass
class Franka:
    """A connected arm.

    Attributes:
        robot: the ``franky.Robot``.
        host: its address.
        model: ``"fr3"``, ``"panda"`` or what the robot's URDF names.
        limits: the connected robot's joint limits (rad, rad/s, rad/s², rad/s³).
    """

    robot: object
    host: str
    model: str
    limits: JointLimits

    @property
    def q(self) -> np.ndarray:
        """Measured joint positions, rad."""
        with talking_to(self.host, "reading the robot's joints"):
            return np.array(self.robot.current_joint_state.position)

    def close(self) -> None:
        """Drop the connection (libfranka serves one client at a time)."""
        import gc

        self.robot = None
        gc.collect()

    def __enter__(self) -> Franka:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def errors(self) -> list[str]:
        """The robot's current error flags (empty when it can move)."""
        with talking_to(self.host, "reading the robot's error flags"):
            if not self.robot.has_errors:
                return []
            errs = self.robot.state.current_errors
        return [str(e) for e in errs] or ["robot reports errors"]


def connect(host: str, connect_timeout: float = 3.0, realtime: bool = False, handshake_timeout: float = 15.0) -> Franka:
    """Connect to the arm at ``host`` and read its model and limits.

    Args:
        host: the robot's FCI address.
        connect_timeout: seconds the TCP probe waits.
        handshake_timeout: seconds libfranka's connection may take after the probe.
        realtime: demand a real-time kernel (libfranka's ``RealtimeConfig.Enforce``); off by
            default so a desktop kernel works — on the real arm use a PREEMPT_RT kernel and set it.
    """
    franky = _franky()
    address = probe(host, connect_timeout)
    rt = franky.RealtimeConfig.Enforce if realtime else franky.RealtimeConfig.Ignore
    box: dict = {}

    def handshake() -> None:
        try:
            box["robot"] = franky.Robot(address, realtime_config=rt)
        except Exception as exc:  # franky's NetworkException, IncompatibleVersionException, ...
            box["error"] = exc

    worker = threading.Thread(target=handshake, daemon=True)
    worker.start()
    worker.join(handshake_timeout)
    if worker.is_alive():
        raise RobotError(
            f"robot {host}: the FCI port answers but libfranka's handshake did not finish "
            f"within {handshake_timeout:g} s (is another program connected to the robot?)"
        )
    if "error" in box:
        exc = box["error"]
        if isinstance(exc, franky_exceptions()):
            raise RobotError(explain(host, exc, "libfranka's connection"))
        raise RobotError(f"robot {host}: libfranka could not connect: {exc}")
    robot = box["robot"]
    try:
        name, lo, hi = urdf_limits(robot.model_urdf)
        as_tuple = lambda v: tuple(float(x) for x in np.asarray(v, float))
        limits = JointLimits(
            q_min=as_tuple(lo),
            q_max=as_tuple(hi),
            velocity=as_tuple(robot.joint_velocity_limit.max),
            acceleration=as_tuple(robot.joint_acceleration_limit.max),
            jerk=as_tuple(robot.joint_jerk_limit.max),
        )
    except RobotError:
        raise
    except franky_exceptions() as exc:
        raise RobotError(explain(host, exc, "reading the robot's model and limits")) from None
    except Exception as exc:
        raise RobotError(f"robot {host}: cannot read the robot's model and limits: {exc}") from None
    return Franka(robot=robot, host=host, model=name, limits=limits)


def realtime_priority(priority: int) -> str:
    """Put the calling thread — the deploy's streaming loop — under ``SCHED_RR`` at ``priority``
    (1-99; 0: leave it). Threads it starts afterwards inherit the policy, franky's control
    thread (started by the first asynchronous move) among them, so call it before the motion.

    This is what libfranka's real-time setup asks of the control loop: on a busy machine a
    normal-priority process can be descheduled for a tenth of a second, and the arm runs on a
    stale torque meanwhile. It needs root or an ``rtprio`` limit (libfranka's ``realtime``
    group); without one nothing changes and the returned words say so. No real-time kernel
    is needed (unlike ``--realtime``, libfranka's ``RealtimeConfig.Enforce``).

    Returns:
        what was done, in words (for the deploy's messages and ``deploy.json``).
    """
    if priority == 0:
        return "normal scheduling (priority 0)"
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
    except OSError as exc:
        return (
            f"normal scheduling: SCHED_RR {priority} not permitted ({exc.strerror}); a busy machine can "
            "stall the stream: run as a member of libfranka's realtime group (rtprio) or free a core"
        )
    return f"SCHED_RR priority {priority}"


def _threads() -> set[int]:
    try:
        return {int(t) for t in os.listdir("/proc/self/task")}
    except OSError:  # not Linux: only the calling thread is known
        return set()


@contextmanager
def realtime(priority: int):
    """:func:`realtime_priority` for the ``with`` block only, yielding its words: on leaving,
    the calling thread and every thread started inside the block that is still alive
    (franky's control thread) return to the calling thread's scheduling from before — so
    what follows the motion (scoring, the report, the pictures) does not run at real-time
    priority and starve a busy machine. Lowering a priority is always permitted.

    The block also runs with the heap *frozen* (:func:`gc.freeze` after a collection; undone on
    leaving): the garbage collector's full passes then skip every object made before the
    motion — the rehearsal's plan, the models — and do not stall the stream (measured in
    docs/design.md, "The deploy under load")."""
    import gc

    before = _threads()
    old = os.sched_getscheduler(0), os.sched_getparam(0)
    gc.collect()
    gc.freeze()
    words = realtime_priority(priority)
    try:
        yield words
    finally:
        gc.unfreeze()
        if words.startswith("SCHED_RR"):
            for tid in [0, *sorted(_threads() - before)]:
                try:
                    os.sched_setscheduler(tid, old[0], old[1])
                except OSError:  # the thread has ended meanwhile
                    pass


_SERVER = """
import sys
import time
from franky_sim import SimulationServer
from franky_sim.mujoco_simulator import MujocoSimulator
with MujocoSimulator(enable_visualization=False) as sim:
    q0 = [float(v) for v in sys.argv[2].split(",")] if len(sys.argv) > 2 else None
    kw = {"initial_q": q0} if q0 else {}
    rm = sim.add_robot(position=(0.0, 0.0, float(sys.argv[1])), **kw)
    with SimulationServer(sim) as server:
        server.run_async()
        time.sleep(0.2)  # let the server's accept loop start
        print(rm.hostname, flush=True)
        sys.stdin.read()  # until the parent closes our stdin (or dies)
"""


class SimulatedFranka:
    """``franky-sim`` in a child process: ``with SimulatedFranka() as host: connect(host)``.

    The child serves until the context exits (stdin closed, then terminated if needed).
    Measured: franky-sim stops answering libfranka's handshake after two bare TCP
    connections in a row, so nothing here probes it; :func:`connect` probes once.
    """

    def __init__(self, mount_height: float = 0.2, initial_q=None, start_timeout: float = 30.0):
        self.mount_height, self.start_timeout = mount_height, start_timeout
        self.initial_q = None if initial_q is None else [float(v) for v in initial_q]
        self.proc: subprocess.Popen | None = None
        self.host = ""

    def __enter__(self) -> str:
        try:
            import franky_sim  # noqa: F401
        except ImportError:
            raise RobotError("the robot simulator needs franky-sim: pip install 'kgrl[franka-sim]'") from None
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self._log = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: it never fills up
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _SERVER, str(self.mount_height)]
            + ([",".join(map(repr, self.initial_q))] if self.initial_q else []),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
            env=env,
        )
        ready, _, _ = select.select([self.proc.stdout], [], [], self.start_timeout)
        line = self.proc.stdout.readline().strip() if ready else ""
        if not line:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait(timeout=10)
            self._log.seek(0)
            err = self._log.read()
            self.__exit__()
            raise RobotError(f"franky-sim did not start: {err.strip()[-500:]}")
        self.host = line
        # not probed here: franky-sim stops answering libfranka after two bare TCP probes
        return self.host

    def kill(self) -> None:
        """Kill the simulator at once, as a pulled network cable would (for tests)."""
        if self.proc is not None:
            self.proc.kill()

    def __exit__(self, *exc) -> None:
        p, self.proc = self.proc, None
        if p is None:
            return
        try:
            p.stdin.close()
            p.wait(timeout=5)
        except Exception:
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        p.stdout.close()
        self._log.close()


__all__ = [
    "realtime",
    "Franka",
    "connect",
    "probe",
    "resolve",
    "check_host",
    "explain",
    "franky_exceptions",
    "talking_to",
    "urdf_limits",
    "SimulatedFranka",
    "FCI_PORT",
    "realtime_priority",
]
