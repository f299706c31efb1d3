r"""The line a policy draws: where it lifts the pen, the corner-keeping smoothing of its path,
and the measures of what it drew beside coverage.

**The drawing** (:func:`drawn_path`): the policy's episode from its learned pen-down point,
cut at its learned stop (:func:`choose_stop`; a closed stroke's where it is back at its
start), plus ``overlap`` steps for a closed stroke so its end meets its start on paper, then smoothed (:func:`smooth_line`). This is the path the
arm draws and the one the evaluation's ``drawn`` figures measure. Both the stop and the
smoothing read only what the policy has: its own path, the rewards of its own episode, and
the knowledge's closure — never the standard trajectory.

**The measures** (:func:`line_metrics`), evaluation figures like coverage (they read the
standard; nothing that learns or draws reads them), of a line resampled every unit:

* ``precision`` — the share of the drawn length within ``line_halfwidth`` (3 units) of the
  stroke: 1.0 for a line on the stroke;
* ``off_length`` — units farther than that; ``stray_length`` — units farther than
  ``near_halfwidth`` (10): ink a person sees as not part of the stroke;
* ``length_ratio`` — drawn length over the stroke's length (a second lap shows as ~2);
* ``wobble`` — the RMS distance (units) of the line from a local quadratic fit to it over
  ``window`` units of arc length (15; Savitzky–Golay): tremor and zigzag, not the shape. The
  moving average the first measurements used (``wobble_moving_average``) cuts every curve:
  the flower's own standard "wobbles" 0.60 units by it, 0.007 by the quadratic fit, so it
  measured the stroke's curvature more than the pen's tremor. A corner adds to both as much
  in a drawing as in the demonstrations, so a drawing's wobble is compared with theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from kgrl.config import at_most, choice, require, settle, sub


@dataclass(frozen=True)
class NewGroundStop:
    """The 'new_ground' stop (:func:`choose_stop`): after the last step paid for a cell of the
    line (``r_line``) that ends ``ground`` units or more from every earlier point of its own
    path; a closed stroke's where the pen is back at its start."""

    ground: float = 6.0
    """Units: a step is new ground when it ends this far from every earlier point of the path
    (the band's width: a pass beside an earlier one, on the band's other edge, is not new)."""
    closing: int = 4
    """A closed stroke's stop (the knowledge's closure, not the standard's) is the step,
    within this many of the last new-ground step, whose end lies nearest the drawing's first
    inked point — where the pen is back at its start. Why: the last new-ground step ends
    ``ground`` units or more short of the start, a step or two before it (a small dot's
    policy had stopped 6 units short, a flower's 2), so a fixed overlap past it either leaves
    a gap or draws on: on a 73-unit dot, 4 steps past it drew 1.2-1.3 times the stroke."""

    def __post_init__(self) -> None:
        require(self, "positive", "ground")
        require(self, "non_negative", "closing")
        at_most(self, 100.0, "ground", why=" units")
        at_most(self, 100, "closing", why=" steps")


@dataclass(frozen=True)
class RewardStop:
    """The 'reward' stop, the rule before 'new_ground': an open stroke's last step that drew
    a line cell not drawn before, a closed stroke's first step by which its episode earned
    ``tolerance`` short of all its return."""

    tolerance: float = 0.01
    """A closed stroke: the share of the return it may leave (1 %)."""

    def __post_init__(self) -> None:
        require(self, "fraction", "tolerance")


