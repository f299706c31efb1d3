"""How many torch threads a repeated computation gets: the count it runs fastest with, timed.

Behaviour cloning evaluates one full-batch loss and gradient hundreds of times. On an idle
machine more torch threads run it faster; while another process keeps the other cores busy,
they run it slower than one thread does (the pool's threads wait for a core; docs/experiments.md,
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
        self.free = False
        """Skip a round's probe, on one thread, while :func:`free_cores` is 1."""
        self._skip = False

    @classmethod
    def for_config(cls, threads: int) -> ThreadTuner:
        """``threads`` ≥ 1: that count; 0: timed between 1 and :func:`cores`, each probe
        trying no more than :func:`free_cores` (``OMP_NUM_THREADS``, which ``kgrl`` sets to 1
        for its many small forward passes, does not bound it — the timing does)."""
        tuner = cls((threads,) if threads else (1, cores()))
        tuner.free = not threads
        return tuner

    def __call__(self, fn):
        import torch  # here, not at the top: the pools read cores() without torch

        k = self.calls % self.every
        self.calls += 1
        n_probe = self.probe * len(self.candidates)
        if k == 0:
            self._times = {}
            self._skip = self.free and len(self.candidates) > 1 and free_cores() == 1
            if self._skip:  # the other cores are busy now: one thread until the next round
                self.best = 1
                self.chosen.append(1)
        if len(self.candidates) == 1 or k >= n_probe or self._skip:
            torch.set_num_threads(self.best)
            return fn()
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


_SHARED: tuple[int, object] | None = None
"""In a worker of the local pool: (the machine's cores, the pool's count of running jobs)."""


def share(machine: int, running) -> None:
    """In a worker of the local pool (:class:`kgrl.experiments.scheduler.LocalPool`): the
    machine's ``machine`` cores are shared among the pool's jobs running now, ``running`` (a
    shared integer the pool keeps)."""
    global _SHARED
    _SHARED = (int(machine), running)


def cores() -> int:
    """The cores this run may use now: ``KGRL_CORES`` where set (by the user, or by Ray for
    its one-CPU tasks); in a worker of the local pool, the machine's cores ÷ the jobs running
    at this moment (two strokes at once get one each; a last stroke alone gets them all) —
    read at every RL iteration and BC fit, so it follows the pool; else the cores this process
    may run on."""
    given = os.environ.get("KGRL_CORES", "").strip()
    if given:
        try:
            n = int(given)
        except ValueError:
            n = 0
        if n < 1:
            raise ConfigError(f"KGRL_CORES={given!r}: expected a whole number of cores >= 1")
        return n
    if _SHARED is not None:
        machine, running = _SHARED
        return max(1, machine // max(1, running.value))
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


_FREE: list = [0.0, 1]
"""``[when, count]`` of the last :func:`free_cores` reading (it is read at every policy step)."""
FREE_FOR_S = 0.2
"""Seconds a reading of the machine's running tasks is used again."""


def free_cores() -> int:
    """The cores of :func:`cores` that no other task is running on at this moment: fewer
    than it by the tasks the kernel counts as running beside this one (``/proc/loadavg``'s
    running count), at least 1. Why: a torch or numba thread pool waits for every one of its
    threads at each barrier, and on a machine with other jobs a thread waits a time slice for a
    core — a cursive word's BC took 51 s with two threads beside three busy processes and
    23 s with one (9 s alone). Read at most every :data:`FREE_FOR_S` s."""
    n = cores()
    now = time.monotonic()
    if now - _FREE[0] < FREE_FOR_S:
        return min(n, _FREE[1])
    try:
        with open("/proc/loadavg") as f:
            running = int(f.read().split()[3].split("/")[0])  # this reading thread included
    except (OSError, ValueError, IndexError):  # not Linux: cores() as it is
        running = 1
    _FREE[:] = [now, max(1, n - (running - 1))]
    return min(n, _FREE[1])


__all__ = ["ThreadTuner", "cores", "free_cores", "share"]
