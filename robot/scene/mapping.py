r"""Canvas ↔ paper ↔ world.

The 600 × 500-unit canvas is printed onto a sheet of paper of ``width`` metres (the height
follows the canvas' aspect ratio) lying on the table, centred at ``center`` in the robot's
base frame (x forward, y left, z up; the table top is z = 0) and turned by ``yaw`` about z.
With the defaults one canvas unit is 0.5 mm and the 30 × 25 cm sheet sits 0.35–0.65 m in
front of the robot, in the Panda's comfortable workspace:

.. math:: p_{world} = c + R_z(\psi) \, s \, (u - W/2,\; v - H/2), \qquad s = w / W.

Canvas x (right) maps to world +x (away from the robot) rotated by ψ, canvas y (up) to +y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.config import require
from kgrl.errors import ConfigError

PAPER_TOP = 0.001  # z of the paper's surface, m (a 1 mm sheet on the table)


@dataclass(frozen=True)
class PaperLayout:
    """Where the canvas lies in the world."""

    center: tuple[float, float] = (0.5, 0.0)
    """Paper centre in the robot base frame, m."""
    width: float = 0.30
    """Paper width (canvas x extent), m."""
    yaw: float = 0.0
    """Rotation of the paper about the vertical, rad."""
    canvas_width: float = 600.0
    """Canvas width in units."""
    canvas_height: float = 500.0
    """Canvas height in units."""

    def __post_init__(self) -> None:
        require(self, "positive", "width", "canvas_width", "canvas_height")
        if len(self.center) != 2:
            raise ConfigError(
                f"center needs 2 values (x y, m), got {len(self.center)}: {' '.join(map(str, self.center))}",
                field="center",
            )
        if not all(np.isfinite(self.center)) or not np.isfinite(self.yaw):
            raise ConfigError(f"center and yaw must be finite, got {self.center}, {self.yaw}", field="center")

    @property
    def scale(self) -> float:
        """Metres per canvas unit."""
        return self.width / self.canvas_width

    @property
    def height(self) -> float:
        """Paper height (canvas y extent), m."""
        return self.canvas_height * self.scale

    def _rot(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def canvas_to_world(self, uv: np.ndarray, z: float = PAPER_TOP) -> np.ndarray:
        """Canvas points ``(n, 2)`` (units) → world points ``(n, 3)`` (m) at height ``z``."""
        uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        local = (uv - [self.canvas_width / 2, self.canvas_height / 2]) * self.scale
        xy = local @ self._rot().T + np.asarray(self.center)
        return np.column_stack([xy, np.full(len(xy), z)])

    def world_to_canvas(self, p: np.ndarray) -> np.ndarray:
        """World points ``(n, 2|3)`` (m) → canvas points ``(n, 2)`` (units); z is ignored."""
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))[:, :2]
        local = (p - np.asarray(self.center)) @ self._rot()
        return local / self.scale + [self.canvas_width / 2, self.canvas_height / 2]

    def corners(self) -> np.ndarray:
        """The paper's four corners in canvas units, ``(4, 2)``."""
        W, H = self.canvas_width, self.canvas_height
        return np.array([[0, 0], [W, 0], [W, H], [0, H]], dtype=np.float64)


__all__ = ["PaperLayout", "PAPER_TOP"]
