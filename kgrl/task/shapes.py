r"""A suite of standard trajectories of different character, in canvas units.

Every shape is drawn around the canvas centre (300, 250) of the default 600 × 500 canvas,
in drawing order, densely sampled (≤ 1 unit between vertices). ``kgrl shapes`` lists them
and draws a contact sheet; ``--standard NAME`` selects one wherever ``--standard FILE``
works.

| name | character | closed | length (units) |
|---|---|---|---|
| ``flower`` | the paper's five-petal rose | yes | 600 |
| ``circle`` | constant curvature | yes | 566 |
| ``heart`` | two cusps (top, bottom) | yes | 613 |
| ``star`` | five sharp corners | yes | 859 |
| ``figure_eight`` | crosses itself | yes | 869 |
| ``rounded_square`` | straight edges, round corners | yes | 709 |
| ``s_curve`` | open, two bends | no | 479 |
| ``spiral`` | open, long (2.5 turns) | no | 1147 |
| ``elle`` | open cursive "elle": loops of two heights | no | 1093 |
| ``zigzag`` | open, sharp reversals | no | 805 |
| ``tick`` | open, short check mark | no | 191 |
| ``bell`` | cursive word (script font): b, e, two l loops | no | ~2170 |
| ``belle`` | cursive word: loops of two heights, crossing themselves | no | ~2040 |
| ``lel`` | cursive word: tall loops around a small one | no | ~2270 |
| ``hello`` | cursive word, a signature-like stroke | no | ~2050 |

The cursive words are Hershey's single-stroke script glyphs (``scripts``, from the
``hershey-fonts`` package), joined into one stroke where a letter ends within
:data:`JOIN_GAP` units of the next one's start, scaled to :data:`WORD_WIDTH` units wide.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, DemoFileError
from kgrl.task.canvas import TaskConfig
from kgrl.task.stroke import StandardTrajectory, flower_curve

CENTER = np.array([300.0, 250.0])


def _dense(poly: np.ndarray, closed: bool, spacing: float = 1.0) -> np.ndarray:
    """Resample a polyline every ``spacing`` units of arc length, keeping its corners."""
    pts = np.vstack([poly, poly[:1]]) if closed else poly
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / spacing)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    dense = np.vstack(out)
    return dense[:-1] if closed else dense


def _curve(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([x, y], axis=1) + CENTER


def circle(n: int = 720) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return _curve(90 * np.cos(t), 90 * np.sin(t))


def heart(n: int = 900) -> np.ndarray:
    """The classic heart curve, from its top cusp, counter-clockwise."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = 16 * np.sin(t) ** 3
    y = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    return _curve(-6.0 * x, 6.0 * (y - 2.5))


def star(points: int = 5, outer: float = 120.0, inner: float = 48.0) -> np.ndarray:
    ang = np.pi / 2 + np.arange(2 * points) * np.pi / points
    r = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return _dense(_curve(r * np.cos(ang), r * np.sin(ang)), closed=True)


