"""The changes a drawing's recording makes to its folder: the template, a take, an undo.

Each holds the folder's lock from its first read to its last write
(:class:`kgrl.record.store.FolderLock`), and a take's files are written together or not at
all (:class:`kgrl.record.store.Created`). The layout is :mod:`kgrl.record.drawing`'s.
"""

from __future__ import annotations

import datetime
import shutil
import tempfile
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, KgrlError
from kgrl.knowledge.dtw import MIN_DEMO_POINTS
from kgrl.record.layout import stroke_folder
from kgrl.record.points import csv_bytes, decimate, device, parse_points, rate_hz, stroke_list
from kgrl.record.store import Created, move_aside, next_number, update_json, write_new
from kgrl.task.drawing import MAX_STROKES, Stroke, read_stroke_folder

CLOSE_GAP = 12.0
"""A stroke of a template drawn on the page whose end is within this many units of its start
is closed (and closed exactly: its start appended, so ``kgrl train --drawing`` reads it
closed). A hand closing a loop on a screen ends some 3-10 units from where it began; the
rule for a stroke from a file (2 reward cells, 4 units,
:meth:`kgrl.task.StandardTrajectory.from_file`) would leave most hand-drawn loops open."""


def write_template(session, strokes: list[Stroke], new: Created) -> list[Stroke]:
    """Write the template's strokes as ``NN_name.csv`` (header ``x,y``), each noted in
    ``new``; returns them as ``kgrl train --drawing`` reads them back. Call under the
    folder's lock."""
    for k, s in enumerate(strokes):
        body = "x,y\n" + "\n".join(f"{x:.6f},{y:.6f}" for x, y in s.points) + "\n"
        new.add(write_new(session.out / f"{stroke_name(k, s.name)}.csv", body.encode()))
    return read_stroke_folder(session.out, session.config, session.drawing)


def stroke_name(k: int, name: str) -> str:
    return stroke_folder(k, name)


def post_template(session, body) -> tuple[str, dict]:
    """``/api/template``: the strokes the person drew as the drawing, checked as ``kgrl train
    --drawing`` checks a folder of strokes (count, length, canvas)."""
    raw = stroke_list(body, "template", MAX_STROKES, "(each stroke is a run of its own): draw a simpler drawing")
    pts = [parse_points(s, session.config, f"stroke {k + 1}", 2) for k, s in enumerate(raw)]
    strokes = [_template_stroke(k, p[:, :2]) for k, p in enumerate(pts)]
    _check_template(strokes, session)
    with session.lock:
        if session.template is not None:
            raise ConfigError("the drawing's template is already recorded: draw its demonstrations")
        try:
            with Created() as new:
                record = {"device": device(body), "strokes": [p.round(4).tolist() for p in pts]}
                new.add(write_new(session.out / "template.json", _json(record)))
                session.template, session.source = write_template(session, strokes, new), "drawn on the page"
                update_json(session.out / "record.json", lambda m: m.update(template=session.template_record()))
        except BaseException:
            session.template = None  # its files are removed: the page asks for it again
            raise
    return f"the drawing's template: {len(strokes)} strokes", {}


def _template_stroke(k: int, xy: np.ndarray) -> Stroke:
    closed = len(xy) > 2 and np.linalg.norm(xy[-1] - xy[0]) <= CLOSE_GAP
    if closed:
        xy = np.vstack([xy, xy[:1]])
    return Stroke(f"stroke{k + 1}", xy, bool(closed))


def _check_template(strokes: list[Stroke], session) -> None:
    """Each stroke long enough to learn, then the reader's own checks on a copy written
    aside: what ``kgrl train --drawing`` would refuse is refused now."""
    least = session.drawing.min_length
    for k, s in enumerate(strokes):
        if s.length < least:
            raise ConfigError(
                f"stroke {k + 1} of the drawing is {s.length:.0f} units long, shorter than --drawing-min-length "
                f"{least:g}: too small to learn; draw it larger, or join it to a neighbour"
            )
    tmp = Path(tempfile.mkdtemp(dir=session.out, prefix=".template-"))
    try:
        for k, s in enumerate(strokes):
            body = "x,y\n" + "\n".join(f"{x:.6f},{y:.6f}" for x, y in s.points) + "\n"
            (tmp / f"{stroke_name(k, s.name)}.csv").write_text(body)
        read_stroke_folder(tmp, session.config, session.drawing)
    except KgrlError as exc:
        raise ConfigError(str(exc).replace(f"{tmp}: ", "the drawing: ").replace(str(tmp), "the drawing")) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _json(obj) -> bytes:
    import json

    from kgrl.io import strict

    return (json.dumps(strict(obj), indent=1, allow_nan=False) + "\n").encode()


