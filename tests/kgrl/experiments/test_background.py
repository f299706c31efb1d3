"""The run's figure worker: a forked child that gets the BC results through a pipe."""

import threading

import pytest

from kgrl.errors import RunFolderError
from kgrl.experiments.background import in_background


def _writer(path):
    def fn(receive):
        path.write_text("before;")  # the part drawn while the parent still works
        path.write_text(path.read_text() + receive())

    return fn


def test_child_gets_the_payload_and_parent_waits(tmp_path):
    out = tmp_path / "fig.txt"
    finish = in_background(_writer(out))
    finish("after")
    assert out.read_text() == "before;after"


def test_inline_when_a_thread_is_alive(tmp_path):
    out = tmp_path / "fig.txt"
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        finish = in_background(_writer(out))
        assert not out.exists()  # inline: nothing runs before finish
        finish("after")
    finally:
        stop.set()
        t.join()
    assert out.read_text() == "before;after"


def test_a_failing_child_is_an_error_naming_the_metrics(tmp_path):
    def fn(receive):
        raise ValueError("no display")

    finish = in_background(fn)
    with pytest.raises(RunFolderError, match="metrics.json"):
        finish(("big", list(range(100_000))))  # the child is gone: sending must not hang
