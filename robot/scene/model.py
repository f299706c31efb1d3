"""Finding MuJoCo Menagerie's Franka Emika Panda (never copied into this repository).

Resolution order:

1. ``KGRL_MENAGERIE_PATH`` — a folder that contains ``franka_emika_panda/``;
2. ``robot_descriptions`` (``pip install robot_descriptions``): its ``panda_mj_description``
   clones menagerie into a cache on first use (needs internet once);
3. otherwise :class:`kgrl.errors.RobotError` naming both.
"""

from __future__ import annotations

import os
from pathlib import Path

from kgrl.errors import RobotError

ENV_VAR = "KGRL_MENAGERIE_PATH"
MODEL_DIR = "franka_emika_panda"


def find_panda_dir() -> Path:
    """The folder holding menagerie's ``panda_nohand.xml`` and ``assets/``."""
    env = os.environ.get(ENV_VAR)
    if env:
        d = Path(env).expanduser() / MODEL_DIR
        if not (d / "panda_nohand.xml").exists():
            raise RobotError(
                f"{ENV_VAR}={env}: expected {d}/panda_nohand.xml (a folder holding menagerie's {MODEL_DIR}/)"
            )
        return d
    try:
        from robot_descriptions import (
            panda_mj_description,  # clones menagerie on first use
        )
    except Exception as exc:  # ImportError, or the clone failing without internet
        raise RobotError(
            "cannot find the Franka Panda model: set KGRL_MENAGERIE_PATH to a folder holding "
            f"MuJoCo Menagerie's {MODEL_DIR}/, or install robot_descriptions "
            f"(pip install robot_descriptions) on a machine with internet ({exc})"
        ) from None
    d = Path(panda_mj_description.PACKAGE_PATH)
    if not (d / "panda_nohand.xml").exists():
        raise RobotError(f"robot_descriptions gave {d}, which has no panda_nohand.xml")
    return d


def panda_xml() -> Path:
    """Path of menagerie's ``panda_nohand.xml``."""
    return find_panda_dir() / "panda_nohand.xml"
