"""Learning a drawing: every stroke a run of its own, in parallel, in one drawing-run folder.

========================  ==========================================================
``drawing.json``          the strokes (name, folder, closed, length, first/last point),
                          the drawing order (:func:`kgrl.task.drawing.order_strokes`), how
                          the file was fitted, the base run config, provenance, per stroke
                          its status and results
``standards/NN_name.csv`` each stroke's standard trajectory (canvas units)
``NN_name/``              each stroke's ``kgrl train`` run folder
========================  ==========================================================

The runs go through the suite's scheduler (:func:`kgrl.experiments.suite.run_jobs`: the local
process pool or Ray), so a 5-stroke drawing on 2 cores takes about the time of its strokes
two at a time. ``resume`` continues the strokes whose run has no ``metrics.json`` yet (each
from its own last completed iteration) and keeps the finished ones.

Before any stroke is learned or any file written, every stroke is checked as its run would
check it (:func:`plan_strokes`: its length and episode budget, its demonstrations present and
readable), and on resume every stroke that has begun is compared with what its run learned
(:func:`refuse_changed`: its standard trajectory and demonstrations by SHA-256, its options):
a changed stroke is refused by name, never resumed on its old knowledge. A stroke that fails
in its worker ends the command with the error type it raised there (:func:`failure_error`: a
full disk is exit 1). Paths read from files stay inside the folder named: a stroke's
demonstrations inside ``--demos``, a ``drawing.json``'s stroke folders inside the drawing run.
"""

from __future__ import annotations

import errno
import hashlib
import logging
import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from kgrl.errors import DemoFileError, KgrlError, RunFolderError
from kgrl.experiments.scheduler import Backend
from kgrl.task.drawing import DrawingConfig, Stroke, inside, order_strokes, safe_name

DRAWING_FILE = "drawing.json"
log = logging.getLogger(__name__)


def stroke_folders(strokes: list[Stroke]) -> list[str]:
    """``NN_name`` per stroke, in the file's order."""
    return [f"{k:02d}_{safe_name(s.name)}" for k, s in enumerate(strokes)]


def stroke_seed(seed: int, index: int) -> int:
    """Stroke ``index``'s seed in a drawing run of ``seed``: ``SeedSequence((seed, index))``'s
    first word, below 2**31. Every stroke draws its own demonstrator, RL and BC randomness
    (one shared seed would give every stroke the same demonstrator's noise), and the drawing
    run is still reproduced from its one seed."""
    return int(np.random.SeedSequence((int(seed), int(index))).generate_state(1)[0] % 2**31)


def standard_csv(points: np.ndarray) -> bytes:
    """A stroke's standard trajectory as the CSV its run reads (``standards/NN_name.csv``);
    its SHA-256 is the stroke's identity on resume."""
    return ("x,y\n" + "\n".join(f"{x:.6f},{y:.6f}" for x, y in points) + "\n").encode()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def demos_sha256(folder: Path) -> str:
    """SHA-256 of what :func:`kgrl.task.files.load_demos` reads from a demonstrations folder:
    ``demos.npz`` if present, else every ``*.csv`` (names and bytes, sorted by name)."""
    files = [folder / "demos.npz"] if (folder / "demos.npz").is_file() else sorted(folder.glob("*.csv"))
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


@dataclass(frozen=True)
class StrokePlan:
    """One stroke of a drawing run, checked before any stroke is learned."""

    folder: str  # NN_name
    stroke: Stroke
    config: object  # its RunConfig
    csv: bytes  # its standard trajectory's file (standard_csv)
    demos: str  # its demonstrations folder ("" generated)
    demos_sha256: str | None


def _demos_folder(demos: Path, stroke: Stroke, folder: str) -> Path:
    """Stroke ``folder``'s demonstrations in ``demos``: ``demos/NN_name``, ``demos/name`` or
    ``demos/NN`` (``name`` made safe, :func:`safe_name`), resolved inside ``demos``."""
    cands = [demos / folder, demos / safe_name(stroke.name), demos / folder[:2]]
    found = next((c for c in cands if c.is_dir()), None)
    if found is None:
        raise RunFolderError(
            f"--demos {demos}: no demonstrations for stroke {stroke.name} "
            f"(expected a folder {folder}/ or {safe_name(stroke.name)}/ in it)"
        )
    return inside(found, demos, "--demos")


