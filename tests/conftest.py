import contextlib
import io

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
    from robot.scene.build import build_scene
    from robot.scene.model import find_panda_dir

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


TWO_STROKES = (
    '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 80">'
    '<path id="wave" d="M 10 60 C 30 20 50 100 90 50"/>'
    '<circle id="dot" cx="50" cy="20" r="10"/></svg>'
)
"""A drawing of two strokes: an open wave and a closed circle above it."""


@pytest.fixture(scope="session")
def drawing_run(tmp_path_factory):
    """A `kgrl train --drawing two.svg --quick` drawing run (two strokes learned two at a time)."""
    from kgrl.cli import main

    d = tmp_path_factory.mktemp("drawing_run")
    (d / "two.svg").write_text(TWO_STROKES)
    out = d / "run"
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        assert main(["train", "--drawing", str(d / "two.svg"), "--quick", "--out", str(out), "--no-progress"]) == 0
    (d / "train_stdout.txt").write_text(said.getvalue())  # what the user read
    return out
