"""The recording server against other sites, DNS rebinding, broken requests and a full disk:
an in-process RecordServer hit with raw sockets (every read with a timeout)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from kgrl.record.points import MAX_POINTS
from kgrl.record.server import MAX_BODY, RecordServer
from kgrl.record.session import RecordSession
from kgrl.task.shapes import standard

HEART = standard("heart").points


@pytest.fixture
def served(tmp_path):
    """A heart session served with a 1 s request timeout: ``(session, port)``."""
    s = RecordSession(tmp_path / "demos", HEART, "heart", n=5)
    with RecordServer(s, timeout=1.0) as url:
        yield s, int(url.rstrip("/").rsplit(":", 1)[1])


def _stroke(http, shift=0.0):
    return {"points": http.timed(HEART[::20] + shift), "device": "mouse"}


def _files(s):
    return sorted(p.relative_to(s.out).as_posix() for p in s.out.rglob("*") if p.is_file() and p.name != ".record.lock")


@pytest.mark.parametrize(
    "host", ["evil.example", "evil.example:{port}", "127.0.0.1:1", "localhost.evil.example:{port}", ""]
)
def test_a_host_not_the_servers_own_is_refused_and_nothing_served(served, http, host):
    s, port = served
    for path in ("/", "/api/state", "/record.js"):
        status, body, _ = http.raw(port, http.request(port, "GET", path, host=host.format(port=port)))
        assert status == 403 and "this page is served as 127.0.0.1:" in body["error"], body
    status, body, _ = http.raw(
        port, http.request(port, "POST", "/api/stroke", json.dumps(_stroke(http)).encode(), host=host.format(port=port))
    )
    assert status == 403 and not s.files()


@pytest.mark.parametrize("host", ["127.0.0.1:{port}", "localhost:{port}", "LOCALHOST:{port}"])
def test_the_servers_own_names_are_served(served, http, host):
    _, port = served
    status, _, head = http.raw(port, http.request(port, "GET", "/api/state", host=host.format(port=port)))
    assert status == 200 and b"application/json" in head


def test_a_post_from_another_site_or_not_json_is_refused_and_changes_nothing(served, http):
    s, port = served
    body = json.dumps(_stroke(http)).encode()
    evil = http.request(port, "POST", "/api/stroke", body, {"Origin": "http://evil.example"})
    status, answer, _ = http.raw(port, evil)
    assert status == 403 and "http://evil.example (another site) is refused" in answer["error"]
    for kind in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x", None):
        status, answer, _ = http.raw(port, http.request(port, "POST", "/api/stroke", body, {"Content-Type": kind}))
        assert status == 403 and "must be Content-Type application/json" in answer["error"], kind
    assert not s.files()
    own = f"http://127.0.0.1:{port}"  # the page itself: saved
    status, _, _ = http.raw(port, http.request(port, "POST", "/api/stroke", body, {"Origin": own}))
    assert status == 200 and [f.name for f in s.files()] == ["demo_000.csv"]
    for path, obj in (("/api/undo", {}), ("/api/discard", {"file": "demo_000.csv"})):
        req = http.request(port, "POST", path, json.dumps(obj).encode(), {"Origin": "http://evil.example"})
        assert http.raw(port, req)[0] == 403
        req = http.request(port, "POST", path, json.dumps(obj).encode(), {"Origin": "null"})
        assert http.raw(port, req)[0] == 403
    assert [f.name for f in s.files()] == ["demo_000.csv"]  # nothing taken back


def test_bad_content_lengths_are_answered_not_waited_on(served, http):
    s, port = served
    body = json.dumps(_stroke(http)).encode()
    for length, match in (("-1", "Content-Length -1 is negative"), ("abc", "'abc' is not a number")):
        req = http.request(port, "POST", "/api/stroke", body, {"Content-Length": length})
        status, answer, _ = http.raw(port, req, timeout=5)
        assert status == 400 and match in answer["error"]
    longer = http.request(port, "POST", "/api/stroke", body, {"Content-Length": str(len(body) + 100)})
    status, answer, _ = http.raw(port, longer, timeout=5)  # the client waits: the server's 1 s timeout
    assert status == 408 and "did not arrive within 1 s" in answer["error"]
    status, answer, _ = http.raw(port, longer, timeout=5, half_close=True)  # the client is done sending
    assert status == 400 and f"the body ended after {len(body)} of its {len(body) + 100} bytes" in answer["error"]
    huge = http.request(port, "POST", "/api/stroke", b"", {"Content-Length": str(MAX_BODY + 1)})
    status, answer, _ = http.raw(port, huge, timeout=5)
    assert status == 413 and "at most" in answer["error"]
    assert not s.files()
    assert http.post(port, "/api/stroke", _stroke(http))[0] == 200  # the server still serves


@pytest.mark.parametrize(
    "path,body,status,match",
    [
        ("/api/stroke", b"[" * 100_000, 400, "nested too deeply"),
        ("/api/discard", b"[" * 100_000, 400, "nested too deeply"),
        ("/api/discard", b'["demo_000.csv"]', 400, "must be a JSON object {...}, got a list"),
        ("/api/discard", b'"demo_000.csv"', 400, "got a str"),
        ("/api/discard", b'{"file": ["demo_000.csv"]}', 400, 'expected {"file": "NAME"}'),
        ("/api/discard", b'{"file": "../record.json"}', 400, "no demonstration '../record.json'"),
        ("/api/stroke", b"not json", 400, "not JSON"),
        ("/api/stroke", b"\xff\xfe{}", 400, "not JSON"),
        ("/api/stroke", b'{"points": "many"}', 400, "a list of [x, y, t, pressure] numbers, got str"),
        ("/api/stroke", b'{"points": [[1, 2, 3]]}', 400, "got shape (1, 3)"),
        ("/api/stroke", b"null", 400, "got a NoneType"),
        ("/api/nothing", b"{}", 404, "no such action /api/nothing"),
    ],
)
def test_every_bad_body_gets_a_json_answer_and_nothing_saved_is_lost(served, http, path, body, status, match):
    s, port = served
    assert http.post(port, "/api/stroke", _stroke(http))[0] == 200
    got, answer, head = http.raw(port, http.request(port, "POST", path, body), timeout=10)
    assert got == status and match in answer["error"], answer
    assert b"application/json" in head
    assert [f.name for f in s.files()] == ["demo_000.csv"]


def test_methods_and_request_lines_the_server_does_not_know_get_json(served, http):
    _, port = served
    status, answer, _ = http.raw(port, http.request(port, "PUT", "/api/stroke"))
    assert status == 501 and answer["error"]
    status, answer, _ = http.raw(port, b"NONSENSE\r\n\r\n")
    assert status == 400 and answer["error"]


def test_a_full_disk_is_a_507_and_nothing_saved_is_lost(served, http, no_disk_space):
    s, port = served
    assert http.post(port, "/api/stroke", _stroke(http))[0] == 200
    before = {f: (s.out / f).read_bytes() for f in _files(s)}
    no_disk_space.enable()
    status, answer = http.post(port, "/api/stroke", _stroke(http, 2.0))
    no_disk_space.disable()
    assert status == 507 and answer["error"].startswith("the disk is full: nothing was saved")
    assert {f: (s.out / f).read_bytes() for f in _files(s)} == before  # no new file, none half-written
    assert not [p for p in s.out.iterdir() if p.name.endswith(".tmp")]
    status, answer = http.post(port, "/api/stroke", _stroke(http, 2.0))  # space again: saved
    assert status == 200 and answer["count"] == 2


def test_the_longest_stroke_is_bounded_and_long_ones_are_compared_resampled(served, http, monkeypatch):
    import kgrl.knowledge.dtw as dtw

    s, port = served
    seen = []
    real = dtw.dtw
    monkeypatch.setattr(dtw, "dtw", lambda a, b: seen.append(max(len(a), len(b))) or real(a, b))
    th = np.linspace(0, 2 * np.pi, MAX_POINTS + 1)
    ring = np.column_stack([300 + 100 * np.cos(th), 250 + 100 * np.sin(th)])
    status, answer = http.post(port, "/api/stroke", {"points": http.timed(ring, dt=0.004)})
    assert status == 400 and f"of {MAX_POINTS + 1} points, more than {MAX_POINTS}" in answer["error"]
    for k in range(3):
        status, answer = http.post(port, "/api/stroke", {"points": http.timed(ring[:MAX_POINTS] + k, dt=0.004)})
        assert status == 200, answer
    assert answer["count"] == 3 and len(seen) == 3 and max(seen) <= 200  # 3 pairs, each once, never at 20,000 points
    status, page, _ = http.raw(port, http.request(port, "GET", "/"), timeout=10)
    assert status == 200 and b"<canvas" in page


def _line(stream, timeout: float) -> str:
    """One line of a child's output, or '' after ``timeout`` s."""
    got = []
    t = threading.Thread(target=lambda: got.append(stream.readline()), daemon=True)
    t.start()
    t.join(timeout)
    return got[0] if got else ""


