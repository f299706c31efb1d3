r"""A recording session: the demonstrations a person draws, saved as they are drawn.

The folder ``out`` holds

| file | what |
|---|---|
| ``demo_XXX.csv`` | one demonstration, columns ``x,y,t,pressure``: canvas units (x right, y up), seconds from the stroke's first point, pen pressure 0..1 (0.5 for a mouse button) — the format ``kgrl train --demos`` reads (it uses x, y) |
| ``standard.csv`` | with ``--new-standard``: the stroke to learn, drawn first |
| ``record.json`` | the standard's name or file, the canvas, each demonstration's device and sampling rate, provenance |
| ``discarded/`` | demonstrations taken back (undo, discard): moved here, never deleted |

Every write is atomic, so a page reloaded, a second page or an interrupted server never
leave a half-written demonstration; numbering is serialised by one lock.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, DemoFileError
from kgrl.io import atomic_write_bytes, atomic_write_json, read_json
from kgrl.knowledge.dtw import MIN_DEMO_POINTS, outliers
from kgrl.task import TaskConfig

DEVICES = ("mouse", "pen", "touch")
"""Pointer kinds the page reports (``PointerEvent.pointerType``)."""


@dataclass
class Stroke:
    """One recorded stroke: ``points (n, 4)`` = x, y (canvas units, y up), t (s), pressure."""

    points: np.ndarray
    device: str

    @classmethod
    def parse(cls, body: dict, config: TaskConfig) -> Stroke:
        """Validate what the page sent: ``{"points": [[x, y, t, p], ...], "device": kind}``."""
        pts = body.get("points") if isinstance(body, dict) else None
        try:
            a = np.asarray(pts, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError("a stroke is a list of [x, y, t, pressure] numbers") from None
        if a.ndim != 2 or a.shape[1] != 4:
            raise ConfigError(f"a stroke is a list of [x, y, t, pressure], got shape {a.shape}")
        if len(a) < MIN_DEMO_POINTS:
            raise ConfigError(f"a stroke of {len(a)} point(s) is too short: draw at least {MIN_DEMO_POINTS} points")
        if not np.isfinite(a).all():
            raise ConfigError("a stroke has NaN or infinite values")
        if np.any(np.diff(a[:, 2]) < 0):
            raise ConfigError("a stroke's time stamps go backwards")
        device = str(body.get("device", "mouse"))
        if device not in DEVICES:
            device = "mouse"
        a[:, 0] = np.clip(a[:, 0], 0.0, config.width)
        a[:, 1] = np.clip(a[:, 1], 0.0, config.height)
        a[:, 2] -= a[0, 2]
        a[:, 3] = np.clip(a[:, 3], 0.0, 1.0)
        moved = np.linalg.norm(np.diff(a[:, :2], axis=0), axis=1).sum()
        if moved < 2 * config.cell:
            raise ConfigError(f"the stroke moved {moved:.1f} units: draw the shape, not a dot")
        return cls(a, device)

    @property
    def rate_hz(self) -> float:
        """Median sampling rate of the pointer events, Hz."""
        dt = np.diff(self.points[:, 2])
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt)) if len(dt) else 0.0

    def csv(self) -> bytes:
        lines = ["x,y,t,pressure"] + [f"{x:.3f},{y:.3f},{t:.4f},{p:.3f}" for x, y, t, p in self.points]
        return ("\n".join(lines) + "\n").encode()


class RecordSession:
    """The demonstrations of one ``kgrl record`` in ``out``.

    Args:
        out: the folder (made if missing).
        standard: the stroke's points ``(m, 2)``, or None for ``new_standard`` (the person
            draws it first).
        name: how ``kgrl train --standard`` names it (a suite shape or a file).
        n: demonstrations wanted.
        append: ``out`` may already hold demonstrations; new ones are numbered after them.
            Without it such a folder is refused (nothing recorded is overwritten).
    """

    def __init__(
        self,
        out: str | Path,
        standard: np.ndarray | None,
        name: str,
        n: int = 10,
        append: bool = False,
        config: TaskConfig = TaskConfig(),
    ):
        from kgrl.provenance import provenance

        if n < 1:
            raise ConfigError(f"--n must be >= 1, got {n}", field="n")
        self.out, self.n, self.config = Path(out), int(n), config
        self.lock = threading.Lock()
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out {self.out}: is a file, not a folder")
        have = sorted(self.out.glob("demo_*.csv")) if self.out.exists() else []
        if have and not append:
            raise ConfigError(
                f"--out {self.out}: already holds {len(have)} demonstration(s); "
                "pass --append to add to them, or choose another folder"
            )
        self.out.mkdir(parents=True, exist_ok=True)
        self.new_standard = standard is None
        self.standard = None if standard is None else np.asarray(standard, dtype=np.float64)
        self.name = name
        if self.new_standard and (self.out / "standard.csv").exists():
            from kgrl.task import load_trajectory_file

            self.standard = load_trajectory_file(self.out / "standard.csv", config)
            self.name = str(self.out / "standard.csv")
        f = self.out / "record.json"
        past = read_json(f) if f.exists() else {}
        self.meta = {
            "standard": self.name,
            "canvas": [config.width, config.height],
            "demos": past.get("demos", {}),
            "provenance": provenance(),
        }
        self._write_meta()

    # -- state ---------------------------------------------------------------------------
    def files(self) -> list[Path]:
        return sorted(self.out.glob("demo_*.csv"))

    def demos(self) -> list[np.ndarray]:
        from kgrl.task import load_demos

        return load_demos(self.out, self.config) if self.files() else []

    def state(self) -> dict:
        """What the page shows: the stroke to draw, the count and each demonstration's flag."""
        files = self.files()
        flagged = self.outliers()
        drawn = [d[:: max(len(d) // 300, 1)].round(1).tolist() for d in self.demos()]
        return {
            "drawn": drawn,
            "canvas": [self.config.width, self.config.height],
            "name": self.name,
            "standard": None
            if self.standard is None
            else self.standard[:: max(len(self.standard) // 400, 1)].round(2).tolist(),
            "need_standard": self.standard is None,
            "n": self.n,
            "count": len(files),
            "demos": [{"file": f.name, "outlier": f.name in flagged} for f in files],
            "done": len(files) >= self.n,
            "train": f"kgrl train --standard {self.name} --demos {self.out} --out runs/{self.out.name}",
        }

    def outliers(self) -> set[str]:
        """Files of demonstrations unlike the others (:func:`kgrl.knowledge.dtw.outliers`)."""
        files = self.files()
        if len(files) < 3:
            return set()
        return {files[i].name for i, _, _ in outliers(self.demos())}

    # -- changes -------------------------------------------------------------------------
    def add(self, stroke: Stroke) -> Path:
        """Save ``stroke``: the standard when it is still missing, else the next demonstration."""
        with self.lock:
            if self.standard is None:
                f = self.out / "standard.csv"
                atomic_write_bytes(f, stroke.csv())
                self.standard, self.name = stroke.points[:, :2], str(f)
                self.meta["standard"] = self.name
                self._write_meta()
                return f
            files = self.files()
            last = int(files[-1].stem.split("_")[1]) if files else -1
            f = self.out / f"demo_{last + 1:03d}.csv"
            atomic_write_bytes(f, stroke.csv())
            self.meta["demos"][f.name] = {
                "device": stroke.device,
                "points": int(len(stroke.points)),
                "rate_hz": round(stroke.rate_hz, 1),
                "duration_s": round(float(stroke.points[-1, 2]), 3),
            }
            self._write_meta()
            return f

    def discard(self, name: str | None = None) -> str:
        """Move demonstration ``name`` (default: the last one, an undo) to ``discarded/``."""
        with self.lock:
            files = self.files()
            if not files:
                raise ConfigError("nothing to take back: no demonstration recorded yet")
            f = files[-1] if name is None else self.out / Path(name).name
            if f not in files:
                raise ConfigError(f"no demonstration {name!r} in {self.out}")
            (self.out / "discarded").mkdir(exist_ok=True)
            f.replace(self.out / "discarded" / f.name)
            self.meta["demos"].pop(f.name, None)
            self._write_meta()
            return f.name

    def preview(self) -> bytes:
        """A PNG of what the knowledge makes of the demonstrations: the ProMP mean with its
        ±2σ band and the time stages, over the stroke."""
        demos = self.demos()
        if len(demos) < 2:
            raise DemoFileError("the preview needs at least 2 demonstrations")
        from kgrl.knowledge.extract import extract_knowledge
        from kgrl.record.preview import knowledge_png

        return knowledge_png(extract_knowledge(demos), self.standard, demos, self.config)

    def _write_meta(self) -> None:
        atomic_write_json(self.out / "record.json", self.meta)


__all__ = ["RecordSession", "Stroke", "DEVICES"]