@dataclass(frozen=True)
class SmoothConfig:
    """The corner-keeping smoothing of a drawing (:func:`smooth_line`)."""

    sigma: float = 2.5
    """Units: the standard deviation along arc length of the Gaussian that smooths the drawing
    between its corners. The policy draws in straight 4-unit steps whose directions jitter, a
    zigzag of ~8 units' wavelength: 2.5 keeps 15 % of it, and shrinks a loop of radius R by
    about 2.5²/2R units (0.5 for a 6-unit loop, well inside the line's ±3)."""
    corner: float = 40.0
    """Degrees: a turn sharper than this, between the chords ``chord`` units behind and
    ahead, is a corner, kept sharp (a rectangle's 90°, a star's tips, a cusp's 180°); a
    wobble of amplitude a turns those chords by only ~a/chord radians (5° for 0.5 units)."""
    chord: float = 6.0
    """Units: the chord length of the corner test."""
    corner_near: float = 6.0
    """Units: a corner of the drawing is kept sharp only within this distance of a corner of
    the demonstrations' mean (the knowledge's, :func:`stroke_shape`); 0 = every corner of the
    drawing itself. Why: the policy draws in 4-unit steps, and round a small curve (a
    signature's 23-unit dot) each step turns 30-50°, so by the turn alone every vertex of the
    dot was a corner and none was smoothed. The demonstrations' mean has the stroke's
    corners (a star's tips, a cusp, a house's eaves) and not the policy's kinks; 6 units (the
    corner test's chord): the policy's corner lies within the line's width of the mean's."""

    def __post_init__(self) -> None:
        require(self, "positive", "sigma", "chord", "corner")
        require(self, "non_negative", "corner_near")
        at_most(self, 180.0, "corner", why=" degrees")
        at_most(self, 100.0, "sigma", "chord", "corner_near", why=" units")


@dataclass(frozen=True)
class LineConfig:
    """How a policy's episode becomes its drawing: the stop, the overlap, the smoothing."""

    stop: str = "new_ground"
    """Where the pen lifts (:func:`choose_stop`): 'new_ground' (default,
    :class:`NewGroundStop`) or 'reward' (the rule before it, :class:`RewardStop`). Why: a pen
    that has finished keeps moving (its actions have a fixed length), and in the 6-unit-wide
    line band a second pass beside the first still earns new line cells — under 'reward' a
    word drew 1.2-1.3 times its length and a circle 2.2 laps."""
    new_ground: NewGroundStop | None = sub(
        NewGroundStop, when=lambda c: c.stop == "new_ground", why="by the 'new_ground' stop (here {stop!r})"
    )
    reward: RewardStop | None = sub(
        RewardStop, when=lambda c: c.stop == "reward", why="by the 'reward' stop (here {stop!r})"
    )
    overlap: int = 1
    """Steps drawn past the stop of a closed stroke, so its end overlaps its start (up to
    the step bound, 4 units; the closure test allows a 10-unit gap)."""
    smooth: SmoothConfig | None = sub(SmoothConfig, why="by the smoothing (--eval-line-smooth)")
    """The smoothing; None (``--no-eval-line-smooth``): the policy's steps as they are."""
    trim: bool = True
    """Ink from where the episode first reaches the line (a cell worth ``r_line``) to where it
    last leaves it, not from the learned pen-down point to the stop itself: the pen-down
    point is the best-earning start within the start radius, often a few units beside the
    stroke, and the steps from it to the line drew a hook (the window's and the smoke's
    off-line ink in the house); the last step of an open stroke may cross the line's end by
    up to a step (a tick's end 5.5 units past it). Read from the rewards of the policy's own
    episode, like the stop."""

    def __post_init__(self) -> None:
        choice(self, "stop", ("new_ground", "reward"))
        require(self, "non_negative", "overlap")
        at_most(self, 100, "overlap", why=" steps")
        settle(self)


