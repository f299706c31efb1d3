r"""The behaviour-cloning networks of :mod:`kgrl.learn.bc` (paper §4.3): canvas position (and
phase) in, action out.

A network maps a canvas position (units) to an action in units of ``max_step``
(:math:`\tanh` output, so :math:`[-1, 1]^2` — the gymnasium env's action space); multiply
by ``max_step`` for a displacement. Styles (one small class each, same interface):

* ``"mlp"`` — inputs scaled to :math:`[-1, 1]`, ``Linear-Tanh`` × 2, ``Linear-Tanh``: the
  layout of stable-baselines3's DDPG actor with ``net_arch=[h, h]``,
  ``activation_fn=nn.Tanh`` (the input scaling folds into its first layer), so its weights
  can initialise one. Tanh hidden units fitted the sharp flower field better than ReLU or
  SiLU at equal cost (return from the demos' start 34.0k vs 30.2k / 20.1k, one run);
* ``"fourier"`` — fixed Fourier features :math:`[\sin 2\pi Bx, \cos 2\pi Bx]` on a
  frequency grid, then one hidden layer: far fewer weights, smooth by construction;
* ``"rbf"`` — Gaussian radial basis features on a regular grid of centres, then a linear
  ``Tanh`` read-out: the smallest, and the smoothest.
"""

from __future__ import annotations

import torch
from torch import nn

from kgrl.errors import ConfigError
from kgrl.learn.bc_config import STYLE_NAMES, BCConfig, FourierNet, MLPNet, RBFNet
from kgrl.task import TaskConfig


class _Scaled(nn.Module):
    """Shared input scaling: canvas units → [-1, 1]² (buffers, not trained)."""

    def __init__(self, width: float, height: float):
        super().__init__()
        self.register_buffer("center", torch.tensor([width / 2, height / 2], dtype=torch.float32))
        self.register_buffer("span", torch.tensor([width / 2, height / 2], dtype=torch.float32))

    def scale(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.center) / self.span

    # every style is head(features(x)); the features have no weights, so training computes
    # them once instead of every step (the results are the same to the bit)
    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.scale(x)

    def head(self, f: torch.Tensor) -> torch.Tensor:
        return self.net(f)

    def for_fit(self, f: torch.Tensor):
        """The features laid out for many :meth:`head` calls on them (here: as they are)."""
        return f

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))


class MLPPolicy(_Scaled):
    def __init__(self, width: float, height: float, hidden: int = 128):
        super().__init__(width, height)
        self.net = nn.Sequential(
            nn.Linear(2, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 2), nn.Tanh()
        )


class FourierPolicy(_Scaled):
    r"""Fourier features of the position; with ``n_phase`` > 0 the input is
    ``(x, y, φ)`` — position and the memory state's phase :math:`\varphi \in (0, 1)`
    (:func:`kgrl.knowledge.phase.phase_feature`) — and the features gain
    :math:`[\sin \pi m \varphi, \cos \pi m \varphi]_{m=1..n_{phase}}` (half a period over the
    stroke, so its start and end differ)."""

    def __init__(self, width: float, height: float, hidden: int = 64, n_freq: int = 8, n_phase: int = 0):
        super().__init__(width, height)
        f = torch.arange(n_freq, dtype=torch.float32) * 0.5 + 0.25  # cycles per half-canvas
        bx, by = torch.meshgrid(f, f, indexing="ij")
        B = torch.stack([bx.ravel(), by.ravel()], 1)
        B = torch.cat([B, B * torch.tensor([1.0, -1.0])])  # both diagonal orientations
        self.register_buffer("B", B)
        self.register_buffer("m", torch.arange(1, n_phase + 1, dtype=torch.float32))
        self.n_phase = n_phase
        self.net = nn.Sequential(
            nn.Linear(2 * len(B) + 2 * n_phase, hidden), nn.ReLU(), nn.Linear(hidden, 2), nn.Tanh()
        )

    def features(self, x: torch.Tensor) -> torch.Tensor:
        z = 2 * torch.pi * self.scale(x[..., :2]) @ self.B.T / 2
        f = [torch.sin(z), torch.cos(z)]
        if self.n_phase:
            zp = torch.pi * x[..., 2:3] * self.m
            f += [torch.sin(zp), torch.cos(zp)]
        return torch.cat(f, dim=-1)


