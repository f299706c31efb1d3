import numpy as np
import pytest

from kgrl.task import Task


@pytest.fixture(scope="session")
def task() -> Task:
    return Task()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
