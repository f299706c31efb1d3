"""A drawing: several strokes drawn one after another with the pen lifted between them.

Read from an SVG file (:func:`read_svg`, with `svgelements`: paths, polylines, polygons, lines,
rectangles, circles, ellipses and their curves; every ``transform`` and the ``viewBox``
applied) or from a folder with one standard-trajectory CSV per stroke
(:func:`read_stroke_folder`). An SVG is fitted into the canvas: scaled uniformly so its
strokes' bounding box fills the canvas less a ``margin`` on each side, centred, with the
SVG's y axis (down) flipped to the canvas's (up). Each subpath of an element is a stroke,
sampled every ``sample_step`` units of arc length; a subpath that ends with ``Z`` (or a
circle, an ellipse, a rectangle, a polygon) is closed. Only what a viewer draws becomes a
stroke (:mod:`kgrl.task.svg`: not what is hidden, nor an unused ``<symbol>``).

The work is bounded before it is done: the SVG's elements and path data as it is streamed
(:mod:`kgrl.task.svg`), its strokes (:data:`MAX_STROKES`) and segments (:data:`MAX_SEGMENTS`)
before any is sampled, each stroke's points (:data:`MAX_STROKE_POINTS`, from its length and
``sample_step``) before they are made. A curve is sampled in canvas units, so the SVG's own
units (a viewBox of 2e9) cost nothing.

:func:`order_strokes` chooses the order the arm draws them in (the rule is in its docstring).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError, DemoFileError
from kgrl.task.canvas import TaskConfig

MAX_STROKES = 50
"""A drawing has at most this many strokes (each is a run of its own)."""
MAX_STROKE_POINTS = 100_000
"""Most points a stroke may have once sampled (its length over ``sample_step``): a standard
trajectory is a run's polyline, read, written and searched whole."""
MIN_SAMPLE_STEP = 0.1
"""Finest ``sample_step``, units: a twentieth of the default reward cell (2 units); finer adds
points the reward map cannot tell apart."""
MAX_SEGMENTS = 20_000
"""Most path segments (lines, curves, arcs) the drawn strokes of an SVG may have: each is
sampled on its own (about 30 µs a segment)."""
MAX_STROKE_FILE = 16_000_000
"""Largest stroke CSV of a folder, bytes (100,000 points take about 2.5 MB)."""
COARSE = 16
"""Intervals a curved segment is first sampled at, to find the drawing's extent and length."""
DENSE = 4
"""Points per ``sample_step`` a curved segment is sampled at, on the canvas, before the
stroke is resampled by arc length."""


@dataclass(frozen=True)
class DrawingConfig:
    """How a drawing file becomes strokes on the canvas."""

    margin: float = 40.0
    """Free canvas kept around the fitted SVG on every side, units."""
    sample_step: float = 2.0
    """Arc length between a stroke's points, units (at least 0.1)."""
    min_length: float = 60.0
    """Shortest stroke accepted, units (a stroke is a run of RL and BC of its own: one of a
    few cells teaches nothing and draws as a dot)."""
    closed_tolerance: float = 1.0
    """A stroke from a folder whose ends are this close is closed, units."""

    def __post_init__(self) -> None:
        require(self, "non_negative", "margin", "closed_tolerance")
        require(self, "positive", "sample_step", "min_length")
        if self.sample_step < MIN_SAMPLE_STEP:
            raise ConfigError(
                f"sample_step must be >= {MIN_SAMPLE_STEP:g} units, got {self.sample_step:g} (a "
                "twentieth of a reward cell; finer adds points the reward map cannot tell apart)",
                field="sample_step",
            )


