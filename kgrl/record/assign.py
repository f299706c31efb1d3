r"""Which stroke of a drawing each stroke of a demonstration is: an optimal assignment.

A person draws a drawing's strokes in any order — the dot of an i before or after the word,
the underline first — so the strokes of a demonstration (split at its pen lifts) are matched
to the template's strokes by *place and shape*, not by their order. Every stroke, drawn or
template, is resampled to ``n_points`` points evenly spaced along its arc length (so a
stroke is compared as a line, whatever its speed or sampling rate, and a 20,000-point stroke
costs what a 100-point one does), and the cost of drawn stroke :math:`a` as template stroke
:math:`b` is their symmetric mean distance, units:

.. math::  c(a, b) = \max\Big(\tfrac1K\sum_k \min_l \|a_k - b_l\|,\;
           \tfrac1K\sum_l \min_k \|a_k - b_l\|\Big)

— small only when each lies along the other where the other is: the same place *and* the
same shape (a stroke in the right place but cut short, or of another shape, leaves one of the
two means large). A drawn stroke may be a template stroke when their cost is within
``max_distance`` and their sizes within ``size_ratio`` of each other (a tap where a small
stroke is lies near it, but is no drawing of it). The assignment
(:func:`scipy.optimize.linear_sum_assignment`) pairs as many strokes as may be paired, and among
those pairings the one of least total cost. What is left over is what does not fit: a template stroke nobody drew
(*missing*), a drawn stroke no template stroke wants (*extra*: a stray dot, a stroke drawn
twice, or one *unlike* every stroke of the drawing).

**Direction.** A paired stroke drawn from its end to its start is recognised (it fits the
template read backwards, point by point, at least twice as well as read forwards;
for a closed stroke: against every starting point of the loop) and *flagged*, not accepted.
The demonstrations of a stroke teach its direction: the knowledge aligns them point by point
from start to end (DTW, paper §3.1), so one reversed demonstration averages the stroke's start
with its end and pulls the mean trajectory apart (:func:`kgrl.knowledge.dtw.outliers` names
"a reversed stroke" for this reason). Reversing it silently would keep the line but play the
person's timing backwards — no longer a demonstration of how a person draws it. The page
shows each template stroke's start and direction, so a flagged stroke is easy to redraw.

Arrays: a stroke is ``(n, 2)`` canvas units (x right, y up), ``n >= 1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError


@dataclass(frozen=True)
class AssignConfig:
    """Thresholds of the assignment, canvas units unless said otherwise."""

    n_points: int = 100
    """Points each stroke is resampled to along its arc length before comparing. 100 put at
    most 8 units between points on an 800-unit word, so a nearest-point distance errs by at
    most ~2 units against the 40-unit gate, and one comparison is 100 x 100 distances."""
    max_distance: float = 40.0
    """A drawn stroke whose symmetric mean distance to a template stroke is above this is not
    that stroke. 40 units is four reward cells, the distance from the stroke at which
    ``kgrl train`` warns that demonstrations are "probably of another stroke"
    (:data:`kgrl.knowledge.dtw.FAR_FROM_STROKE`): a trace over the faint template lies far
    closer (the browser test's synthetic traces: under 1 unit; a hand adds its tremor and
    offset), while the strokes of one drawing a pen
    lift apart (the two words of a signature, the dot above them) are mostly further apart
    (a drawing whose strokes overlap more needs a smaller value)."""
    reversed_ratio: float = 0.5
    """A paired stroke is drawn backwards when, compared point by point with the template,
    reading the template backwards gives at most this fraction of the forward mean distance.
    A stroke drawn the right way lies ~5-10 units from the template forwards and about half
    its size backwards; 0.5 asks for a clear win, so a stroke that reads alike both ways (a
    small dot) is never called reversed."""
    size_ratio: float = 2.0
    """A drawn stroke is a template stroke only if its size — the RMS distance of its
    resampled points from their centroid, units — is within this factor of the template
    stroke's, either way. The size of a traced stroke is its template's within ~20% (unlike
    its arc length, which a hand's tremor inflates); a tap where a small stroke is (the dot
    of an i: near it, but no demonstration of its shape) is far below half."""
    dot_length: float = 20.0
    """A drawn stroke shorter than this is called a dot when it is extra (in the message
    only). A tap or a flick of the pen covers a few units; the shortest stroke a drawing may
    have is 60 (:attr:`kgrl.task.drawing.DrawingConfig.min_length`); 20 lies well between."""

    def __post_init__(self) -> None:
        require(self, "positive", "max_distance", "reversed_ratio", "dot_length")
        if not self.size_ratio >= 1 or not np.isfinite(self.size_ratio):
            raise ConfigError(f"size_ratio must be >= 1 and finite, got {self.size_ratio!r}", field="size_ratio")
        if isinstance(self.n_points, bool) or not isinstance(self.n_points, int) or not 8 <= self.n_points <= 1000:
            raise ConfigError(f"n_points must be an integer in 8..1000, got {self.n_points!r}", field="n_points")


def resample(points: np.ndarray, n: int, closed: bool = False) -> np.ndarray:
    """``(n, 2)`` points evenly spaced along the polyline's arc length (both ends kept); for a
    ``closed`` one along the loop, its closing segment included and the start not repeated.
    A polyline of no length gives ``n`` copies of its point."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if closed and len(p) > 1:
        p = np.vstack([p, p[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if s[-1] <= 0:
        return np.repeat(p[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n + 1 if closed else n)[:n]
    return np.column_stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])])