def post_take(session, body) -> tuple[str, dict]:
    """``/api/take``: a demonstration of the whole drawing. While it is incomplete (a template
    stroke not yet drawn) and the page does not say ``"done": true``, only its assignment is
    answered; then it is saved — split into its strokes' demonstrations when it fits, kept
    aside in ``rejected/`` when it does not."""
    if session.template is None:
        raise ConfigError("draw the drawing's template first (its strokes, then Done)")
    strokes, dev = session.parse_take(body)
    a = session.assign(strokes)
    problems = a.problems + [
        f"drawn stroke {i + 1} ('{session.names[j]}') has {len(strokes[i])} points; a demonstration needs "
        f"at least {MIN_DEMO_POINTS}: draw it a little slower"
        for i, j in enumerate(a.template_of)
        if j >= 0 and len(strokes[i]) < MIN_DEMO_POINTS
    ]
    result = {"assignment": a.to_dict(), "problems": problems, "strokes": [decimate(s[:, :2], 300) for s in strokes]}
    if not (body.get("done") is True or (a.drawn_of >= 0).all()):
        return "", {"pending": result}
    kept = not problems
    with session.lock:
        k = _next_take(session)
        name = f"take_{k:03d}"
        record = _take_record(session, name, strokes, dev, a, problems)
        with Created() as new:
            if kept:
                new.add(write_new(session.out / "takes" / f"{name}.json", _json(record)))
                for j, folder in enumerate(session.folders):
                    f = session.out / folder / f"demo_{k:03d}.csv"
                    new.add(write_new(f, csv_bytes(strokes[a.drawn_of[j]])))
            else:
                new.add(write_new(session.out / "rejected" / f"{name}.json", _json(record)))
            update_json(session.out / "record.json", lambda m: _note_take(m, name, k, record, kept))
    order = ", ".join(session.names[j] if j >= 0 else "?" for j in a.template_of)
    if kept:
        return f"kept {name} (drawn in the order {order})", {"result": {**result, "take": name, "kept": True}}
    line = f"{name} does not fit, kept aside in {session.out / 'rejected'}: {'; '.join(problems)}"
    return line, {"result": {**result, "take": name, "kept": False}}


def _next_take(session) -> int:
    from kgrl.io import read_json

    f = session.out / "record.json"
    n = read_json(f).get("next_take", 0) if f.exists() else 0
    n = n if isinstance(n, int) and not isinstance(n, bool) and n >= 0 else 0
    out = session.out
    return next_number([out / "takes", out / "rejected", out / "discarded" / "takes"], "take", n)


def _take_record(session, name: str, strokes, dev: str, a, problems: list[str]) -> dict:
    names = session.names
    return {
        "take": name,
        "kept": not problems,
        "device": dev,
        "time": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "order": [names[j] if j >= 0 else None for j in a.template_of],
        "strokes": [
            {
                "template": int(j),
                "name": names[j] if j >= 0 else None,
                "reversed": bool(a.reversed[i]),
                "points": s.round(4).tolist(),
            }
            for i, (s, j) in enumerate(zip(strokes, a.template_of))
        ],
        "assignment": a.to_dict(),
        "problems": problems,
        "rate_hz": round(float(np.median([rate_hz(s) for s in strokes])), 1),
        "duration_s": round(float(strokes[-1][-1, 2]), 3),
    }


def _note_take(meta: dict, name: str, k: int, record: dict, kept: bool) -> None:
    short = {key: record[key] for key in ("device", "time", "order", "problems", "rate_hz", "duration_s")}
    short["template_of"] = record["assignment"]["template_of"]
    short["reversed"] = record["assignment"]["reversed"]
    meta.setdefault("takes" if kept else "rejected", {})[name] = short
    meta["next_take"] = max(k + 1, meta.get("next_take", 0) if isinstance(meta.get("next_take"), int) else 0)


def take_back(session, name: str | None) -> tuple[str, dict]:
    """``/api/undo`` (the last kept take) and ``/api/discard`` (``name``): the take's stroke
    demonstrations and its file move to ``discarded/``; nothing is deleted."""
    with session.lock:
        takes = session.take_files()
        if not takes:
            raise ConfigError("nothing to take back: no demonstration of the drawing kept yet")
        f = takes[-1] if name is None else session.out / "takes" / f"{name}.json"
        if f not in takes:
            raise ConfigError(f"no demonstration {name!r} kept in {session.out / 'takes'}")
        k = f.stem[len("take_") :]
        for folder in session.folders:  # the strokes first: an interrupted undo is finished by the next
            p = session.out / folder / f"demo_{k}.csv"
            if p.exists():
                move_aside(p, session.out / "discarded" / folder)
        to = move_aside(f, session.out / "discarded" / "takes")

        def note(m: dict) -> None:
            m.setdefault("discarded", {})[to.stem] = m.setdefault("takes", {}).pop(f.stem, None)

        update_json(session.out / "record.json", note)
    return f"took back {f.stem} (in {session.out / 'discarded'})", {}


__all__ = ["write_template", "post_template", "post_take", "take_back", "CLOSE_GAP"]
