r"""A recording session of one stroke: the demonstrations a person draws, saved as they are drawn.

The folder ``out`` holds

| file | what |
|---|---|
| ``demo_XXX.csv`` | one demonstration, columns ``x,y,t,pressure``: canvas units (x right, y up), seconds from the stroke's first point, pen pressure 0..1 (0.5 for a mouse button) — the format ``kgrl train --demos`` reads (it uses x, y) |
| ``standard/standard.csv`` | with ``--new-standard``: the stroke to learn, drawn first (in a folder of its own: ``kgrl train --demos OUT`` reads every ``*.csv`` of ``OUT`` as a demonstration) |
| ``record.json`` | the standard's name or file, the canvas, each demonstration's device and sampling rate, the next number, provenance |
| ``discarded/`` | demonstrations taken back (undo, discard): moved here, never deleted, never overwritten |

Several pages and several ``kgrl record`` processes may record into one folder at once: every
change holds the folder's lock, numbers are never given twice (not even after an undo), files
are written atomically and never overwritten (:mod:`kgrl.record.store`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, DemoFileError
from kgrl.knowledge.dtw import MIN_DEMO_POINTS
from kgrl.record.cache import DemoCache
from kgrl.record.points import DEVICES, csv_bytes, decimate, device, parse_points, rate_hz
from kgrl.record.store import Created, FolderLock, move_aside, next_number, numbers, update_json, write_new
from kgrl.task import TaskConfig

STANDARD = "standard/standard.csv"
"""Where ``--new-standard`` saves the stroke drawn first, in ``out``: not among the
demonstrations (``kgrl train --demos OUT`` reads every ``*.csv`` of ``OUT``; a
``standard.csv`` beside them was read as one more demonstration)."""
PREVIEW_POINTS = 1_000
"""The knowledge preview reads every k-th point of a demonstration, at most about this many:
the preview answers in seconds whatever the strokes' lengths (training reads them whole)."""


