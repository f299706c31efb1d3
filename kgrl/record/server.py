"""``kgrl record``'s local web server (the standard library's ``http.server``).

It serves the drawing page (``page/``, shipped in the package: no CDN, so a machine without
internet works) and a small JSON API the page calls:

| request | does |
|---|---|
| ``GET /api/state`` | the session: the stroke to draw, the count, each demonstration's outlier flag |
| ``POST /api/stroke`` | ``{"points": [[x, y, t, pressure], ...], "device": "mouse"|"pen"|"touch"}``: saves it |
| ``POST /api/undo`` | takes the last demonstration back (to ``discarded/``) |
| ``POST /api/discard`` | ``{"file": "demo_003.csv"}``: takes that one back |
| ``GET /api/preview.png`` | the knowledge preview (ProMP mean, band, stages) |

It binds 127.0.0.1 unless told otherwise; a request's error is a JSON ``{"error": ...}`` with
status 400, never a traceback.
"""

from __future__ import annotations

import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources

from kgrl.errors import KgrlError
from kgrl.record.session import RecordSession, Stroke

PAGE_FILES = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/record.js": ("record.js", "text/javascript; charset=utf-8"),
    "/style.css": ("style.css", "text/css; charset=utf-8"),
}
MAX_BODY = 8_000_000
"""Largest request body, bytes (a stroke of ~100,000 points)."""


def _page(name: str) -> bytes:
    return resources.files("kgrl.record").joinpath("page", name).read_bytes()


def make_handler(session: RecordSession):
    class Handler(BaseHTTPRequestHandler):
        server_version = "kgrl-record"

        def log_message(self, *args) -> None:  # quiet: the terminal shows the session's lines
            pass

        def _send(self, status: int, body: bytes, kind: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, obj, status: int = 200) -> None:
            self._send(status, json.dumps(obj).encode(), "application/json")

        def do_GET(self) -> None:
            path = self.path.split("?")[0]
            try:
                if path in PAGE_FILES:
                    name, kind = PAGE_FILES[path]
                    return self._send(200, _page(name), kind)
                if path == "/api/state":
                    return self._json(session.state())
                if path == "/api/preview.png":
                    return self._send(200, session.preview(), "image/png")
            except KgrlError as exc:
                return self._json({"error": str(exc)}, HTTPStatus.BAD_REQUEST)
            self._json({"error": f"no such page {path}"}, HTTPStatus.NOT_FOUND)

        def do_POST(self) -> None:
            path = self.path.split("?")[0]
            try:
                n = int(self.headers.get("Content-Length") or 0)
                if n > MAX_BODY:
                    return self._json({"error": f"request of {n} bytes (at most {MAX_BODY})"}, 413)
                body = json.loads(self.rfile.read(n) or b"{}")
                if path == "/api/stroke":
                    f = session.add(Stroke.parse(body, session.config))
                    print(f"kgrl record: saved {f}", flush=True)
                elif path == "/api/undo":
                    print(f"kgrl record: took back {session.discard()}", flush=True)
                elif path == "/api/discard":
                    print(f"kgrl record: discarded {session.discard(str(body.get('file', '')))}", flush=True)
                else:
                    return self._json({"error": f"no such action {path}"}, HTTPStatus.NOT_FOUND)
            except (KgrlError, ValueError) as exc:  # ValueError: a body that is not JSON
                return self._json({"error": str(exc)}, HTTPStatus.BAD_REQUEST)
            self._json(session.state())

    return Handler


class RecordServer:
    """The server in a background thread: ``with RecordServer(session) as url: ...``.

    Args:
        host: the address to bind (127.0.0.1: this machine only).
        port: 0 = a free port.
    """

    def __init__(self, session: RecordSession, host: str = "127.0.0.1", port: int = 0):
        try:
            self.httpd = ThreadingHTTPServer((host, port), make_handler(session))
        except OSError as exc:
            raise KgrlError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        self.httpd.daemon_threads = True
        self.host, self.port = host, self.httpd.server_address[1]
        self.url = f"http://{host if ':' not in host else f'[{host}]'}:{self.port}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, name="kgrl record", daemon=True)

    def __enter__(self) -> str:
        self.thread.start()
        return self.url

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


__all__ = ["RecordServer", "make_handler"]
