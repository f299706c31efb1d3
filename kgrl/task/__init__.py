"""The drawing task: canvas, standard trajectory, reward map, the batch core and the gym env.

| module | what |
|---|---|
| :mod:`~kgrl.task.canvas` | :class:`TaskConfig`: canvas size, reward bands, step bound, episode |
| :mod:`~kgrl.task.stroke` | :class:`StandardTrajectory`: the stroke to draw (the flower, or a file) |
| :mod:`~kgrl.task.files` | trajectory files (CSV/NPZ), validated at the boundary |
| :mod:`~kgrl.task.reward` | :class:`Task`: the stroke rasterised into a reward map |
| :mod:`~kgrl.task.grid` | which cells a segment passes through |
| :mod:`~kgrl.task.core` | :class:`BatchCore`: thousands of pens at once, one-time rewards |
| :mod:`~kgrl.task.env` | the gymnasium env ``kgrl/FlowerDraw-v0`` |
| :mod:`~kgrl.task.scoring`, :mod:`~kgrl.task.evaluate` | scores of polylines; the §5.2 protocol |
| :mod:`~kgrl.task.demos` | the human-like demonstration generator |
| :mod:`~kgrl.task.render` | canvas images |
"""

from kgrl.task.canvas import TaskConfig
from kgrl.task.core import BatchCore, clip_actions, rollout
from kgrl.task.demos import DemoConfig, demo_stats, generate_demos
from kgrl.task.env import FlowerDrawEnv, register_envs
from kgrl.task.evaluate import EvalConfig, evaluate_policy, stroke_metrics
from kgrl.task.files import (
    load_demos,
    load_trajectory_file,
    save_demos,
    validate_trajectory,
)
from kgrl.task.reward import Task
from kgrl.task.scoring import (
    polyline_cells,
    polyline_coverage,
    polyline_return,
    reference_score,
)
from kgrl.task.stroke import StandardTrajectory, flower_curve

__all__ = [
    "TaskConfig",
    "BatchCore",
    "clip_actions",
    "rollout",
    "DemoConfig",
    "demo_stats",
    "generate_demos",
    "FlowerDrawEnv",
    "register_envs",
    "EvalConfig",
    "evaluate_policy",
    "stroke_metrics",
    "load_demos",
    "load_trajectory_file",
    "save_demos",
    "validate_trajectory",
    "Task",
    "polyline_cells",
    "polyline_coverage",
    "polyline_return",
    "reference_score",
    "StandardTrajectory",
    "flower_curve",
]
