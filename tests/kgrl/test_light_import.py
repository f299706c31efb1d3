"""`import kgrl` (and so `import kgrl.errors`, as robot/'s modules and the video's workers do)
registers the env and loads nothing heavy; the package's names load on first use."""

import subprocess
import sys

CHECK = """
import sys
import kgrl.errors
heavy = sorted(m for m in ("numba", "scipy", "torch", "matplotlib", "kgrl.task", "kgrl.knowledge")
               if m in sys.modules)
import gymnasium as gym
print(heavy, "kgrl/FlowerDraw-v0" in gym.registry)
import kgrl
print(kgrl.Task.__module__, kgrl.task.Task is kgrl.Task, kgrl.Knowledge.__module__)
"""


def test_import_kgrl_is_light_and_its_names_load_on_use():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.splitlines()[:2]
    assert first == "[] True", first  # nothing heavy imported, the env registered
    assert second == "kgrl.task.reward True kgrl.knowledge.extract", second