def _stroke_config(base, std: Path, stroke: Stroke, demos_path: str, index: int):
    """The run config of one stroke: the base config with this stroke's standard trajectory,
    closed or open as the stroke is, its seed (:func:`stroke_seed`: BC, RL and generated
    demonstrations), and its demonstrations (``demos_path``; "": generated by the base
    config's demonstration profile)."""
    closed = "yes" if stroke.closed else "no"
    seed = stroke_seed(base.seed, index)
    return replace(
        base,
        standard_path=str(std.resolve()),
        standard_closed=closed,
        demos_path=demos_path,
        knowledge=replace(base.knowledge, closed=closed),
        seed=seed,
        rl=replace(base.rl, seed=seed),
        demo=replace(base.demo, seed=seed),
    )


def plan_strokes(out: Path, strokes: list[Stroke], base, demos: Path | None, source="") -> list[StrokePlan]:
    """Every stroke's plan, each checked as its run would check it at its start — its task
    (length, episode budget) and its demonstrations (present, readable) — so a bad stroke is
    refused before any is learned."""
    from kgrl.task import StandardTrajectory, Task
    from kgrl.task.files import load_demos
    from kgrl.task.shapes import MIN_STROKE_CELLS

    plans = []
    for k, (s, folder) in enumerate(zip(strokes, stroke_folders(strokes))):
        where = f"--drawing {source}: stroke {folder}" if source else f"stroke {folder}"
        if s.length < MIN_STROKE_CELLS * base.task.cell:
            raise DemoFileError(
                f"{where} is {s.length:.3g} units long, shorter than {MIN_STROKE_CELLS} reward cells "
                f"({MIN_STROKE_CELLS * base.task.cell:g} units): nothing to learn"
            )
        try:
            Task(base.task, StandardTrajectory(s.points, closed=s.closed, name=s.name))
            found = _demos_folder(demos, s, folder) if demos is not None else None
            if found is not None:
                load_demos(found, base.task)
        except KgrlError as exc:
            raise type(exc)(f"{where}: {exc}") from None
        cfg = _stroke_config(base, out / "standards" / f"{folder}.csv", s, str(found or ""), k)
        sha = demos_sha256(found) if found is not None else None
        plans.append(StrokePlan(folder, s, cfg, standard_csv(s.points), str(found or ""), sha))
    return plans


def finished(run: Path) -> bool:
    """Whether a stroke's run has finished (its ``metrics.json`` is written last)."""
    return (run / "metrics.json").is_file()


def started(run: Path) -> bool:
    """Whether a stroke's run has begun (its ``config.json`` is written first)."""
    return (run / "config.json").is_file()


@dataclass(frozen=True)
class DrawingFile:
    """Where a drawing's strokes were read from — the drawing file or folder — and how they
    were fitted to the canvas (:func:`kgrl.task.drawing.read_drawing`'s config): what
    ``drawing.json`` records of them."""

    path: str | Path
    fit: DrawingConfig = DrawingConfig()


