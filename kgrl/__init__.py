"""kgrl — human-skill-knowledge guided trajectory RL, and a Franka that draws the result.

The pipeline, one subpackage a stage (paper §3–§5):

* :mod:`kgrl.task` — canvas, standard trajectory, reward map, batch core, gym env, demos;
* :mod:`kgrl.knowledge` — DTW, ProMPs, time stages, knowledge policy, cones, sampled states;
* :mod:`kgrl.learn` — sampled-state RL, policy reading, behaviour cloning, DDPG, CMA-ES;
* :mod:`kgrl.experiments` — one run, the experiment suite, report, figures;
* :mod:`kgrl.cli` — the ``kgrl`` command (``robot`` plugs in ``draw``/``demo``).

Importing kgrl registers the gymnasium environment ``kgrl/FlowerDraw-v0``.
"""

from kgrl.errors import (
                       ConfigError,
                       DemoFileError,
                       KgrlError,
                       RobotError,
                       RunFolderError,
)
from kgrl.knowledge import Knowledge, KnowledgeConfig, extract_knowledge
from kgrl.task import (
                       BatchCore,
                       DemoConfig,
                       EvalConfig,
                       FlowerDrawEnv,
                       StandardTrajectory,
                       Task,
                       TaskConfig,
                       clip_actions,
                       evaluate_policy,
                       flower_curve,
                       generate_demos,
                       load_demos,
                       polyline_coverage,
                       polyline_return,
                       reference_score,
                       register_envs,
                       rollout,
                       save_demos,
)

register_envs()

__version__ = "0.2.0"

__all__ = [
    "BatchCore", "clip_actions", "rollout",
    "DemoConfig", "generate_demos", "load_demos", "save_demos",
    "FlowerDrawEnv", "register_envs", "EvalConfig", "evaluate_policy",
    "ConfigError", "DemoFileError", "KgrlError", "RobotError", "RunFolderError",
    "polyline_coverage", "polyline_return", "reference_score",
    "StandardTrajectory", "Task", "TaskConfig", "flower_curve",
    "Knowledge", "KnowledgeConfig", "extract_knowledge",
]
