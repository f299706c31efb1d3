"""What the library says while it works: standard :mod:`logging`, never ``print``.

Library functions (:func:`kgrl.experiments.training.train`,
:func:`kgrl.experiments.drawing.learn_drawing`, :func:`kgrl.experiments.suite.run_suite`)
report progress lines — the state a run chose, a resume, how many runs a suite starts —
through their module's logger (``logging.getLogger(__name__)``, children of ``"kgrl"``) at
level INFO.

Why standard logging and not a callback parameter: it is the hook a Python user already
knows — silent in a library by default (no handler: INFO is dropped), heard with
``logging.basicConfig(level=logging.INFO)`` or a handler of one's own, captured in tests by
pytest's ``caplog`` — and nothing has to be passed down through every call.

The ``kgrl`` command installs :func:`printed` for the length of a command: every message is
printed as it is, one plain line on standard output; warnings (demonstrations unlike the
stroke, a read-only package folder) go to standard error as ``kgrl: warning: ...``.
"""

from __future__ import annotations

import logging
import sys
from contextlib import contextmanager

LOGGER = "kgrl"
"""The package's logger; every module's logger is a child of it."""


class PrintHandler(logging.Handler):
    """Prints each message as it is to the ``sys.stdout`` of the moment (so that a
    redirected or captured standard output gets it); a warning or worse goes to
    ``sys.stderr`` as ``kgrl: warning: MESSAGE``, apart from the command's own output."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            if record.levelno >= logging.WARNING:
                print(f"kgrl: warning: {self.format(record)}", file=sys.stderr)
            else:
                print(self.format(record))
        except Exception:  # logging's rule: a handler never raises
            self.handleError(record)


@contextmanager
def printed(level: int = logging.INFO):
    """The package's messages of ``level`` and above printed plainly to standard output
    within the block (the ``kgrl`` command's terminal output)."""
    logger = logging.getLogger(LOGGER)
    handler, was = PrintHandler(), logger.level
    logger.addHandler(handler)
    logger.setLevel(level)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(was)


@contextmanager
def quiet(name: str):
    """The INFO messages of logger ``name`` (and its children) dropped within the block: a
    run inside a suite job says nothing of its own, as when it runs in a worker."""
    logger = logging.getLogger(name)
    was = logger.level
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(was)


__all__ = ["LOGGER", "PrintHandler", "printed", "quiet"]
