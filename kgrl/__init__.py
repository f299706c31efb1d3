"""kgrl — human-skill-knowledge guided trajectory RL, and a simulated Franka that draws it.

Importing kgrl registers the gymnasium environment ``kgrl/FlowerDraw-v0``.
"""

from kgrl.core import BatchCore, clip_actions, rollout
from kgrl.demos import DemoConfig, generate_demos, load_demos, save_demos
from kgrl.env import FlowerDrawEnv, register_envs
from kgrl.errors import ConfigError, DemoFileError, KgrlError, RobotError, RunFolderError
from kgrl.scoring import polyline_coverage, polyline_return, reference_score
from kgrl.task import StandardTrajectory, Task, TaskConfig, flower_curve

register_envs()

__version__ = "0.1.0"

__all__ = [
    "BatchCore", "clip_actions", "rollout",
    "DemoConfig", "generate_demos", "load_demos", "save_demos",
    "FlowerDrawEnv", "register_envs",
    "ConfigError", "DemoFileError", "KgrlError", "RobotError", "RunFolderError",
    "polyline_coverage", "polyline_return", "reference_score",
    "StandardTrajectory", "Task", "TaskConfig", "flower_curve",
]