def figure_eight(n: int = 900) -> np.ndarray:
    """Lemniscate of Gerono turned on its side: crosses itself at the centre."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return _curve(170 * np.sin(t), 110 * np.sin(t) * np.cos(t))


def rounded_square(side: float = 190.0, radius: float = 30.0, n_arc: int = 40) -> np.ndarray:
    h = side / 2 - radius
    pts = []
    for k, (cx, cy) in enumerate([(h, -h), (h, h), (-h, h), (-h, -h)]):  # corners, CCW
        a = np.linspace(-np.pi / 2 + k * np.pi / 2, k * np.pi / 2, n_arc)
        pts.append(np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], 1))
    return _dense(np.vstack(pts) + CENTER, closed=True)


def s_curve(n: int = 700) -> np.ndarray:
    """An S drawn top to bottom: two opposite bends."""
    u = np.linspace(0, 1, n)
    return _curve(95 * np.sin(2 * np.pi * u) * (1 - 0.15 * u), 150 - 300 * u)


def spiral(n: int = 1800, turns: float = 2.5, r0: float = 15.0, r1: float = 130.0) -> np.ndarray:
    """Archimedean spiral from the centre outwards, counter-clockwise."""
    th = np.linspace(0, 2 * np.pi * turns, n)
    r = r0 + (r1 - r0) * th / th[-1]
    return _curve(r * np.cos(th), r * np.sin(th))


def elle(n_per_loop: int = 400) -> np.ndarray:
    """Cursive "elle": loops on a baseline (prolate trochoid arcs), e small and l tall,
    with a lead-in and a lead-out stroke."""
    heights = (60.0, 150.0, 150.0, 60.0)
    k, d = 11.0, 24.0  # advance per radian < loop radius -> the pen goes back: a loop
    x0, base = -150.0, -60.0
    parts = [np.stack([np.linspace(x0 - 30, x0, 30), np.linspace(base - 10, base, 30)], 1)]
    for h in heights:
        t = np.linspace(0, 2 * np.pi, n_per_loop)
        parts.append(np.stack([x0 + k * t - d * np.sin(t), base + h * (1 - np.cos(t)) / 2], 1))
        x0 += k * 2 * np.pi
    parts.append(np.stack([np.linspace(x0, x0 + 30, 30), np.linspace(base, base + 10, 30)], 1))
    return np.vstack(parts) + CENTER


def zigzag(teeth: int = 6, width: float = 360.0, height: float = 120.0) -> np.ndarray:
    x = np.linspace(-width / 2, width / 2, teeth + 1)
    y = np.where(np.arange(teeth + 1) % 2 == 0, -height / 2, height / 2)
    return _dense(_curve(x, y), closed=False)


def tick() -> np.ndarray:
    return _dense(np.array([[255.0, 262.0], [290.0, 222.0], [375.0, 330.0]]), closed=False)


def flower() -> np.ndarray:
    return flower_curve()


WORD_WIDTH = 440.0
"""Width of a cursive word on the canvas, units."""
JOIN_GAP = 30.0
"""Letters of a cursive word are joined when one ends within this many units (in the font's
coordinates, 100 units high) of where the next begins; a larger gap is a pen lift (an error:
the suite's words are single strokes)."""


def cursive(word: str) -> np.ndarray:
    """``word`` in Hershey's script font as one stroke: the glyphs' segments chained, letters
    joined by a straight piece where they almost meet, scaled to :data:`WORD_WIDTH` units wide
    and centred on the canvas (y up)."""
    from HersheyFonts import HersheyFonts

    font = HersheyFonts()
    font.load_default_font("scripts")
    font.normalize_rendering(100)
    chains: list[list] = []
    for a, b in font.lines_for_text(word):
        if chains and np.allclose(chains[-1][-1], a):
            chains[-1].append(b)
        else:
            chains.append([a, b])
    for prev, nxt in zip(chains, chains[1:]):
        gap = float(np.linalg.norm(np.subtract(nxt[0], prev[-1])))
        if gap > JOIN_GAP:
            raise ConfigError(
                f"cursive word {word!r}: a pen lift of {gap:.0f} font units; the suite's words are single strokes"
            )
    pts = np.array([p for c in chains for p in c], dtype=np.float64)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
    pts = pts[keep]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pts = (pts - (lo + hi) / 2) * (WORD_WIDTH / (hi[0] - lo[0]))
    return _dense(pts + CENTER, closed=False)


SHAPES = {
    "flower": (flower, True, "the paper's five-petal rose"),
    "circle": (circle, True, "constant curvature"),
    "heart": (heart, True, "two cusps"),
    "star": (star, True, "five sharp corners"),
    "figure_eight": (figure_eight, True, "crosses itself"),
    "rounded_square": (rounded_square, True, "straight edges, round corners"),
    "s_curve": (s_curve, False, "open, two bends"),
    "spiral": (spiral, False, "open, long"),
    "elle": (elle, False, "open cursive 'elle', loops"),
    "zigzag": (zigzag, False, "open, sharp reversals"),
    "tick": (tick, False, "open, short"),
    "bell": (lambda: cursive("bell"), False, "cursive word 'bell'"),
    "belle": (lambda: cursive("belle"), False, "cursive word 'belle'"),
    "lel": (lambda: cursive("lel"), False, "cursive word 'lel'"),
    "hello": (lambda: cursive("hello"), False, "cursive word 'hello', signature-like"),
}
"""name -> (builder () -> (n, 2) points, closed, character)."""


def shape_points(name: str) -> tuple[np.ndarray, bool]:
    """``(points (n, 2), closed)`` of a suite shape; a ``ConfigError`` lists the names."""
    if name not in SHAPES:
        raise ConfigError(f"unknown shape {name!r}; the suite has: {', '.join(SHAPES)}")
    build, closed, _ = SHAPES[name]
    return np.asarray(build(), dtype=np.float64), closed


def standard(
    spec: str | Path, config: TaskConfig | None = None, closed: bool | None = None, option: str = "--standard"
) -> StandardTrajectory:
    """The standard trajectory ``spec`` names: a suite shape, or a CSV/NPZ polyline file.

    A name that is neither a shape nor an existing file is an error listing the shapes; the
    error names ``option``, the command-line option the name came from.
    """
    cfg = config or TaskConfig()
    s = str(spec)
    if not s.strip():
        raise DemoFileError(f"{option} '': name a suite shape or a CSV/NPZ file (omit it for the flower)")
    if s in SHAPES:
        if s == "flower" and closed is not False:
            return StandardTrajectory.flower()
        pts, is_closed = shape_points(s)
        return StandardTrajectory(pts, closed=is_closed if closed is None else closed, name=s)
    p = Path(s)
    if not p.exists() and p.is_symlink():
        raise DemoFileError(f"{option} {s}: a symbolic link that leads nowhere (missing target, or a loop)")
    if not p.exists() and p.suffix.lower() not in (".csv", ".npz"):
        raise DemoFileError(f"{option} {s}: neither a suite shape ({', '.join(SHAPES)}) nor a CSV/NPZ file")
    std = StandardTrajectory.from_file(p, cfg, closed)
    if std.length() < MIN_STROKE_CELLS * cfg.cell:
        raise DemoFileError(
            f"{p}: the stroke is {std.length():.3g} units long, shorter than "
            f"{MIN_STROKE_CELLS} reward cells ({MIN_STROKE_CELLS * cfg.cell:g} units): "
            "nothing to learn"
        )
    return std


MIN_STROKE_CELLS = 5
"""A standard trajectory spans at least this many reward cells."""


__all__ = ["SHAPES", "shape_points", "standard"]
