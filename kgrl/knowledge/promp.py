r"""Probabilistic movement primitives, one per dimension (paper §3.1, eq. 2–3).

Array conventions: trajectories ``(n_steps, n_dims)``, sets of them
``(n_demos, n_steps, n_dims)``; weights ``(n_dims, n_basis)``, their covariances
``(n_dims, n_basis, n_basis)`` (dimensions are independent, as in the paper: one ProMP and
one :math:`\theta_k = \{\mu_{w_k}, \Sigma_{w_k}\}` per dimension :math:`k`).

Model (eq. 2): :math:`y_k(t) = \Phi(z_t)^\top w_k + \epsilon_y`, :math:`w_k \sim
\mathcal{N}(\mu_{w_k}, \Sigma_{w_k})`, :math:`\epsilon_y \sim \mathcal{N}(0, \sigma_y^2)`,
with phase :math:`z_t = t / (N - 1)` and normalised Gaussian basis functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kgrl.errors import ConfigError


def gaussian_basis(z: np.ndarray, n_basis: int, width: float | None = None) -> np.ndarray:
    r"""Normalised Gaussian basis over phase, ``(len(z), n_basis)``.

    :math:`b_i(z) = \exp(-(z - c_i)^2 / (2h))`, :math:`\Phi_i = b_i / \sum_j b_j`, centres
    :math:`c_i` evenly spaced on :math:`[0, 1]`, :math:`h` = ``width`` (default: the squared
    centre spacing, so neighbouring bases overlap smoothly).
    """
    z = np.atleast_1d(np.asarray(z, dtype=np.float64))
    c = np.linspace(0.0, 1.0, n_basis)
    h = (1.0 / (n_basis - 1)) ** 2 if width is None else width
    b = np.exp(-((z[:, None] - c[None, :]) ** 2) / (2 * h))
    return b / b.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class ProMP:
    """A fitted ProMP over ``n_steps`` time steps.

    Attributes:
        mu_w: ``(n_dims, n_basis)`` weight means.
        cov_w: ``(n_dims, n_basis, n_basis)`` weight covariances.
        n_steps: length ``N`` of the timeline.
        sigma_y: observation noise :math:`\\sigma_y` in units.
    """

    mu_w: np.ndarray
    cov_w: np.ndarray
    n_steps: int
    sigma_y: float = 1.0

    @property
    def n_dims(self) -> int:
        return self.mu_w.shape[0]

    @property
    def n_basis(self) -> int:
        return self.mu_w.shape[1]

    def phase(self, t) -> np.ndarray:
        """Phase :math:`z = t / (N-1)` of integer or fractional times ``t``."""
        return np.asarray(t, dtype=np.float64) / (self.n_steps - 1)

    def basis(self, t=None) -> np.ndarray:
        """:math:`\\Phi` at times ``t`` (default every step), ``(len(t), n_basis)``."""
        t = np.arange(self.n_steps) if t is None else t
        return gaussian_basis(self.phase(t), self.n_basis)

    @classmethod
    def fit(
        cls,
        trajectories: np.ndarray,
        n_basis: int = 40,
        ridge: float = 1e-6,
        cov_reg: float = 1e-2,
        sigma_y: float = 1.0,
    ) -> ProMP:
        """Fit from aligned demonstrations ``(n_demos, n_steps, n_dims)``.

        Per demonstration and dimension, ridge regression
        :math:`w = (\\Phi^\\top\\Phi + \\lambda I)^{-1}\\Phi^\\top y`; then
        :math:`\\mu_w` = mean, :math:`\\Sigma_w` = covariance + ``cov_reg``·I (Σ_w has rank
        ≤ n_demos − 1 without it).
        """
        y = np.asarray(trajectories, dtype=np.float64)
        if y.ndim != 3:
            raise ConfigError(f"trajectories must be (n_demos, n_steps, n_dims), got {y.shape}")
        n_demos, n_steps, n_dims = y.shape
        if n_steps < 2 or n_basis < 2:
            raise ConfigError(f"need n_steps >= 2 and n_basis >= 2, got {n_steps}, {n_basis}")
        phi = gaussian_basis(np.linspace(0, 1, n_steps), n_basis)
        A = phi.T @ phi + ridge * np.eye(n_basis)
        w = np.linalg.solve(A, phi.T @ y.transpose(1, 0, 2).reshape(n_steps, -1))  # (B, D*k)
        w = w.reshape(n_basis, n_demos, n_dims).transpose(2, 1, 0)  # (k, D, B)
        mu = w.mean(axis=1)
        dev = w - mu[:, None, :]
        cov = np.einsum("kdi,kdj->kij", dev, dev) / max(n_demos - 1, 1)
        cov = cov + cov_reg * np.eye(n_basis)[None]
        return cls(mu, cov, n_steps, sigma_y)

    def weights_of(self, trajectories: np.ndarray, ridge: float = 1e-6) -> np.ndarray:
        """Ridge-regressed weights ``(n_demos, n_dims, n_basis)`` of trajectories."""
        y = np.asarray(trajectories, dtype=np.float64)
        phi = self.basis()
        A = phi.T @ phi + ridge * np.eye(self.n_basis)
        w = np.linalg.solve(A, phi.T @ y.transpose(1, 0, 2).reshape(self.n_steps, -1))
        return w.reshape(self.n_basis, len(y), self.n_dims).transpose(1, 2, 0)

    def mean(self, t=None) -> np.ndarray:
        """Mean trajectory :math:`\\Phi\\mu_w`, ``(len(t), n_dims)``."""
        return self.basis(t) @ self.mu_w.T

    def var(self, t=None) -> np.ndarray:
        """Variance :math:`\\Phi\\Sigma_w\\Phi^\\top + \\sigma_y^2` per step, ``(len(t), n_dims)``."""
        phi = self.basis(t)
        return np.einsum("ti,kij,tj->tk", phi, self.cov_w, phi) + self.sigma_y**2

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """``n`` trajectories drawn from the weight distribution, ``(n, n_steps, n_dims)``."""
        rng = np.random.default_rng(rng)
        L = np.linalg.cholesky(self.cov_w)  # (k, B, B)
        w = self.mu_w[None] + np.einsum("kij,nkj->nki", L, rng.standard_normal((n, self.n_dims, self.n_basis)))
        return np.einsum("ti,nki->ntk", self.basis(), w)

    def gain(self, t: float, sigma_obs: float | None = None) -> np.ndarray:
        """Kalman gain :math:`K = \\Sigma_w\\phi / (\\sigma^2 + \\phi^\\top\\Sigma_w\\phi)` of a
        position observation at time ``t``, ``(n_dims, n_basis)``."""
        s = self.sigma_y if sigma_obs is None else sigma_obs
        phi = self.basis([t])[0]
        sphi = self.cov_w @ phi  # (k, B)
        return sphi / (s**2 + sphi @ phi)[:, None]

    def condition(self, t: float, y: np.ndarray, sigma_obs: float | None = None) -> ProMP:
        """A new ProMP conditioned on passing through ``y (n_dims,)`` at time ``t``.

        Gaussian conditioning per dimension:
        :math:`\\mu' = \\mu + K(y - \\phi^\\top\\mu)`, :math:`\\Sigma' = \\Sigma - K\\phi^\\top\\Sigma`,
        with observation noise ``sigma_obs`` (default :math:`\\sigma_y`).
        """
        y = np.asarray(y, dtype=np.float64)
        if y.shape != (self.n_dims,):
            raise ConfigError(f"via-point must have shape ({self.n_dims},), got {y.shape}")
        phi = self.basis([t])[0]
        K = self.gain(t, sigma_obs)
        mu = self.mu_w + K * (y - self.mu_w @ phi)[:, None]
        cov = self.cov_w - np.einsum("ki,kj->kij", K, self.cov_w @ phi)
        cov = 0.5 * (cov + cov.transpose(0, 2, 1))
        return ProMP(mu, cov, self.n_steps, self.sigma_y)

    def conditioned_means(self, t: np.ndarray, y: np.ndarray, times=None, sigma_obs: float | None = None) -> np.ndarray:
        """Conditioned mean trajectories for many via-points at once.

        Args:
            t: ``(n,)`` integer conditioning times.
            y: ``(n, n_dims)`` via-points.
            times: evaluation times (default all steps).

        Returns:
            ``(n, len(times), n_dims)``; row ``i`` equals
            ``self.condition(t[i], y[i]).mean(times)``.
        """
        t = np.asarray(t)
        phi_eval = self.basis(times)
        base = phi_eval @ self.mu_w.T  # (T, k)
        uniq, inv = np.unique(t, return_inverse=True)
        gains = np.stack([phi_eval @ self.gain(tt, sigma_obs).T for tt in uniq])  # (U, T, k)
        innov = np.asarray(y) - self.mean(uniq)[inv]  # (n, k)
        return base[None] + gains[inv] * innov[:, None, :]


__all__ = ["ProMP", "gaussian_basis"]
