"""A trained run's policy, as the arm uses it: ``policy(pos (n, 2)) -> actions (n, 2)`` in
canvas units, and its canvas path from the demonstrations' start."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from kgrl.errors import RunFolderError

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
        n = min(n, int(stop) + (OVERLAP_STEPS if task.standard.closed else 0))
    path = rollout(task, know.start[None], policy, max(n, 1), phase0=0)["paths"][0]
    return path, stroke_metrics(task, path)


class LoadedPolicy(NamedTuple):
    """A run's policy with what drawing it needs."""

    task: object  # the run's kgrl.task.Task
    know: object  # its kgrl.knowledge.Knowledge, ``start`` = the policy's learned pen-down point
    policy: object  # policy(pos (n, 2)) -> actions (n, 2), or a policy with memory
    description: str  # e.g. "BC policy (fourier)"
    stop: int | None = None  # the learned stop: policy steps after which the pen lifts (None: older run)


def load_policy(run: str | Path, style: str | None = None) -> LoadedPolicy:
    """The policy of the ``kgrl train`` folder ``run`` (``--policy RUN [--style S]``): the run's BC
    network (or its sampled policy) in canvas units — ``policy(pos (n, 2)) -> actions`` for
    the position state, a policy with memory (``tracked(phase0)``, the knowledge's tracker)
    for the phase state.

    ``know.start`` is where this policy's drawing starts: the pen-down point its run learned
    and saved (``metrics.json``; :func:`kgrl.task.evaluate.choose_pen_down`) — never searched
    here. A run without one draws from the demonstrations' start."""
    from kgrl.experiments.run import load_run_task
    from kgrl.knowledge.extract import Knowledge
    from kgrl.learn.bc import PhaseNetPolicy, as_policy, load_network

    task, cfg = load_run_task(run)
    run = Path(run)
    know = Knowledge.load(run / "knowledge")
    from kgrl.experiments.run import RunConfig, check_knowledge

    run_cfg = RunConfig.from_dict(cfg, f"{run}/config.json")
    check_knowledge(know, run_cfg, run / "knowledge")
    style = style or cfg["bc_styles"][0]
    rl_cfg = run_cfg.rl.resolved(know)  # the state the run drew with ('auto' resolved)
    rl = {**cfg.get("rl", {}), "state": rl_cfg.state}
    L = rl["action_length"]
    phase = rl_cfg.state == "phase"
    pmap = None
    if phase:
        from kgrl.learn.states import phase_map

        pmap = phase_map(know, task.config, rl_cfg)
    if style == "sampled":  # the sampled policy itself, read between its sample states
        from kgrl.io import load_npz
        from kgrl.learn.reader import FieldPolicy, PhaseFieldPolicy, PhaseReader, PolicyReader

        pol = load_npz(run / "policy.npz", keys=("points", "actions"))
        if pol["points"].shape != pol["actions"].shape or pol["points"].shape[1:] != (2,):
            raise RunFolderError(
                f"{run}/policy.npz: points {pol['points'].shape} and actions {pol['actions'].shape} must both be (n, 2)"
            )
        saved = str(pol.get("state", "position"))
        if saved != rl.get("state", "position"):
            raise RunFolderError(
                f"{run}/policy.npz: a policy of the {saved} state, but config.json gives the {rl['state']!r} state"
            )
        if phase:
            if "stage" not in pol:
                raise RunFolderError(f"{run}/policy.npz: no 'stage' for the phase state")
            reader = PhaseReader(
                pol["points"],
                pol["stage"],
                _primary(pol, know, pmap, rl),
                pmap,
                k=rl["policy_k"],
                band=rl["phase_band"],
            )
            policy = PhaseFieldPolicy(reader, pol["actions"], L)
        else:
            policy = FieldPolicy(PolicyReader(pol["points"], task.config, k=rl["policy_k"]), pol["actions"], L)
        return LoadedPolicy(task, _with_start(know, run, "final"), policy, "sampled policy", _stop(run, "final"))
    f = run / f"bc_{style}.pt"
    if not f.exists():
        have = sorted(x.stem.removeprefix("bc_") for x in run.glob("bc_*.pt"))
        raise RunFolderError(
            f"{run}: no BC network {f.name} (style {style!r}); the run has "
            f"{', '.join(have) or 'none'} — train with --bc-styles {style}, or pick "
            "--style from those"
        )
    net, _ = load_network(f, task.config)
    if bool(getattr(net, "n_phase", 0)) != phase:
        raise RunFolderError(
            f"{f}: a network over {'(position, phase)' if not phase else 'position'}"
            f" does not fit the run's {rl['state']} state"
        )
    policy = PhaseNetPolicy(net, pmap, task.config, L) if phase else as_policy(net, task.config, L)
    return LoadedPolicy(task, _with_start(know, run, style), policy, f"BC policy ({style})", _stop(run, style))


def _primary(pol, know, pmap, rl):
    """Which saved states read far cells: the knowledge's points and refinement's states."""
    from kgrl.knowledge.phase import phase_states

    n_first = len(phase_states(pmap, know.points, know.point_stage, rl["phase_band"])[0])
    i = np.arange(len(pol["points"]))
    return (i < len(know.points)) | (i >= n_first)


def _with_start(know, run: Path, which: str):
    """``know`` with ``start`` moved to the pen-down point the run saved for ``which`` (a BC
    style, or 'final' for the sampled policy): ``metrics.json``'s ``bc_styles[style].start``
    or ``final.start``. A run without it (unfinished, or older) draws from the
    demonstrations' start."""
    import dataclasses

    from kgrl.io import read_json

    f = run / "metrics.json"
    m = read_json(f) if f.exists() else {}
    ev = m.get("final", {}) if which == "final" else m.get("bc_styles", {}).get(which, {})
    start = ev.get("start") if isinstance(ev, dict) else None
    if start is None:
        return know
    try:
        p = np.asarray(start, dtype=np.float64).reshape(2)
    except (TypeError, ValueError):
        raise RunFolderError(f"{f}: {which} start {start!r} is not a point (x, y)") from None
    if not np.isfinite(p).all():
        raise RunFolderError(f"{f}: {which} start {start!r} is not finite")
    return dataclasses.replace(know, start=p)


def _stop(run: Path, which: str) -> int | None:
    """The learned stop the run saved for ``which`` (``metrics.json``: ``bc_styles[style]``
    or ``final``, ``stop_step``), or None for a run from before it was learned."""
    from kgrl.io import read_json

    f = run / "metrics.json"
    m = read_json(f) if f.exists() else {}
    ev = m.get("final", {}) if which == "final" else m.get("bc_styles", {}).get(which, {})
    stop = ev.get("stop_step") if isinstance(ev, dict) else None
    if stop is None:
        return None
    if not isinstance(stop, int) or isinstance(stop, bool) or stop < 0:
        raise RunFolderError(f"{f}: {which} stop_step {stop!r} is not a step count")
    return stop


__all__ = ["LoadedPolicy", "load_policy", "policy_path", "OVERLAP_STEPS"]
