"""How many torch threads a repeated computation gets: the count it runs fastest with, timed.

Behaviour cloning evaluates one full-batch loss and gradient hundreds of times. On an idle
machine more torch threads run it faster; while another process keeps the other cores busy,
they run it slower than one thread does (the pool's threads wait for a core; README,
"Behaviour cloning", has the numbers). Neither count is right everywhere, so
:class:`ThreadTuner` measures: every ``every`` calls it runs ``probe`` calls with each
candidate count, then keeps the count with the shortest call.

The choice must not change the numbers, or a run would depend on the machine's load: in
every fit measured the networks were equal to the bit with 1 and 2 threads, and
``tests/kgrl/learn/test_threads.py`` checks it on a small fit.
"""

from __future__ import annotations

import os
import time

from kgrl.errors import ConfigError


class ThreadTuner:
    """Call ``tuner(fn)`` in place of ``fn()`` inside a loop; the thread count of each call is
    chosen by timing (see the module doc).

    Args:
        candidates: the thread counts tried; one count = always that count, never timed.
        every: calls between two probes (load on the machine changes during a fit).
        probe: calls timed per candidate in a probe; the shortest counts (noise is one-sided).
    """

    def __init__(self, candidates: tuple[int, ...], every: int = 100, probe: int = 2):
        if not candidates or min(candidates) < 1 or every < 1 or probe < 1:
            raise ValueError(f"ThreadTuner: candidates {candidates}, every {every} and probe {probe} must all be >= 1")
        self.candidates = tuple(dict.fromkeys(candidates))
        self.every, self.probe = every, probe
        self.calls = 0
        self.best = self.candidates[-1]
        self._times: dict[int, float] = {}
        self.chosen: list[int] = []
        """The count kept after each probe (for the fit's statistics)."""

    @classmethod
    def for_config(cls, threads: int) -> ThreadTuner:
        """``threads`` ≥ 1: that count; 0: timed between 1 and :func:`cores`
        (``OMP_NUM_THREADS``, which ``kgrl`` sets to 1 for its many small forward passes,
        does not bound it — the timing does)."""
        return cls((threads,) if threads else (1, cores()))

    def __call__(self, fn):
        import torch  # here, not at the top: the pools read cores() without torch

        k = self.calls % self.every
        self.calls += 1
        n_probe = self.probe * len(self.candidates)
        if len(self.candidates) == 1 or k >= n_probe:
            torch.set_num_threads(self.best)
            return fn()
        if k == 0:
            self._times = {}
        threads = self.candidates[k % len(self.candidates)]
        torch.set_num_threads(threads)
        t = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t
        self._times[threads] = min(dt, self._times.get(threads, float("inf")))
        if k == n_probe - 1:
            self.best = min(self._times, key=self._times.get)
            self.chosen.append(self.best)
        return out


def cores() -> int:
    """The cores this run may use: ``KGRL_CORES`` where set — the local pool and Ray set it
    for their workers to the machine's cores ÷ the workers (several runs at once gain
    nothing from BC threads, and their probes would mislead each other) — else the cores
    this process may run on."""
    given = os.environ.get("KGRL_CORES", "").strip()
    if given:
        try:
            n = int(given)
        except ValueError:
            n = 0
        if n < 1:
            raise ConfigError(f"KGRL_CORES={given!r}: expected a whole number of cores >= 1")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


__all__ = ["ThreadTuner", "cores"]