def resample(path: np.ndarray, step: float = 1.0) -> np.ndarray:
    """Points every ``step`` units of arc length along ``path (n, 2)``, its end included."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if len(path) < 2 or s[-1] <= 0:
        return path[:1].copy()
    q = np.append(np.arange(0.0, s[-1], step), s[-1])
    return np.stack([np.interp(q, s, path[:, 0]), np.interp(q, s, path[:, 1])], axis=1)


def length(path: np.ndarray) -> float:
    """Arc length of ``path (n, 2)``, units."""
    return float(np.linalg.norm(np.diff(np.asarray(path).reshape(-1, 2), axis=0), axis=1).sum())


def wobble(path: np.ndarray, window: float = 15.0) -> float:
    """RMS distance (units) of ``path`` (resampled every unit) from its local quadratic fit over
    ``window`` units of arc length (Savitzky–Golay, only where the whole window fits): 0 for a
    straight line or a circle of radius well above the window; nan for a line shorter than it."""
    from scipy.signal import savgol_filter

    p = resample(path, 1.0)
    w = int(round(window)) | 1  # odd
    if len(p) < w:
        return float("nan")
    h = w // 2
    fit = savgol_filter(p, w, 2, axis=0)
    return float(np.sqrt((np.sum((p - fit)[h:-h] ** 2, axis=1)).mean()))


def wobble_moving_average(path: np.ndarray, window: float = 15.0) -> float:
    """RMS distance (units) of ``path`` from its own moving average over ``window`` units of
    arc length (resampled every unit; only where the whole window fits): the first measure,
    which also counts a curve's own bend (see the module docstring)."""
    p = resample(path, 1.0)
    w = int(round(window))
    if len(p) < w + 1:
        return float("nan")
    kernel = np.ones(w + 1) / (w + 1)
    avg = np.stack([np.convolve(p[:, i], kernel, mode="valid") for i in range(2)], axis=1)
    mid = p[w // 2 : w // 2 + len(avg)]
    return float(np.sqrt((np.sum((mid - avg) ** 2, axis=1)).mean()))


def line_metrics(standard, path, line_halfwidth: float, near_halfwidth: float) -> dict:
    """Precision, off and stray length, length ratio and wobble of the drawn ``path (n, 2)``
    — or of a list of them, pieces of ink with the pen lifted between — against the
    ``standard`` trajectory (see the module docstring), every length in units; a drawing's
    wobble is the length-weighted RMS of its pieces'."""
    pieces = [resample(p, 1.0) for p in (path if isinstance(path, (list, tuple)) else [path]) if len(p)]
    seg = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in pieces]
    mids = [(p[:-1] + p[1:]) / 2 for p in pieces]
    seg = np.concatenate(seg) if seg else np.zeros(0)
    d = standard.distance(np.concatenate(mids)) if len(seg) else np.zeros(0)
    total = float(seg.sum())
    off = float(seg[d > line_halfwidth].sum())
    return {
        "precision": 1.0 - off / total if total > 0 else 0.0,
        "off_length": off,
        "stray_length": float(seg[d > near_halfwidth].sum()),
        "drawn_length": total,
        "length_ratio": total / standard.length(),
        "wobble": _pooled(wobble, pieces),
        "wobble_moving_average": _pooled(wobble_moving_average, pieces),
    }


class Strokes:
    """Several standard trajectories as one for :func:`line_metrics` (a drawing's): the
    distance to the nearest of them, the length of all."""

    def __init__(self, standards: list):
        self.standards = list(standards)

    def distance(self, points: np.ndarray) -> np.ndarray:
        return np.min([s.distance(points) for s in self.standards], axis=0)

    def length(self) -> float:
        return float(sum(s.length() for s in self.standards))


def _pooled(measure, pieces: list[np.ndarray]) -> float:
    """A per-piece RMS measure pooled over pieces, weighted by length (nan if none measures)."""
    vals = [(measure(p), length(p)) for p in pieces]
    vals = [(v, w) for v, w in vals if np.isfinite(v)]
    if not vals:
        return float("nan")
    v, w = np.array(vals).T
    return float(np.sqrt((v**2 * w).sum() / w.sum()))


def _line_steps(task, path: np.ndarray) -> np.ndarray:
    """``(T,)`` whether step k (``path[k-1] → path[k]``) is paid for a cell of the line (a
    cell worth ``r_line`` that no earlier step passed: the one-time reward of its own
    episode), the steps sampled every half unit."""
    cfg = task.config
    a, b = path[:-1], path[1:]
    n = int(np.ceil(np.linalg.norm(b - a, axis=1).max(initial=0.0) / 0.5)) + 1
    t = np.linspace(0.0, 1.0, n)
    pts = a[:, None] + t[None, :, None] * (b - a)[:, None]
    ix = np.clip((pts[..., 0] / cfg.cell).astype(np.int64), 0, cfg.nx - 1)
    iy = np.clip((pts[..., 1] / cfg.cell).astype(np.int64), 0, cfg.ny - 1)
    cell = iy * cfg.nx + ix  # (T, n)
    step = np.broadcast_to(np.arange(len(a))[:, None], cell.shape)
    first = np.full(cfg.nx * cfg.ny, len(a))
    np.minimum.at(first, cell.ravel(), step.ravel())  # the step that first passed each cell
    line = task.reward_map.ravel()[cell] >= cfg.r_line
    return (line & (first[cell] == step)).any(axis=1)