def length(points: np.ndarray) -> float:
    """Arc length of a polyline ``(n, 2)``, units."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def cost_matrix(drawn: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Symmetric mean distances ``(n_drawn, n_template)`` between resampled strokes
    ``drawn (n_drawn, K, 2)`` and ``template (n_template, K, 2)`` (the module's :math:`c`)."""
    out = np.empty((len(drawn), len(template)))
    for j, t in enumerate(template):  # <= 50 template strokes; each a (n_drawn, K, K) block
        d = np.linalg.norm(drawn[:, :, None, :] - t[None, None, :, :], axis=-1)
        out[:, j] = np.maximum(d.min(axis=2).mean(axis=1), d.min(axis=1).mean(axis=1))
    return out


def direction_distances(a: np.ndarray, b: np.ndarray, closed: bool) -> tuple[float, float]:
    """Point-by-point mean distances of resampled ``a (K, 2)`` to ``b (K, 2)`` read forwards
    and backwards; for a ``closed`` ``b``, the best over every starting point of the loop."""
    if not closed:
        return float(np.linalg.norm(a - b, axis=1).mean()), float(np.linalg.norm(a - b[::-1], axis=1).mean())
    k = len(b)
    shifts = (np.arange(k)[:, None] + np.arange(k)[None, :]) % k  # (start, step)
    fwd = np.linalg.norm(a[None] - b[shifts], axis=-1).mean(axis=1).min()
    back = np.linalg.norm(a[None] - b[::-1][shifts], axis=-1).mean(axis=1).min()
    return float(fwd), float(back)


@dataclass
class Assignment:
    """What a demonstration's strokes are (indices 0-based; the messages count from 1).

    Attributes:
        template_of: ``(n_drawn,)`` the template stroke each drawn stroke is, -1 for none.
        drawn_of: ``(n_template,)`` the drawn stroke each template stroke is, -1: missing.
        cost: ``(n_drawn, n_template)`` the symmetric mean distances, units.
        reversed: ``(n_drawn,)`` drawn from the template stroke's end to its start.
        missing: template strokes not drawn. extra: drawn strokes no template stroke is.
        problems: one sentence per thing that does not fit, for the page.
    """

    template_of: np.ndarray
    drawn_of: np.ndarray
    cost: np.ndarray
    reversed: np.ndarray
    missing: list[int] = field(default_factory=list)
    extra: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict:
        return {
            "template_of": self.template_of.tolist(),
            "drawn_of": self.drawn_of.tolist(),
            "reversed": self.reversed.tolist(),
            "cost": np.round(self.cost, 2).tolist(),
            "missing": self.missing,
            "extra": self.extra,
            "problems": self.problems,
        }


