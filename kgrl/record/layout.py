"""The folder of a drawing's recording: its kind, its stroke folders' names, the checks of an
``--out`` before recording into it and of a recording before learning from it (the layout is
:mod:`kgrl.record.drawing`'s)."""

from __future__ import annotations

import re
from pathlib import Path

from kgrl.errors import ConfigError, DemoFileError
from kgrl.task.drawing import Stroke, read_stroke_folder, safe_name

KIND = "drawing"
"""``record.json``'s ``kind`` of a drawing's recording."""


def stroke_folder(index: int, name: str) -> str:
    """``NN_name``: the file stem of template stroke ``index`` and its demonstrations' folder
    (a leading ``NN_`` of ``name`` — a template read from a recording — is not repeated)."""
    return f"{index:02d}_{safe_name(re.sub(r'^[0-9]{2}_', '', name))}"


def check_out_folder(out: Path, append: bool) -> list[Stroke] | None:
    """Refuse an ``--out`` that holds something else, or takes without ``append``; the
    template already in it (read as ``kgrl train --drawing`` reads it), or None."""
    from kgrl.io import read_json

    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder")
    if not out.exists():
        return None
    meta = read_json(out / "record.json") if (out / "record.json").exists() else None
    if (meta is not None and meta.get("kind") != KIND) or list(out.glob("demo_*.csv")):
        raise ConfigError(
            f"--out {out}: holds the demonstrations of a single stroke (kgrl record --standard); "
            "choose another folder for a drawing"
        )
    csvs = sorted(out.glob("*.csv"))
    if meta is None:
        if csvs:
            raise ConfigError(
                f"--out {out}: already holds CSV files ({', '.join(f.name for f in csvs[:3])}) that are no "
                "recording (kgrl train --drawing would read them as strokes); choose an empty or new folder"
            )
        return None
    kept = list((out / "takes").glob("take_*.json"))
    if kept and not append:
        raise ConfigError(
            f"--out {out}: already holds {len(kept)} demonstration(s) of a drawing; "
            "pass --append to add to them, or choose another folder"
        )
    return read_stroke_folder(out, _task(meta)) if csvs else None


def _task(meta: dict):
    from kgrl.task import TaskConfig

    w, h = (meta.get("canvas") or [600.0, 500.0])[:2]
    return TaskConfig(width=float(w), height=float(h))


def recording_demos(spec) -> Path | None:
    """``spec`` itself when it names the folder of a drawing recorded by ``kgrl record
    --drawing`` (a ``record.json`` of kind ``drawing``): the folder holds both the template's
    strokes and their demonstrations, so ``kgrl train --drawing DIR`` reads its demonstrations
    from ``DIR``; else None.

    Raises:
        DemoFileError: the recording is incomplete — a stroke folder missing, empty, or with
            fewer or more demonstrations than the others — in one line naming the folder.
    """
    from kgrl.io import read_json

    p = Path(str(spec))
    if not (p.is_dir() and (p / "record.json").is_file()):
        return None
    meta = read_json(p / "record.json")
    if meta.get("kind") != KIND:
        return None
    counts = {}
    for f in sorted(p.glob("*.csv")):
        d = p / f.stem
        counts[f.stem] = len(list(d.glob("demo_*.csv"))) if d.is_dir() else 0
    if not counts:
        raise DemoFileError(f"--drawing {p}: a drawing's recording without its template (no NN_name.csv)")
    most = max(counts.values())
    for name, k in counts.items():
        if k < most or k == 0:
            others = ", ".join(f"{n} {c}" for n, c in counts.items() if n != name)
            raise DemoFileError(
                f"--drawing {p}: the stroke folder {p / name} holds {k} demonstration(s), the others "
                f"{others or 'none'}: record the drawing again (kgrl record --drawing {p} --out {p} --append) "
                "or move the extra ones to discarded/"
            )
    return p


__all__ = ["KIND", "stroke_folder", "check_out_folder", "recording_demos"]
