"""Named settings of a run: one definition each, used by ``kgrl train --preset`` and the suite.

* ``default`` — the package's defaults (sampling band, refinement, the learned pen-down);
* ``paper`` — exactly the paper's setting (:data:`PAPER_PINS`): sample states by
  demonstration density alone (``sampling.band`` 0), the fixed sampled states
  (``rl.refinements`` 0), the drawing from the demonstrations' start (``eval.start_radius``
  0), the position state, the demonstrations where they were drawn (``register`` off:
  :mod:`kgrl.learn.register`), eq. 6's target over the next stage (``knowledge.target``
  'stage'), 40 ProMP basis functions whatever the stroke's length (``knowledge.basis_spacing``
  0), the discount γ1 of 0.9 (``rl.gamma1``; the paper gives none, 0.9 is the value its
  setting was reproduced with), behaviour cloning fitted once (``bc.repair`` off:
  :mod:`kgrl.learn.repair`); and unless given, 600 L-BFGS iterations of the fit
  (``bc.epochs``, :data:`PAPER_SIZES`: the fit its figures were reproduced with; the default
  is 300).

``quick`` is a size, not a setting: at most :data:`QUICK_SIZES` (``kgrl train --quick``,
``kgrl demo``, the suite's quick preset); a size the command gives is kept.
"""

from __future__ import annotations

from kgrl.config import get_path, set_path
from kgrl.errors import ConfigError

PRESETS = ("default", "paper")
QUICK_ITERATIONS = 20
"""Quick: at most this many RL iterations."""
QUICK_EPOCHS = 800
"""Quick: at most this many BC iterations of the fourier style."""
QUICK_MLP_EPOCHS = 600
"""Quick: at most this many BC iterations of the mlp style."""
QUICK_SIZES = {"rl.iterations": QUICK_ITERATIONS, "bc.epochs": QUICK_EPOCHS, "bc.mlp.epochs": QUICK_MLP_EPOCHS}
"""The sizes ``quick`` caps, ``"path": at most``."""

PAPER_PINS = {
    "sampling.band": 0.0,
    "rl.refinements": 0,
    "rl.state": "position",
    "eval.start_radius": 0.0,
    "register": None,
    "knowledge.target": "stage",
    "knowledge.basis_spacing": 0.0,
    "rl.gamma1": 0.9,
    "bc.repair": None,
    "eval.curve_every": 1,
}
"""The fields the ``paper`` preset sets, ``"path": value`` (None: a sub-config off)."""
PAPER_SIZES = {"bc.epochs": 600}
"""Sizes the ``paper`` preset sets where the command does not give them: a size scales a
run (like ``rl.iterations``), it is not part of the setting, so ``--bc-epochs`` is read."""


def _set(cfg, path: str, value):
    try:
        return set_path(cfg, path, value)
    except ConfigError as exc:  # a field the new value leaves unread: named by its whole path
        section = path.split(".")[0]
        raise ConfigError(f"{section}.{exc}", field=f"{section}.{exc.field}" if exc.field else None) from None


def paper(cfg, keep_state: bool = False, keep: tuple[str, ...] = ()):
    """``cfg`` (a :class:`kgrl.experiments.run.RunConfig`) in the paper's setting
    (:data:`PAPER_PINS`) and sizes (:data:`PAPER_SIZES`, but those named in ``keep``, the
    ones a command gave); ``keep_state``: leave ``rl.state`` as it is (the suite's ablation of
    the state)."""
    pins = {**PAPER_PINS, **{k: v for k, v in PAPER_SIZES.items() if k not in keep}}
    if keep_state:
        del pins["rl.state"]
    for path, value in pins.items():
        cfg = _set(cfg, path, value)
    return cfg


def apply(cfg, name: str, keep: tuple[str, ...] = ()):
    """``cfg`` with preset ``name`` applied (``default`` leaves it as it is); ``keep``: the
    paths the command gave (their sizes are kept)."""
    if name not in PRESETS:
        raise ConfigError(f"--preset must be one of {PRESETS}, got {name!r}", field="preset")
    return paper(cfg, keep=keep) if name == "paper" else cfg


def quick(sections: dict, keep: tuple[str, ...] = ()) -> dict:
    """A run's config ``sections`` (``{"rl": RLConfig, "bc": BCConfig, ...}``) cut to the quick
    size (:data:`QUICK_SIZES`), but the sizes in ``keep`` (the paths a command gave)."""
    sections = dict(sections)
    for path, cap in QUICK_SIZES.items():
        name, _, rest = path.partition(".")
        have = get_path(sections[name], rest)
        if path not in keep and have is not None and have > cap:
            sections[name] = _set(sections[name], rest, cap)
    return sections


__all__ = [
    "PRESETS",
    "PAPER_PINS",
    "PAPER_SIZES",
    "QUICK_SIZES",
    "apply",
    "paper",
    "quick",
    "QUICK_ITERATIONS",
    "QUICK_EPOCHS",
    "QUICK_MLP_EPOCHS",
]
