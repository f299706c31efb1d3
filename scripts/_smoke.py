"""What ``--smoke`` means for every script here: seconds, not minutes.

A smoke run is the smallest configuration that still goes through the script's whole code
path — a 2-iteration run instead of 100, one trial instead of ten — so a benchmark that no
longer runs (an option renamed, a command that now asks before it moves a robot) fails CI
instead of rotting unseen. Its figures mean nothing; its outputs are where CI looks for them:
``NAME.json`` (the script's result) and the folder ``NAME/`` (what it ran) in the current
folder, unless ``--json`` / ``--out`` name others. ``tests/test_scripts.py`` runs every
``scripts/*.py --smoke`` this way. The full (paper-scale) modes are untouched by it.

Not a benchmark itself (the leading ``_``: the test skips it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

TINY_RUN = (
    "--rl-iterations",
    "2",
    "--rl-n-cone",
    "2",
    "--rl-n-local",
    "1",
    "--bc-epochs",
    "20",
    "--eval-n-starts",
    "20",
    "--bc-styles",
    "fourier",
    "--no-bc-repair",
    "--bc-threads",
    "1",
)
"""``kgrl train`` options of the smallest run that still learns and clones a policy end to end
(2 RL iterations, 20 BC epochs fitted once on one thread, 20 evaluation starts)."""


QUICK_MOVES = (
    "--motion-travel-speed",
    "0.4",
    "--motion-down-time",
    "0.3",
    "--motion-settle-time",
    "0.1",
    "--motion-lift-wait",
    "0.3",
)
"""``kgrl draw`` / ``demo`` options of quick moves to and from the paper (a shorter drawing to
simulate, render and deploy)."""


def add_smoke(ap: argparse.ArgumentParser) -> None:
    """The ``--smoke`` option (module doc)."""
    ap.add_argument(
        "--smoke",
        action="store_true",
        help="seconds: the smallest run through the whole script (its figures mean nothing), "
        "writing NAME.json and NAME/ in the current folder; what CI runs",
    )


def outputs(args: argparse.Namespace, name: str) -> None:
    """With ``--smoke``, default ``args.json`` to ``./NAME.json`` and ``args.out`` (if the script
    has one) to ``./NAME``."""
    if not args.smoke:
        return
    if getattr(args, "json", None) is None:
        args.json = Path(f"{name}.json")
    if hasattr(args, "out") and args.out is None:
        args.out = Path(name)


def sizes(args: argparse.Namespace, **full_and_smoke: tuple) -> None:
    """Fill each size option the user did not give (``None``) with its full value, or its smoke
    value under ``--smoke``: ``sizes(args, trials=(10, 1))``. A value given on the command line
    is kept either way."""
    for name, (full, smoke) in full_and_smoke.items():
        if getattr(args, name) is None:
            setattr(args, name, smoke if args.smoke else full)


def _plain(v):
    """JSON for what a result holds besides dicts, lists, numbers and strings."""
    if hasattr(v, "item"):  # a numpy scalar
        return v.item()
    if hasattr(v, "tolist"):  # a numpy array
        return v.tolist()
    return str(v)  # a path


def write(path, result) -> None:
    """Write ``result`` as JSON to ``path`` (nothing when ``path`` is None)."""
    if path is not None:
        Path(path).write_text(json.dumps(result, indent=1, default=_plain))
