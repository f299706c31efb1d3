"""An error in a worker process reaches the command as the kind of error it was — its type,
and an OSError's errno — not as text: a full disk in a stroke's worker or in a run's figure
child is a full disk for the command too (exit 1), a bad input a bad input (exit 2)."""

import errno
import threading

import pytest

from kgrl.errors import ConfigError, DemoFileError, RunFolderError


def test_a_job_that_fails_in_a_spawned_worker_reports_its_type_and_errno(tmp_path):
    from kgrl.experiments.drawing import failure_error
    from kgrl.experiments.suite import run_jobs

    job = {"config": {}, "out": str(tmp_path / ("x" * 300) / "run"), "method": "guided", "seed": 0, "shape": "s"}
    (r,) = run_jobs([job], "local", "", workers=2)  # two workers: the process pool, not in-process
    assert r["status"] == "failed" and r["error_type"] == "OSError" and r["errno"] == errno.ENAMETOOLONG, r
    exc = failure_error(tmp_path, [("00_s", r)])
    assert isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG


def _failed(exc: Exception) -> dict:
    from kgrl.experiments.background import error_info

    return {"status": "failed", **error_info(exc)}


def test_the_drawing_ends_with_the_kind_of_error_its_strokes_raised(tmp_path):
    from kgrl.experiments.drawing import failure_error

    disk = _failed(OSError(errno.ENOSPC, "No space left on device", "/x/01_b/state.npz"))
    bad = _failed(ConfigError("the stroke is 9000 units long", field="episode_steps"))
    exc = failure_error(tmp_path, [("00_a", bad), ("01_b", disk)])
    assert isinstance(exc, OSError) and exc.errno == errno.ENOSPC  # a full disk is what is said
    assert exc.filename == "/x/01_b/state.npz" and "in stroke 01_b (and 1 more stroke(s)" in exc.strerror
    exc = failure_error(tmp_path, [("00_a", bad)])
    assert type(exc) is ConfigError and "stroke 00_a failed: the stroke is 9000 units long" in str(exc)
    exc = failure_error(tmp_path, [("00_a", _failed(DemoFileError("demo_1.csv: empty file")))])
    assert type(exc) is DemoFileError
    exc = failure_error(tmp_path, [("00_a", _failed(ZeroDivisionError("division by zero")))])
    assert type(exc) is RunFolderError and "ZeroDivisionError: division by zero" in str(exc)  # a bug, named


def test_a_full_disk_in_the_figure_child_is_a_full_disk(tmp_path):
    from kgrl.experiments.background import in_background

    if threading.active_count() > 1:
        pytest.skip("another thread is alive: in_background would run inline, not in a child")

    def figures(receive):
        receive()
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "fig.png"))

    finish = in_background(figures)
    with pytest.raises(OSError) as e:
        finish("payload")
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(tmp_path / "fig.png")


def test_a_worker_killed_from_outside_is_one_line_and_leaves_no_worker():
    """A worker that dies without a word (here ``os._exit(9)``, as the OOM killer would end
    it) is a one-line error, not concurrent.futures' BrokenProcessPool traceback; the pool's
    other workers are stopped."""
    import multiprocessing as mp
    import os

    from kgrl.experiments.scheduler import LocalPool

    with pytest.raises(RunFolderError, match=r"a worker process ended abruptly \(killed, or out of memory\)"):
        with LocalPool(os._exit, 2) as pool:
            pool.submit(0, 9)
            pool.finished()
    assert not mp.active_children()
