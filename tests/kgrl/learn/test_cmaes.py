import numpy as np
import pytest

from kgrl.knowledge.extract import extract_knowledge
from kgrl.learn.cmaes import CMAConfig, episode_returns, run_cmaes, trajectory_paths
from kgrl.task.demos import generate_demos
from kgrl.task.scoring import polyline_return


def test_paths_and_returns(task):
    know = extract_knowledge(generate_demos(task.standard))
    paths = trajectory_paths(know.promp, know.promp.mu_w[None].repeat(2, 0), know.start, 4.0, 200)
    assert paths.shape == (2, 201, 2)
    np.testing.assert_allclose(paths[:, 0], np.tile(know.start, (2, 1)))
    steps = np.linalg.norm(np.diff(paths[0], axis=0), axis=1)
    assert steps.max() <= 4.0 + 1e-9
    r = episode_returns(task, paths)
    assert r[0] == r[1] and r[0] == polyline_return(task, paths[0])


def test_cmaes_improves(task):
    """The search distribution moves to better strokes: later generations' candidates earn
    more on average than the first ones, and the reported best is what its path earns."""
    know = extract_knowledge(generate_demos(task.standard))
    res = run_cmaes(task, know, CMAConfig(generations=16, popsize=8, sigma0=2.0))
    gen_mean = np.array([h["mean_return"] for h in res["history"]])
    assert gen_mean[-4:].mean() > gen_mean[:4].mean() + 500
    assert res["final"]["start_return"] > res["initial_return"] + 1000
    assert res["final"]["start_return"] == pytest.approx(polyline_return(task, res["best_path"]))
    assert res["final"]["env_steps"] == 16 * 8 * 200
