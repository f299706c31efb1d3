"""The progress bars of every long command: tqdm, without its monitor thread.

tqdm's monitor is a thread that outlives the bar; a process with a thread alive cannot fork
safely, so the run's figure worker (:func:`kgrl.experiments.background.in_background`)
would then draw inline. Every bar of kgrl and robot/ is made here.
"""

from __future__ import annotations


def progress_bar(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)`` with ``monitor_interval`` 0 (no monitor thread)."""
    import tqdm

    tqdm.tqdm.monitor_interval = 0
    return tqdm.tqdm(iterable, **kwargs)


__all__ = ["progress_bar"]
