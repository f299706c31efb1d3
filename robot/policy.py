"""A trained run's policy, as the arm uses it: ``policy(pos (n, 2)) -> actions (n, 2)`` in
canvas units, and its canvas path from the demonstrations' start."""

from __future__ import annotations

from pathlib import Path

from kgrl.errors import RunFolderError


OVERLAP_STEPS = 4
"""A policy path is drawn up to where the stroke closes plus this many steps, so its end
overlaps its beginning on paper (the closure test allows a 10-unit gap)."""


def policy_path(task, know, policy, steps, full):
    """The policy's canvas path from the demonstrations' start (``steps`` or the task's
    budget) and its metrics. Unless ``full``, the path is cut after closing +
    :data:`OVERLAP_STEPS`; a drawing that never completes the stroke, after the last step
    that drew a part of it not drawn before — what follows only inks beside the stroke."""
    from kgrl.task.core import rollout
    from kgrl.task.evaluate import stroke_metrics

    path = rollout(task, know.start[None], policy, steps or task.config.episode_steps)["paths"][0]
    m = stroke_metrics(task, path)
    if m["closed"] and not full:
        path = path[: m["close_step"] + 1 + OVERLAP_STEPS]
    elif m["last_new_step"] is not None and not full:
        path = path[: m["last_new_step"] + 1]
    return path, m


def policy_from_args(args):
    """``(task, know, policy, description)`` of ``--policy RUN [--style S]``: the run's BC
    network (or its sampled policy) as ``policy(pos (n, 2)) -> actions (n, 2)`` in units.

    ``know.start`` is where this policy's drawing starts — the pen-down point its run's
    evaluation chose (:func:`kgrl.task.evaluate.drawing_start`, within the run's
    ``eval.start_radius`` of the demonstrations' start; runs from before that option: the
    demonstrations' start)."""
    from kgrl.experiments.run import load_run_task
    from kgrl.knowledge.extract import Knowledge
    from kgrl.learn.bc import as_policy, load_network

    task, cfg = load_run_task(args.policy)
    know = Knowledge.load(Path(args.policy) / "knowledge")
    style = args.style or cfg["bc_styles"][0]
    L = cfg["rl"]["action_length"]
    if style == "sampled":  # the sampled policy itself, read between its sample points
        from kgrl.io import load_npz
        from kgrl.learn.reader import PolicyReader

        pol = load_npz(Path(args.policy) / "policy.npz", keys=("points", "actions"))
        if pol["points"].shape != pol["actions"].shape or pol["points"].shape[1:] != (2,):
            raise RunFolderError(f"{args.policy}/policy.npz: points {pol['points'].shape} and "
                                 f"actions {pol['actions'].shape} must both be (n, 2)")
        reader = PolicyReader(pol["points"], task.config, k=cfg["rl"]["policy_k"])
        policy = lambda p: reader.read(pol["actions"], p, L)  # noqa: E731
        return task, _with_start(task, know, policy, cfg), policy, "sampled policy"
    f = Path(args.policy) / f"bc_{style}.pt"
    if not f.exists():
        have = sorted(x.stem.removeprefix("bc_") for x in Path(args.policy).glob("bc_*.pt"))
        raise RunFolderError(f"{args.policy}: no BC network {f.name} (style {style!r}); the run has "
                             f"{', '.join(have) or 'none'} — train with --bc-styles {style}, or pick "
                             "--style from those")
    net, _ = load_network(f, task.config)
    policy = as_policy(net, task.config, L)
    return task, _with_start(task, know, policy, cfg), policy, f"BC policy ({style})"


def _with_start(task, know, policy, cfg: dict):
    """``know`` with ``start`` moved to the policy's pen-down point (see :func:`policy_from_args`)."""
    import dataclasses

    from kgrl.config import dataclass_from_dict
    from kgrl.task.evaluate import EvalConfig, drawing_start

    # a run from before the pen-down search has no start_radius: its demonstrations' start
    ev = dataclass_from_dict(EvalConfig, {"start_radius": 0.0, **cfg.get("eval", {})},
                             "config.json:eval")
    return dataclasses.replace(know, start=drawing_start(task, policy, know.start, ev))

__all__ = ["policy_from_args", "policy_path", "OVERLAP_STEPS"]
