"""Evaluation protocol of §5.2, plus stroke metrics from the demonstrations' start.

* **mean return**: 600 start points uniform over the canvas (a fixed, seeded set), 200
  steps each, in the batch core;
* from the **pen-down point** the run learned (:func:`choose_pen_down`, a training step: the
  point within ``start_radius`` of the demonstrations' mean start whose episode earns the
  most; 0 = the demonstrations' start itself, the paper's protocol) — one 200-step path, and
  the same from the demonstrations' start (``from_demos_start``):
  - **coverage**: fraction of the standard trajectory drawn (:meth:`Task.coverage_of`);
  - **closed**: the drawn part of the standard trajectory has no gap longer than
    ``close_gap`` units (for a closed stroke, cyclically) — the stroke is complete and
    meets itself; ``close_step`` is the first step at which that holds; ``last_new_step``
    the last step that drew a part of the stroke not drawn before (None if none);
  - **geometric error**: mean and max distance from the path's points to the standard
    trajectory, and the symmetric Hausdorff distance between the two curves (scipy).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.distance import directed_hausdorff

from kgrl.config import at_most, require
from kgrl.errors import ConfigError
from kgrl.task.canvas import MAX_AUTO_STEPS
from kgrl.task.core import rollout
from kgrl.task.line import LineConfig, choose_stop, drawn_path, line_metrics
from kgrl.task.reward import Task
from kgrl.task.scoring import polyline_cells


@dataclass(frozen=True)
class EvalConfig:
    """The evaluation protocol."""

    n_starts: int = 600
    """Uniform start points over the canvas (paper: 600)."""
    steps: int = 0
    """Steps per evaluation trajectory (0 = the task's episode budget; the flower's: the
    paper's 200). Set it only to evaluate with another budget than the env's."""
    seed: int = 12345
    """Seed of the start points (fixed, so every method sees the same starts)."""
    close_gap: float = 10.0
    """Largest undrawn stretch of the standard trajectory (units) for a stroke to count as
    closed/complete."""
    start_radius: float = 25.0
    """Training learns the pen-down point within this radius (units) of the demonstrations'
    mean start whose episode earns the most (:func:`choose_pen_down`, its episodes counted in
    the run's steps): people start a stroke where it begins, not where their copies happened
    to begin (0 = at the demonstrations' start, the paper's protocol)."""
    start_spacing: float = 2.0
    """Grid spacing (units) of the candidate pen-down points within ``start_radius``."""
    start_tolerance: float = 0.01
    """Pen-down candidates earning within this fraction of the best return count as equal;
    the nearest to the demonstrations' start among them wins (an approach through the
    reward bands earns a little more without drawing more of the stroke)."""

    curve_every: int = 10
    """Iterations between two points of the RL's mean-return curve (Figure 9, ``history``),
    the recorded iterations and the last always among them. Why 10: a point is 600 episodes
    over the whole budget, run on a thread beside the RL, whose rollouts already use every
    core — a point every iteration took a quarter of a signature stroke's RL time, on the
    other stroke's core. The paper's setting keeps every iteration (its claims read the
    curve)."""
    line: LineConfig = field(default_factory=LineConfig)
    """How a policy's episode becomes its drawing: the learned stop, the overlap of a closed
    stroke and the smoothing (:class:`kgrl.task.line.LineConfig`)."""

    def __post_init__(self) -> None:
        require(self, "at_least_one", "n_starts")
        require(self, "non_negative", "seed", "close_gap", "steps", "start_radius")
        require(self, "fraction", "start_tolerance")
        require(self, "positive", "start_spacing")
        at_most(self, 100_000, "n_starts", why=" episodes")
        require(self, "at_least_one", "curve_every")
        at_most(self, 1_000_000, "curve_every", why=" iterations")
        at_most(self, MAX_AUTO_STEPS * 5, "steps", why=" steps an episode")
        at_most(self, 2**32 - 1, "seed")
        n = (2 * np.floor(self.start_radius / self.start_spacing) + 1) ** 2
        if n > 100_000:
            raise ConfigError(
                f"start_spacing {self.start_spacing} with start_radius {self.start_radius} "
                f"makes {n:.0f} pen-down candidates (at most 100,000): raise it",
                field="start_spacing",
            )


def eval_starts(task: Task, config: EvalConfig = EvalConfig()) -> np.ndarray:
    """The ``(n_starts, 2)`` uniform start points."""
    cfg = task.config
    return np.random.default_rng(config.seed).uniform([0, 0], [cfg.width, cfg.height], (config.n_starts, 2))


def drawing_start(task: Task, policy, start: np.ndarray, config: EvalConfig = EvalConfig()) -> np.ndarray:
    """The pen-down point :func:`choose_pen_down` picks (without its step count)."""
    return choose_pen_down(task, policy, start, config)[0]


def choose_pen_down(task: Task, policy, start: np.ndarray, config: EvalConfig = EvalConfig()) -> tuple[np.ndarray, int]:
    r"""Learn where the pen goes down — a training step, run once after the policy is learned
    and saved with it; evaluations, the arm and deploy then use the saved point and never
    search. Of the candidates within ``config.start_radius`` of ``start`` (the
    demonstrations' mean start) whose episode (``config.steps``, or the task's budget) under
    ``policy`` earns at least :math:`(1 - \text{start\_tolerance})` of the best candidate's
    return, the one nearest ``start``.

    Candidates are ``start`` and a square grid of ``start_spacing`` around it, clipped to the
    disc and the canvas; all episodes run at once in the batch core, each drawing from phase 0
    for a policy with memory. Only returns are read, as in the RL, so the choice of the first
    state is learned from rewards like the actions are; ``start_radius`` = 0 gives ``start``.

    Returns:
        ``(point (2,), env_steps)``: the pen-down point (units) and the environment steps its
        episodes took (counted in the run's steps).
    """
    start = np.asarray(start, dtype=np.float64).reshape(2)
    radius, spacing = config.start_radius, config.start_spacing
    if radius <= 0:
        return start, 0
    r = np.arange(-np.floor(radius / spacing), np.floor(radius / spacing) + 1) * spacing
    gx, gy = np.meshgrid(r, r)
    off = np.stack([gx.ravel(), gy.ravel()], 1)
    off = off[np.hypot(off[:, 0], off[:, 1]) <= radius]
    cand = np.clip(start + off, 0.0, [task.config.width, task.config.height])
    steps = config.steps or task.config.episode_steps
    ret = rollout(task, cand, policy, steps, record=False, coverage=False, phase0=0)["returns"]
    dist = np.linalg.norm(cand - start, axis=1)
    good = np.flatnonzero(ret >= ret.max() - config.start_tolerance * abs(ret.max()))
    return cand[good[np.argmin(dist[good])]], int(len(cand) * steps)


def drawn_metrics(task: Task, policy, pen: np.ndarray, stop: int, shape, config: EvalConfig) -> dict:
    """What the arm draws of ``policy`` — its drawing from ``pen`` to its learned ``stop``,
    the overlap and the smoothing (:func:`kgrl.task.line.drawn_path`, ``config.line``) — and
    how well: its coverage and closure (:func:`stroke_metrics`) and its precision, stray ink,
    length and wobble (:func:`kgrl.task.line.line_metrics`). ``shape``: the knowledge's
    closure and corners (:func:`kgrl.task.line.stroke_shape`). Returns the figures and the
    path (``_path``)."""
    path = drawn_path(task, policy, pen, stop, shape, config.line)
    sm = stroke_metrics(task, path, config.close_gap)
    lm = line_metrics(task.standard, path, task.config.line_halfwidth, task.config.near_halfwidth)
    return {
        "steps": int(stop),
        "coverage": sm["coverage"],
        "closed": sm["closed"],
        "max_gap": sm["max_gap"],
        **lm,
        "_path": path,
    }


def _covered_step(task: Task, path: np.ndarray) -> np.ndarray:
    """For each coverage point, the first step at which it is drawn (inf if never)."""
    first = np.full(task.config.nx * task.config.ny, np.inf)
    for k in range(len(path) - 1, 0, -1):  # later steps first, earlier overwrite
        first[polyline_cells(task, path[k - 1 : k + 1])] = k
    ids = task.reward_ids
    rewarded_first = first[np.flatnonzero(ids >= 0)]
    S = task.coverage_matrix.tocsr()
    out = np.full(S.shape[0], np.inf)
    for i in range(S.shape[0]):  # ~300 points, each a handful of cells
        cols = S.indices[S.indptr[i] : S.indptr[i + 1]]
        if len(cols):
            out[i] = rewarded_first[cols].min()
    return out


def _max_gap(task: Task, covered: np.ndarray) -> float:
    """Longest undrawn stretch (units) of the standard trajectory."""
    spacing = task.config.cell
    n = len(covered)
    if not covered.any():
        return n * spacing
    idx = np.flatnonzero(covered)
    if task.standard.closed:
        gaps = np.diff(np.concatenate([idx, [idx[0] + n]])) - 1
    else:
        gaps = np.diff(np.concatenate([[-1], idx, [n]])) - 1
    return float(gaps.max() * spacing)


def stroke_metrics(task: Task, path: np.ndarray, close_gap: float = 10.0) -> dict:
    """Coverage, closure and geometric error of one path ``(T+1, 2)``."""
    step = _covered_step(task, path)
    covered = np.isfinite(step)
    closed = _max_gap(task, covered) <= close_gap
    close_step = None
    if closed:
        for k in np.unique(step[covered]):  # earliest step at which the gap condition holds
            if _max_gap(task, step <= k) <= close_gap:
                close_step = int(k)
                break
    d = task.standard.distance(path)
    dense = task.standard.resample(1.0)
    haus = max(directed_hausdorff(path, dense)[0], directed_hausdorff(dense, path)[0])
    last_new = int(step[covered].max()) if covered.any() else None
    return {
        "coverage": float(covered.mean()),
        "closed": bool(closed),
        "close_step": close_step,
        "last_new_step": last_new,
        "max_gap": _max_gap(task, covered),
        "mean_error": float(d.mean()),
        "max_error": float(d.max()),
        "hausdorff": float(haus),
    }


def evaluate_policy(
    task: Task,
    policy,
    start: np.ndarray,
    config: EvalConfig = EvalConfig(),
    keep_paths: bool = False,
    pen_down: np.ndarray | None = None,
    drawn: dict | None = None,
) -> dict:
    """The full protocol for ``policy(pos (n, 2)) -> actions (n, 2)`` in units (or a policy
    with memory, :class:`kgrl.learn.reader.PhaseFieldPolicy`); ``start`` is the
    demonstrations' mean start.

    The drawing starts at ``pen_down`` — the point the run learned
    (:func:`choose_pen_down`) — or at ``start`` when None; nothing is searched here. A policy
    with memory draws from phase 0 and the 600 episodes start with the phase of where each
    starts. The stroke metrics are those from ``pen_down``; ``from_demos_start`` has the same
    from ``start`` itself. ``drawn``: those two drawings, already run by the caller
    (``{"returns" (2,), "paths" (2, steps + 1, 2)}``, from ``[pen_down, start]`` at phase 0),
    used instead of drawing them again."""
    steps = config.steps or task.config.episode_steps
    start = np.asarray(start, dtype=np.float64).reshape(2)
    pen = start if pen_down is None else np.asarray(pen_down, dtype=np.float64).reshape(2)
    many = rollout(task, eval_starts(task, config), policy, steps, record=keep_paths)
    one = drawn if drawn is not None else rollout(task, np.stack([pen, start]), policy, steps, phase0=0)
    out = {
        "mean_return": float(many["returns"].mean()),
        "std_return": float(many["returns"].std()),
        "mean_coverage_600": float(many["coverage"].mean()),
        "start_return": float(one["returns"][0]),
        "start": pen.tolist(),
        "start_offset": float(np.linalg.norm(pen - start)),
        **stroke_metrics(task, one["paths"][0], config.close_gap),
    }
    demo = stroke_metrics(task, one["paths"][1], config.close_gap)
    out["from_demos_start"] = {
        "return": float(one["returns"][1]),
        "coverage": demo["coverage"],
        "closed": demo["closed"],
    }
    if keep_paths:
        out["_paths"] = many["paths"]
    out["_start_path"] = one["paths"][0]
    return out


def public(ev: dict) -> dict:
    """An evaluation without its ``_``-prefixed arrays (paths), for JSON."""
    return {k: v for k, v in ev.items() if not k.startswith("_")}


def mean_return(task: Task, policy, config: EvalConfig = EvalConfig()) -> float:
    """Only the mean return over the 600 starts (for the per-iteration curve)."""
    return float(
        rollout(
            task,
            eval_starts(task, config),
            policy,
            config.steps or task.config.episode_steps,
            record=False,
            coverage=False,
        )["returns"].mean()
    )


__all__ = [
    "EvalConfig",
    "eval_starts",
    "stroke_metrics",
    "evaluate_policy",
    "mean_return",
    "public",
    "drawing_start",
    "choose_pen_down",
    "choose_stop",
    "drawn_metrics",
]
