"""Where jobs run: a local pool of processes or a Ray cluster, behind one interface
(``submit(i, job)``, ``finished() -> [(i, result)]``, ``running``, ``capacity``, ``close()``,
``stop()``) that :func:`kgrl.experiments.suite.run_graph` schedules through, one rule for both.
``stop()`` ends the running jobs at once: what the command does on Ctrl-C or SIGTERM, whether
the signal reached the workers too (a terminal's Ctrl-C) or the command alone (``kill PID``)."""

from __future__ import annotations

from dataclasses import dataclass

from kgrl.errors import ConfigError, RunFolderError


@dataclass(frozen=True)
class Backend:
    """Where independent runs go (:func:`kgrl.experiments.suite.run_graph`): ``kind``
    'local' — ``workers`` spawned processes on this machine — or 'ray' — a Ray cluster at
    ``address`` ('' starts a local one), ``workers`` runs at a time."""

    kind: str = "local"
    address: str = ""
    workers: int = 2


def probe_ray(address: str, timeout: float = 3.0) -> None:
    """Refuse a Ray cluster ``HOST:PORT`` that does not answer within ``timeout`` s, before
    ``ray.init`` retries it for a minute."""
    import socket

    host, _, port = address.rpartition(":")
    host = host.removeprefix("ray://") or "127.0.0.1"
    try:
        port_n = int(port)
        if not 0 < port_n < 65536:
            raise ValueError
    except ValueError:
        raise ConfigError(f"--address {address!r}: expected HOST:PORT with a port in 1..65535") from None
    try:
        socket.create_connection((host, port_n), timeout=timeout).close()
    except OSError as exc:
        raise ConfigError(
            f"--address {address}: no Ray cluster answers there "
            f"({exc.strerror or exc}); start one (`ray start --head`) or drop --address"
        ) from None


def _share_cores(n: int) -> None:
    """A worker's share of the machine: what :func:`kgrl.learn.threads.cores` reports in it."""
    import os

    os.environ["KGRL_CORES"] = str(n)


def _stop_on_sigterm() -> None:
    """In a worker: SIGTERM (the parent's :meth:`LocalPool.stop`) ends the worker's own
    children at once (a run's figure child) and unwinds its job as Ctrl-C does, so what the
    job writes is left whole (atomic writes remove their temporary file; the resume state
    holds the last completed iteration)."""
    import multiprocessing as mp
    import signal

    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second one ends the worker at once
        for child in mp.active_children():
            child.kill()
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _stoppable(fn, job):
    """``fn(job)`` in a local worker; stopped (:func:`_stop_on_sigterm`, or a terminal's
    Ctrl-C), the worker ends as soon as the job has unwound, without the interpreter's
    teardown of torch and numba (seconds, with nothing to save)."""
    import os

    try:
        return fn(job)
    except KeyboardInterrupt:
        os._exit(130)


def _worker_setup(machine: int, running) -> None:
    """A local worker's start: the machine's cores shared among the pool's running jobs
    (:func:`kgrl.learn.threads.share`), and SIGTERM handled (:func:`_stop_on_sigterm`)."""
    from kgrl.learn.threads import share

    share(machine, running)
    _stop_on_sigterm()


def _on_one_core(fn, job):
    """``fn(job)`` in a Ray task of one CPU, its BC told so (:func:`_share_cores`)."""
    _share_cores(1)
    return fn(job)


class _Pool:
    """A pool as a context: leaving it on an exception (Ctrl-C, SIGTERM) stops the running jobs
    at once (``stop()``) instead of waiting for them; leaving it always closes it."""

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:
            self.stop()
        self.close()


