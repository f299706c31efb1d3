"""Helpers that let a run use the machine's second core: an import on a thread while numpy
and numba work, and a forked child for the figures (:func:`in_background`)."""

from __future__ import annotations

import os
import sys

from kgrl.errors import RunFolderError


def import_in_background(name: str):
    """Start importing module ``name`` on a thread; returns a function that waits for it and
    returns the module (re-raising the import's error, if any). The import runs while this
    thread is in GIL-free numpy/numba work (knowledge extraction, RL), so it costs little."""
    import importlib
    import threading

    box: dict = {}

    def work():
        try:
            box["module"] = importlib.import_module(name)
        except BaseException as exc:  # handed to the caller
            box["error"] = exc

    thread = threading.Thread(target=work, name=f"import {name}", daemon=True)
    thread.start()

    def wait():
        thread.join()
        if "error" in box:
            raise box["error"]
        return box["module"]

    return wait


def error_info(exc: BaseException) -> dict:
    """What a child process sends its parent of the error it ended with: plain data (any
    error can be sent), and enough to raise the same kind — an ``OSError``'s errno and file."""
    is_os = isinstance(exc, OSError)
    return {
        "error": f"{type(exc).__name__}: {exc}",
        "error_type": type(exc).__name__,
        "errno": exc.errno if is_os else None,
        "filename": str(exc.filename) if is_os and exc.filename is not None else None,
    }


def _child_error(info: dict, exitcode: int) -> Exception:
    """The error of a child that ended with ``info`` (:func:`error_info`, or {} if it sent
    none): a full disk stays a full disk (exit 1), anything else names what failed."""
    if info.get("errno") is not None:
        return OSError(info["errno"], os.strerror(info["errno"]), info.get("filename"))
    why = info.get("error") or f"exit code {exitcode}"
    return RunFolderError(f"drawing the figures failed ({why}); the run's numbers are in metrics.json")


STOP_SIGNALS = {2, 15}
"""SIGINT and SIGTERM: the signals that stop a command (held back while it forks)."""


def in_background(fn):
    """Run ``fn(receive)`` in a forked child process — another core, no shared GIL — and
    return ``finish(payload)``: it hands ``payload`` to the child (what ``receive()`` returns
    there) and waits for the child to end. Inline, all of it at ``finish``, where forking is
    not safe: no ``fork`` on the platform, or other threads alive in this process (e.g.
    inside a Ray worker)."""
    import multiprocessing as mp
    import threading

    if "fork" not in mp.get_all_start_methods() or threading.active_count() > 1:
        return lambda payload: fn(lambda: payload)

    fork = mp.get_context("fork")
    ours, theirs = fork.Pipe()

    def child():
        import signal

        # the command's Ctrl-C / SIGTERM are the parent's to handle; it ends this child
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        try:
            fn(theirs.recv)
        except BaseException as exc:  # to the parent, which raises it: one line, not a child's traceback
            try:
                theirs.send(error_info(exc))
            except Exception:
                print(f"kgrl: drawing the figures failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            os._exit(1)

    import signal

    proc = fork.Process(target=child, daemon=True)
    # a signal during the fork would be raised inside the fork's own hooks, and lost there:
    # held back until the child exists, then raised here
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        proc.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def finish(payload):
        try:
            ours.send(payload)
        except (BrokenPipeError, EOFError, OSError):  # the child failed before reading it
            pass
        try:
            proc.join()
        except BaseException:  # interrupted while waiting: the child goes too
            proc.kill()
            proc.join(5)
            raise
        if proc.exitcode != 0:
            raise _child_error(ours.recv() if ours.poll() else {}, proc.exitcode)

    return finish


__all__ = ["import_in_background", "in_background", "error_info", "STOP_SIGNALS"]
