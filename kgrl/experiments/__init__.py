"""Experiments (paper §5): one training run, the suite of experiments 1–5, report and figures.

| module | what |
|---|---|
| :mod:`~kgrl.experiments.run` | the resumable run folder: config, demos, knowledge, state, provenance |
| :mod:`~kgrl.experiments.training` | one training run's stages: knowledge policy → RL → BC → evaluation → figures |
| :mod:`~kgrl.experiments.background` | the second core: a background import, the figures' forked child |
| :mod:`~kgrl.experiments.presets` | the paper's setting, quick |
| :mod:`~kgrl.experiments.drawing` | a drawing of several strokes: one run per stroke |
| :mod:`~kgrl.experiments.suite` | experiments 1–5 + CMA-ES over seeds and shapes, local or Ray |
| :mod:`~kgrl.experiments.claims` | the paper's §5.3 claims, checked against the numbers |
| :mod:`~kgrl.experiments.report` | ``report.md``: tables, curves, the claims |
| :mod:`~kgrl.experiments.plots` | Figures 3–10 |

Names are imported lazily (matplotlib and torch load on first use).
"""

from kgrl._lazy import lazy

_NAMES = {
    "RunConfig": "kgrl.experiments.run",
    "Run": "kgrl.experiments.run",
    "METHODS": "kgrl.experiments.run",
    "train": "kgrl.experiments.training",
    "load_metrics": "kgrl.experiments.run",
    "load_run_task": "kgrl.experiments.run",
    "run_suite": "kgrl.experiments.suite",
    "run_job": "kgrl.experiments.suite",
    "write_report": "kgrl.experiments.report",
    "learn_drawing": "kgrl.experiments.drawing",
}
__getattr__, __dir__ = lazy(__name__, _NAMES)
__all__ = list(_NAMES)