class LocalPool(_Pool):
    """``fn(job)`` in ``workers`` spawned processes (a fresh interpreter each: no forked
    threads), kept for the pool's life (the stack is imported once per worker). The cores are
    shared among the jobs running at the moment (:func:`kgrl.learn.threads.cores`): two jobs
    on two cores get one each, and the last job of a drawing, left alone, gets both for its
    RL's rollouts and its BC's threads (a signature's last stroke ran 13 s on one core while
    the other stood idle)."""

    def __init__(self, fn, workers: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        from kgrl.learn.threads import cores

        self.fn, self.capacity = fn, workers
        ctx = mp.get_context("spawn")
        self.jobs_running = ctx.Value("i", 0)
        self.ex = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_worker_setup,
            initargs=(cores(), self.jobs_running),
        )
        self.running: dict = {}
        self.stopped = False

    def submit(self, i: int, job: dict) -> None:
        self.running[self.ex.submit(_stoppable, self.fn, job)] = i
        self._count()

    def _count(self) -> None:
        """The jobs the workers run now (those submitted and not finished, at most one a
        worker): what their cores are shared among (:func:`kgrl.learn.threads.cores`)."""
        with self.jobs_running.get_lock():
            self.jobs_running.value = min(len(self.running), self.capacity)

    def finished(self) -> list[tuple[int, dict]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        done, _ = wait(self.running, return_when=FIRST_COMPLETED)
        with self.jobs_running.get_lock():  # counted out at once: a job left alone takes the freed core
            self.jobs_running.value = min(len(self.running) - len(done), self.capacity)
        try:
            return [(self.running.pop(f), f.result()) for f in done]
        except BrokenProcessPool:  # a worker killed from outside (a signal, the OOM killer)
            raise RunFolderError(
                "a worker process ended abruptly (killed, or out of memory); what finished is "
                "kept: run the command again to resume (a drawing: with --resume)"
            ) from None

    def close(self) -> None:
        self.ex.shutdown(wait=not self.stopped)

    def stop(self, grace: float = 5.0) -> None:
        """End the running jobs now (Ctrl-C or SIGTERM to the command): SIGTERM to every worker
        (:func:`_stop_on_sigterm`: its children go at once, its job unwinds), up to ``grace``
        seconds for them to end, then SIGKILL; no job is started after it."""
        import os
        import signal
        import time

        procs = list(getattr(self.ex, "_processes", {}).values())  # ProcessPoolExecutor's workers
        manager = getattr(self.ex, "_executor_manager_thread", None)  # shutdown() forgets it
        for p in procs:
            if p.is_alive():
                try:
                    os.kill(p.pid, signal.SIGTERM)
                except ProcessLookupError:  # it ended between the two lines
                    pass
        self.ex.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + grace
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)
        # the executor's own thread reaps the workers it saw die: until it is done, a reaped
        # worker still looks alive to every other thread (multiprocessing's poll)
        if manager is not None:
            manager.join(max(1.0, deadline - time.monotonic()))
        self.running.clear()
        self.stopped = True


class RayPool(_Pool):
    """``fn(job)`` as Ray tasks of one CPU each (``KGRL_CORES`` 1 in them); Ray queues what
    the cluster cannot run yet.
    ``address``: a running cluster (probed first, so a wrong one fails in seconds), or ""
    for a local Ray with ``workers`` CPUs."""

    def __init__(self, fn, address: str, workers: int):
        try:
            import ray
        except ImportError:
            raise ConfigError("backend 'ray' needs Ray: pip install 'kgrl[ray]'") from None
        if address and address != "auto":
            probe_ray(address)
        if not ray.is_initialized():
            ray.init(
                address=address or None,
                num_cpus=None if address else workers,
                include_dashboard=False,
                log_to_driver=False,
            )
        self.ray, self.capacity, self.fn = ray, float("inf"), fn
        self.remote = ray.remote(num_cpus=1)(_on_one_core)
        self.running: dict = {}

    def submit(self, i: int, job: dict) -> None:
        self.running[self.remote.remote(self.fn, job)] = i

    def finished(self) -> list[tuple[int, dict]]:
        done, _ = self.ray.wait(list(self.running), num_returns=1)
        return [(self.running.pop(r), self.ray.get(r)) for r in done]

    def close(self) -> None:
        pass

    def stop(self) -> None:
        """End the running tasks now (Ctrl-C or SIGTERM to the command)."""
        for ref in list(self.running):
            self.ray.cancel(ref, force=True)
        self.running.clear()


__all__ = ["Backend", "LocalPool", "RayPool", "probe_ray"]
