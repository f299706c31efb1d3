"""A drawing: several strokes drawn one after another with the pen lifted between them.

Read from an SVG file (:func:`read_svg`, with `svgelements`: paths, polylines, polygons, lines,
rectangles, circles, ellipses and their curves; every ``transform`` and the ``viewBox``
applied) or from a folder with one standard-trajectory CSV per stroke
(:func:`read_stroke_folder`). An SVG is fitted into the canvas: scaled uniformly so its
strokes' bounding box fills the canvas less a ``margin`` on each side, centred, with the
SVG's y axis (down) flipped to the canvas's (up). Each subpath of an element is a stroke,
sampled every ``sample_step`` units of arc length; a subpath that ends with ``Z`` (or a
circle, an ellipse, a rectangle, a polygon) is closed.

:func:`order_strokes` chooses the order the arm draws them in (the rule is in its docstring).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError, DemoFileError
from kgrl.task.canvas import TaskConfig

MAX_STROKES = 50
"""A drawing has at most this many strokes (each is a run of its own)."""


@dataclass(frozen=True)
class DrawingConfig:
    """How a drawing file becomes strokes on the canvas."""

    margin: float = 40.0
    """Free canvas kept around the fitted SVG on every side, units."""
    sample_step: float = 2.0
    """Arc length between a stroke's points, units."""
    min_length: float = 60.0
    """Shortest stroke accepted, units (a stroke is a run of RL and BC of its own: one of a
    few cells teaches nothing and draws as a dot)."""
    closed_tolerance: float = 1.0
    """A stroke from a folder whose ends are this close is closed, units."""

    def __post_init__(self) -> None:
        require(self, "non_negative", "margin", "closed_tolerance")
        require(self, "positive", "sample_step", "min_length")


@dataclass(frozen=True)
class Stroke:
    """One stroke of a drawing, in canvas units (y up)."""

    name: str  # the SVG element's id (``#k`` for a subpath k > 0), or the CSV's file name
    points: np.ndarray  # (n, 2)
    closed: bool

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def _sample(points: np.ndarray, step: float) -> np.ndarray:
    """``points`` resampled every ``step`` units of arc length (both ends kept)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / step)), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])])


def _svg_subpaths(path: Path) -> tuple[list[tuple[str, np.ndarray, bool]], tuple[float, float, float, float]]:
    """``[(name, dense points in SVG units, closed)]`` and the bounding box of all of them."""
    import svgelements as se

    try:
        ET.parse(path)  # svgelements skips what it cannot parse; a malformed file is an error here
    except ET.ParseError as exc:
        raise DemoFileError(f"{path}: not a valid SVG file (malformed XML: {exc})") from None
    try:
        svg = se.SVG.parse(str(path), reify=True)
    except Exception as exc:  # svgelements raises assorted errors on odd input
        raise DemoFileError(f"{path}: cannot read the SVG ({type(exc).__name__}: {exc})") from None
    out = []
    for k, e in enumerate(svg.elements()):
        tag = type(e).__name__
        if tag.lower() in ("text", "image") or isinstance(e, (se.Text, se.Image)):
            name = getattr(e, "id", None) or f"element {k}"
            raise DemoFileError(
                f"{path}: {name} is an SVG <{tag.lower()}>, which has no strokes; "
                "convert it to paths (e.g. Inkscape: Path > Object to Path) or remove it"
            )
        if not isinstance(e, se.Shape):
            continue
        name = e.id or f"{tag.lower()}-{k}"
        p = se.Path(e)
        p.reify()  # the element's transforms (its own, its groups', the viewBox's) into the points
        for j, sub in enumerate(p.as_subpaths()):
            sub = se.Path(sub)
            segs = [s for s in sub.segments() if not isinstance(s, se.Move)]
            if not segs:
                continue
            length = sub.length(error=1e-4)
            n = max(int(np.ceil(length / 0.25)), 8)  # dense: curves sampled at 1/4 SVG unit
            pts = np.asarray(sub.npoint(np.linspace(0.0, 1.0, n + 1)), dtype=np.float64).reshape(-1, 2)
            closed = isinstance(segs[-1], se.Close) or isinstance(e, (se.Circle, se.Ellipse, se.Rect, se.Polygon))
            out.append((name if j == 0 else f"{name}#{j}", pts, bool(closed)))
    if not out:
        raise DemoFileError(
            f"{path}: no strokes (paths, lines, polylines, polygons, circles, ellipses or rectangles) in the SVG"
        )
    allp = np.concatenate([p for _, p, _ in out])
    if not np.isfinite(allp).all():
        raise DemoFileError(f"{path}: a path has non-finite coordinates")
    lo, hi = allp.min(0), allp.max(0)
    return out, (lo[0], lo[1], hi[0], hi[1])


def read_svg(
    path: str | Path, task: TaskConfig = TaskConfig(), config: DrawingConfig = DrawingConfig()
) -> list[Stroke]:
    """The strokes of an SVG file, fitted into the canvas (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise DemoFileError(f"--drawing {path}: no such file")
    subs, (x0, y0, x1, y1) = _svg_subpaths(path)
    w, h = max(x1 - x0, 1e-12), max(y1 - y0, 1e-12)
    room_w, room_h = task.width - 2 * config.margin, task.height - 2 * config.margin
    if room_w <= 0 or room_h <= 0:
        raise ConfigError(
            f"--drawing-margin {config.margin:g}: leaves no room on the {task.width:g} x {task.height:g} canvas",
            field="margin",
        )
    scale = min(room_w / w, room_h / h)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    strokes = []
    for name, pts, closed in subs:
        uv = np.column_stack(
            [task.width / 2 + scale * (pts[:, 0] - cx), task.height / 2 - scale * (pts[:, 1] - cy)]
        )  # SVG y is down
        uv = np.clip(uv, 0.0, [task.width, task.height])  # inside by construction, up to rounding
        strokes.append(Stroke(name, _sample(uv, config.sample_step), closed))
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
    strokes = []
    for f in files:
        pts = load_trajectory_file(f, task)
        closed = bool(np.linalg.norm(pts[0] - pts[-1]) <= config.closed_tolerance)
        strokes.append(Stroke(f.stem, _sample(pts, config.sample_step), closed))
    return _checked(strokes, str(path), task, config)


EXAMPLES = Path(__file__).resolve().parent / "drawings"
"""The drawings that ship with kgrl (``flower``: petals, heart, stem and two leaves)."""


def examples() -> list[str]:
    """Names of the shipped drawings."""
    return sorted(p.stem for p in EXAMPLES.glob("*.svg"))


def drawing_path(spec: str | Path) -> Path:
    """The file or folder ``spec`` names: a shipped drawing's name (:func:`examples`), or a path."""
    s = str(spec)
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
    """A file-system-safe folder name for a stroke."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "stroke"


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
    "MAX_STROKES",
]
