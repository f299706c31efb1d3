"""Named settings of a run: one definition each, used by ``kgrl train --preset`` and the suite.

* ``default`` — the package's defaults (sampling band, refinement, the learned pen-down);
* ``paper`` — exactly the paper's setting (:data:`PAPER_PINS`): sample states by
  demonstration density alone (``sampling.band`` 0), the fixed sampled states
  (``rl.refinements`` 0), the drawing from the demonstrations' start (``eval.start_radius``
  0), the position state, the demonstrations where they were drawn (``register.enabled``
  false: :mod:`kgrl.learn.register`), eq. 6's target over the next stage
  (``knowledge.target`` 'stage'), 40 ProMP basis functions whatever the stroke's length
  (``knowledge.basis_spacing`` 0), the discount γ1 of 0.9 (``rl.gamma1``; the paper gives
  none, 0.9 is the value its setting was reproduced with), behaviour cloning fitted once
  (``bc.repair_rounds`` 0: :mod:`kgrl.learn.repair`); and unless given, 600 L-BFGS
  iterations of the fit (``bc.epochs``, :data:`PAPER_SIZES`: the fit its figures were
  reproduced with; the default is 300).

``quick`` is a size, not a setting: at most :data:`QUICK_ITERATIONS` RL iterations and
:data:`QUICK_EPOCHS` BC iterations (``kgrl train --quick``, ``kgrl demo``, the suite's quick preset).
"""

from __future__ import annotations

from dataclasses import replace

from kgrl.errors import ConfigError

PRESETS = ("default", "paper")
QUICK_ITERATIONS = 20
"""Quick: at most this many RL iterations."""
QUICK_EPOCHS = 800
"""Quick: at most this many BC iterations of the fourier style."""
QUICK_MLP_EPOCHS = 600
"""Quick: at most this many BC iterations of the mlp style."""


PAPER_PINS = {
    "sampling.band": 0.0,
    "rl.refinements": 0,
    "rl.state": "position",
    "eval.start_radius": 0.0,
    "register.enabled": False,
    "knowledge.target": "stage",
    "knowledge.basis_spacing": 0.0,
    "rl.gamma1": 0.9,
    "bc.repair_rounds": 0,
}
"""The fields the ``paper`` preset sets, ``"section.field": value``."""
PAPER_SIZES = {"bc.epochs": 600}
"""Sizes the ``paper`` preset sets where the command does not give them: a size scales a
run (like ``rl.iterations``), it is not part of the setting, so ``--bc-epochs`` is read."""


def paper(cfg, keep_state: bool = False, keep: tuple[str, ...] = ()):
    """``cfg`` (a :class:`kgrl.experiments.run.RunConfig`) in the paper's setting
    (:data:`PAPER_PINS`) and sizes (:data:`PAPER_SIZES`, but those named in ``keep``, the
    ones a command gave); ``keep_state``: leave ``rl.state`` as it is (the suite's ablation of
    the state). Only the knowledge's target rule is pinned: an 'ahead' distance given with
    the paper's setting is refused by :class:`kgrl.knowledge.KnowledgeConfig` (nothing reads it)."""
    fields = {**PAPER_PINS, **{k: v for k, v in PAPER_SIZES.items() if k not in keep}}
    if keep_state:
        del fields["rl.state"]
    sections = {}
    for key, value in fields.items():
        sec, name = key.split(".")
        sections.setdefault(sec, {})[name] = value
    return replace(cfg, **{sec: replace(getattr(cfg, sec), **kw) for sec, kw in sections.items()})


def apply(cfg, name: str, keep: tuple[str, ...] = ()):
    """``cfg`` with preset ``name`` applied (``default`` leaves it as it is); ``keep``: the
    sizes of :data:`PAPER_SIZES` the command gave."""
    if name not in PRESETS:
        raise ConfigError(f"--preset must be one of {PRESETS}, got {name!r}", field="preset")
    return paper(cfg, keep=keep) if name == "paper" else cfg


def quick(rl, bc):
    """``(rl, bc)`` cut to the quick size."""
    return (
        replace(rl, iterations=min(rl.iterations, QUICK_ITERATIONS)),
        replace(bc, epochs=min(bc.epochs, QUICK_EPOCHS), mlp_epochs=min(bc.mlp_epochs, QUICK_MLP_EPOCHS)),
    )


__all__ = [
    "PRESETS",
    "PAPER_PINS",
    "PAPER_SIZES",
    "apply",
    "paper",
    "quick",
    "QUICK_ITERATIONS",
    "QUICK_EPOCHS",
    "QUICK_MLP_EPOCHS",
]
