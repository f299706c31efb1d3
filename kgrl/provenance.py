"""Where a result came from: kgrl's version and git commit, key package versions, the command
line and a timestamp — recorded in every run folder, ``score.json`` and suite ``metrics.json``."""

from __future__ import annotations

import datetime
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = (
    "numpy",
    "scipy",
    "torch",
    "gymnasium",
    "stable-baselines3",
    "mujoco",
    "mink",
    "rerun-sdk",
    "cma",
    "franky-control",
    "franky-sim",
)
"""Distributions whose versions are recorded (absent ones are left out)."""


def git_commit(path: str | Path | None = None) -> dict | None:
    """``{"commit": sha, "dirty": bool}`` of the git checkout holding ``path`` (default: this
    package's source), or None when it is not a checkout or git is missing."""
    path = Path(path or Path(__file__).resolve().parent)
    try:
        sha = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if sha.returncode != 0:
            return None
        st = subprocess.run(
            ["git", "-C", str(path), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        return {"commit": sha.stdout.strip(), "dirty": bool(st.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return None


def package_versions(names=PACKAGES) -> dict[str, str]:
    out = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            pass
    return out


def provenance(argv: list[str] | None = None) -> dict:
    """Plain-data record of this process: version, commit, packages, command, time."""
    from kgrl import __version__

    return {
        "kgrl_version": __version__,
        "git": git_commit(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": package_versions(),
        "command": list(sys.argv if argv is None else argv),
        "timestamp": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


__all__ = ["provenance", "git_commit", "package_versions", "PACKAGES"]
