"""Helpers of the recording tests: raw HTTP requests to an in-process server, with a timeout
on every read (a server that never answers fails the test instead of hanging it)."""

import json
import socket

import numpy as np
import pytest


def raw(port: int, data: bytes, timeout: float = 10.0, half_close: bool = False) -> tuple[int, dict, bytes]:
    """Send ``data`` to ``127.0.0.1:port`` and read the whole answer: ``(status, body (parsed
    when JSON), headers)``. ``socket.timeout`` (the test fails) if the server is silent for ``timeout`` s."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        s.sendall(data)
        if half_close:
            s.shutdown(socket.SHUT_WR)
        buf = b""
        while chunk := s.recv(65536):
            buf += chunk
    head, _, body = buf.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1."), buf[:200]
    return int(head.split()[1]), json.loads(body) if b"application/json" in head else body, head


def request(
    port: int, method: str, path: str, body: bytes = b"", headers: dict | None = None, host: str | None = None
) -> bytes:
    """An HTTP/1.1 request's bytes; ``Host`` is the server's own unless given (None: none),
    ``Content-Length`` the body's unless given in ``headers``."""
    h = {"Host": f"127.0.0.1:{port}" if host is None else host}
    if host == "":
        h.pop("Host")
    if method == "POST":
        h["Content-Type"] = "application/json"
        h["Content-Length"] = str(len(body))
    h.update(headers or {})
    lines = [f"{method} {path} HTTP/1.1", *(f"{k}: {v}" for k, v in h.items() if v is not None), "Connection: close"]
    return ("\r\n".join(lines) + "\r\n\r\n").encode() + body


def port_of(url: str) -> int:
    return int(url.rstrip("/").rsplit(":", 1)[1])


def post(port: int, path: str, obj, **kw) -> tuple[int, dict]:
    """POST ``obj`` as JSON the way the page does; ``(status, answer)``."""
    status, body, _ = raw(port, request(port, "POST", path, json.dumps(obj).encode(), **kw))
    return status, body


def timed(points: np.ndarray, t0: float = 0.0, dt: float = 0.01, pressure: float = 0.5) -> list:
    """``points (n, 2)`` as the page sends them: ``[[x, y, t, pressure], ...]``, ``dt`` s apart."""
    n = len(points)
    return np.column_stack([points, t0 + dt * np.arange(n), np.full(n, pressure)]).tolist()


class Http:
    """The helpers above, as the ``http`` fixture gives them."""

    raw = staticmethod(raw)
    request = staticmethod(request)
    post = staticmethod(post)
    port_of = staticmethod(port_of)
    timed = staticmethod(timed)


@pytest.fixture
def http():
    return Http


@pytest.fixture
def chrome(tmp_path):
    """``chrome(width, height)``: a headless Chromium (Debian's chromium + chromedriver,
    selenium) with a window of that size; every one opened is closed after the test."""
    import os
    import shutil

    webdriver = pytest.importorskip("selenium.webdriver")
    binary, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if not (binary and driver_path):
        pytest.skip("needs Debian's chromium and chromium-driver")
    os.environ.setdefault("SE_OFFLINE", "true")  # never let selenium fetch a driver
    opened = []

    def start(width: int = 1200, height: int = 900):
        opts = webdriver.ChromeOptions()
        opts.binary_location = binary
        for a in (
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
            f"--window-size={width},{height}",
            f"--user-data-dir={tmp_path / f'chrome{len(opened)}'}",
        ):
            opts.add_argument(a)
        d = webdriver.Chrome(options=opts, service=webdriver.ChromeService(executable_path=driver_path))
        d.set_page_load_timeout(30)
        d.set_script_timeout(30)
        opened.append(d)
        return d

    yield start
    for d in opened:
        d.quit()


def draw_strokes(driver, strokes, kind: str = "mouse", pressure: float = 0.5, canvas_size=(600.0, 500.0)):
    """Draw ``strokes`` (each ``(n, 2)`` canvas units, y up) on the page's canvas with one
    pointer of ``kind``, lifting it between them (a 0.2 s pause), as a person draws."""
    from selenium.webdriver.common.actions import interaction
    from selenium.webdriver.common.actions.action_builder import ActionBuilder
    from selenium.webdriver.common.actions.pointer_input import PointerInput
    from selenium.webdriver.common.by import By

    canvas = driver.find_element(By.ID, "canvas")
    w, h = canvas.size["width"], canvas.size["height"]
    W, H = canvas_size
    off = lambda p: (int(round((p[0] / W - 0.5) * w)), int(round((0.5 - p[1] / H) * h)))
    ptr = PointerInput(getattr(interaction, f"POINTER_{kind.upper()}"), kind)
    ab = ActionBuilder(driver, mouse=ptr, duration=10)
    for points in strokes:
        ab.pointer_action.move_to(canvas, *off(points[0]))
        ab.pointer_action.pointer_down(pressure=pressure)
        for p in points[1:]:
            ab.pointer_action.move_to(canvas, *off(p), pressure=pressure)
        ab.pointer_action.pointer_up()
        ab.pointer_action.pause(0.2)
    ab.perform()


@pytest.fixture
def pen():
    """The page's pointer: ``pen(driver, strokes, kind, pressure)`` (:func:`draw_strokes`)."""
    return draw_strokes