def learn_drawing(
    out: str | Path,
    strokes: list[Stroke],
    base,
    source: str | Path | DrawingFile,
    demos: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
    backend: Backend = Backend(),
) -> dict:
    """Learn every stroke of a drawing (see the module docstring); returns ``drawing.json``.

    Every stroke is checked (:func:`plan_strokes`) and, on resume, compared with what its
    run learned (:func:`refuse_changed`) before any stroke is learned or any file written.
    How many strokes there are to learn goes to this module's logger (:mod:`kgrl.messages`).

    Args:
        strokes: the drawing's strokes (:func:`kgrl.task.drawing.read_drawing`).
        base: a :class:`kgrl.experiments.run.RunConfig` every stroke's run starts from.
        source: the drawing file or folder (recorded with its SHA-256), with the fit it was
            read with (:class:`DrawingFile`; a plain path: read with the default fit).
        demos: a folder with one demonstrations folder per stroke, or None for generated ones.
        progress: a bar over the strokes as their runs end.
        backend: where the strokes' runs go, how many at a time.
    """
    from kgrl.experiments.suite import run_jobs
    from kgrl.io import atomic_write_json
    from kgrl.progress import run_bar

    out = Path(out)
    src = source if isinstance(source, DrawingFile) else DrawingFile(source)
    f = out / DRAWING_FILE
    old = _previous(out, strokes, resume)
    plans = plan_strokes(out, strokes, base, Path(demos) if demos else None, str(src.path))
    if old is not None:
        refuse_changed(out, old, plans)
    _write_standards(out, plans)
    jobs = [_job(out, p) for p in plans if not finished(out / p.folder)]
    home = np.array([base.task.width / 2, 0.0])  # the pen starts over the canvas's near edge
    record = _record(src, plans, order_strokes(strokes, home), base)
    atomic_write_json(f, {**record, "status": "learning"})
    log.info(
        f"drawing: {len(strokes)} strokes, {len(jobs)} to learn ({len(strokes) - len(jobs)} finished), "
        f"{backend.workers if backend.kind == 'local' else backend.kind} at a time"
    )
    with run_bar(len(jobs), "strokes", progress) as on_done:  # a bar over the strokes as they end
        results = run_jobs(jobs, backend.kind, backend.address, backend.workers, on_done) if jobs else []
    failed = [(Path(j["out"]).name, r) for j, r in zip(jobs, results) if r.get("status") != "ok"]
    record["results"] = [_result(out / p.folder) for p in plans]
    record["status"] = "failed" if failed else "done"
    if failed:
        record["failed"] = [
            {"stroke": n, "error": r.get("error", ""), "traceback": r.get("traceback", "")} for n, r in failed
        ]
    atomic_write_json(f, record)
    if failed:
        raise failure_error(out, failed)
    return record


def _previous(out: Path, strokes: list[Stroke], resume: bool) -> dict | None:
    """The drawing run's ``drawing.json`` to resume (None for a new run), checked: it exists
    exactly when resuming, and its strokes are this drawing's (by folder)."""
    from kgrl.io import read_json

    f = out / DRAWING_FILE
    if f.exists() and not resume:
        raise RunFolderError(
            f"{out}: already holds a drawing run; pass --resume to continue it, or choose another --out"
        )
    if resume and not f.exists():
        raise RunFolderError(f"{out}: nothing to resume (no {DRAWING_FILE})")
    if not resume:
        return None
    old = checked_record(read_json(f), f, out)
    if [s["folder"] for s in old["strokes"]] != stroke_folders(strokes):
        raise RunFolderError(
            f"{f}: its strokes ({len(old['strokes'])}) are not this drawing's "
            f"({len(strokes)}); resume with the same --drawing"
        )
    return old


def refuse_changed(out: Path, old: dict, plans: list[StrokePlan]) -> None:
    """Refuse to resume a drawing run if a stroke that has begun learning is not the one it
    began with: its standard trajectory (:func:`_same_standard`: the SHA-256 of its CSV, in
    ``drawing.json`` and of the file its run reads), its demonstrations (the SHA-256 of what
    is read from them) or its run's options. A stroke not yet begun takes the drawing as it
    is now. Refused, not relearned: relearning would replace a finished stroke's files, and
    deleting the stroke's folder says so explicitly."""
    from kgrl.experiments.run import RunConfig, config_diff
    from kgrl.io import read_json

    begun = [(p, rec) for p, rec in zip(plans, old["strokes"]) if started(out / p.folder) or finished(out / p.folder)]
    saved = {}
    for p, _ in begun:
        f = out / p.folder / "config.json"
        saved[p.folder] = RunConfig.from_dict(read_json(f), str(f))
    changed = [p.folder for p, rec in begun if not _same_standard(out, p, rec)]
    redo = "learn the changed drawing in another --out, or delete its folder in the run to learn it again"
    if changed:
        raise RunFolderError(
            f"{out}: stroke(s) {', '.join(changed)} not the one(s) their runs learned (the standard "
            f"trajectory changed since): {redo}"
        )
    for p, rec in begun:
        cfg = saved[p.folder]
        was = rec.get("demos_sha256") if "demos_sha256" in rec else cfg.demos_path
        if was != (p.demos_sha256 if "demos_sha256" in rec else p.demos):
            said = f"--demos {Path(cfg.demos_path).parent}" if cfg.demos_path else "generated ones"
            raise RunFolderError(
                f"{out}: stroke {p.folder} was learned from other demonstrations ({said}); resume "
                f"with the ones it was learned from, or {redo}"
            )
        diff = [d for d in config_diff(cfg, p.config) if not d.startswith(("standard_path", "demos_path"))]
        if diff:
            raise RunFolderError(
                f"{out}: --resume with options that differ from stroke {p.folder}'s run: "
                f"{'; '.join(diff[:4])}; resume with the drawing's own options, or choose another --out"
            )


