"""Behaviour-cloning hyperparameters, without torch: parsing options and run configs does not
load it (``import torch`` is ~1 s here; :func:`kgrl.experiments.training.train` imports it on a
background thread while the knowledge is extracted and the RL runs).

A tree (:mod:`kgrl.config`): each network style's own sizes (:class:`MLPNet`,
:class:`FourierNet`, :class:`RBFNet`) are present for the styles a run clones, the phase
network's (:class:`PhaseNet`) with the phase state, the refits (:class:`RepairConfig`) unless
switched off (``--no-bc-repair``, the paper's behaviour cloning).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from kgrl.config import at_most, choice, require, sub
from kgrl.errors import ConfigError

STYLE_NAMES = ("mlp", "fourier", "rbf")
"""The network styles of :mod:`kgrl.learn.bc`."""
REPAIR_KEEP = ("mean", "worse")
"""The rules of :attr:`RepairConfig.keep`."""
MAX_WIDTH = 4096
"""Widest hidden layer, frequency or centre count of a network (a million-weight layer fits
in seconds on 2 cores; beyond it a fit would not end)."""


@dataclass(frozen=True)
class MLPNet:
    """The mlp style: two hidden layers."""

    hidden: int = 128
    """Hidden width (both layers)."""
    epochs: int = 1500
    """L-BFGS iterations of its fit (17 k weights: on the knowledge policy 600 gave 9.0° mean
    angle error, 1500 6.4°; Adam takes ``BCConfig.epochs``)."""

    def __post_init__(self) -> None:
        require(self, "at_least_one", "hidden", "epochs")
        at_most(self, MAX_WIDTH, "hidden")
        at_most(self, 1_000_000, "epochs", why=" iterations")


@dataclass(frozen=True)
class FourierNet:
    """The fourier style: fixed Fourier features of the position, one hidden layer."""

    hidden: int = 32
    """Hidden width of its one layer."""
    n_freq: int = 8
    """Frequencies per axis (features: 2 · n_freq²); the phase network's position features too."""

    def __post_init__(self) -> None:
        require(self, "at_least_one", "hidden", "n_freq")
        at_most(self, MAX_WIDTH, "hidden")
        at_most(self, 64, "n_freq", why=" (features: 2 · n_freq²)")


@dataclass(frozen=True)
class RBFNet:
    """The rbf style: Gaussian bumps on a grid."""

    n_centres: int = 24
    """Centres along x (y scaled to keep them square)."""

    def __post_init__(self) -> None:
        if isinstance(self.n_centres, bool) or not isinstance(self.n_centres, int) or self.n_centres < 2:
            raise ConfigError(f"n_centres must be >= 2, got {self.n_centres!r}", field="n_centres")
        at_most(self, 256, "n_centres", why=" (a grid of n_centres² bumps)")


@dataclass(frozen=True)
class PhaseNet:
    """The phase state's network: fourier features of the position and of the phase, one
    read-out per anchor spread over the phase (:class:`kgrl.learn.networks.PhaseFourierPolicy`)."""

    hidden: int = 64
    """Hidden width."""
    n_freq: int = 8
    """Frequencies of the phase features (sin, cos of π m φ, m = 1..n_freq)."""
    n_anchor: int = 24
    """Read-outs, one per anchor spread over the phase."""

    def __post_init__(self) -> None:
        require(self, "at_least_one", "hidden", "n_freq", "n_anchor")
        at_most(self, MAX_WIDTH, "hidden", "n_freq", "n_anchor")


@dataclass(frozen=True)
class RepairConfig:
    """Refits on the network's own drawings while they do not follow the sampled policy's
    (:mod:`kgrl.learn.repair`, DAgger, Ross et al. 2011)."""

    rounds: int = 2
    """Refits at most."""
    follow: float = 0.97
    """A network whose drawing passes within ``radius`` of at least this share of its
    teacher's drawing (the sampled policy's, to where it lifts the pen) is not refitted."""
    gap: float = 20.0
    """Units: a network whose drawing leaves a stretch of its teacher's drawing longer than
    this (every point of it farther than ``radius``) is refitted, whatever its share
    (:func:`kgrl.learn.repair.longest_gap`); 0 = the share alone. Why: the share scales with
    the stroke — 3 % of a 2,000-unit word is 60 units, a letter's whole tip — and a cut tip is
    one stretch; the suite's networks that drew well left none longer than 16."""
    radius: float = 3.0
    """Units: how near the network's drawing must pass a point of the teacher's to follow it."""
    start: bool = True
    """Whether the drawing from the demonstrations' start must follow as well (default): a
    network is then refitted while either of its two drawings follows less than ``follow``,
    and the fit kept is chosen by ``keep``. False: the drawing from the learned pen-down alone
    counts. Why on: a network can draw well from its pen-down point and stall from the
    demonstrations' start."""
    keep: str = "mean"
    """With ``start``, which fit is kept: 'mean' (default) — the one whose two drawings follow
    most on average; 'worse' — the one whose worse drawing follows most. Why 'mean': the
    drawing from the learned pen-down is the one the robot draws, and under 'worse' a fit that
    stalls from both starts can beat, by a hair, one that stalls from the demonstrations'
    start only."""
    iterations: int = 300
    """L-BFGS iterations (Adam steps) of a refit, from the network's weights."""

    def __post_init__(self) -> None:
        require(self, "at_least_one", "rounds", "iterations")
        require(self, "fraction", "follow")
        require(self, "positive", "radius")
        require(self, "non_negative", "gap")
        choice(self, "keep", REPAIR_KEEP)
        at_most(self, 100, "rounds", why=" refits")
        at_most(self, 1_000_000, "iterations", why=" iterations")
        if self.keep != "mean" and not self.start:
            raise ConfigError("keep is read with start only (two drawings a fit), and start is off", field="keep")