@dataclass(frozen=True)
class Stroke:
    """One stroke of a drawing, in canvas units (y up)."""

    name: str  # the SVG element's id (``#k`` for a subpath k > 0), or the CSV's file name
    points: np.ndarray  # (n, 2)
    closed: bool

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def _sample(points: np.ndarray, step: float, where: str) -> np.ndarray:
    """``points`` resampled every ``step`` units of arc length (both ends kept); a stroke that
    would have more than :data:`MAX_STROKE_POINTS` is refused before they are made."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    _check_points(s[-1], step, where)
    n = max(int(np.ceil(s[-1] / step)), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])])


def _check_points(length: float, step: float, where: str) -> None:
    """Refuse a stroke of ``length`` units whose samples every ``step`` would be too many."""
    n = length / step
    if not n <= MAX_STROKE_POINTS:  # NaN too
        raise DemoFileError(
            f"{where} is {length:,.0f} units long on the canvas: at --drawing-sample-step {step:g} "
            f"that is {n:,.0f} points, more than {MAX_STROKE_POINTS:,}; give a larger step or "
            "a shorter stroke"
        )


def stroke_name(text) -> str:
    """An element's id as a stroke's name: printable, on one line, at most 64 characters (a
    path is made of it only through :func:`safe_name`)."""
    return " ".join("".join(c if c.isprintable() else " " for c in str(text)).split())[:64]


def _svg_subpaths(path: Path) -> list[tuple[str, list, bool]]:
    """``[(name, segments, closed)]``: each drawn subpath's svgelements segments, in SVG units.
    More than :data:`MAX_STROKES` strokes or :data:`MAX_SEGMENTS` segments are refused here,
    before any is sampled."""
    import svgelements as se

    from kgrl.task.svg import drawn_shapes

    out, n_segs = [], 0
    for k, e in drawn_shapes(path):
        tag = type(e).__name__
        name = stroke_name(getattr(e, "id", None) or "") or f"{tag.lower()}-{k}"
        if isinstance(e, se.Text | se.Image):
            raise DemoFileError(
                f"{path}: {name} is an SVG <{tag.lower()}>, which has no strokes; "
                "convert it to paths (e.g. Inkscape: Path > Object to Path) or remove it"
            )
        p = se.Path(e)
        p.reify()  # the element's transforms (its own, its groups', the viewBox's) into the points
        shape_closed = isinstance(e, se.Circle | se.Ellipse | se.Rect | se.Polygon)
        for j, sub in enumerate(p.as_subpaths()):
            segs = [s for s in se.Path(sub).segments() if not isinstance(s, se.Move)]
            if segs:
                out.append((name if j == 0 else f"{name}#{j}", segs, isinstance(segs[-1], se.Close) or shape_closed))
                n_segs += len(segs)
        if len(out) > MAX_STROKES:
            raise DemoFileError(
                f"{path}: more than {MAX_STROKES} strokes (each is a run of its own); simplify the drawing"
            )
        if n_segs > MAX_SEGMENTS:
            raise DemoFileError(
                f"{path}: its strokes have more than {MAX_SEGMENTS:,} segments; simplify its paths "
                "(e.g. Inkscape: Path > Simplify)"
            )
    if not out:
        raise DemoFileError(
            f"{path}: no strokes (paths, lines, polylines, polygons, circles, ellipses or rectangles) in the SVG"
        )
    return out


def _segment_points(segs: list, counts: list[int]) -> list[np.ndarray]:
    """Segment i sampled at ``counts[i] + 1`` uniform parameters (a straight one at its ends)."""
    import svgelements as se

    return [
        np.asarray(s.npoint(np.linspace(0.0, 1.0, 2 if isinstance(s, se.Linear) else n + 1)), float).reshape(-1, 2)
        for s, n in zip(segs, counts)
    ]


def _joined(parts: list[np.ndarray]) -> np.ndarray:
    """Consecutive segments' points as one polyline (each shared end once)."""
    return np.concatenate([parts[0][:1], *(p[1:] for p in parts)])


def _fit_scale(pts: np.ndarray, task: TaskConfig, config: DrawingConfig) -> tuple[float, np.ndarray]:
    """The uniform scale that fits the bounding box of ``pts`` (SVG units) into the canvas
    less the margin, and the box's centre."""
    lo, hi = pts.min(0), pts.max(0)
    w, h = max(hi[0] - lo[0], 1e-12), max(hi[1] - lo[1], 1e-12)
    room_w, room_h = task.width - 2 * config.margin, task.height - 2 * config.margin
    if room_w <= 0 or room_h <= 0:
        raise ConfigError(
            f"--drawing-margin {config.margin:g}: leaves no room on the {task.width:g} x {task.height:g} canvas",
            field="margin",
        )
    return min(room_w / w, room_h / h), (lo + hi) / 2


