"""The tests' child-process helper (tests/conftest.py ``Child``): a read of a live child that
says nothing fails within its timeout, names what the child wrote, and the child is stopped."""

import sys
import time

import pytest

SILENT = (
    "import sys, time; print('ready', flush=True); print('on stderr', file=sys.stderr, flush=True); time.sleep(600)"
)


def test_a_read_of_a_silent_live_child_fails_in_time_and_kills_it(spawn):
    p = spawn([sys.executable, "-c", SILENT])
    assert p.readline(timeout=30) == "ready\n"
    t0 = time.monotonic()
    with pytest.raises(
        pytest.fail.Exception,
        match=r"(?s)no line starting 'never printed' from the child within 0.5 s.*stderr: on stderr",
    ):
        p.wait_for("never printed", timeout=0.5)
    assert time.monotonic() - t0 < 5 and p.poll() is not None  # failed at once, the child killed
    with pytest.raises(pytest.fail.Exception, match="no line from the child within 0.2 s"):
        spawn([sys.executable, "-c", "import time; time.sleep(600)"]).readline(timeout=0.2)


def test_communicate_of_a_child_that_does_not_end_fails_and_kills_it(spawn):
    p = spawn([sys.executable, "-c", SILENT])
    with pytest.raises(pytest.fail.Exception, match=r"(?s)did not end within 0.5 s.*stdout: ready"):
        p.communicate(timeout=0.5)
    assert p.poll() is not None


def test_a_child_that_ends_without_the_line_fails_at_its_end(spawn):
    p = spawn([sys.executable, "-c", "print('something else')"])
    with pytest.raises(pytest.fail.Exception, match="ended without a line starting 'wanted'"):
        p.wait_for("wanted", timeout=30)
    assert p.communicate(timeout=30) == ("something else\n", "") and p.returncode == 0