_STYLE_WHY = "for a run that clones the {} style (--bc-styles)"


@dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning hyperparameters."""

    style: str = "fourier"
    """The network style of this fit: 'mlp', 'fourier' or 'rbf' (a run sets it per style of
    its ``bc_styles``)."""
    mlp: MLPNet | None = sub(MLPNet, when="the run's bc_styles", why=_STYLE_WHY.format("mlp"))
    """The mlp style's sizes; present when the run clones it."""
    fourier: FourierNet | None = sub(FourierNet, when="the run's bc_styles", why=_STYLE_WHY.format("fourier"))
    """The fourier style's sizes; present when the run clones it (the phase network too)."""
    rbf: RBFNet | None = sub(RBFNet, when="the run's bc_styles", why=_STYLE_WHY.format("rbf"))
    """The rbf style's sizes; present when the run clones it."""
    phase: PhaseNet | None = sub(PhaseNet, when="the run's state", why="by the phase state's network")
    """The phase state's network; present when the run may take the phase state."""
    optimizer: str = "lbfgs"
    """'lbfgs' (default: full-batch L-BFGS-B, scipy) or 'adam' (full-batch Adam,
    cosine-annealed). On the flower's guided policies, L-BFGS-B's 600 iterations fit the
    fourier style to 5.6-6.2° mean angle error in 1.7 s, Adam's 2000 steps to 6.0-6.3° in
    4-14 s, with the same drawings."""
    epochs: int = 300
    """Full-batch optimisation steps of a first fit: L-BFGS iterations, or Adam steps (Adam
    needs ~2000); the mlp style's L-BFGS fit takes ``mlp.epochs``. The paper preset keeps 600;
    300 drew the suite as well in half the time."""
    lr: float = 1e-2
    """Adam learning rate (L-BFGS: step 1 with its line search)."""
    weight_decay: float = 0.0
    """Adam weight decay (an L2 penalty of this weight with L-BFGS)."""
    augment: int = 4
    """Jittered copies of each sample point, labelled by the sampled policy."""
    jitter: float = 4.0
    """Standard deviation of the jitter, units."""
    threads: int = 0
    """torch threads while training: 0 (default) = timed during the fit between 1 and the
    cores this run may use, the faster kept (:class:`kgrl.learn.threads.ThreadTuner`; the
    numbers do not depend on it); n ≥ 1 = n. numpy's BLAS always gets 1: L-BFGS-B's small
    vector ops only lose to thread start-up."""
    seed: int = 0
    """Seed of the weight initialisation, jitter and features (a run sets it)."""
    repair: RepairConfig | None = sub(
        RepairConfig, why="by the refits (--no-bc-repair and --preset paper turn them off)"
    )
    """The refits on the network's own drawing; off: fit once (the paper's behaviour cloning)."""

    def __post_init__(self) -> None:
        choice(self, "style", STYLE_NAMES)
        choice(self, "optimizer", ("lbfgs", "adam"))
        if getattr(self, self.style) is None:  # this fit's own style is read
            object.__setattr__(self, self.style, {"mlp": MLPNet, "fourier": FourierNet, "rbf": RBFNet}[self.style]())
        require(self, "at_least_one", "epochs")
        require(self, "positive", "lr")
        require(self, "non_negative", "weight_decay", "augment", "jitter", "seed", "threads")
        at_most(self, 1_000_000, "epochs", why=" iterations")
        at_most(self, 1_000, "augment", why=" copies a sample point")
        at_most(self, 1_024, "threads")
        at_most(self, 2**32 - 1, "seed")  # numpy's legacy seeding (SB3) takes 32 bits

    def for_style(self, style: str, seed: int) -> BCConfig:
        """This config as the fit of one ``style`` with ``seed`` (a run's per-style fit)."""
        return replace(self, style=style, seed=seed)

    @property
    def phase_net(self) -> PhaseNet:
        """The phase network's sizes (its defaults where the config has none)."""
        return self.phase or PhaseNet()


__all__ = ["BCConfig", "FourierNet", "MLPNet", "PhaseNet", "RBFNet", "RepairConfig", "REPAIR_KEEP", "STYLE_NAMES"]