def _same_standard(out: Path, p: StrokePlan, rec: dict) -> bool:
    """Whether stroke ``p``'s standard is the one its run learned: the SHA-256 recorded in
    drawing.json and that of ``standards/NN_name.csv``, the file its run reads (either, if
    the other is gone; only files inside the drawing run are read)."""
    now = _sha256(p.csv)
    std = out / "standards" / f"{p.folder}.csv"
    learned = [rec.get("standard_sha256"), _sha256(std.read_bytes()) if std.is_file() else None]
    known = [h for h in learned if h is not None]
    return bool(known) and all(h == now for h in known)


def _write_standards(out: Path, plans: list[StrokePlan]) -> None:
    """``standards/NN_name.csv``, each stroke's standard (a file that holds it already is left)."""
    from kgrl.io import atomic_write_bytes

    for p in plans:
        std = out / "standards" / f"{p.folder}.csv"
        if not (std.is_file() and std.read_bytes() == p.csv):
            atomic_write_bytes(std, p.csv)


def _job(out: Path, p: StrokePlan) -> dict:
    """The scheduler's job of one stroke: a begun stroke resumes with its own config."""
    from kgrl.io import read_json

    run = out / p.folder
    cfg = read_json(run / "config.json") if started(run) else p.config.to_dict()
    return {"config": cfg, "out": str(run), "method": p.config.method, "seed": p.config.seed, "shape": p.stroke.name}


def _record(source: DrawingFile, plans: list[StrokePlan], order: list[int], base) -> dict:
    """``drawing.json``'s content before the strokes are learned."""
    from kgrl.provenance import provenance

    src = Path(source.path)
    return {
        "source": str(src.resolve()),
        "source_sha256": _sha256(src.read_bytes()) if src.is_file() else None,  # a folder: see standards/
        "drawing": asdict(source.fit),
        "strokes": [
            {
                "name": p.stroke.name,
                "folder": p.folder,
                "closed": p.stroke.closed,
                "length": p.stroke.length,
                "n_points": int(len(p.stroke.points)),
                "first": p.stroke.points[0].tolist(),
                "last": p.stroke.points[-1].tolist(),
                "standard_sha256": _sha256(p.csv),
                "demos": p.demos,
                "demos_sha256": p.demos_sha256,
            }
            for p in plans
        ],
        "order": order,
        "order_rule": "nearest first point to the pen, from the canvas's near edge centre",
        "seed_rule": "stroke k learns with SeedSequence((seed, k))'s first word mod 2**31 (BC, RL, demonstrations)",
        "config": base.to_dict(),
        "provenance": provenance(),
    }


