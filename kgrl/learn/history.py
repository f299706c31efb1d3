r"""What the drawing has already painted: the canvas an exploration starts on (phase state).

The paper's explorations start every rollout on a fresh canvas: every cell pays. A state's
:math:`Q` then values a pass over cells that the drawing, when it gets there, has already
been paid for — so retracing the leg it came down (the two legs of a narrow loop are
~10 units apart) or drawing a second copy of the stroke beside the first looks as good as
drawing what is left, and where demonstrations copied beside the stroke put the
knowledge's *other* leg on the one just drawn, the policy learns to go back on itself.

With the memory state a state knows where in the stroke it is, and so what the drawing has
done before it. Every iteration the current policy draws from the demonstrations' start
with phase 0 (as :meth:`kgrl.learn.sampled_rl.SampledRL.refine` does); an exploration from a
state of stage :math:`k` then starts with the one-time memory of the cells that drawing was
paid for before it first reached stage :math:`k - \ell` (:math:`\ell` = ``lag``; the stage
just behind is left unpaid, so the state's own neighbourhood, drawn at about stage
:math:`k`, still pays). This is the environment's own reward — the cells are paid once —
from a start the agent's own drawing reached; it reads neither the reward map nor the
standard trajectory. A state the drawing never reached starts after all of it.
"""

from __future__ import annotations

import numpy as np

from kgrl.task.core import first_paid


def progress(pmap, phases: np.ndarray) -> np.ndarray:
    """The drawing's phase at each step, unwrapped (a closed stroke's stages counted on
    past ``S - 1``) and never decreasing: how far along the stroke it has come."""
    ph = np.asarray(phases, dtype=np.int64).reshape(-1)
    if len(ph) == 0:
        return ph
    step = pmap.delta(ph[:-1], ph[1:]) if pmap.cyclic else np.diff(ph)
    return np.maximum.accumulate(np.concatenate([[ph[0]], ph[0] + np.cumsum(step)]))


def painted_before(task, pmap, path: np.ndarray, phases: np.ndarray, lag: int = 1) -> np.ndarray:
    """``(S, n_rewarded)`` bool: the cells a drawing along ``path (T + 1, 2)``, with the
    tracker's phase ``phases (T,)`` at each of its first ``T`` positions, was paid for before
    it first reached stage ``k - lag`` — row ``k`` is what an exploration from a state of
    stage ``k`` starts with (module doc). Rows ``k <= lag`` are empty."""
    S = pmap.n_stages
    paid = first_paid(task, path)  # (R,) step of payment, inf never
    prog = progress(pmap, phases)
    # the first step at which the (never decreasing) progress had come to stage k - lag;
    # len(prog): never
    reached = np.searchsorted(prog, np.arange(S) - int(lag), side="left")
    return paid[None, :] < reached[:, None]


__all__ = ["painted_before", "progress"]