class PhaseFourierPolicy(FourierPolicy):
    r"""The fourier style over (position, phase) with a phase-gated read-out: the hidden layer
    :math:`z = \mathrm{relu}(A\,[f(x), g(\varphi)] + b)` (Fourier features of the position and
    of the phase, :class:`FourierPolicy`), then

    .. math:: a = \tanh\Big(\sum_{m=1}^{M} h_m(\varphi)\,(V_m z + c_m)\Big),

    :math:`h_m` piecewise-linear "hat" weights of :math:`M` anchors spread over the phase
    (they sum to 1). One read-out per stretch of the stroke: where two passes cross, the same
    position gives each its own action; an additive phase input alone blends them, and the
    cloned drawing then takes the wrong branch at crossings."""

    def __init__(
        self, width: float, height: float, hidden: int = 64, n_freq: int = 8, n_phase: int = 8, n_anchor: int = 24
    ):
        super().__init__(width, height, hidden, n_freq, n_phase)
        self.n_anchor = n_anchor
        self.net = nn.Sequential(nn.Linear(2 * len(self.B) + 2 * n_phase, hidden), nn.ReLU())
        self.out = nn.Linear(hidden, 2 * n_anchor)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        phi = x[..., 2:3].clamp(0.0, 1.0) * (self.n_anchor - 1)
        anchors = torch.arange(self.n_anchor, dtype=x.dtype)
        hat = torch.clamp(1.0 - (phi - anchors).abs(), min=0.0)  # (n, M), rows sum to 1
        return torch.cat([super().features(x), hat], dim=-1)

    def head(self, f) -> torch.Tensor:
        feat, hat = f if isinstance(f, tuple) else (f[..., : -self.n_anchor], f[..., -self.n_anchor :])
        z = self.net(feat)
        per = self.out(z).view(*z.shape[:-1], self.n_anchor, 2)
        return torch.tanh((hat[..., None] * per).sum(-2))

    def for_fit(self, f: torch.Tensor):
        """``(features, hat weights)``, each contiguous: a fit's hundreds of loss calls then
        skip reading a column slice of ``f`` (docs/experiments.md, "The phase network's fit input in two
        pieces"; the results equal to the bit, tested)."""
        return f[..., : -self.n_anchor].contiguous(), f[..., -self.n_anchor :].contiguous()


class RBFPolicy(_Scaled):
    def __init__(self, width: float, height: float, n_centres: int = 24):
        super().__init__(width, height)
        ny = max(2, int(round(n_centres * height / width)))
        cx = torch.linspace(-1, 1, n_centres)
        cy = torch.linspace(-1, 1, ny)
        gx, gy = torch.meshgrid(cx, cy, indexing="ij")
        self.register_buffer("centres", torch.stack([gx.ravel(), gy.ravel()], 1))
        self.register_buffer("inv_w", torch.tensor(1.0 / (2.0 / (n_centres - 1)) ** 2))
        self.out = nn.Sequential(nn.Linear(len(self.centres), 2), nn.Tanh())

    def features(self, x: torch.Tensor) -> torch.Tensor:
        d2 = ((self.scale(x)[:, None, :] - self.centres[None]) ** 2).sum(-1)
        return torch.exp(-0.5 * d2 * self.inv_w)

    def head(self, f: torch.Tensor) -> torch.Tensor:
        return self.out(f)


STYLES = {"mlp": MLPPolicy, "fourier": FourierPolicy, "rbf": RBFPolicy}
assert tuple(STYLES) == STYLE_NAMES


def make_network(config: BCConfig, task_config: TaskConfig, phase: bool = False) -> nn.Module:
    """A fresh network of ``config.style`` for a canvas of ``task_config``'s size; ``phase``:
    its input is (position, phase) (the fourier style only)."""
    torch.manual_seed(config.seed)
    w, h = task_config.width, task_config.height
    if phase and config.style != "fourier":
        raise ConfigError(
            f"the phase state is cloned into the fourier style only, not {config.style!r} (--bc-styles fourier)",
            field="style",
        )
    if config.style == "mlp":
        return MLPPolicy(w, h, (config.mlp or MLPNet()).hidden)
    if config.style == "fourier":
        f = config.fourier or FourierNet()
        if phase:
            p = config.phase_net
            return PhaseFourierPolicy(w, h, p.hidden, f.n_freq, p.n_freq, p.n_anchor)
        return FourierPolicy(w, h, f.hidden, f.n_freq)
    return RBFPolicy(w, h, (config.rbf or RBFNet()).n_centres)


__all__ = ["MLPPolicy", "FourierPolicy", "PhaseFourierPolicy", "RBFPolicy", "STYLES", "make_network"]
