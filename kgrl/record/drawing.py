r"""A recording session of a whole drawing: several strokes, drawn with pen lifts, N times.

The person draws the *template* first (``--new-drawing``: the strokes, then *Done*) or it is
read from an SVG, a shipped drawing or a folder of stroke CSVs
(:func:`kgrl.task.drawing.read_drawing`); then each demonstration (a *take*) is the whole
drawing, one stroke per pen lift, in any order. The server assigns each take's strokes to the
template's (:mod:`kgrl.record.assign`); a take that fits is split into one demonstration per
stroke, a take that does not is kept aside and shown on the page with what is wrong.

The folder ``out`` is what ``kgrl train --drawing OUT`` reads as it is:

=============================  ==============================================================
``NN_name.csv``                the template's strokes (``x,y``, canvas units), in order
``NN_name/demo_XXX.csv``       stroke NN's demonstration from take XXX (``x,y,t,pressure``,
                               t from the stroke's first point)
``takes/take_XXX.json``        each kept take as drawn: every stroke's points (t from the
                               take's first point), the order, the assignment
``rejected/take_XXX.json``     each take that did not fit, as drawn, with its problems
``discarded/``                 takes taken back (undo, discard): ``takes/`` and ``NN_name/``
``template.json``              with ``--new-drawing``: the template as drawn (x, y, t, pressure)
``record.json``                kind ``drawing``, the template's source and strokes, per take
                               its order, assignment, device and sampling rate, provenance
=============================  ==============================================================

A take's number is given once (kept, rejected or taken back, it is never given again) and a
take's files are written together: if one fails (a full disk) the others are removed, so a
stroke folder never holds a demonstration its neighbours lack.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import asdict
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError
from kgrl.record.assign import AssignConfig, Assignment, assign_strokes
from kgrl.record.cache import DemoCache
from kgrl.record.layout import KIND, check_out_folder, recording_demos, stroke_folder
from kgrl.record.points import decimate, device, parse_points, stroke_list
from kgrl.record.store import Created, FolderLock, numbers, update_json
from kgrl.task import TaskConfig
from kgrl.task.drawing import MAX_STROKES, DrawingConfig, Stroke

MAX_TAKE_STROKES = 2 * MAX_STROKES
"""A take of more strokes than this is refused unread: twice the most a drawing may have
(:data:`kgrl.task.drawing.MAX_STROKES`) leaves room for every slip and stray dot of a person,
not for a flood of lifts."""


class DrawingSession:
    """The takes of one ``kgrl record --drawing`` in ``out`` (see the module docstring).

    Args:
        out: the folder (made if missing).
        template: the drawing's strokes, or None to draw them on the page first (a folder
            that already holds a template keeps it).
        source: where the template came from (a file, a shipped name), for ``record.json``.
        n: takes wanted.
        append: ``out`` may already hold takes of this drawing; new ones are added.
        assign: the thresholds of the assignment.
    """

    page = "drawing.html"
    learner = None
    """A :class:`kgrl.record.learn.Learner` (``kgrl record --learn RUN``): the page may then
    learn and draw the drawing (``/api/learn``)."""

    def __init__(
        self,
        out: str | Path,
        template: list[Stroke] | None,
        source: str,
        n: int = 5,
        append: bool = False,
        config: TaskConfig = TaskConfig(),
        drawing: DrawingConfig = DrawingConfig(),
        assign: AssignConfig = AssignConfig(),
    ):
        from kgrl.record.takes import write_template

        if n < 1:
            raise ConfigError(f"--n must be >= 1, got {n}", field="n")
        self.out, self.n, self.config = Path(out), int(n), config
        self.drawing, self.assign_config = drawing, assign
        old = check_out_folder(self.out, append)
        self.out.mkdir(parents=True, exist_ok=True)
        self.lock, self.cache = FolderLock(self.out), DemoCache(config)
        with self.lock:
            if old and template is not None and not _same(old, template):
                raise ConfigError(
                    f"--out {self.out}: records another drawing ({len(old)} strokes: "
                    f"{', '.join(s.name for s in old)}); choose another folder"
                )
            self.template = old or None
            self.source = source if not old else self._meta().get("template", {}).get("source", source)
            with Created() as new:
                if self.template is None and template is not None:
                    self.template = write_template(self, template, new)
                self._start()

    # -- the folder ----------------------------------------------------------------------
    def _meta(self) -> dict:
        from kgrl.io import read_json

        f = self.out / "record.json"
        return read_json(f) if f.exists() else {}

    def _start(self) -> None:
        from kgrl.provenance import provenance

        me = provenance()

        def start(m: dict) -> None:
            m.update(kind=KIND, canvas=[self.config.width, self.config.height], n=self.n)
            m.update(drawing=asdict(self.drawing), assign=asdict(self.assign_config))
            if self.template is not None:
                m["template"] = self.template_record()
            m.setdefault("takes", {})
            m.setdefault("provenance", me)
            m.setdefault("sessions", []).append(me)

        update_json(self.out / "record.json", start)

    def template_record(self) -> dict:
        """The template for ``record.json``: its source and each stroke's name, file, folder,
        closed, length (units) and point count."""
        return {
            "source": self.source,
            "strokes": [
                {
                    "name": s.name,
                    "file": f"{self.folders[k]}.csv",
                    "folder": self.folders[k],
                    "closed": s.closed,
                    "length": round(s.length, 2),
                    "n_points": int(len(s.points)),
                }
                for k, s in enumerate(self.template)
            ],
        }

    @property
    def folders(self) -> list[str]:
        return [stroke_folder(k, s.name) for k, s in enumerate(self.template or [])]

    @property
    def names(self) -> list[str]:
        return [re.sub(r"^[0-9]{2}_", "", s.name) for s in self.template or []]

    def take_files(self) -> list[Path]:
        """The kept takes, ``takes/take_NNN.json``, by number."""
        return sorted(p for p in (self.out / "takes").glob("take_*.json") if numbers([p], "take"))

    # -- state ---------------------------------------------------------------------------
    def state(self) -> dict:
        """What the page shows: the template, the kept and rejected takes, what each stroke's
        demonstrations look like and which are unlike their stroke's others."""
        with self.lock:
            takes = self.take_files()
            rejected = sorted((self.out / "rejected").glob("take_*.json"))
            demos = [sorted((self.out / f).glob("demo_*.csv")) for f in self.folders]
            got = [[self.cache.get(p)[1] for p in files] for files in demos]
        self.cache.forget_missing({p for files in demos for p in files})
        unlike: dict[str, list[str]] = {}
        for name, files in zip(self.names, demos):
            for i in self.cache.unlike_others(files):
                unlike.setdefault("take" + files[i].stem[4:], []).append(name)
        return {
            "kind": KIND,
            "canvas": [self.config.width, self.config.height],
            "name": self.source,
            "need_template": self.template is None,
            "template": [
                {"name": nm, "points": decimate(s.points, 400), "closed": s.closed}
                for nm, s in zip(self.names, self.template or [])
            ],
            "max_strokes": MAX_STROKES,
            "n": self.n,
            "count": len(takes),
            "rejected": len(rejected),
            "takes": [{"take": t.stem, "unlike": unlike.get(t.stem, [])} for t in takes],
            "drawn": [[r.round(1).tolist() for r in res] for res in got],
            "done": len(takes) >= self.n,
            "train": self._next_command(),
            "learn": self.learner.state() if self.learner is not None else None,
        }

    def _next_command(self) -> str:
        """The command that learns and draws the recording: the learner's next, else one for
        the terminal (``--host ROBOT`` added: on paper)."""
        if self.learner is not None:
            return shlex.join(self.learner.command(self.learner.next_run()))
        return f"kgrl demo --from {self.out} --out runs/{self.out.name}"

    def summary(self) -> str:
        """One line for the terminal when the server stops."""
        k = len(self.take_files())
        return f"stopped with {k} demonstration(s) of the drawing in {self.out}" + (
            f"; learn and draw it: kgrl demo --from {self.out} --out runs/{self.out.name} (add --host ROBOT for paper)"
            if k >= 2
            else ""
        )

    # -- changes -------------------------------------------------------------------------
    @property
    def actions(self) -> dict:
        """The page's POST requests: path -> function(body) -> (terminal line, extra answer)."""
        from kgrl.record import takes

        changes = {
            "/api/template": lambda body: takes.post_template(self, body),
            "/api/take": lambda body: takes.post_take(self, body),
            "/api/undo": lambda body: takes.take_back(self, None),
            "/api/discard": lambda body: takes.take_back(self, _take_name(body)),
        }
        if self.learner is None:
            return changes
        return {**{path: self._not_while_learning(f) for path, f in changes.items()}, "/api/learn": self._learn}

    def _not_while_learning(self, change):
        """``change``, refused while the learner reads the folder."""

        def guarded(body):
            if self.learner.running:
                raise ConfigError(
                    f"the drawing is being learned from these demonstrations (into {self.learner.run}): "
                    "wait until it is done, then draw or discard"
                )
            return change(body)

        return guarded

    def _learn(self, body) -> tuple[str, dict]:
        """``/api/learn``: learn and draw the recording (:class:`kgrl.record.learn.Learner`)."""
        k = len(self.take_files())
        if k < 2:
            raise ConfigError(f"learning needs 2 demonstrations of the drawing at least; {k} recorded so far")
        return self.learner.start(), {}

    def parse_take(self, body) -> tuple[list[np.ndarray], str]:
        """The strokes of a take the page sent, ``{"strokes": [[[x, y, t, p], ...], ...]}``:
        each ``(n, 4)``, t from the take's first point; and the device."""
        strokes = stroke_list(
            body,
            "demonstration",
            MAX_TAKE_STROKES,
            f"(the drawing has {len(self.template or [])}): clear it and draw the drawing again",
        )
        pts = [parse_points(s, self.config, f"stroke {k + 1}") for k, s in enumerate(strokes)]
        starts = np.array([p[0, 2] for p in pts])
        ends = np.array([p[-1, 2] for p in pts])
        if np.any(starts[1:] < ends[:-1]):
            raise ConfigError("the strokes' time stamps overlap: send them in the order they were drawn")
        t0 = starts[0]
        for p in pts:
            p[:, 2] -= t0
        return pts, device(body)

    def assign(self, strokes: list[np.ndarray]) -> Assignment:
        """The assignment of a take's strokes ``(n, >=2)`` to the template's."""
        t = self.template or []
        return assign_strokes(
            [s[:, :2] for s in strokes], [s.points for s in t], self.names, [s.closed for s in t], self.assign_config
        )


def _same(a: list[Stroke], b: list[Stroke]) -> bool:
    """Whether two templates are one drawing: as many strokes, each within 1 unit on average
    (a template written to CSV and read back differs by rounding)."""
    from kgrl.record.assign import resample

    if len(a) != len(b):
        return False
    return all(np.abs(resample(x.points, 100) - resample(y.points, 100)).mean() < 1.0 for x, y in zip(a, b))


def _take_name(body) -> str:
    v = body.get("take") if isinstance(body, dict) else None
    if not isinstance(v, str) or not re.fullmatch(r"take_[0-9]+", v):
        raise ConfigError(f'expected {{"take": "take_NNN"}}, got {str(body)[:80]}')
    return v


__all__ = ["DrawingSession", "recording_demos", "stroke_folder", "MAX_TAKE_STROKES", "KIND"]