def failure_error(out: Path, failed: list[tuple[str, dict]]) -> Exception:
    """The error a drawing run ends with when strokes failed in their workers, of the type
    the worker raised (:func:`kgrl.experiments.suite.run_job` sends its name, and an
    ``OSError``'s errno): a full disk is an ``OSError`` ENOSPC here too (the command exits 1),
    a bad input a :class:`KgrlError` (exit 2). A full disk anywhere is what is reported."""
    import kgrl.errors

    disk = [(n, r) for n, r in failed if r.get("errno") == errno.ENOSPC]
    name, r = (disk or failed)[0]
    more = f" (and {len(failed) - 1} more stroke(s): see {out / DRAWING_FILE})" if len(failed) > 1 else ""
    text = r.get("error", "").split(": ", 1)[-1]
    if r.get("errno") is not None:
        return OSError(r["errno"], f"{os.strerror(r['errno'])}, in stroke {name}{more}", r.get("filename"))
    cls = getattr(kgrl.errors, str(r.get("error_type")), None)
    if not (isinstance(cls, type) and issubclass(cls, KgrlError)):
        cls, text = RunFolderError, r.get("error", "")  # a bug: its type and text, the traceback in drawing.json
    return cls(f"{out}: stroke {name} failed: {text}{more}; fix the cause and run again with --resume")


def _result(run: Path) -> dict:
    """A finished stroke's numbers from its ``metrics.json``."""
    from kgrl.io import read_json

    if not finished(run):
        return {"status": "unfinished"}
    m = read_json(run / "metrics.json")
    b = m.get("bc", {})
    return {
        "status": "done",
        "bc_coverage": b.get("coverage"),
        "bc_closed": b.get("closed"),
        "bc_style": b.get("style"),
        "sampled_coverage": m.get("final", {}).get("coverage"),
        "wall_time_s": m.get("wall_time_s"),
        "env_steps": m.get("env_steps", {}).get("total"),
        "state": m.get("state", "position"),
    }


def checked_record(d, f: Path, folder: Path) -> dict:
    """``drawing.json``'s content ``d`` (read from ``f`` in the drawing run ``folder``), its
    strokes checked: each names a stroke folder that is a plain name (no separator, not
    ``..``) and lies inside ``folder`` once resolved — a drawing.json never leads a read
    elsewhere — and ``order`` is a permutation of them."""
    if not isinstance(d, dict) or not isinstance(d.get("strokes"), list) or not d["strokes"]:
        raise RunFolderError(f"{f}: no strokes")
    for k, s in enumerate(d["strokes"]):
        name = s.get("folder") if isinstance(s, dict) else None
        if not isinstance(name, str) or not isinstance(s.get("name"), str):
            raise RunFolderError(f"{f}: stroke {k} has no 'folder' and 'name' (not a drawing.json kgrl wrote)")
        if name in ("", ".", "..") or Path(name).name != name or "\\" in name:
            raise RunFolderError(f"{f}: stroke {k}'s folder {name!r} is not a folder of the drawing run")
        real = (folder / name).resolve()
        if not real.is_relative_to(folder.resolve()):
            raise RunFolderError(f"{f}: stroke {k}'s folder {name!r} leads outside the drawing run (to {real})")
    order = d.get("order")
    n = len(d["strokes"])
    if not isinstance(order, list) or sorted(o if isinstance(o, int) else -1 for o in order) != list(range(n)):
        raise RunFolderError(f"{f}: 'order' is not a permutation of its {n} strokes")
    return d


def load_drawing_run(folder: str | Path) -> dict:
    """``drawing.json`` of a finished drawing run, checked (:func:`checked_record`); its
    strokes' runs have finished."""
    from kgrl.io import read_json

    folder = Path(folder)
    f = folder / DRAWING_FILE
    if not f.is_file():
        raise RunFolderError(f"{folder}: not a drawing run (no {DRAWING_FILE})")
    d = checked_record(read_json(f), f, folder)
    missing = [s["folder"] for s in d["strokes"] if not finished(folder / s["folder"])]
    if missing:
        raise RunFolderError(
            f"{folder}: stroke(s) {', '.join(missing)} not finished; continue with kgrl train --drawing ... --resume"
        )
    return d


__all__ = [
    "stroke_seed",
    "learn_drawing",
    "DrawingFile",
    "load_drawing_run",
    "checked_record",
    "plan_strokes",
    "refuse_changed",
    "failure_error",
    "standard_csv",
    "demos_sha256",
    "stroke_folders",
    "finished",
    "started",
    "DRAWING_FILE",
]
