"""``kgrl record``'s local web server (the standard library's ``http.server``).

It serves the drawing page (``page/``, shipped in the package: no CDN, so a machine without
internet works) and a small JSON API the page calls. A session (:class:`~kgrl.record.session.
RecordSession` for one stroke, :class:`~kgrl.record.drawing.DrawingSession` for a drawing)
names its page and its POST actions:

| request | does |
|---|---|
| ``GET /api/state`` | the session: what to draw, the count, what is flagged |
| ``POST /api/stroke`` | one stroke: ``{"points": [[x, y, t, pressure], ...], "device": ...}`` |
| ``POST /api/template``, ``/api/take`` | a drawing's template, a demonstration of it: ``{"strokes": [...]}`` |
| ``POST /api/undo`` | takes the last demonstration back (to ``discarded/``) |
| ``POST /api/discard`` | ``{"file": "demo_003.csv"}`` or ``{"take": "take_003"}``: takes that one back |
| ``GET /api/preview.png`` | the knowledge preview of one stroke (ProMP mean, band, stages) |
| ``POST /api/learn``, ``GET /api/learn`` | with ``--learn RUN``: learn and draw the drawing; its lines |
| ``GET /api/learned.png`` | the learned drawing, drawn by the simulated arm |

Only this machine's pages may use it, as local servers such as Jupyter check:

* the ``Host`` header must be the server's own address (``127.0.0.1:PORT``,
  ``localhost:PORT``, or the ``--host`` it is bound to), so a DNS-rebound name is refused;
* a POST must be ``Content-Type: application/json`` (a page of another site cannot send that
  without asking first, and is never answered yes) and carry no ``Origin`` but the page's own.

Anything else is a 403. Every request gets a JSON answer — ``{"error": ...}`` with 400 for bad
input, 403 refused, 404, 408 a body that does not arrive within ``timeout`` seconds, 413 too
large, 507 a full disk — never a traceback and never silence.
"""

from __future__ import annotations

import errno
import ipaddress
import json
import socket
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources

from kgrl.errors import KgrlError

PAGES = {
    "index.html": "text/html; charset=utf-8",
    "drawing.html": "text/html; charset=utf-8",
    "common.js": "text/javascript; charset=utf-8",
    "record.js": "text/javascript; charset=utf-8",
    "drawing.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}
MAX_BODY = 8_000_000
"""Largest request body, bytes (a take of ~100,000 points)."""
REQUEST_TIMEOUT = 10.0
"""Seconds a request may take to arrive (its headers, its body): a page sends a stroke in
milliseconds; a client that announces more than it sends is answered 408 and let go."""


class Refused(Exception):
    """A request answered with ``status`` and ``message`` before any session code runs."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def _page(name: str) -> bytes:
    return resources.files("kgrl.record").joinpath("page", name).read_bytes()


def own_hosts(host: str, port: int) -> set[str]:
    """The ``Host`` header values of this server, lower case: the loopback names and ``host``,
    each with ``:port`` (and without it on port 80)."""
    names = {"127.0.0.1", "localhost", "[::1]", host.lower() if ":" not in host else f"[{host.lower()}]"}
    out = {f"{n}:{port}" for n in names}
    return out | (names if port == 80 else set())


def host_ok(header: str | None, host: str, port: int) -> bool:
    """Whether ``header`` names this server. Bound to every address (``0.0.0.0``, ``::``), any
    IP literal of this machine's port is its own too (a DNS name is not: rebinding)."""
    if not header:
        return False
    h = header.strip().lower()
    if h in own_hosts(host, port):
        return True
    if host not in ("0.0.0.0", "::", ""):
        return False
    name, _, p = h.rpartition(":")
    if p != str(port):
        return False
    try:
        ipaddress.ip_address(name.strip("[]"))
    except ValueError:
        return name in {socket.gethostname().lower(), socket.getfqdn().lower()}
    return True


class RecordHandler(BaseHTTPRequestHandler):
    """A request to a session's server; :func:`make_handler` gives it its session, address and
    timeout (class attributes)."""

    session = None
    host, port, timeout_s = "127.0.0.1", 0, REQUEST_TIMEOUT
    server_version = "kgrl-record"
    default_request_version = "HTTP/1.0"  # a broken request line is answered with a status too

    def setup(self) -> None:
        self.timeout = self.timeout_s  # read timeout of the socket (StreamRequestHandler)
        super().setup()

    def log_message(self, *args) -> None:  # quiet: the terminal shows the session's lines
        pass

    def send_error(self, code, message=None, explain=None) -> None:
        """The base class's errors (a bad request line, an unknown method) as JSON."""
        text = message or HTTPStatus(code).phrase
        try:
            self._json({"error": text}, code, close=True)
        except OSError:
            pass

    def _send(self, status: int, body: bytes, kind: str, close: bool = False) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        if close:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj, status: int = 200, close: bool = False) -> None:
        self._send(status, json.dumps(obj).encode(), "application/json", close)

    def do_GET(self) -> None:
        self._answer(self._get)

    def do_POST(self) -> None:
        self._answer(self._post)

    def _answer(self, work) -> None:
        """Run ``work`` and answer every outcome in JSON (see the module docstring)."""
        try:
            if not host_ok(self.headers.get("Host"), self.host, self.port):
                raise Refused(
                    403, f"this page is served as {self.host}:{self.port}, not as {self.headers.get('Host')!r}"
                )
            work()
            return
        except ConnectionError:  # the page went away: nobody to answer
            return
        except Refused as exc:
            status, error, close = exc.status, str(exc), True
        except KgrlError as exc:
            status, error, close = HTTPStatus.BAD_REQUEST, str(exc), False
        except TimeoutError:
            status, error, close = 408, f"the request's body did not arrive within {self.timeout_s:g} s", True
        except OSError as exc:
            status, error, close = _disk_error(exc), _disk_message(exc), False
        except Exception as exc:  # a bug here: the page hears of it, the server keeps serving
            print(f"kgrl record: internal error on {self.path}: {exc!r}", file=sys.stderr, flush=True)
            status, error, close = 500, f"internal error ({type(exc).__name__}): nothing was saved", False
        try:
            self._json({"error": error}, status, close)
        except OSError:
            pass

    def _get(self) -> None:
        path = self.path.split("?")[0]
        page = self.session.page
        name = page if path in ("/", "/index.html", f"/{page}") else path.lstrip("/")
        if name in PAGES and (name == page or not name.endswith(".html")):  # the session's own page
            return self._send(200, _page(name), PAGES[name])
        if path == "/api/state":
            return self._json(self.session.state())
        if path == "/api/preview.png" and hasattr(self.session, "preview"):
            return self._send(200, self.session.preview(), "image/png")
        learner = getattr(self.session, "learner", None)
        if learner is not None and path == "/api/learn":
            return self._json(learner.state())
        if learner is not None and path == "/api/learned.png":
            try:
                return self._send(200, learner.picture(), "image/png")
            except FileNotFoundError:
                raise Refused(
                    404, "no learned drawing yet: press Learn and draw it, and wait until it is done"
                ) from None
        self._json({"error": f"no such page {path}"}, HTTPStatus.NOT_FOUND)

    def _post(self) -> None:
        path = self.path.split("?")[0]
        action = self.session.actions.get(path)
        if action is None:
            raise Refused(404, f"no such action {path}")
        origin = self.headers.get("Origin")
        if origin is not None and origin.lower() != f"http://{self.headers.get('Host', '').lower()}":
            raise Refused(403, f"a request from {origin} (another site) is refused; use the page itself")
        kind = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if kind != "application/json":
            raise Refused(403, f"a POST must be Content-Type application/json, got {kind or 'none'!r}")
        line, extra = action(self._body())
        if line:
            print(f"kgrl record: {line}", flush=True)
        self._json({**self.session.state(), **extra})

    def _body(self) -> dict:
        """The request's JSON object; its size announced, bounded and all received."""
        text = self.headers.get("Content-Length")
        try:
            n = int(text) if text is not None else 0
        except ValueError:
            raise Refused(400, f"Content-Length {text!r} is not a number of bytes") from None
        if n < 0:
            raise Refused(400, f"Content-Length {n} is negative")
        if n > MAX_BODY:
            raise Refused(413, f"request of {n} bytes (at most {MAX_BODY})")
        raw = self.rfile.read(n) if n else b"{}"
        if len(raw) < n:
            raise Refused(400, f"the body ended after {len(raw)} of its {n} bytes (Content-Length)")
        try:
            body = json.loads(raw)
        except RecursionError:
            raise Refused(400, "not JSON the page sends: nested too deeply") from None
        except ValueError as exc:  # UnicodeDecodeError included
            raise Refused(400, f"not JSON: {exc}") from None
        if not isinstance(body, dict):
            raise Refused(400, f"the body must be a JSON object {{...}}, got a {type(body).__name__}")
        return body


