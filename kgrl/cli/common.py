"""Pieces every subcommand shares: the standard-trajectory options and the task they build."""

from __future__ import annotations

import argparse
from pathlib import Path

from kgrl.config import PREFIXES, add_dataclass_args, dataclass_from_args


def _int_at_least(low: int, high: int | None = None):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {v}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"must be <= {high:,}, got {v}")
        return v

    parse.__name__ = f"integer >= {low}"
    return parse


nonneg_int = _int_at_least(0)
"""argparse type: an integer >= 0."""
int_between = _int_at_least
"""``int_between(low, high)``: an argparse type of an integer in ``low .. high``."""
seed_int = _int_at_least(0, 2**32 - 1)
"""argparse type: a seed, 0 .. 2**32 - 1 (numpy's legacy seeding, which SB3 uses, takes 32 bits)."""
positive_int = _int_at_least(1)
"""argparse type: an integer >= 1 (counts, steps, frame rates)."""


def a_path(text: str) -> Path:
    """argparse type of every path option: ``Path(text)``, but ``''`` is refused (``Path('')``
    is the current folder: a mistyped variable would quietly read or write there)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; name a file or folder")
    return Path(text)


def out_folder(text: str) -> Path:
    """argparse type of ``--out``: a folder, or a path where one can be made (not a file)."""
    p = a_path(text)
    try:
        if p.exists() and not p.is_dir():
            raise argparse.ArgumentTypeError(f"{p} is a file, not a folder")
        for parent in p.absolute().parents:
            if parent.exists():
                if not parent.is_dir():
                    raise argparse.ArgumentTypeError(f"{parent} is a file, so {p} cannot be a folder")
                break
    except OSError as exc:  # a name too long, a symlink loop, ...
        raise argparse.ArgumentTypeError(f"{p}: {exc.strerror or exc}") from None
    return p


def task_parent() -> argparse.ArgumentParser:
    """Options of the task (``--standard``, ``--closed``, ``--task-*``), shared by subcommands."""
    from kgrl.task import TaskConfig

    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("standard trajectory")
    g.add_argument(
        "--standard",
        default=None,
        help="the stroke to draw: a suite shape (`kgrl shapes` lists them) or a "
        "CSV/NPZ polyline (demo file format); default: the flower",
    )
    g.add_argument(
        "--closed",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="whether --standard is a closed stroke (default: inferred)",
    )
    add_dataclass_args(p, TaskConfig, prefix=PREFIXES["task"])
    return p


def build_task(args):
    """The :class:`kgrl.task.Task` the parsed options describe."""
    from kgrl.task import StandardTrajectory, Task, TaskConfig
    from kgrl.task.shapes import standard

    cfg = dataclass_from_args(TaskConfig, args, prefix=PREFIXES["task"])
    given = getattr(args, "standard", None)
    std = standard(given, cfg, args.closed) if given is not None else StandardTrajectory.flower()
    return Task(cfg, std)


__all__ = ["task_parent", "build_task", "int_between", "nonneg_int", "positive_int", "seed_int", "out_folder"]
