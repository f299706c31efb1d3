"""A trained run's policy, as the arm uses it (:class:`kgrl.experiments.folder.RunFolder`):
``policy(pos (n, 2)) -> actions (n, 2)`` in canvas units, and the canvas path the arm draws of
it — from its learned pen-down point to its learned stop (:func:`kgrl.task.line.drawn_path`)."""

from __future__ import annotations

import numpy as np

from kgrl.experiments.folder import LoadedPolicy, load_policy


def policy_path(lp: LoadedPolicy, steps: int | None = None, full: bool = False) -> tuple[np.ndarray, dict]:
    """The canvas path of the loaded policy ``lp`` and its figures (for the report).

    By default its drawing: the episode from its learned pen-down point to its learned stop,
    the overlap of a closed stroke and the corner-keeping smoothing (``lp.line``); a run from
    before the stop was learned draws its whole budget. ``steps`` (a number of raw policy
    steps) or ``full`` (the whole budget) draw the raw episode instead. Nothing here looks at
    the stroke to decide where to end."""
    if steps is None and not full:
        from kgrl.task.line import drawn_path, stroke_shape

        shape = stroke_shape(lp.know.stages.mean_traj, lp.know.stages.cyclic, lp.line)
        path = drawn_path(lp.task, lp.policy, lp.know.start, lp.stop, shape, lp.line)
    else:
        path = episode(lp.task, lp.policy, lp.know.start, steps)
    return path, path_metrics(lp.task, path)


def episode(task, policy, start: np.ndarray, steps: int | None = None) -> np.ndarray:
    """The raw episode of ``policy`` from ``start``: ``steps`` policy steps (default: the
    task's budget); a policy with memory draws from phase 0."""
    from kgrl.task.core import rollout

    n = steps or task.config.episode_steps
    return rollout(task, np.asarray(start, dtype=np.float64)[None], policy, max(n, 1), phase0=0)["paths"][0]


def path_metrics(task, path: np.ndarray) -> dict:
    """Coverage and closure of a canvas path, and what else it drew (precision, stray ink,
    length, wobble: :func:`kgrl.task.line.line_metrics`)."""
    from kgrl.task.evaluate import stroke_metrics
    from kgrl.task.line import line_metrics

    c = task.config
    return {**stroke_metrics(task, path), **line_metrics(task.standard, path, c.line_halfwidth, c.near_halfwidth)}


__all__ = ["LoadedPolicy", "episode", "load_policy", "path_metrics", "policy_path"]