def test_ctrl_c_stops_the_command_at_once_while_it_compares_long_strokes(tmp_path, http):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    cmd = [sys.executable, "-m", "kgrl", "record", "--standard", "heart", "--out", str(tmp_path / "d"), "--no-browser"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = _line(p.stdout, 60)
        assert "the drawing page is at http://127.0.0.1:" in line, line
        port = http.port_of(line.split(" at ")[1].split(" ")[0])
        th = np.linspace(0, 2 * np.pi, MAX_POINTS)
        rings = [
            {"points": http.timed(np.column_stack([300 + 100 * np.cos(th) + k, 250 + 100 * np.sin(th)]), dt=0.004)}
            for k in range(3)
        ]
        for ring in rings[:2]:
            assert http.post(port, "/api/stroke", ring)[0] == 200
        third = threading.Thread(target=lambda: http.post(port, "/api/stroke", rings[2]), daemon=True)
        third.start()  # the third: the server compares the three while the signal comes
        time.sleep(0.3)
        p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        out, err = p.communicate(timeout=60)
        waited = time.monotonic() - t0
        assert waited < 5, f"Ctrl-C took {waited:.1f} s"  # a server deaf to it (the GIL held for minutes)
        assert p.returncode == 0 and "stopped with" in out and "Traceback" not in err, err
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=10)