def _dense(path: Path, subs: list, task: TaskConfig, config: DrawingConfig) -> list[np.ndarray]:
    """Each subpath as a polyline dense on the canvas (:data:`DENSE` points per
    ``sample_step`` along its curves), in SVG units over the largest coordinate (so no length
    overflows, whatever the SVG's units). A first pass of :data:`COARSE` intervals per curve
    gives the drawing's extent and each stroke's length, so a stroke too long for its
    samples is refused before the dense points are made."""
    coarse = [_segment_points(segs, [COARSE] * len(segs)) for _, segs, _ in subs]
    allp = np.concatenate([p for parts in coarse for p in parts])
    if not np.isfinite(allp).all():
        raise DemoFileError(f"{path}: a path has non-finite coordinates (or beyond 1e308)")
    unit = max(float(np.abs(allp).max()), 1e-300)
    scale, _ = _fit_scale(allp / unit, task, config)
    step = config.sample_step
    out = []
    for k, ((name, segs, _), parts) in enumerate(zip(subs, coarse)):
        seg_len = np.array([np.linalg.norm(np.diff(p / unit, axis=0), axis=1).sum() for p in parts]) * scale
        _check_points(float(seg_len.sum()), step, f"{path}: stroke {k} ({name})")
        counts = np.maximum(COARSE, np.ceil(1.1 * DENSE * seg_len / step)).astype(int).tolist()
        out.append(_joined(_segment_points(segs, counts)) / unit)
    if not np.isfinite(np.concatenate(out)).all():
        raise DemoFileError(f"{path}: a path has non-finite coordinates (or beyond 1e308)")
    return out


def read_svg(
    path: str | Path, task: TaskConfig = TaskConfig(), config: DrawingConfig = DrawingConfig()
) -> list[Stroke]:
    """The strokes of an SVG file, fitted into the canvas (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise DemoFileError(f"--drawing {path}: no such file")
    subs = _svg_subpaths(path)
    dense = _dense(path, subs, task, config)
    scale, (cx, cy) = _fit_scale(np.concatenate(dense), task, config)
    strokes = []
    for k, ((name, _, closed), pts) in enumerate(zip(subs, dense)):
        uv = np.column_stack(
            [task.width / 2 + scale * (pts[:, 0] - cx), task.height / 2 - scale * (pts[:, 1] - cy)]
        )  # SVG y is down
        uv = np.clip(uv, 0.0, [task.width, task.height])  # inside by construction, up to rounding
        strokes.append(Stroke(name, _sample(uv, config.sample_step, f"{path}: stroke {k} ({name})"), closed))
    return _checked(strokes, str(path), task, config)


def read_stroke_folder(
    path: str | Path, task: TaskConfig = TaskConfig(), config: DrawingConfig = DrawingConfig()
) -> list[Stroke]:
    """One stroke per ``*.csv`` in ``path`` (sorted by name), in canvas units as given; a
    stroke whose ends meet (``closed_tolerance``) is closed."""
    from kgrl.task.files import load_trajectory_file

    path = Path(path)
    files = sorted(path.glob("*.csv"))
    if not files:
        raise DemoFileError(f"--drawing {path}: no stroke CSV files (x,y per line) in the folder")
    if len(files) > MAX_STROKES:
        raise DemoFileError(
            f"--drawing {path}: {len(files)} stroke CSV files, more than {MAX_STROKES} (each is a "
            "run of its own); simplify the drawing"
        )
    strokes = []
    for f in files:
        inside(f, path, "--drawing")
        if f.stat().st_size > MAX_STROKE_FILE:
            raise DemoFileError(
                f"{f}: {f.stat().st_size / 1e6:,.1f} MB, more than a stroke's {MAX_STROKE_FILE / 1e6:g} MB "
                f"(at most {MAX_STROKE_POINTS:,} points)"
            )
        pts = load_trajectory_file(f, task)
        closed = bool(np.linalg.norm(pts[0] - pts[-1]) <= config.closed_tolerance)
        strokes.append(Stroke(stroke_name(f.stem), _sample(pts, config.sample_step, str(f)), closed))
    return _checked(strokes, str(path), task, config)


def inside(p: Path, folder: Path, option: str) -> Path:
    """``p`` resolved, refused unless it lies in ``folder`` (resolved): a name read from a file
    or a link in the folder never leads a read elsewhere."""
    real, home = Path(p).resolve(), Path(folder).resolve()
    if not real.is_relative_to(home):
        raise DemoFileError(
            f"{option} {folder}: {p} leads outside the folder (to {real}); only what is inside it is read"
        )
    return real


EXAMPLES = Path(__file__).resolve().parent / "drawings"
"""The drawings that ship with kgrl (``flower``: petals, heart, stem and two leaves)."""


def examples() -> list[str]:
    """Names of the shipped drawings."""
    return sorted(p.stem for p in EXAMPLES.glob("*.svg"))


def drawing_path(spec: str | Path) -> Path:
    """The file or folder ``spec`` names: a shipped drawing's name (:func:`examples`), or a path."""
    s = str(spec)
    if not s.strip():
        raise DemoFileError(
            f"--drawing '': name an SVG file, a folder of stroke CSVs or a shipped drawing ({', '.join(examples())})"
        )
    if s in examples():
        return EXAMPLES / f"{s}.svg"
    p = Path(s)
    if not p.exists():
        raise DemoFileError(
            f"--drawing {s}: no such file or folder, and not a shipped drawing ({', '.join(examples())})"
        )
    return p


