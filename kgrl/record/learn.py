"""Learning a recorded drawing from its page: ``kgrl record --drawing ... --learn RUN``.

Once the demonstrations are recorded, the page offers *Learn and draw it*. The server then
runs ``kgrl demo --from OUT --out RUN --no-video`` (learn every stroke, draw the drawing with
the simulated arm) as a child process; the page shows the child's lines as they come and,
when it is done, ``RUN/draw/drawing.png``; the terminal shows the same lines.

Why a child process running the command, not a function in a thread: the learning uses both
cores through its own pool, so the server's thread stays free to answer the page; and it is
exactly the command a user would type — its checks, its resume hint, its exit codes — with
``kgrl/`` never importing ``robot/``.

Each press learns into a folder of its own (``RUN``, then ``RUN-2``, ...; never one that
exists): nothing learned before is overwritten, and a recording changed since the last press
(a take added or discarded) is learned anew rather than refused as a changed drawing. While
the child runs, the session refuses new takes, undo and discard (the child is reading the
folder). Stopping the server stops the child and its workers (SIGTERM to its process group).
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import threading
from collections import deque
from pathlib import Path

from kgrl.errors import ConfigError

SHOWN_LINES = 40
"""The child's last lines the page shows (the terminal gets every one)."""
PICTURE = Path("draw") / "drawing.png"
"""Where ``kgrl demo --from`` writes the picture of the drawing, in its ``--out``."""


class Learner:
    """``kgrl demo --from recording`` in a child process, started from the page.

    Args:
        recording: the recording's folder (``kgrl record --out``).
        run: where the first learn goes; later ones go to ``run-2``, ``run-3``, ...
        extra: more ``kgrl demo`` options (the command passes ``--no-video``; tests a small
            config).
    """

    def __init__(self, recording: str | Path, run: str | Path, extra: tuple[str, ...] = ("--no-video",)):
        self.recording, self.base, self.extra = Path(recording), Path(run), tuple(extra)
        self.run: Path | None = None
        self.proc: subprocess.Popen | None = None
        self.lines: deque[str] = deque(maxlen=SHOWN_LINES)
        self.code: int | None = None
        self.reader: threading.Thread | None = None
        self.lock = threading.Lock()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.code is None

    def command(self, run: Path) -> list[str]:
        """The ``kgrl demo`` words this learner runs into ``run``."""
        return ["kgrl", "demo", "--from", str(self.recording), "--out", str(run), "--no-progress", *self.extra]

    def next_run(self) -> Path:
        """``base``, else ``base-2``, ``base-3``, ...: the first that does not exist."""
        k, run = 1, self.base
        while run.exists():
            k += 1
            run = self.base.with_name(f"{self.base.name}-{k}")
        return run

    def start(self) -> str:
        """Start learning; returns the terminal's line. Refused while a learn runs."""
        with self.lock:
            if self.running:
                raise ConfigError(f"the drawing is already being learned into {self.run}: wait until it is done")
            run = self.next_run()
            words = self.command(run)
            env = {**os.environ, "PYTHONUNBUFFERED": "1"}
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "kgrl", *words[1:]],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                text=True,
                errors="replace",
                env=env,
                start_new_session=True,  # its own group: stopped with its workers, never by the terminal alone
            )
            self.run, self.code = run, None
            self.lines.clear()
            self.lines.append("$ " + shlex.join(words))
            self.reader = threading.Thread(target=self._read, args=(self.proc,), name="kgrl learn", daemon=True)
            self.reader.start()
        return f"learning the drawing: {shlex.join(words)}"

    def _read(self, proc: subprocess.Popen) -> None:
        """The child's lines to the page and the terminal, then its exit code."""
        for line in proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            print(f"  {line}", flush=True)
        code = proc.wait()
        self.lines.append(f"(kgrl demo ended with exit code {code})" if code else "(done)")
        self.code = code

    def state(self) -> dict:
        """What the page shows of the learning."""
        picture = self.run is not None and self.code == 0 and (self.run / PICTURE).is_file()
        return {
            "run": str(self.run) if self.run is not None else None,
            "next": str(self.next_run()) if not self.running else None,
            "running": self.running,
            "code": self.code,
            "lines": list(self.lines),
            "picture": picture,
            "deploy": f"kgrl deploy {self.run / 'draw'} --host ROBOT" if picture else None,
        }

    def picture(self) -> bytes:
        """The learned drawing's picture (``RUN/draw/drawing.png``) once a learn has finished."""
        if self.run is None or self.code != 0:
            raise FileNotFoundError("no learned drawing yet")
        return (self.run / PICTURE).read_bytes()

    def stop(self, grace: float = 10.0) -> None:
        """Stop a running learn: SIGTERM to its process group (``kgrl demo`` stops its strokes,
        keeping those finished), up to ``grace`` seconds, then SIGKILL."""
        proc = self.proc
        if proc is None:
            return
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(grace)
            except ProcessLookupError:
                pass
            except subprocess.TimeoutExpired:
                pass
        _end_group(proc, 5.0)
        self._join()

    def _join(self) -> None:
        if self.reader is not None:
            self.reader.join(5)


def _end_group(proc: subprocess.Popen, wait: float) -> None:
    """Every process of ``proc``'s group ended: its pool's workers and multiprocessing's
    resource tracker (which ignores SIGTERM and ends once its users have) get ``wait``
    seconds after ``proc`` has ended, then SIGKILL; at most 5 s more are spent on them."""
    import time

    now = time.monotonic()
    kill_at = now + (wait if proc.poll() is not None else 0.0)
    give_up = kill_at + 5.0
    while time.monotonic() < give_up:
        try:
            os.killpg(proc.pid, signal.SIGKILL if time.monotonic() >= kill_at else 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
        proc.poll()  # reaps the child itself


__all__ = ["Learner", "PICTURE", "SHOWN_LINES"]