MIN_MOVE = 0.5
"""Units: a step that moves less draws nothing new (a pen that stands still at the border or
where its actions cancel), whatever cells it stands in."""


def _new_ground(path: np.ndarray, ground: float, max_step: float) -> np.ndarray:
    """``(T,)`` whether step k moves at least :data:`MIN_MOVE` and ends ``ground`` units or
    more from every earlier point of the path but the last few (those within ``ground`` of it
    along the path by construction)."""
    lag = int(np.ceil(ground / max(max_step, 1e-9))) + 1
    T = len(path) - 1
    out = np.linalg.norm(np.diff(path, axis=0), axis=1) >= MIN_MOVE
    for start in range(0, T, 512):  # blocks of steps: memory bounded, vectorised inside
        k = np.arange(start, min(start + 512, T)) + 1
        d = np.linalg.norm(path[k][:, None] - path[None, :], axis=-1)
        earlier = np.arange(len(path))[None, :] <= (k - lag)[:, None]
        d = np.where(earlier, d, np.inf)
        out[k - 1] &= d.min(axis=1) >= ground
    return out


def choose_stop(task, path: np.ndarray, closed: bool, config: LineConfig = LineConfig()) -> int:
    """Learn where the pen lifts — a training step, like the pen-down point: the number of
    policy steps of the policy's own episode ``path (T+1, 2)`` from its learned pen-down point
    after which it draws no more of the stroke (``config.stop``, see :class:`LineConfig`).
    ``closed``: the knowledge's closure. An episode that never passes the line stops at 0."""
    path = np.asarray(path, dtype=np.float64)
    if len(path) < 2:
        return 0
    if config.stop == "reward":
        return _reward_stop(task, path, closed, config.reward.tolerance)
    useful = _line_steps(task, path) & _new_ground(path, config.new_ground.ground, task.config.max_step)
    stop = int(np.flatnonzero(useful)[-1] + 1) if useful.any() else 0
    return _closing_step(task, path, stop, config) if closed and stop else stop


