import time

import numpy as np
import pytest
import torch

from kgrl.errors import ConfigError
from kgrl.learn.bc import BCConfig, train_bc
from kgrl.learn.reader import PolicyReader
from kgrl.learn.threads import ThreadTuner, cores


def _costly_with(slow: int):
    """A call that takes 20 ms with ``slow`` torch threads and 1 ms with any other count."""

    def fn():
        time.sleep(0.02 if torch.get_num_threads() == slow else 0.001)
        return torch.get_num_threads()

    return fn


@pytest.mark.parametrize("slow,fast", [(2, 1), (1, 2)])
def test_the_tuner_keeps_the_faster_count_and_probes_again(slow, fast):
    before = torch.get_num_threads()
    try:
        tuner = ThreadTuner((1, 2), every=10, probe=2)
        counts = [tuner(_costly_with(slow)) for _ in range(25)]
        # calls 0-3 probe (1, 2, 1, 2), then the faster; probes again at 10 and 20
        assert counts[:4] == [1, 2, 1, 2] and counts[10:14] == [1, 2, 1, 2]
        assert set(counts[4:10]) == set(counts[14:20]) == {fast}
        assert tuner.chosen == [fast, fast, fast]
    finally:
        torch.set_num_threads(before)


def test_a_given_count_is_never_probed():
    before = torch.get_num_threads()
    try:
        assert ThreadTuner.for_config(0).candidates == tuple(dict.fromkeys((1, cores())))
        tuner = ThreadTuner.for_config(1)
        assert [tuner(_costly_with(1)) for _ in range(5)] == [1] * 5 and tuner.chosen == []
    finally:
        torch.set_num_threads(before)
    with pytest.raises(ValueError, match="must all be >= 1"):
        ThreadTuner((0, 2))


def test_the_fit_is_the_same_to_the_bit_with_one_or_two_threads(task):
    """What lets the tuner choose freely: the count changes the time, never the network."""
    rng = np.random.default_rng(1)
    pts = rng.uniform([0, 0], [600, 500], (300, 2))
    a = 4.0 * np.stack([np.cos(pts[:, 0] / 50), np.sin(pts[:, 1] / 50)], 1)
    reader = PolicyReader(pts, task.config)
    nets = [
        train_bc(pts, a, reader, BCConfig(style="fourier", epochs=40, augment=2, threads=n), task.config)
        for n in (1, 2)
    ]
    (n1, s1), (n2, s2) = nets
    assert s1["threads"] == [1] and s2["threads"] == [2]
    for (k, v1), v2 in zip(n1.state_dict().items(), n2.state_dict().values()):
        assert torch.equal(v1, v2), k


def test_a_runs_share_of_the_cores_comes_from_kgrl_cores(monkeypatch):
    monkeypatch.setenv("KGRL_CORES", "1")
    assert cores() == 1 and ThreadTuner.for_config(0).candidates == (1,)  # a pool's worker: never probed
    monkeypatch.setenv("KGRL_CORES", "3")
    assert ThreadTuner.for_config(0).candidates == (1, 3)
    for bad in ("0", "two"):
        monkeypatch.setenv("KGRL_CORES", bad)
        with pytest.raises(ConfigError, match=f"KGRL_CORES='{bad}'"):
            cores()


def test_the_local_pool_shares_the_cores_among_the_jobs_running_now(monkeypatch):
    """Two jobs at once get half the cores each; a job alone gets them all (a drawing's last
    stroke). The count is the parent's (submitted, not yet finished), read by the workers at
    each call. Red if the share is fixed at the workers' start, or counted from the workers'
    side (the first job would see all the cores before the second starts). No timing is
    assumed: the count is read as each job would read it."""
    import multiprocessing as mp
    import operator

    from kgrl.experiments.scheduler import LocalPool
    from kgrl.learn import threads

    monkeypatch.delenv("KGRL_CORES", raising=False)
    machine = 4
    with LocalPool(operator.call, 2) as pool:  # fn(job) = job()
        pool.submit(0, cores)
        pool.submit(1, cores)
        assert pool.jobs_running.value == 2  # counted by the parent as it submits
        got = []
        while len(got) < 2:
            got += [n for _, n in pool.finished()]
        assert pool.jobs_running.value == 0
        pool.submit(2, cores)
        [(_, alone)] = pool.finished()
    assert alone == cores()  # a job alone: every core (the workers were started with cores())
    running = mp.Value("i", 2)  # a worker's reading, as the pool's initializer sets it up
    monkeypatch.setattr(threads, "_SHARED", None)
    threads.share(machine, running)
    assert threads.cores() == 2
    running.value = 1
    assert threads.cores() == 4  # followed at the next call, not fixed at the start


def test_free_cores_leave_out_what_other_tasks_run_on(monkeypatch):
    """With every core busy elsewhere, one thread; on an idle machine, all of cores()."""
    from kgrl.learn import threads

    def loadavg(running: int):
        import io

        return lambda *a, **k: io.StringIO(f"0.5 0.5 0.5 {running}/300 1234\n")

    monkeypatch.setenv("KGRL_CORES", "2")
    for running, want in ((1, 2), (2, 1), (5, 1)):
        monkeypatch.setattr(threads, "_FREE", [0.0, 1])
        monkeypatch.setattr("builtins.open", loadavg(running))
        assert threads.free_cores() == want, running


def test_a_pool_counts_at_most_one_running_job_a_worker():
    """Three jobs on two workers: two run, the third waits; the cores are shared by two."""
    import time

    from kgrl.experiments.scheduler import LocalPool

    with LocalPool(time.sleep, 2) as pool:
        for i in range(3):
            pool.submit(i, 0.5)
        assert pool.jobs_running.value == 2
        done = []
        while len(done) < 3:
            done += pool.finished()


@pytest.mark.slow  # a worker started and stopped: ~3 s
def test_leaving_a_pool_on_an_exception_stops_its_running_jobs_at_once():
    """Ctrl-C (or any exception) inside ``with LocalPool(...)``: the running jobs are
    stopped, not waited for; no worker is left."""
    import multiprocessing as mp
    import time

    from kgrl.experiments.scheduler import LocalPool

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with LocalPool(time.sleep, 1) as pool:
            pool.submit(0, 120.0)
            time.sleep(3.0)  # the worker is up and sleeping in its job
            raise KeyboardInterrupt
    assert time.monotonic() - t0 < 30.0  # not the job's 120 s
    assert not mp.active_children()
