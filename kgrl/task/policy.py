"""What draws on the canvas: the two kinds of policy every rollout, evaluation and the arm drive.

* :class:`Policy` — ``policy(pos (n, 2)) -> actions (n, 2)``, displacements in canvas units
  (the position state: the sampled policy read between its states, a BC network);
* :class:`MemoryPolicy` — a policy with memory (the phase state): ``tracked(phase0)`` gives a
  :class:`Policy` for one drawing of a set of pens, which keeps where along the stroke each
  pen is and moves it on at every call (``peek(pos)`` previews a step without moving it).

:func:`for_drawing` is the one place that tells them apart.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """``policy(pos (n, 2)) -> actions (n, 2)``: displacements, canvas units."""

    def __call__(self, pos: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class MemoryPolicy(Protocol):
    """A policy with memory: ``tracked(phase0)`` is a fresh :class:`Policy` for one drawing,
    its pens starting at phase ``phase0`` (an int for all, an array per pen; None: the phase
    of where each pen starts)."""

    def tracked(self, phase0=None) -> Policy: ...


def for_drawing(policy, phase0=None) -> Policy:
    """The :class:`Policy` that draws one drawing: a memory policy's fresh tracker, else the
    policy itself."""
    return policy.tracked(phase0) if isinstance(policy, MemoryPolicy) else policy


__all__ = ["MemoryPolicy", "Policy", "for_drawing"]