def _pairs(cost: np.ndarray, allowed: np.ndarray, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """``template_of, drawn_of``: the most ``allowed`` pairs (each of cost <= ``gate``), and of
    those pairings the one of least total cost."""
    from scipy.optimize import linear_sum_assignment

    n, m = cost.shape
    template_of, drawn_of = np.full(n, -1), np.full(m, -1)
    if n == 0 or m == 0:
        return template_of, drawn_of
    big = (min(n, m) + 1) * gate + 1.0  # one pair more outweighs any cost of the others
    rows, cols = linear_sum_assignment(np.where(allowed, cost, big))
    ok = allowed[rows, cols]
    template_of[rows[ok]], drawn_of[cols[ok]] = cols[ok], rows[ok]
    return template_of, drawn_of


def sizes(resampled: np.ndarray) -> np.ndarray:
    """``(n,)`` RMS distance of each resampled stroke's points ``(n, K, 2)`` from their centroid, units."""
    d = resampled - resampled.mean(axis=1, keepdims=True)
    return np.sqrt((d**2).sum(-1).mean(-1))


def allowed_pairs(cost: np.ndarray, drawn_size: np.ndarray, template_size: np.ndarray, config: AssignConfig):
    """``(n_drawn, n_template)`` bool: which drawn stroke may be which template stroke — within
    ``max_distance`` and of a size within ``size_ratio`` of the template stroke's."""
    ratio = (drawn_size[:, None] + 1e-9) / (template_size[None, :] + 1e-9)
    return (cost <= config.max_distance) & (ratio <= config.size_ratio) & (ratio >= 1 / config.size_ratio)


def assign_strokes(
    drawn: list[np.ndarray],
    template: list[np.ndarray],
    names: list[str] | None = None,
    closed: list[bool] | None = None,
    config: AssignConfig = AssignConfig(),
) -> Assignment:
    """Match the strokes of one demonstration ``drawn`` (in the order drawn, each ``(n, 2)``)
    to the template's strokes ``template`` (see the module docstring).

    Args:
        names: the template strokes' names, for the messages (default ``stroke 1``, ...).
        closed: whether each template stroke is closed (its direction is then checked against
            every starting point of the loop).
    """
    m = len(template)
    names = names or [f"stroke {i + 1}" for i in range(m)]
    closed = closed or [False] * m
    k = config.n_points
    a = np.stack([resample(d, k) for d in drawn]) if drawn else np.zeros((0, k, 2))
    b = np.stack([resample(t, k, c) for t, c in zip(template, closed)]) if m else np.zeros((0, k, 2))
    cost = cost_matrix(a, b)
    size = sizes(a), sizes(b)
    allowed = allowed_pairs(cost, *size, config)
    template_of, drawn_of = _pairs(cost, allowed, config.max_distance)
    rev = np.zeros(len(drawn), dtype=bool)
    for i, j in enumerate(template_of):
        if j >= 0:
            fwd, back = direction_distances(a[i], b[j], closed[j])
            rev[i] = back <= config.reversed_ratio * fwd
    out = Assignment(template_of, drawn_of, cost, rev)
    out.missing = [int(j) for j in np.flatnonzero(drawn_of < 0)]
    out.extra = [int(i) for i in np.flatnonzero(template_of < 0)]
    out.problems = _problems(out, allowed, size, [length(d) for d in drawn], names, config)
    return out


def _problems(a: Assignment, allowed, size, drawn_len, names: list[str], config: AssignConfig) -> list[str]:
    """The sentences the page shows: missing, extra (a dot, drawn twice, unlike), reversed."""
    m, (drawn_size, template_size) = len(names), size
    out = [f"'{names[j]}' (stroke {j + 1} of {m}) is missing: no drawn stroke lies along it" for j in a.missing]
    for i in a.extra:
        near = int(np.argmin(a.cost[i])) if m else -1
        what = f"drawn stroke {i + 1} is extra: "
        if drawn_len[i] < config.dot_length:
            n = round(drawn_len[i])
            out.append(what + f"a dot ({n} unit{'' if n == 1 else 's'} long) that is no stroke of the drawing")
        elif near >= 0 and allowed[i, near]:
            out.append(
                what + f"it lies along '{names[near]}' ({a.cost[i, near]:.0f} units off), "
                f"which drawn stroke {a.drawn_of[near] + 1} already is"
            )
        elif near >= 0 and a.cost[i, near] <= config.max_distance:
            out.append(
                f"drawn stroke {i + 1} lies near '{names[near]}' but is {2 * drawn_size[i]:.0f} units across, "
                f"the stroke {2 * template_size[near]:.0f}: draw the whole stroke, once"
            )
        else:
            nearest = f" (nearest: '{names[near]}', {a.cost[i, near]:.0f} units off)" if near >= 0 else ""
            out.append(
                f"drawn stroke {i + 1} is unlike every stroke of the drawing{nearest}; "
                f"a stroke is recognised within {config.max_distance:g} units"
            )
    for i in np.flatnonzero(a.reversed):
        j = a.template_of[i]
        out.append(f"drawn stroke {i + 1} ('{names[j]}') was drawn backwards: start it at its dot, follow the arrow")
    return out


__all__ = [
    "AssignConfig",
    "Assignment",
    "assign_strokes",
    "resample",
    "cost_matrix",
    "direction_distances",
    "length",
    "sizes",
    "allowed_pairs",
]
