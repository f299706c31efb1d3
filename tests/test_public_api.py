import importlib

import pytest

MODULES = ["kgrl", "robot", "robot.model", "robot.scene", "robot.mapping", "robot.motion",
           "robot.control", "robot.ink", "robot.limits", "robot.render", "robot.rerun_log",
           "robot.draw", "robot.cli", "kgrl.task", "kgrl.grid", "kgrl.core", "kgrl.env", "kgrl.demos",
           "kgrl.scoring", "kgrl.errors", "kgrl.io", "kgrl.config", "kgrl.plots",
           "kgrl.dtw", "kgrl.promp", "kgrl.stages", "kgrl.knowledge", "kgrl.cones", "kgrl.sampling",
           "kgrl.policy", "kgrl.guided", "kgrl.bc", "kgrl.evaluate", "kgrl.train", "kgrl.ddpg",
           "kgrl.cmaes", "kgrl.experiments", "kgrl.report"]


@pytest.mark.parametrize("name", MODULES)
def test_all_names_resolve(name):
    mod = importlib.import_module(name)
    for n in getattr(mod, "__all__", []):
        assert hasattr(mod, n), f"{name}.__all__ names missing {n}"


def test_kgrl_never_imports_robot():
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parent.parent / "kgrl"
    for f in root.glob("*.py"):
        assert not re.search(r"^\s*(from|import) robot", f.read_text(), re.M), f
