"""A trained run's policy, as the arm uses it (:class:`kgrl.experiments.folder.RunFolder`):
``policy(pos (n, 2)) -> actions (n, 2)`` in canvas units, and its canvas path from its
learned pen-down point to its learned stop."""

from __future__ import annotations

from kgrl.experiments.folder import LoadedPolicy, load_policy

OVERLAP_STEPS = 4
"""A policy path is drawn up to where the stroke closes plus this many steps, so its end
overlaps its beginning on paper (the closure test allows a 10-unit gap)."""


def policy_path(task, know, policy, steps, full, stop: int | None = None):
    """The policy's canvas path from its pen-down point ``know.start`` and the path's stroke
    metrics (for the report); a policy with memory draws from phase 0.

    The path runs ``steps`` policy steps, or — unless ``full`` — up to the run's learned stop
    ``stop`` (:func:`kgrl.task.evaluate.choose_stop`) plus :data:`OVERLAP_STEPS` for a closed
    stroke; without a learned stop (a run from before it was learned), or with ``full``, the
    task's whole step budget. Nothing here looks at the stroke to decide where to end."""
    from kgrl.task.core import rollout
    from kgrl.task.evaluate import stroke_metrics

    n = steps or task.config.episode_steps
    if steps is None and not full and stop is not None:
        n = min(n, int(stop) + (OVERLAP_STEPS if know.stages.cyclic else 0))  # the knowledge's closure, not the standard's
    path = rollout(task, know.start[None], policy, max(n, 1), phase0=0)["paths"][0]
    return path, stroke_metrics(task, path)


__all__ = ["LoadedPolicy", "load_policy", "policy_path", "OVERLAP_STEPS"]
