import numpy as np
import pytest

from kgrl.task import Task


@pytest.fixture(scope="session")
def task() -> Task:
    return Task()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def scene():
    """The compiled drawing scene (needs the Panda: KGRL_MENAGERIE_PATH or robot_descriptions)."""
    from kgrl.errors import RobotError
    from robot.scene.model import find_panda_dir
    from robot.scene.build import build_scene

    try:
        find_panda_dir()
    except RobotError as exc:  # CI sets KGRL_MENAGERIE_PATH, so these tests run there
        pytest.skip(f"Panda model not available: {exc}")
    return build_scene()


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory, scene):
    """A `kgrl train --quick` flower run (guided RL + fourier BC, ~6 s): a policy that draws."""
    from kgrl.cli import main

    out = tmp_path_factory.mktemp("quick_run") / "run"
    assert main(["train", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out