def make_handler(session, host: str = "127.0.0.1", port: int = 0, timeout: float = REQUEST_TIMEOUT):
    """The request handler class of ``session`` served at ``host:port``."""
    return type("Handler", (RecordHandler,), {"session": session, "host": host, "port": port, "timeout_s": timeout})


def _disk_error(exc: OSError) -> int:
    """507 for a full disk or quota, 500 for another failure of the file system."""
    return 507 if exc.errno in (errno.ENOSPC, errno.EDQUOT) else 500


def _disk_message(exc: OSError) -> str:
    """The page's line for a file system error (the terminal gets one too)."""
    kept = "nothing was saved, and nothing saved before is lost"
    if _disk_error(exc) == 507:
        print(f"kgrl record: the disk is full ({exc.filename or ''})", file=sys.stderr, flush=True)
        return f"the disk is full: {kept}; free some space and draw it again"
    what = f"cannot write {exc.filename or 'the folder'} ({exc.strerror or exc})"
    print(f"kgrl record: {what}", file=sys.stderr, flush=True)
    return f"{what}: {kept}"


class RecordServer:
    """The server in a background thread: ``with RecordServer(session) as url: ...``.

    Args:
        host: the address to bind (127.0.0.1: this machine only).
        port: 0 = a free port.
        timeout: seconds a request may take to arrive (:data:`REQUEST_TIMEOUT`).
    """

    def __init__(self, session, host: str = "127.0.0.1", port: int = 0, timeout: float = REQUEST_TIMEOUT):
        cls = ThreadingHTTPServer
        if ":" in host:
            cls = type("ThreadingHTTPServer6", (ThreadingHTTPServer,), {"address_family": socket.AF_INET6})
        try:
            self.httpd = cls((host, port), BaseHTTPRequestHandler, bind_and_activate=True)
        except OSError as exc:
            raise KgrlError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        self.host, self.port = host, self.httpd.server_address[1]
        self.httpd.RequestHandlerClass = make_handler(session, host, self.port, timeout)
        self.httpd.daemon_threads = True
        self.url = f"http://{host if ':' not in host else f'[{host}]'}:{self.port}/"
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, kwargs={"poll_interval": 0.1}, name="kgrl record", daemon=True
        )

    def __enter__(self) -> str:
        self.thread.start()
        return self.url

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


__all__ = ["RecordServer", "RecordHandler", "make_handler", "host_ok", "own_hosts", "MAX_BODY", "REQUEST_TIMEOUT"]
