r"""Behaviour cloning that looks at its own drawing: refits on the states the network visits.

A cloned network is trained on the sampled policy's states (and jittered copies). Drawing,
it feeds every action back into its next position, so a small error takes the pen where no
training state lies — a narrow loop's bowl it circles, a cusp it rounds off — and it does not
come back (the compounding error of behaviour cloning). The remedy is DAgger's (Ross, Gordon
& Bagnell 2011, "A reduction of imitation learning and structured prediction to no-regret
online learning"): label the states of the network's own drawing with the teacher — the
sampled policy, read there as everywhere (:class:`kgrl.learn.reader.PolicyReader`, or at the
tracked phase, :class:`kgrl.learn.reader.PhaseReader`) — add them to the training data and
fit again.

**When** (:func:`clone`). After each fit the network's pen-down point is learned
(:func:`kgrl.task.evaluate.choose_pen_down`) and the network draws from it. Its drawing
*follows* the teacher's — the sampled policy's drawing from its own pen-down point, to where
it lifts the pen — on the share of the teacher's drawing (resampled every unit) that lies
within ``repair_radius`` units of the network's; with ``repair_start`` (default) the
network's drawing from the demonstrations' start must follow as well, and the lower share
counts. Below ``repair_follow`` — or, with ``repair_gap`` > 0, where either drawing leaves a
stretch of the teacher's longer than ``repair_gap`` units (:func:`longest_gap`) — the states
of the network's drawings from its pen-down point and from the demonstrations' start (each with
``augment`` jittered copies of ``jitter`` units, the phase kept) are labelled, added, and the
network is refit from its weights for ``repair_iterations`` (at most the first fit's); at
most ``repair_rounds`` times. Of the fits, the one that follows most is kept — with
``repair_start``, the mean of its two shares (``repair_keep`` 'mean') or the lower
('worse'); ties: the higher return from the pen-down point.

Why a stretch as well as a share: the share scales with the stroke — 3 % of a 2,000-unit word
is 60 units, a whole letter's tip — while a cut tip or skipped loop is one stretch, as long on
a word as on a flower (docs/experiments.md, "Refitting on a skipped stretch", measured).

Why not the return: a network that draws the stroke as its teacher does still earns less
(it runs a little off the centre line), by a share that differs from stroke to stroke and
overlaps the share lost by one that leaves the stroke (docs/experiments.md, "Refitting on its own
drawing", measured). The follow measure reads neither the reward map nor the standard
trajectory — two drawings of the agent's own — and every episode drawn here is counted in
the run's environment steps. A network that already follows is fitted once, as before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from kgrl.knowledge.phase import phase_feature
from kgrl.learn.reader import PolicyReader
from kgrl.task.core import rollout
from kgrl.task.evaluate import choose_pen_down
from kgrl.task.policy import MemoryPolicy


def draw(task, policy, starts: np.ndarray, steps: int):
    """The drawings of ``policy`` from ``starts (n, 2)``, each from phase 0 for a policy with
    memory: ``(returns (n,), paths (n, steps + 1, 2), phases (n, steps) or None)`` —
    ``phases[:, t]`` the phase the pen acted on at ``paths[:, t]``."""
    tracked = policy.tracked(0) if isinstance(policy, MemoryPolicy) else None
    out = rollout(task, starts, tracked if tracked is not None else policy, steps, coverage=False)
    phases = None if tracked is None else np.stack(tracked.history, axis=1)
    return out["returns"], out["paths"], phases


def label(
    reader,
    actions: np.ndarray,
    paths: np.ndarray,
    phases,
    augment: int,
    jitter: float,
    rng: np.random.Generator,
    bounds,
) -> tuple[np.ndarray, np.ndarray]:
    """The network's inputs at the states of ``paths (n, T+1, 2)`` (those it acted at: the
    first ``T``) and ``augment`` jittered copies of each, with the sampled policy's actions
    there (units, the mean length of ``actions``): ``(x (m, 2 or 3), y (m, 2))``."""
    T = paths.shape[1] - 1
    pos = paths[:, :T].reshape(-1, 2)
    ph = None if phases is None else phases[:, :T].reshape(-1)
    length = float(np.linalg.norm(actions, axis=1).mean())
    xs, ys = [], []
    for i in range(augment + 1):
        p = pos if i == 0 else np.clip(pos + rng.normal(0, jitter, pos.shape), 0, bounds)
        if ph is None:
            xs.append(p)
            ys.append(reader.read(actions, p, length))
        else:  # the phase the network acted on; the teacher read at that pass
            row = reader.pmap.row_of(ph, p)
            xs.append(np.column_stack([p, phase_feature(ph, reader.pmap.n_stages)]))
            ys.append(PolicyReader._combine(reader.w[row], actions[reader.idx[row]], length))
    return np.concatenate(xs), np.concatenate(ys)


def _dense(p: np.ndarray) -> np.ndarray:
    """``p (n, 2)`` resampled along it, at most a unit apart."""
    from kgrl.knowledge.phase import dense_mean

    p = np.asarray(p, dtype=np.float64)
    return dense_mean(p, np.zeros(len(p), dtype=np.int64), 1.0)[0]  # one stage: a plain resampling


def missed(path: np.ndarray, teacher: np.ndarray, radius: float) -> np.ndarray:
    """``(M,)`` bool: which points of ``teacher (T, 2)``, resampled at most a unit apart along
    it, lie farther than ``radius`` units from ``path (N, 2)`` (resampled the same way)."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(_dense(path)).query(_dense(teacher), distance_upper_bound=radius + 1e-9)
    return ~(d <= radius)