def _closing_step(task, path: np.ndarray, stop: int, config: LineConfig) -> int:
    """The step within ``config.new_ground.closing`` of ``stop`` whose end lies nearest the first inked
    point of ``path`` (:func:`lead_in` with ``config.trim``, else its first point); the last
    ``closing`` steps of the path only, never one before the stroke's second half."""
    first = lead_in(task, path) if config.trim else 0
    near = config.new_ground.closing
    lo = max(first + 1, stop - near, (first + stop) // 2)
    hi = min(len(path) - 1, stop + near)
    if hi < lo:
        return stop
    k = np.arange(lo, hi + 1)
    return int(k[np.argmin(np.linalg.norm(path[k] - path[first], axis=1))])


def _reward_stop(task, path: np.ndarray, closed: bool, tolerance: float) -> int:
    """The rule before 'new_ground' (:attr:`LineConfig.stop` 'reward')."""
    from kgrl.task.scoring import polyline_cells

    seen = np.zeros(task.config.nx * task.config.ny, dtype=bool)
    flat = task.reward_map.ravel()
    earned = np.zeros(len(path) - 1)
    line = np.zeros(len(earned), dtype=bool)
    for k in range(1, len(path)):
        cells = polyline_cells(task, path[k - 1 : k + 1])
        new = cells[~seen[cells]]
        seen[new] = True
        earned[k - 1] = flat[new].sum()
        line[k - 1] = (flat[new] >= task.config.r_line).any()
    total = earned.sum()
    if total <= 0:
        return 0
    if not closed:
        return int(np.flatnonzero(line)[-1] + 1) if line.any() else 0
    return int(np.argmax(np.cumsum(earned) >= (1.0 - tolerance) * total) + 1)


def corners(path: np.ndarray, angle: float = 40.0, chord: float = 6.0) -> np.ndarray:
    """Indices of ``path`` (resampled every unit) where it turns sharper than ``angle``
    degrees between its chords ``chord`` units behind and ahead: the sharpest point of each
    turn (one per ``chord`` units)."""
    c = int(round(chord))
    n = len(path)
    if n < 2 * c + 1:
        return np.zeros(0, dtype=np.int64)
    i = np.arange(c, n - c)
    turn = _turn(path, i, c)
    sharp = turn > angle
    out = []
    for run in np.split(np.flatnonzero(sharp), np.flatnonzero(np.diff(np.flatnonzero(sharp)) > 1) + 1):
        if len(run):
            out.append(i[run[np.argmax(turn[run])]])
    return np.asarray(out, dtype=np.int64)


class StrokeShape(NamedTuple):
    """What a drawing reads of the knowledge (never of the standard): whether the stroke is
    closed, and where its corners are (``(k, 2)`` units; None: the drawing's own corners)."""

    closed: bool
    corners: np.ndarray | None = None


def stroke_shape(mean: np.ndarray, closed: bool, config: LineConfig = LineConfig()) -> StrokeShape:
    """The :class:`StrokeShape` of a stroke whose demonstrations' mean is ``mean (n, 2)``
    (the knowledge's, ``know.stages.mean_traj``) and closure ``closed``: the mean's corners
    by :func:`corners` (across the seam of a closed one), or None without smoothing or with
    ``corner_near`` 0."""
    sm = config.smooth
    if sm is None or sm.corner_near <= 0:
        return StrokeShape(bool(closed), None)
    p = resample(np.vstack([mean, mean[:1]]) if closed else mean, 1.0)
    c = int(round(sm.chord))
    if closed and len(p) > 2 * c:
        p = np.vstack([p[-c - 1 : -1], p, p[1 : c + 1]])  # the seam inside the test's reach
    found = corners(p, sm.corner, sm.chord)
    pts = p[found[_concentrated(p, found, sm.chord)]]
    return StrokeShape(bool(closed), np.unique(pts, axis=0))  # the seam's corner found twice, once


def _concentrated(p: np.ndarray, idx: np.ndarray, chord: float) -> np.ndarray:
    """Which corners ``idx`` of ``p`` (resampled every unit) turn within a short stretch: their
    turn between chords of ``2 chord`` is under 1.5 times that between chords of ``chord``. A
    corner's turn is the same at both lengths; a curve's doubles (a 12-unit-radius dot turns
    30° between 6-unit chords, 60° between 12-unit ones), so a small circle has none."""
    c = 2 * int(round(chord))
    ok = (idx >= c) & (idx < len(p) - c)
    i = idx[ok]
    wide = _turn(p, i, c)
    narrow = _turn(p, i, c // 2)
    out = np.ones(len(idx), dtype=bool)
    out[ok] = wide < 1.5 * narrow
    return out


def _turn(p: np.ndarray, i: np.ndarray, c: int) -> np.ndarray:
    """Degrees between the chords ``c`` points behind and ahead of ``p[i]``."""
    back, ahead = p[i] - p[i - c], p[i + c] - p[i]
    cos = (back * ahead).sum(1) / np.maximum(np.linalg.norm(back, axis=1) * np.linalg.norm(ahead, axis=1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def smooth_line(
    path: np.ndarray, sigma: float = 2.5, angle: float = 40.0, chord: float = 6.0, keep=None, near: float = 10.0
) -> np.ndarray:
    """``path (n, 2)`` resampled every unit and smoothed between its corners: a Gaussian of
    ``sigma`` units along arc length over each piece from corner to corner (:func:`corners`),
    the corners and the ends held where they are — so a wobble is smoothed away and a
    rectangle's corner, a star's tip or a cusp stays sharp. ``keep (k, 2)``: only the corners
    within ``near`` units of one of these points are kept (the stroke's own, from the
    knowledge: :func:`stroke_shape`); None keeps every corner. ``sigma`` 0: ``path`` as it is."""
    from scipy.ndimage import gaussian_filter1d

    if sigma <= 0:
        return np.asarray(path, dtype=np.float64)
    p = resample(path, 1.0)
    if len(p) < 3:
        return p
    found = corners(p, angle, chord)
    if keep is not None:
        keep = np.asarray(keep, dtype=np.float64).reshape(-1, 2)
        d = np.linalg.norm(p[found][:, None] - keep[None], axis=-1).min(axis=1, initial=np.inf)
        found = found[d <= near]
    cuts = [0, *found.tolist(), len(p) - 1]
    out = p.copy()
    for a, b in zip(cuts[:-1], cuts[1:]):
        piece = p[a : b + 1]
        if len(piece) < 3:
            continue
        sm = gaussian_filter1d(piece, sigma, axis=0, mode="nearest")
        w = np.clip(np.minimum(np.arange(len(piece)), np.arange(len(piece))[::-1]) / (2 * sigma), 0, 1)[:, None]
        out[a : b + 1] = w * sm + (1 - w) * piece  # the piece's ends (corners) stay put
    return out


def drawn_path(task, policy, start: np.ndarray, stop: int | None, shape: StrokeShape, config: LineConfig) -> np.ndarray:
    """The drawing of ``policy`` (see the module docstring): its episode from ``start`` (the
    learned pen-down point; a memory policy from phase 0) for ``stop`` steps — plus
    ``overlap`` for a closed stroke (``shape``: the knowledge's closure and corners,
    :func:`stroke_shape`) — or the task's whole budget when ``stop`` is None (a run from
    before the stop was learned); inked from where it first reaches the line
    (:func:`lead_in`, with ``config.trim``), then smoothed between the stroke's corners."""
    from kgrl.task.core import rollout

    budget = task.config.episode_steps
    n = budget if stop is None else min(budget, int(stop) + (config.overlap if shape.closed else 0))
    path = rollout(task, np.asarray(start, dtype=np.float64).reshape(1, 2), policy, max(n, 1), phase0=0)["paths"][0]
    sm = config.smooth
    if config.trim:
        path = _on_line(task, path if sm is None else resample(path, 0.5))
    if sm is None:
        return np.asarray(path, dtype=np.float64)
    return smooth_line(path, sm.sigma, sm.corner, sm.chord, shape.corners, sm.corner_near)


def lead_in(task, path: np.ndarray) -> int:
    """Index of the first point of ``path`` on a cell of the line (``r_line``: what the pen
    is paid there), 0 if none: the steps before it only approach the stroke from the learned
    pen-down point."""
    on = _line_points(task, path)
    return int(on[0]) if len(on) else 0


def _on_line(task, path: np.ndarray) -> np.ndarray:
    """``path`` from its first point on a cell of the line to its last (:func:`lead_in`, and
    the same from the end): the approach from the pen-down point and a last step's overshoot
    past an open stroke's end are not ink. ``path`` as it is if it never reaches the line."""
    on = _line_points(task, path)
    return path[on[0] : on[-1] + 1] if len(on) else path


def _line_points(task, path: np.ndarray) -> np.ndarray:
    """Indices of the points of ``path`` on a cell of the line (worth ``r_line``)."""
    cfg = task.config
    ix = np.clip((path[:, 0] / cfg.cell).astype(np.int64), 0, cfg.nx - 1)
    iy = np.clip((path[:, 1] / cfg.cell).astype(np.int64), 0, cfg.ny - 1)
    return np.flatnonzero(task.reward_map[iy, ix] >= cfg.r_line)


__all__ = [
    "LineConfig",
    "NewGroundStop",
    "RewardStop",
    "SmoothConfig",
    "StrokeShape",
    "Strokes",
    "choose_stop",
    "corners",
    "drawn_path",
    "length",
    "line_metrics",
    "resample",
    "smooth_line",
    "stroke_shape",
    "wobble",
    "wobble_moving_average",
]
