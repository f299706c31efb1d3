import contextlib
import io
import queue
import subprocess
import threading

import numpy as np
import pytest

from kgrl.task import Task


@pytest.fixture(scope="session")
def task() -> Task:
    return Task()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def scene():
    """The compiled drawing scene (needs the Panda: KGRL_MENAGERIE_PATH or robot_descriptions)."""
    from kgrl.errors import RobotError
    from robot.scene.build import build_scene
    from robot.scene.model import find_panda_dir

    try:
        find_panda_dir()
    except RobotError as exc:  # CI sets KGRL_MENAGERIE_PATH, so these tests run there
        pytest.skip(f"Panda model not available: {exc}")
    return build_scene()


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory, scene):
    """A `kgrl train --quick` flower run (guided RL + fourier BC, ~6 s): a policy that draws."""
    from kgrl.cli import main

    out = tmp_path_factory.mktemp("quick_run") / "run"
    assert main(["train", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


TWO_STROKES = (
    '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 80">'
    '<path id="wave" d="M 10 60 C 30 20 50 100 90 50"/>'
    '<circle id="dot" cx="50" cy="20" r="10"/></svg>'
)
"""A drawing of two strokes: an open wave and a closed circle above it."""


@pytest.fixture(scope="session")
def drawing_run(tmp_path_factory):
    """A `kgrl train --drawing two.svg --quick` drawing run (two strokes learned two at a time)."""
    from kgrl.cli import main

    d = tmp_path_factory.mktemp("drawing_run")
    (d / "two.svg").write_text(TWO_STROKES)
    out = d / "run"
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        assert main(["train", "--drawing", str(d / "two.svg"), "--quick", "--out", str(out), "--no-progress"]) == 0
    (d / "train_stdout.txt").write_text(said.getvalue())  # what the user read
    return out


class Child:
    """A child process whose stdout and stderr are read line by line by two threads, so that
    every read a test makes has a timeout (a pipe's ``read`` blocks for as long as the child
    lives) and a failure can show what the child wrote so far.

    Made by the :func:`spawn` fixture, which stops it after the test.
    """

    def __init__(self, args: list[str], **kw):
        self.args = args
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
        self.out, self.err = [], []  # every line read so far
        self._lines = queue.Queue()  # stdout's lines, then None at its end
        self._readers = [
            threading.Thread(target=self._read, args=(self.proc.stdout, self.out, self._lines), daemon=True),
            threading.Thread(target=self._read, args=(self.proc.stderr, self.err, None), daemon=True),
        ]
        for r in self._readers:
            r.start()

    @staticmethod
    def _read(pipe, seen: list, lines) -> None:
        for line in pipe:
            seen.append(line)
            if lines is not None:
                lines.put(line)
        if lines is not None:
            lines.put(None)

    @property
    def returncode(self):
        return self.proc.returncode

    def poll(self):
        return self.proc.poll()

    def send_signal(self, sig) -> None:
        self.proc.send_signal(sig)

    def said(self) -> str:
        """What the child wrote so far (its command, stdout, stderr), for a failure message."""
        return f"{' '.join(self.args)}\nstdout: {''.join(self.out)}\nstderr: {''.join(self.err)}"

    def _next(self, timeout: float) -> str | None:
        """The next line of stdout, '' once it ended, None when none came within ``timeout`` s."""
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            return None
        if line is None:
            self._lines.put(None)  # stays at its end
            return ""
        return line

    def readline(self, timeout: float) -> str:
        """The next line of stdout ('' once it ended); the test fails after ``timeout`` s."""
        line = self._next(timeout)
        if line is None:
            self.stop()
            pytest.fail(f"no line from the child within {timeout:g} s; {self.said()}")
        return line

    def wait_for(self, prefix: str, timeout: float) -> str:
        """Read stdout until a line starts with ``prefix`` and return it; the test fails when
        none does within ``timeout`` s in all, or stdout ends first."""
        import time

        end = time.monotonic() + timeout
        while True:
            line = self._next(max(end - time.monotonic(), 0.0))
            if line is None:
                self.stop()
                pytest.fail(f"no line starting {prefix!r} from the child within {timeout:g} s; {self.said()}")
            if line.startswith(prefix):
                return line
            if not line:
                self.stop()
                pytest.fail(f"the child ended without a line starting {prefix!r}; {self.said()}")

    def communicate(self, timeout: float) -> tuple[str, str]:
        """Wait for the child to end (the test fails after ``timeout`` s, the child killed);
        returns everything it wrote ``(stdout, stderr)``."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            pytest.fail(f"the child did not end within {timeout:g} s; {self.said()}")
        for r in self._readers:
            r.join(timeout=10)
        return "".join(self.out), "".join(self.err)

    def stop(self) -> None:
        """Kill the child if it still runs, and reap it."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)
        for r in self._readers:
            r.join(timeout=10)


@pytest.fixture
def spawn():
    """``spawn(args, **popen_kw) -> Child``: start a child process with piped, text stdout and
    stderr; every child still running after the test is killed."""
    children = []

    def start(args, **kw) -> Child:
        children.append(Child(list(map(str, args)), **kw))
        return children[-1]

    yield start
    for c in children:
        c.stop()


@pytest.fixture
def no_disk_space(monkeypatch):
    """``enable()``: every new file's write fails as on a full disk (ENOSPC)."""
    import errno
    import os

    real = os.fdopen

    class Full:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.f.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    class Switch:
        def enable(self):
            monkeypatch.setattr(os, "fdopen", lambda fd, mode="r", *a, **k: Full(real(fd, mode, *a, **k)))

        def disable(self):
            monkeypatch.setattr(os, "fdopen", real)

    return Switch()
