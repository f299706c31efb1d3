"""The ``kgrl`` command. ``kgrl --help`` lists the subcommands; each has its own ``--help``.

Subcommands of other packages plug in through the entry-point group ``kgrl.commands``: each
entry is a ``register(subparsers, task_parent)`` function (``robot.commands.cli:register`` adds
``draw`` and ``demo``), so :mod:`kgrl` itself never imports :mod:`robot`.
"""

from __future__ import annotations

import argparse
import os
import sys

# small torch networks run fastest on one thread here (OpenMP overhead); a user may override
os.environ.setdefault("OMP_NUM_THREADS", "1")

from kgrl.cli.common import build_task, task_parent
from kgrl.errors import KgrlError
from kgrl.messages import printed

ENTRY_POINT_GROUP = "kgrl.commands"
RESUME_HINTS = {
    "train": "the run resumes {where}: `kgrl train --resume --out {out}`",
    "demo": "the learning run keeps its last completed iteration: run `kgrl demo --out {out}` again to resume",
    "experiments": "finished runs are kept: run the same `kgrl experiments --out {out}` again to resume",
}
"""One line printed on Ctrl-C, saying how to pick the work up again."""


def plugins() -> list:
    """``register`` functions declared by installed packages in :data:`ENTRY_POINT_GROUP`."""
    from importlib.metadata import entry_points

    out = []
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            out.append(ep.load())
        except Exception as exc:  # a broken plugin must not take the whole command down
            print(f"kgrl: warning: cannot load subcommands {ep.name!r} ({ep.value}): {exc}", file=sys.stderr)
    return out


def make_parser(extra=None) -> argparse.ArgumentParser:
    """The parser; ``extra`` (default: the installed :func:`plugins`) adds subcommands."""
    from kgrl import __version__
    from kgrl.cli import experiments, knowledge, record, task, train

    parser = argparse.ArgumentParser(
        prog="kgrl",
        description="Human-skill-knowledge guided trajectory RL "
        "(demos -> knowledge -> sampled RL -> BC) and a Franka Panda that draws it.",
    )
    parser.add_argument("--version", action="version", version=f"kgrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    parent = task_parent()
    for register in [
        task.register,
        knowledge.register,
        train.register,
        experiments.register,
        record.register,
        *(plugins() if extra is None else extra),
    ]:
        register(sub, parent)
    from kgrl import config

    for name, p in sub.choices.items():
        hidden = sum(a.help == argparse.SUPPRESS for a in p._actions)
        if hidden and not config.SHOW_ALL:
            p.epilog = (
                f"{hidden} more options (every field of the configs above) are accepted: "
                f"`kgrl {name} --help-all` lists them"
            )
    return parser


BUILTIN = ("env", "demos", "shapes", "knowledge", "train", "experiments", "record")
"""kgrl's own subcommands: running one of them does not load the plug-ins (mujoco, mink)."""


def main(argv: list[str] | None = None, extra=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--help-all" in argv:  # every option of every config in the help
        from kgrl import config

        config.SHOW_ALL = True
        argv = ["--help" if a == "--help-all" else a for a in argv]
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        from kgrl.cli.run_options import renamed

        renamed(argv)  # an option of an older kgrl: by its new name
    except KgrlError as exc:
        print(f"kgrl {command or ''}: error: {exc}".replace("  ", " "), file=sys.stderr)
        return 2
    if extra is None and command in BUILTIN:
        extra = []
    try:
        parser = make_parser(extra)
        args = parser.parse_args(argv)
    finally:
        from kgrl import config

        config.SHOW_ALL = False
    _terminate_as_interrupt()
    try:
        from kgrl.learn.threads import cores

        cores()  # a bad KGRL_CORES is refused now, not after the learning
        with printed():  # the library's messages (kgrl.messages), as plain lines
            return int(args.func(args) or 0)
    except KgrlError as exc:
        print(f"kgrl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system said no: full disk, permission, name too long
        import errno

        where = exc.filename or getattr(args, "out", None) or ""
        print(
            f"kgrl {args.command}: error: {where}: {exc.strerror or exc}"
            + (
                " (free some space and run the command again; finished files are kept)"
                if exc.errno == errno.ENOSPC
                else ""
            ),
            file=sys.stderr,
        )
        return 1 if exc.errno == errno.ENOSPC else 2
    except KeyboardInterrupt as exc:
        out = getattr(args, "out", None)
        own = getattr(args, "resume_hint", None)  # a command may say its own (a drawing of several strokes)
        hint = own() if own else RESUME_HINTS.get(args.command, "").format(out=out, where=_resume_point(out))
        what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"kgrl {args.command}: {what}" + (f"; {hint}" if hint else ""), file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130


class Terminated(KeyboardInterrupt):
    """SIGTERM (what a process manager sends), handled as Ctrl-C is: the run keeps its resume
    point, a deploy brakes the robot and saves what it measured."""


def _terminate_as_interrupt() -> None:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends it at once
        raise Terminated()

    signal.signal(signal.SIGTERM, handler)


def _resume_point(out) -> str:
    """Where ``kgrl train --resume`` will pick up a run folder: after iteration N of its
    ``state.npz``, or from the start."""
    import json
    from pathlib import Path

    import numpy as np

    f = Path(out or ".") / "state.npz"
    try:
        with np.load(f, allow_pickle=False) as d:
            it = json.loads(str(d["meta"]))["iteration"]
        return f"after iteration {int(it)}"
    except Exception:  # no state yet, or unreadable: resume starts the RL over
        return "from the start of its RL"


def console() -> None:
    """The ``kgrl`` console script: :func:`main`, then a fast exit — the interpreter's
    teardown of torch and numba takes ~0.6 s and has nothing to save. (A normal exit when
    Ray was started, so that its shutdown hook stops the cluster.)"""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if "multiprocessing" in sys.modules:  # os._exit skips the clean-up that ends children
        for child in sys.modules["multiprocessing"].active_children():
            child.kill()
            child.join(5)
    if "ray" in sys.modules:
        sys.exit(code)
    os._exit(code)


__all__ = ["main", "console", "make_parser", "plugins", "build_task", "task_parent", "ENTRY_POINT_GROUP"]
