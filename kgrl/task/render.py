"""Raster pictures of the canvas (numpy only, fast enough for ``env.render()``)."""

from __future__ import annotations

import numpy as np

from kgrl.task.reward import Task

BAND_COLORS = {"none": (255, 255, 255), "far": (250, 236, 160), "near": (222, 170, 40), "line": (20, 20, 20)}
PATH_COLORS = np.array(
    [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (23, 190, 207), (255, 127, 14)], dtype=np.uint8
)


def reward_image(task: Task, scale: float = 1.0) -> np.ndarray:
    """The reward map as an RGB image ``(H, W, 3)`` uint8, one pixel per ``1/scale`` units,
    row 0 at the top of the canvas (largest y)."""
    cfg = task.config
    h, w = int(round(cfg.height * scale)), int(round(cfg.width * scale))
    rows = np.minimum(((h - 1 - np.arange(h) + 0.5) / scale / cfg.cell).astype(int), cfg.ny - 1)
    cols = np.minimum(((np.arange(w) + 0.5) / scale / cfg.cell).astype(int), cfg.nx - 1)
    r = task.reward_map[rows][:, cols]
    img = np.empty((h, w, 3), np.uint8)
    img[:] = BAND_COLORS["none"]
    img[r >= cfg.r_far] = BAND_COLORS["far"]
    img[r >= cfg.r_near] = BAND_COLORS["near"]
    img[r >= cfg.r_line] = BAND_COLORS["line"]
    return img


def draw_polyline(img: np.ndarray, points: np.ndarray, color, scale: float = 1.0, width: int = 1) -> None:
    """Draw a polyline ``(n, 2)`` in canvas units onto ``img`` in place."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    n = np.maximum(np.ceil(seg * scale * 2).astype(int), 1)
    t = np.concatenate([np.linspace(0, 1, k, endpoint=False) for k in n] + [[1.0]])
    i = np.concatenate([np.full(k, j) for j, k in enumerate(n)] + [[len(seg) - 1]])
    p = pts[i] + t[:, None] * (pts[np.minimum(i + 1, len(pts) - 1)] - pts[i])
    h, w = img.shape[:2]
    x = (p[:, 0] * scale).astype(int)
    y = (h - 1 - p[:, 1] * scale).astype(int)
    for ox in range(-(width // 2), width - width // 2):
        for oy in range(-(width // 2), width - width // 2):
            img[np.clip(y + oy, 0, h - 1), np.clip(x + ox, 0, w - 1)] = color


def canvas_image(task: Task, paths=(), scale: float = 1.0, width: int = 2) -> np.ndarray:
    """Reward map with the given pen paths (each ``(n, 2)``) drawn over it."""
    img = reward_image(task, scale)
    for k, p in enumerate(paths):
        draw_polyline(img, p, PATH_COLORS[k % len(PATH_COLORS)], scale, width)
    return img
