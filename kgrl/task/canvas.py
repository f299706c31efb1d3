"""The drawing task's canvas and its parameters (paper §5, Figure 3).

Conventions used everywhere in kgrl:

* The canvas spans ``x ∈ [0, width]`` (right) and ``y ∈ [0, height]`` (up), in abstract
  *units* (600 × 500 by default). Points are arrays of shape ``(..., 2)`` holding ``(x, y)``.
* Reward *locations* are the cells of a regular grid of side ``cell`` units: cell ``(i, j)``
  covers ``[i·cell, (i+1)·cell) × [j·cell, (j+1)·cell)``; its flat index is ``j·nx + i``.
  Arrays over the grid have shape ``(ny, nx)`` with row ``j`` = y (row 0 at the *bottom*).
* The reward of a cell is set by the distance ``d`` from its centre to the standard
  trajectory: ``r_line`` if ``d ≤ line_halfwidth``, ``r_near`` if ``d ≤ near_halfwidth``,
  ``r_far`` if ``d ≤ far_halfwidth``, else 0 (the paper's black, dark-yellow, light-yellow
  and white parts).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError

MIN_STEPS = 200
"""The shortest automatic episode: the paper's 200 steps."""
MAX_AUTO_STEPS = 2000
"""The longest automatic episode (a ~6,000-unit stroke at step 4): beyond it a stroke is
refused unless ``episode_steps`` is set explicitly."""


MAX_CELLS = 2_000_000
"""Most reward cells a canvas may have (cell 0.39 on 600 × 500): a batch of 15,000 pens keeps
one bit per pen and rewarded cell, and the maps 8 bytes a cell."""
MAX_EPISODE_STEPS = 20_000
"""Longest episode a run or a drawing may ask for (80,000 units at the step bound 4)."""


@dataclass(frozen=True)
class TaskConfig:
    """Parameters of the drawing task. Defaults reproduce the paper's flower task."""

    width: float = 600.0
    """Canvas width in units (x axis, pointing right)."""
    height: float = 500.0
    """Canvas height in units (y axis, pointing up)."""
    cell: float = 2.0
    """Side of a reward location (grid cell) in units."""
    line_halfwidth: float = 3.0
    """Cells whose centre is within this distance of the standard trajectory earn ``r_line``."""
    near_halfwidth: float = 10.0
    """Outer edge of the near (dark yellow) band, in units from the trajectory."""
    far_halfwidth: float = 20.0
    """Outer edge of the far (light yellow) band, in units from the trajectory."""
    r_line: float = 100.0
    """Reward of a cell on the line (paper: 100)."""
    r_near: float = 2.0
    """Reward of a cell in the near band (paper: 2)."""
    r_far: float = 0.05
    """Reward of a cell in the far band (paper: 0.05)."""
    max_step: float = 4.0
    """Bound on the length of one action (displacement) in units."""
    episode_steps: int = 0
    """Steps per episode; 0 = from the stroke's length L (:meth:`steps_for`):
    max(200, ceil(margin · L / max_step)) — the paper's 200 for the flower."""
    budget_margin: float = 1.3
    """The automatic episode budget allows this many times the steps the stroke needs at the
    step bound (the paper's 200 steps are 1.33x the flower's 150)."""

    def __post_init__(self) -> None:
        require(self, "positive", "width", "height", "cell", "max_step")
        require(self, "non_negative", "r_line", "r_near", "r_far")
        require(self, "non_negative", "episode_steps")
        require(self, "at_least_one", "budget_margin")
        cells = float(np.ceil(self.width / self.cell)) * float(np.ceil(self.height / self.cell))
        if cells > MAX_CELLS:
            raise ConfigError(
                f"cell {self.cell:g} on a {self.width:g} x {self.height:g} canvas makes {cells:,.0f} "
                f"reward cells (~{cells * 8 / 1e9:,.1f} GB of maps), more than {MAX_CELLS:,}: the "
                f"smallest cell here is {np.sqrt(self.width * self.height / MAX_CELLS):.2f}",
                field="cell",
            )
        if self.episode_steps > MAX_EPISODE_STEPS:
            raise ConfigError(
                f"episode_steps must be <= {MAX_EPISODE_STEPS:,}, got {self.episode_steps}", field="episode_steps"
            )
        if not (0 < self.line_halfwidth <= self.near_halfwidth <= self.far_halfwidth):
            raise ConfigError(
                "need 0 < line_halfwidth <= near_halfwidth <= far_halfwidth, got "
                f"{self.line_halfwidth}, {self.near_halfwidth}, {self.far_halfwidth}"
            )

    @property
    def nx(self) -> int:
        """Number of grid columns."""
        return int(np.ceil(self.width / self.cell))

    @property
    def ny(self) -> int:
        """Number of grid rows."""
        return int(np.ceil(self.height / self.cell))

    def steps_for(self, length: float) -> int:
        r"""The episode budget for a stroke of ``length`` units: ``episode_steps`` if set, else
        :math:`\max(200, \lceil m L / L_{step} \rceil)` (``budget_margin`` m, ``max_step``)."""
        if self.episode_steps:
            return self.episode_steps
        steps = max(MIN_STEPS, int(np.ceil(self.budget_margin * length / self.max_step - 1e-9)))
        if steps > MAX_AUTO_STEPS:
            raise ConfigError(
                f"the stroke is {length:.0f} units long: drawing it at step "
                f"{self.max_step:g} needs {steps} steps, more than the automatic "
                f"budget's {MAX_AUTO_STEPS}; set --task-episode-steps (and expect "
                "long runs), or shorten the stroke",
                field="episode_steps",
            )
        return steps

    def to_dict(self) -> dict:
        return asdict(self)


__all__ = ["TaskConfig"]
