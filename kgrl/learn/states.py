"""The sample states of sampled RL (paper §4.1–4.2, and the memory state): which states
there are, how the policy is read between them, and where refinement adds new ones.

* :func:`sample_states` — the knowledge's sample points (position state), plus a state per
  other pass of the stroke nearby (phase state, :func:`kgrl.knowledge.phase.phase_states`);
* :func:`make_reader` — the reading between them (:mod:`kgrl.learn.reader`);
* :func:`phase_map` — the phase tracker of a run's config;
* :func:`off_the_states`, :func:`off_the_phase_states` — refinement (our addition,
  :meth:`kgrl.learn.sampled_rl.SampledRL.refine`): the positions of the current drawing that
  no state lies near, at most one per ``spacing`` square (per phase, with the memory state).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from kgrl.knowledge.extract import Knowledge
from kgrl.knowledge.phase import TrackerRule, build_phase_map, phase_states
from kgrl.learn.reader import PhaseReader, PolicyReader
from kgrl.learn.rl_config import PhaseConfig, RLConfig


def phase_map(know: Knowledge, task_config, phase: PhaseConfig):
    """The phase tracker (:func:`kgrl.knowledge.phase.build_phase_map`) of the phase state's
    options ``phase``."""
    rule = TrackerRule(
        radius=phase.radius, ahead=phase.ahead, back=phase.back, heading=phase.heading, travel=phase.travel
    )
    return build_phase_map(know, task_config.width, task_config.height, rule)


def sample_states(know: Knowledge, pmap, config: RLConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(positions, stages)`` of the sample states: the knowledge's points and their stages
    (position state), or those and a state per other pass nearby (phase state,
    :func:`kgrl.knowledge.phase.phase_states`)."""
    if pmap is None:
        return know.points, know.point_stage
    pos, stage, _ = phase_states(pmap, know.points, know.point_stage, config.phase.band)
    return pos, stage


def make_reader(points, stage, primary, pmap, task_config, config: RLConfig):
    """The reading between sample states: :class:`PolicyReader` (position) or
    :class:`PhaseReader` (phase)."""
    if pmap is None:
        return PolicyReader(points, task_config, k=config.policy_k)
    return PhaseReader(points, stage, primary, pmap, k=config.policy_k, band=config.phase.band)


def off_the_states(path: np.ndarray, points: np.ndarray, spacing: float) -> np.ndarray:
    """The positions of ``path (T, 2)`` with no state of ``points (n, 2)`` within ``spacing``
    units, the first of each ``spacing`` × ``spacing`` square (in the drawing's order)."""
    dist, _ = cKDTree(points).query(path)
    far = path[dist >= spacing]
    square = np.floor(far / spacing).astype(np.int64)
    _, first = np.unique(square, axis=0, return_index=True)
    return far[np.sort(first)]


def off_the_phase_states(
    path: np.ndarray, phases: np.ndarray, reader: PhaseReader, points: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`off_the_states` over the memory state: a position of ``path (T, 2)``, read at
    the tracker's ``phases (T,)``, is new unless the nearest state of the row it read lies
    within ``spacing``; the first of each (square, phase). Returns ``(indices into path,
    every position's reading row (T,))``."""
    row = reader.pmap.row_of(phases, path)
    dist = np.linalg.norm(path - points[reader.nearest[row]], axis=1)
    far = np.flatnonzero(dist >= spacing)
    key = np.concatenate([np.floor(path[far] / spacing).astype(np.int64), phases[far, None]], 1)
    _, first = np.unique(key, axis=0, return_index=True)
    return far[np.sort(first)], row


__all__ = ["phase_map", "sample_states", "make_reader", "off_the_states", "off_the_phase_states"]
