"""The progress bars of every long command: tqdm, without its monitor thread.

tqdm's monitor is a thread that outlives the bar; a process with a thread alive cannot fork
safely, so the run's figure worker (:func:`kgrl.experiments.background.in_background`)
would then draw inline. Every bar of kgrl and robot/ is made here.
"""

from __future__ import annotations

from contextlib import contextmanager


def progress_bar(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)`` with ``monitor_interval`` 0 (no monitor thread)."""
    import tqdm

    tqdm.tqdm.monitor_interval = 0
    return tqdm.tqdm(iterable, **kwargs)


@contextmanager
def run_bar(total: int, what: str, progress: bool = True):
    """A tqdm bar of ``total`` runs, yielding the ``on_done`` that advances it (nothing shown
    with ``progress`` False)."""
    if not progress or not total:
        yield None
        return
    with progress_bar(total=total, desc=what, unit="run") as bar:
        yield lambda result: bar.update(1)


__all__ = ["progress_bar", "run_bar"]
