"""A stroke as the page sends it, checked: ``[[x, y, t, pressure], ...]``.

x, y in canvas units (x right, y up), t in seconds, pressure 0..1 (0.5 for a mouse button).
Every check raises a :class:`~kgrl.errors.ConfigError` whose message the page shows as it is.
"""

from __future__ import annotations

import numpy as np

from kgrl.errors import ConfigError

DEVICES = ("mouse", "pen", "touch")
"""Pointer kinds the page reports (``PointerEvent.pointerType``)."""
MAX_POINTS = 20_000
"""Most points of one stroke: 80 s of pen events at 240 Hz, longer than any stroke drawn by
hand. Bounds the work of one request (the files, the comparisons) and its memory."""


def parse_points(pts, config, what: str = "a stroke", min_points: int = 1) -> np.ndarray:
    """``(n, 4)`` float64 points from the page's list, checked and tidied: x, y clipped to the
    canvas ``config`` (``width``, ``height``), pressure clipped to 0..1, t as sent.

    Raises:
        ConfigError: not a list of ``[x, y, t, pressure]`` numbers, fewer than ``min_points``
            or more than :data:`MAX_POINTS` points, NaN or infinite values, times that go back.
    """
    if not isinstance(pts, list):
        raise ConfigError(f"{what} is a list of [x, y, t, pressure] numbers, got {type(pts).__name__}")
    if len(pts) > MAX_POINTS:
        raise ConfigError(
            f"{what} of {len(pts)} points, more than {MAX_POINTS} (80 s of pen events): lift the pen between strokes"
        )
    try:
        a = np.asarray(pts, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} is a list of [x, y, t, pressure] numbers") from None
    if a.ndim != 2 or a.shape[1] != 4:
        raise ConfigError(f"{what} is a list of [x, y, t, pressure], got shape {a.shape}")
    if len(a) < min_points:
        raise ConfigError(f"{what} of {len(a)} point(s) is too short: draw at least {min_points} points")
    if not np.isfinite(a).all():
        raise ConfigError(f"{what} has NaN or infinite values")
    if np.any(np.diff(a[:, 2]) < 0):
        raise ConfigError(f"{what}'s time stamps go backwards")
    a[:, 0] = np.clip(a[:, 0], 0.0, config.width)
    a[:, 1] = np.clip(a[:, 1], 0.0, config.height)
    a[:, 3] = np.clip(a[:, 3], 0.0, 1.0)
    return a


def stroke_list(body, what: str, most: int, too_many: str) -> list:
    """The ``"strokes"`` list of a posted drawing ``{"strokes": [...]}`` (``what``: a template,
    a demonstration), refused in one line if it is not one, empty, or longer than ``most``
    (``too_many``: what to say then, after the count)."""
    if not isinstance(body, dict):
        raise ConfigError(f"a {what} is a JSON object {{'strokes': [...]}}, got {type(body).__name__}")
    strokes = body.get("strokes")
    if not isinstance(strokes, list) or not strokes:
        raise ConfigError(f"a {what} of 0 strokes: draw the drawing, lifting the pen between its strokes")
    if len(strokes) > most:
        raise ConfigError(f"a {what} of {len(strokes)} strokes, more than {most} {too_many}")
    return strokes


def device(body: dict) -> str:
    """The pointer kind the page reported, ``mouse`` when unknown."""
    d = str(body.get("device", "mouse"))
    return d if d in DEVICES else "mouse"


def rate_hz(points: np.ndarray) -> float:
    """Median sampling rate of the pointer events ``(n, 4)``, Hz (0 for fewer than 2)."""
    dt = np.diff(points[:, 2])
    dt = dt[dt > 0]
    return float(1.0 / np.median(dt)) if len(dt) else 0.0


def csv_bytes(points: np.ndarray) -> bytes:
    """The demonstration file: header ``x,y,t,pressure``, t from the stroke's first point."""
    p = np.array(points, dtype=np.float64)
    p[:, 2] -= p[0, 2]
    lines = ["x,y,t,pressure"] + [f"{x:.3f},{y:.3f},{t:.4f},{q:.3f}" for x, y, t, q in p]
    return ("\n".join(lines) + "\n").encode()


def decimate(points: np.ndarray, most: int) -> list:
    """At most about ``most`` of ``points``' rows (every k-th), as a list for the page."""
    p = np.asarray(points)
    return p[:: max(len(p) // most, 1)].round(1).tolist()


__all__ = ["DEVICES", "MAX_POINTS", "parse_points", "stroke_list", "device", "rate_hz", "csv_bytes", "decimate"]