def read_drawing(
    path: str | Path, task: TaskConfig = TaskConfig(), config: DrawingConfig = DrawingConfig()
) -> list[Stroke]:
    """An SVG file, a folder of stroke CSVs (see :func:`read_svg`, :func:`read_stroke_folder`)
    or the name of a shipped drawing."""
    p = drawing_path(path)
    if p.is_dir():
        return read_stroke_folder(p, task, config)
    if p.suffix.lower() != ".svg":
        raise DemoFileError(f"--drawing {p}: expected an .svg file or a folder of stroke CSVs")
    return read_svg(p, task, config)


def _checked(strokes: list[Stroke], source: str, task: TaskConfig, config: DrawingConfig) -> list[Stroke]:
    if len(strokes) > MAX_STROKES:
        raise DemoFileError(
            f"{source}: {len(strokes)} strokes, more than {MAX_STROKES} (each is a run of "
            "its own); simplify the drawing"
        )
    for k, s in enumerate(strokes):
        where = f"{source}: stroke {k} ({s.name})"
        if s.length < config.min_length:
            raise DemoFileError(
                f"{where} is {s.length:.1f} units long on the canvas, shorter than "
                f"--drawing-min-length {config.min_length:g}: too small to learn; "
                "enlarge it, join it to a neighbour or remove it"
            )
        out = ((s.points < 0) | (s.points > [task.width, task.height])).any(axis=1)
        if out.any():
            raise DemoFileError(
                f"{where} leaves the canvas [0, {task.width:g}] x [0, {task.height:g}] ({out.sum()} points)"
            )
    names = [s.name for s in strokes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DemoFileError(f"{source}: stroke names repeat ({', '.join(dup)}); give each element its own id")
    return strokes


def order_strokes(strokes: list[Stroke], start: np.ndarray) -> list[int]:
    """The order to draw ``strokes`` in, from the pen's position ``start`` (canvas units).

    Rule: nearest neighbour — next is the undrawn stroke whose first point is nearest to
    where the pen is (the last stroke's end, or ``start``); ties go to the earlier stroke.
    Strokes are never reversed: each is drawn in its own direction, the one its
    demonstrations and policy know. Greedy: short travel, not the shortest.
    """
    firsts = np.array([s.points[0] for s in strokes])
    left = list(range(len(strokes)))
    at = np.asarray(start, dtype=np.float64)
    order = []
    while left:
        d = np.linalg.norm(firsts[left] - at, axis=1)
        k = left.pop(int(np.argmin(d)))
        order.append(k)
        at = strokes[k].points[-1]
    return order


class DrawingTask:
    """A drawing's strokes as one canvas, for scoring the whole drawing: the strokes' shared
    grid (``config``) and the cell-wise maximum of their reward maps (``reward_map``), so a
    cell two strokes share is paid once."""

    def __init__(self, tasks: list):
        if not tasks:
            raise ConfigError("a drawing needs at least one stroke")
        grid = {(t.config.width, t.config.height, t.config.cell) for t in tasks}
        if len(grid) > 1:
            raise ConfigError(f"the strokes of a drawing must share one canvas grid, got {sorted(grid)}")
        self.tasks = list(tasks)
        self.config = tasks[0].config
        self.reward_map = np.max(np.stack([t.reward_map for t in tasks]), axis=0)

    @property
    def standards(self) -> list:
        return [t.standard for t in self.tasks]


def safe_name(name: str) -> str:
    """A file-system-safe folder name for a stroke: letters, digits, ``_``, ``-`` and single
    inner ``.`` only (no separator, never ``..``), at most 64 characters."""
    return re.sub(r"\.{2,}", ".", re.sub(r"[^A-Za-z0-9_.-]+", "_", name)).strip("._")[:64].strip("._") or "stroke"


__all__ = [
    "DrawingConfig",
    "DrawingTask",
    "Stroke",
    "EXAMPLES",
    "examples",
    "drawing_path",
    "read_svg",
    "read_stroke_folder",
    "read_drawing",
    "order_strokes",
    "safe_name",
    "stroke_name",
    "inside",
    "MAX_STROKES",
    "MAX_STROKE_POINTS",
    "MIN_SAMPLE_STEP",
]
