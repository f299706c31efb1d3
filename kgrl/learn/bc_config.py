"""Behaviour-cloning hyperparameters, without torch: parsing options and run configs does not
load it (``import torch`` is ~1 s here; :func:`kgrl.experiments.training.train` imports it on a
background thread while the knowledge is extracted and the RL runs)."""

from __future__ import annotations

from dataclasses import dataclass

from kgrl.config import defaults, require
from kgrl.errors import ConfigError

STYLE_NAMES = ("mlp", "fourier", "rbf")
"""The network styles of :mod:`kgrl.learn.bc`."""
REPAIR_FIELDS = ("repair_follow", "repair_gap", "repair_radius", "repair_iterations", "repair_start", "repair_keep")
"""Read only when ``repair_rounds`` > 0 (given otherwise, they are refused)."""
REPAIR_KEEP = ("mean", "worse")
"""The rules of :attr:`BCConfig.repair_keep`."""


@dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning hyperparameters."""

    style: str = "mlp"
    """Network style: 'mlp', 'fourier' or 'rbf'."""
    hidden: int = 128
    """Hidden width of the mlp style (both layers)."""
    fourier_hidden: int = 32
    """Hidden width of the fourier style (its one layer)."""
    phase_hidden: int = 64
    """Hidden width of the fourier style over (position, phase) (the phase state)."""
    n_phase: int = 8
    """Phase state: frequencies of the phase features (sin, cos of π m φ, m = 1..n_phase)."""
    n_anchor: int = 24
    """Phase state: read-outs of the fourier network, one per anchor spread over the phase
    (:class:`kgrl.learn.networks.PhaseFourierPolicy`)."""
    n_freq: int = 8
    """Fourier style: frequencies per axis (features: 2 · n_freq²)."""
    n_centres: int = 24
    """RBF style: centres along x (y scaled to keep them square)."""
    optimizer: str = "lbfgs"
    """'lbfgs' (default: full-batch L-BFGS-B, scipy) or 'adam' (full-batch Adam,
    cosine-annealed). Measured on the flower's guided policies, seeds 0-2: L-BFGS-B 600
    iterations fit the fourier style to 5.6-6.2° mean angle error in 1.7 s; Adam 2000 steps
    to 6.0-6.3° in 4-14 s; coverage from the demos' start 0.977-0.990 vs 0.987-0.997, all
    closed."""
    epochs: int = 300
    """Full-batch optimisation steps: L-BFGS iterations, or Adam steps (Adam needs ~2000); the
    paper preset keeps 600. Over the suite's 90 runs 300 drew as well as 600 in half the fit's
    time (README, "Half the fit")."""
    mlp_epochs: int = 1500
    """L-BFGS iterations of the mlp style (17 k weights; on the knowledge policy 600 gave 9.0°
    mean angle error, 1500 6.4° in 14 s, Adam 2000 steps 5.7° in 20 s)."""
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
    cores this run may use, the faster kept (:class:`kgrl.learn.threads.ThreadTuner`,
    :func:`kgrl.learn.threads.cores`; the numbers do not depend on it); n ≥ 1 = n. numpy's
    BLAS always gets 1: L-BFGS-B's small vector ops only lose to thread start-up."""
    seed: int = 0
    """Seed of the weight initialisation, jitter and features."""
    repair_rounds: int = 2
    """Refits on the network's own drawings while they do not follow the sampled policy's
    (:mod:`kgrl.learn.repair`, DAgger); 0 = fit once (the paper's behaviour cloning)."""
    repair_follow: float = 0.97
    """A network whose drawing passes within ``repair_radius`` of at least this share of its
    teacher's drawing (the sampled policy's, to where it lifts the pen) is not refitted."""
    repair_gap: float = 20.0
    """Units: a network whose drawing leaves a stretch of its teacher's drawing longer than this
    (every point of it farther than ``repair_radius``) is refitted, whatever its share
    (:func:`kgrl.learn.repair.longest_gap`); 0 = the share alone. Why: the share scales with
    the stroke — 3 % of a 2,000-unit word is 60 units, a letter's whole tip — and a cut tip is
    one stretch. Why 20: on the suite's 90 runs the longest stretch was at most 16 units but on
    three networks, 31-35 (README, "Refitting on a skipped stretch", measured)."""
    repair_radius: float = 3.0
    """Units: how near the network's drawing must pass a point of the teacher's to follow it."""
    repair_start: bool = True
    """Whether the drawing from the demonstrations' start must follow as well (default): a
    network is then refitted while either of its two drawings follows less than
    ``repair_follow``, and the fit kept is chosen by ``repair_keep``. False: the drawing from
    the learned pen-down alone counts. Why on: a network can draw well from its pen-down point
    and stall from the demonstrations' start (README, "Refitting on the drawing from the
    demonstrations' start", measured)."""
    repair_keep: str = "mean"
    """With ``repair_start``, which fit is kept: 'mean' (default) — the one whose two drawings
    follow most on average; 'worse' — the one whose worse drawing follows most. Why 'mean':
    the drawing from the learned pen-down is the one the robot draws, and under 'worse' a fit
    that stalls from both starts can beat, by a hair, one that stalls from the demonstrations'
    start only (README, "Which fit is kept", measured)."""
    repair_iterations: int = 300
    """L-BFGS iterations (Adam steps) of a refit, from the network's weights."""

    def __post_init__(self) -> None:
        if self.style not in STYLE_NAMES:
            raise ConfigError(f"style must be one of {sorted(STYLE_NAMES)}, got {self.style!r}", field="style")
        if self.optimizer not in ("lbfgs", "adam"):
            raise ConfigError(f"optimizer must be 'lbfgs' or 'adam', got {self.optimizer!r}", field="optimizer")
        require(
            self,
            "at_least_one",
            "hidden",
            "fourier_hidden",
            "phase_hidden",
            "n_phase",
            "n_anchor",
            "n_freq",
            "epochs",
            "mlp_epochs",
        )
        require(self, "positive", "lr")
        require(self, "non_negative", "weight_decay", "augment", "jitter", "seed", "threads", "repair_rounds")
        require(self, "at_least_one", "repair_iterations")
        require(self, "fraction", "repair_follow")
        require(self, "positive", "repair_radius")
        require(self, "non_negative", "repair_gap")
        if self.repair_keep not in REPAIR_KEEP:
            raise ConfigError(
                f"repair_keep must be one of {REPAIR_KEEP}, got {self.repair_keep!r}", field="repair_keep"
            )
        if self.repair_keep != "mean" and not self.repair_start:
            raise ConfigError(
                "repair_keep is read with repair_start only (two drawings a fit), and repair_start is off",
                field="repair_keep",
            )
        changed = [f for f, d in defaults(BCConfig, REPAIR_FIELDS).items() if getattr(self, f) != d]
        if changed and self.repair_rounds == 0:
            raise ConfigError(f"{changed[0]} is read by the refits only, and repair_rounds is 0", field=changed[0])
        if self.n_centres < 2:
            raise ConfigError(f"n_centres must be >= 2, got {self.n_centres}", field="n_centres")


__all__ = ["BCConfig", "STYLE_NAMES", "REPAIR_FIELDS", "REPAIR_KEEP"]
