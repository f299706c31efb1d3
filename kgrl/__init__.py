"""kgrl — human-skill-knowledge guided trajectory RL, and a Franka that draws the result.

The pipeline, one subpackage a stage (paper §3–§5):

* :mod:`kgrl.task` — canvas, standard trajectory, reward map, batch core, gym env, demos;
* :mod:`kgrl.knowledge` — DTW, ProMPs, time stages, knowledge policy, cones, sampled states;
* :mod:`kgrl.learn` — sampled-state RL, policy reading, behaviour cloning, DDPG, CMA-ES;
* :mod:`kgrl.experiments` — one run, the experiment suite, report, figures;
* :mod:`kgrl.cli` — the ``kgrl`` command (``robot`` plugs in ``draw``/``demo``).

Importing kgrl registers the gymnasium environment ``kgrl/FlowerDraw-v0``; the names below
are imported on first use.
"""

from kgrl._lazy import lazy
from kgrl.envs import register_envs
from kgrl.errors import ConfigError, DemoFileError, KgrlError, RobotError, RunFolderError

register_envs()

# the rest on first use: `import kgrl.errors` (as robot/'s modules and the video's workers do)
# then costs nothing of numba, scipy or the reward map
_NAMES = {
    **{
        name: "kgrl.task"
        for name in (
            "BatchCore",
            "DemoConfig",
            "EvalConfig",
            "FlowerDrawEnv",
            "StandardTrajectory",
            "Task",
            "TaskConfig",
            "clip_actions",
            "evaluate_policy",
            "flower_curve",
            "generate_demos",
            "load_demos",
            "polyline_coverage",
            "polyline_return",
            "reference_score",
            "rollout",
            "save_demos",
        )
    },
    **{name: "kgrl.knowledge" for name in ("Knowledge", "KnowledgeConfig", "extract_knowledge")},
}
_SUBPACKAGES = ("task", "knowledge", "learn", "experiments", "record", "cli")
_lazy_getattr, _ = lazy(__name__, _NAMES)


def __getattr__(name: str):
    if name in _SUBPACKAGES:  # `import kgrl; kgrl.task.…`, as when the package imported them all
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    return _lazy_getattr(name)


def __dir__():
    return sorted(set(globals()) | set(_NAMES) | set(_SUBPACKAGES))


__version__ = "0.2.0"

__all__ = [
    "BatchCore",
    "clip_actions",
    "rollout",
    "DemoConfig",
    "generate_demos",
    "load_demos",
    "save_demos",
    "FlowerDrawEnv",
    "register_envs",
    "EvalConfig",
    "evaluate_policy",
    "ConfigError",
    "DemoFileError",
    "KgrlError",
    "RobotError",
    "RunFolderError",
    "polyline_coverage",
    "polyline_return",
    "reference_score",
    "StandardTrajectory",
    "Task",
    "TaskConfig",
    "flower_curve",
    "Knowledge",
    "KnowledgeConfig",
    "extract_knowledge",
]
