import importlib

import pytest

MODULES = ["kgrl", "kgrl.task", "kgrl.grid", "kgrl.core", "kgrl.env", "kgrl.demos",
           "kgrl.scoring", "kgrl.errors", "kgrl.io", "kgrl.config", "kgrl.plots",
           "kgrl.dtw", "kgrl.promp", "kgrl.stages", "kgrl.knowledge", "kgrl.cones", "kgrl.sampling",
           "kgrl.policy", "kgrl.guided", "kgrl.bc", "kgrl.evaluate", "kgrl.train"]


@pytest.mark.parametrize("name", MODULES)
def test_all_names_resolve(name):
    mod = importlib.import_module(name)
    for n in getattr(mod, "__all__", []):
        assert hasattr(mod, n), f"{name}.__all__ names missing {n}"