def follow(path: np.ndarray, teacher: np.ndarray, radius: float) -> float:
    """The share of ``teacher (T, 2)`` (resampled every unit) within ``radius`` units of
    ``path (N, 2)`` (resampled every unit): 1.0 when the drawing follows it everywhere."""
    return float(1.0 - np.mean(missed(path, teacher, radius)))


def longest_gap(path: np.ndarray, teacher: np.ndarray, radius: float) -> float:
    """Units: the longest stretch of ``teacher (T, 2)`` that ``path (N, 2)`` leaves — a run of
    consecutive teacher points (:func:`missed`) all farther than ``radius`` from it, times their
    mean spacing; 0.0 when it follows everywhere. A cut tip or a skipped loop is one such
    stretch."""
    miss = missed(path, teacher, radius)
    edges = np.diff(np.concatenate([[0], miss.astype(np.int8), [0]]))
    longest = (np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max(initial=0)
    t = _dense(teacher)
    spacing = np.linalg.norm(np.diff(t, axis=0), axis=1).sum() / max(len(t) - 1, 1)
    return round(float(longest * spacing), 6)  # points → units


class Student(NamedTuple):
    """The network behaviour cloning fits and refits."""

    config: object
    """Its :class:`kgrl.learn.bc_config.BCConfig` (the refits': its ``repair``)."""
    task_config: object
    """The :class:`kgrl.task.TaskConfig` its inputs and actions are scaled by."""
    make_policy: Callable
    """``make_policy(net)``: the drawing policy of a network."""


def clone(bc, task, sampled, student: Student, eval_cfg, start: np.ndarray, teacher: np.ndarray):
    """Fit ``student``'s network to the sampled policy ``sampled`` (its ``points``, ``actions``
    and ``reader``), then refit it on its own drawings while they do not follow ``teacher``
    (the sampled policy's drawing, ``(T, 2)`` units, to where it lifts the pen; module doc).
    Its pen-down point is chosen with ``eval_cfg`` near ``start``, the demonstrations' start.
    ``bc`` is the module :mod:`kgrl.learn.bc` (torch is imported late).

    Returns:
        ``(net, fit, policy, pen, env_steps, drawn)``: the network kept, its fit statistics
        (with ``repair``: each round's follow share and returns), its drawing policy and
        pen-down point, the environment steps of every episode drawn here, and the kept
        network's drawings from ``[pen, start]`` (``{"returns", "paths"}``, for
        :func:`kgrl.task.evaluate.evaluate_policy` not to draw them again; None with
        ``repair_rounds`` 0).
    """
    bcfg, task_config, make_policy = student
    steps = eval_cfg.steps or task.config.episode_steps
    net, fit = bc.train_bc(sampled.points, sampled.actions, sampled.reader, bcfg, task_config)
    policy = make_policy(net)
    pen, env = choose_pen_down(task, policy, start, eval_cfg)
    rep = bcfg.repair
    if rep is None:
        return net, fit, policy, pen, env, None
    iters = min(rep.iterations, bc.fit_iterations(bcfg))
    rng = np.random.default_rng([bcfg.seed, 1])
    bounds = [task_config.width, task_config.height]
    best, rounds, extra = None, [], None
    for r in range(rep.rounds + 1):
        ret, paths, phases = draw(task, policy, np.stack([pen, start]), steps)
        env += 2 * steps
        counted = paths[: 2 if rep.start else 1]
        shares = [follow(p, teacher, rep.radius) for p in counted]
        gaps = [longest_gap(p, teacher, rep.radius) if rep.gap > 0 else 0.0 for p in counted]
        share = min(shares)  # the rounds go on while either drawing does not follow
        score = share if rep.keep == "worse" else float(np.mean(shares))
        rounds.append(_round(r, ret, shares, gaps, rep.start))
        if best is None or (score, ret[0]) > best[0]:
            best = ((score, float(ret[0])), r, net, fit, policy, pen, {"returns": ret, "paths": paths})
        follows = share >= rep.follow and max(gaps) <= rep.gap  # gaps 0 with gap 0
        if follows or r == rep.rounds:
            break
        x, y = label(sampled.reader, sampled.actions, paths, phases, bcfg.augment, bcfg.jitter, rng, bounds)
        extra = (x, y) if extra is None else (np.concatenate([extra[0], x]), np.concatenate([extra[1], y]))
        net, fit = bc.train_bc(
            sampled.points, sampled.actions, sampled.reader, bcfg, task_config, extra=extra, init=net, iterations=iters
        )
        policy = make_policy(net)
        pen, n = choose_pen_down(task, policy, start, eval_cfg)
        env += n
    _, kept, net, fit, policy, pen, drawn = best
    fit = {**fit, "repair": {"rounds": rounds, "kept": kept}}
    return net, fit, policy, pen, env, drawn


def _round(r: int, ret: np.ndarray, shares: list, gaps: list, from_start: bool) -> dict:
    """Refit round ``r``'s record: the follow share and longest gap of the drawing from the
    pen-down point (and, ``from_start``, from the demonstrations' start) and both returns."""
    return {
        "round": r,
        "follow": shares[0],
        "gap": gaps[0],
        "return": float(ret[0]),
        "return_from_demos_start": float(ret[1]),
        **({"follow_from_demos_start": shares[1], "gap_from_demos_start": gaps[1]} if from_start else {}),
    }


__all__ = ["Student", "clone", "draw", "follow", "label", "longest_gap", "missed"]