@dataclass
class Stroke:
    """One recorded stroke: ``points (n, 4)`` = x, y (canvas units, y up), t (s), pressure."""

    points: np.ndarray
    device: str

    @classmethod
    def parse(cls, body: dict, config: TaskConfig) -> Stroke:
        """Validate what the page sent: ``{"points": [[x, y, t, p], ...], "device": kind}``."""
        if not isinstance(body, dict):
            raise ConfigError(f"a stroke is a JSON object {{'points': [...]}}, got {type(body).__name__}")
        a = parse_points(body.get("points"), config, "a stroke", MIN_DEMO_POINTS)
        a[:, 2] -= a[0, 2]
        moved = np.linalg.norm(np.diff(a[:, :2], axis=0), axis=1).sum()
        if moved < 2 * config.cell:
            raise ConfigError(f"the stroke moved {moved:.1f} units: draw the shape, not a dot")
        return cls(a, device(body))

    @property
    def rate_hz(self) -> float:
        """Median sampling rate of the pointer events, Hz."""
        return rate_hz(self.points)

    def csv(self) -> bytes:
        return csv_bytes(self.points)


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

    page = "index.html"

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
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out {self.out}: is a file, not a folder")
        if _kind(self.out) == "drawing" or (self.out / "takes").is_dir():
            raise ConfigError(f"--out {self.out}: holds a drawing's recording; record a drawing with --drawing")
        have = self.files() if self.out.exists() else []
        if have and not append:
            raise ConfigError(
                f"--out {self.out}: already holds {len(have)} demonstration(s); "
                "pass --append to add to them, or choose another folder"
            )
        self.out.mkdir(parents=True, exist_ok=True)
        self.lock, self.cache = FolderLock(self.out), DemoCache(config)
        self.standard = None if standard is None else np.asarray(standard, dtype=np.float64)
        self.name = name
        with self.lock:
            drawn = next((f for f in (self.out / STANDARD, self.out / "standard.csv") if f.exists()), None)
            if standard is None and drawn is not None:  # standard.csv: a folder recorded before
                from kgrl.task import load_trajectory_file

                self.standard = load_trajectory_file(drawn, config)
                self.name = str(drawn)
            me = provenance()

            def start(meta: dict) -> None:
                meta.update(standard=self.name, canvas=[config.width, config.height])
                meta.setdefault("demos", {})
                meta.setdefault("provenance", me)  # the folder's first session
                meta.setdefault("sessions", []).append(me)

            update_json(self.out / "record.json", start)

    # -- state ---------------------------------------------------------------------------
    def files(self) -> list[Path]:
        """The demonstrations, ``demo_NNN.csv``, by number."""
        return sorted((p for p in self.out.glob("demo_*.csv") if numbers([p], "demo")), key=lambda p: p.name)

    def _snapshot(self) -> tuple[list[Path], list[np.ndarray], list[np.ndarray]]:
        """The files, their points and resampled copies, read in one hold of the lock (another
        process may take one back meanwhile)."""
        with self.lock:
            files = self.files()
            got = [self.cache.get(f) for f in files]
        self.cache.forget_missing(set(files))
        return files, [g[0] for g in got], [g[1] for g in got]

    def demos(self) -> list[np.ndarray]:
        return self._snapshot()[1]

    def state(self) -> dict:
        """What the page shows: the stroke to draw, the count and each demonstration's flag."""
        files, _, resampled = self._snapshot()
        flagged = {files[i].name for i in self.cache.unlike_others(files)}
        return {
            "kind": "stroke",
            "drawn": [r.round(1).tolist() for r in resampled],
            "canvas": [self.config.width, self.config.height],
            "name": self.name,
            "standard": None if self.standard is None else decimate(self.standard, 400),
            "need_standard": self.standard is None,
            "n": self.n,
            "count": len(files),
            "demos": [{"file": f.name, "outlier": f.name in flagged} for f in files],
            "done": len(files) >= self.n,
            "train": f"kgrl train --standard {self.name} --demos {self.out} --out runs/{self.out.name}",
        }

    def outliers(self) -> set[str]:
        """Files of demonstrations unlike the others (:meth:`kgrl.record.cache.DemoCache.unlike_others`)."""
        return {d["file"] for d in self.state()["demos"] if d["outlier"]}

    def summary(self) -> str:
        """One line for the terminal when the server stops."""
        k = len(self.files())
        s = self.state()["train"] if k >= 2 else ""
        return f"stopped with {k} demonstration(s) in {self.out}" + (f"; train on them: {s}" if s else "")

    # -- changes -------------------------------------------------------------------------
    @property
    def actions(self) -> dict:
        """The page's POST requests: path -> function(body) -> (terminal line, extra answer)."""
        return {
            "/api/stroke": lambda body: (f"saved {self.add(Stroke.parse(body, self.config))}", {}),
            "/api/undo": lambda body: (f"took back {self.discard()}", {}),
            "/api/discard": lambda body: (f"discarded {self.discard(_name(body, 'file'))}", {}),
        }

    def add(self, stroke: Stroke) -> Path:
        """Save ``stroke``: the standard when it is still missing, else the next demonstration."""
        with self.lock, Created() as new:
            if self.standard is None:
                f = new.add(write_new(self.out / STANDARD, stroke.csv()))
                update_json(self.out / "record.json", lambda m: m.update(standard=str(f)))
                self.standard, self.name = stroke.points[:, :2], str(f)
                return f
            meta = self.out / "record.json"
            k = next_number([self.out, self.out / "discarded"], "demo", _counter(meta, "next_demo"))
            f = new.add(write_new(self.out / f"demo_{k:03d}.csv", stroke.csv()))
            info = {
                "device": stroke.device,
                "points": int(len(stroke.points)),
                "rate_hz": round(stroke.rate_hz, 1),
                "duration_s": round(float(stroke.points[-1, 2]), 3),
            }

            def note(m: dict) -> None:
                m.setdefault("demos", {})[f.name] = info
                m["next_demo"] = k + 1

            update_json(meta, note)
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
            to = move_aside(f, self.out / "discarded")

            def note(m: dict) -> None:
                info = m.setdefault("demos", {}).pop(f.name, None)
                m.setdefault("discarded", {})[to.name] = info

            update_json(self.out / "record.json", note)
            return f.name

    def preview(self) -> bytes:
        """A PNG of what the knowledge makes of the demonstrations: the ProMP mean with its
        ±2σ band and the time stages, over the stroke (every k-th point: :data:`PREVIEW_POINTS`)."""
        demos = [d[:: max(len(d) // PREVIEW_POINTS, 1)] for d in self.demos()]
        if len(demos) < 2:
            raise DemoFileError("the preview needs at least 2 demonstrations")
        from kgrl.knowledge.extract import extract_knowledge
        from kgrl.record.preview import knowledge_png

        return knowledge_png(extract_knowledge(demos), self.standard, demos, self.config)


def _name(body: dict, key: str) -> str:
    """``body[key]``, a file or take name the page sent."""
    v = body.get(key) if isinstance(body, dict) else None
    if not isinstance(v, str) or not v:
        raise ConfigError(f'expected {{"{key}": "NAME"}}, got {str(body)[:80]}')
    return v


def _kind(out: Path) -> str | None:
    """``record.json``'s kind in ``out`` (None: no recording; a single stroke's has none)."""
    from kgrl.io import read_json

    f = out / "record.json"
    return read_json(f).get("kind", "stroke") if f.is_file() else None


def _counter(meta: Path, key: str) -> int:
    """``record.json``'s count of numbers given (0 when missing or not a count)."""
    from kgrl.io import read_json

    v = read_json(meta).get(key, 0) if meta.exists() else 0
    return v if isinstance(v, int) and not isinstance(v, bool) and v >= 0 else 0


__all__ = ["RecordSession", "Stroke", "DEVICES", "PREVIEW_POINTS"]
