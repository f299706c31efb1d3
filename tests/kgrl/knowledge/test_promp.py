import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.knowledge.promp import ProMP, gaussian_basis


@pytest.fixture(scope="module")
def demos():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 150)
    out = []
    for _ in range(8):
        a, b = rng.normal(1, 0.1), rng.normal(0, 0.2)
        out.append(np.stack([a * np.sin(2 * np.pi * t) + b, t * 3 + 0.3 * a], 1))
    return np.stack(out)


def test_basis_is_a_partition_of_unity():
    phi = gaussian_basis(np.linspace(0, 1, 33), 12)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0)
    assert phi.shape == (33, 12)


def test_fit_reconstructs_demos(demos):
    pm = ProMP.fit(demos, n_basis=20)
    w = pm.weights_of(demos)
    rec = np.einsum("ti,nki->ntk", pm.basis(), w)
    assert np.abs(rec - demos).max() < 0.02
    np.testing.assert_allclose(pm.mean(), demos.mean(axis=0), atol=0.02)


def test_cov_is_symmetric_psd(demos):
    pm = ProMP.fit(demos, n_basis=20, cov_reg=0.0)
    np.testing.assert_allclose(pm.cov_w, pm.cov_w.transpose(0, 2, 1))
    assert np.linalg.eigvalsh(pm.cov_w).min() > -1e-9


def test_variance_and_samples_match_the_demos(demos):
    pm = ProMP.fit(demos, n_basis=20, cov_reg=1e-8, sigma_y=1e-3)
    samples = pm.sample(4000, rng=1)
    np.testing.assert_allclose(samples.var(axis=0), pm.var() - 1e-6, rtol=0.15, atol=1e-4)
    np.testing.assert_allclose(pm.var(), demos.var(axis=0, ddof=1) + 1e-6, rtol=0.1, atol=2e-3)
    # negative control: a model fitted to other data does not match these variances
    other = ProMP.fit(demos * 3.0, n_basis=20, cov_reg=1e-8)
    assert not np.allclose(other.var(), demos.var(axis=0, ddof=1), rtol=0.3)


def test_condition_passes_through_via_point(demos):
    pm = ProMP.fit(demos, n_basis=20)
    y = pm.mean([60])[0] + 2 * np.sqrt(pm.var([60])[0] - pm.sigma_y**2)  # a 2-sigma via-point
    for sigma in (0.001, 0.01):
        c = pm.condition(60, y, sigma_obs=sigma)
        m, v = c.mean([60])[0], c.var([60])[0] - pm.sigma_y**2
        assert np.all(np.abs(m - y) <= 3 * sigma + 1e-9)
        assert np.all(v < pm.var([60])[0])  # conditioning shrinks the variance
        assert np.isclose(c.mu_w, pm.mu_w).all() is np.False_  # a new object, this one untouched
    assert pm.condition(60, y).n_steps == pm.n_steps


def test_zero_noise_at_a_demos_own_point_changes_nothing_there(demos):
    pm = ProMP.fit(demos, n_basis=20)
    w = pm.weights_of(demos[:1])[0]
    own = (pm.basis([40]) @ w.T)[0]  # the demo's own (model) position at t = 40
    c = pm.condition(40, own, sigma_obs=0.0)
    np.testing.assert_allclose(c.mean([40])[0], own, atol=1e-8)


def test_conditioned_means_batch_equals_loop(demos):
    pm = ProMP.fit(demos, n_basis=20)
    t = np.array([10, 60, 60, 140])
    y = np.array([[0.1, 0.2], [1.0, 1.5], [0.9, 1.2], [-0.1, 3.0]])
    batch = pm.conditioned_means(t, y, sigma_obs=0.5)
    for i in range(4):
        np.testing.assert_allclose(batch[i], pm.condition(t[i], y[i], 0.5).mean(), atol=1e-10)


def test_bad_shapes_raise(demos):
    with pytest.raises(ConfigError, match="n_demos, n_steps, n_dims"):
        ProMP.fit(demos[0])
    with pytest.raises(ConfigError, match="via-point"):
        ProMP.fit(demos).condition(3, np.zeros(3))
