"""Matplotlib figures in the style of the paper's Figures 3–10 (saved as PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from kgrl.io import atomic_savefig  # noqa: E402
from kgrl.render import reward_image  # noqa: E402
from kgrl.task import Task  # noqa: E402


def canvas_axes(task: Task, ax=None, title: str | None = None, reward: bool = True):
    """An axes showing the canvas in units (x right, y up), with the reward map behind."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 5))
    cfg = task.config
    if reward:
        ax.imshow(reward_image(task), extent=(0, cfg.width, 0, cfg.height), interpolation="nearest")
    ax.set_xlim(0, cfg.width)
    ax.set_ylim(0, cfg.height)
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=7)
    return ax


def plot_demos(task: Task, demos: list[np.ndarray], path: str | Path) -> Path:
    """Figure 3: the reward map with the demonstrations in grey and their start marked."""
    fig, ax = plt.subplots(figsize=(7, 6))
    canvas_axes(task, ax, f"{len(demos)} demonstrations over the reward map")
    for d in demos:
        ax.plot(d[:, 0], d[:, 1], color="0.45", lw=0.7, alpha=0.8)
    starts = np.array([d[0] for d in demos])
    ax.plot(starts[:, 0], starts[:, 1], "o", color="tab:blue", ms=3, label="starts")
    ax.legend(loc="lower left", fontsize=7)
    return atomic_savefig(path, fig)


def plot_paths(task: Task, paths: np.ndarray, path: str | Path, title: str = "",
               highlight: np.ndarray | None = None, max_paths: int = 600) -> Path:
    """Trajectory set (Figures 7–8): ``paths (n, T, 2)`` in thin lines, one highlighted."""
    fig, ax = plt.subplots(figsize=(7, 6))
    plot_paths_on(task, ax, paths, title, highlight, max_paths)
    return atomic_savefig(path, fig)


def plot_paths_on(task: Task, ax, paths: np.ndarray, title: str = "",
                  highlight: np.ndarray | None = None, max_paths: int = 600) -> None:
    canvas_axes(task, ax, title)
    for p in paths[:max_paths]:
        ax.plot(p[:, 0], p[:, 1], color="tab:blue", lw=0.3, alpha=0.35)
    if highlight is not None:
        ax.plot(highlight[:, 0], highlight[:, 1], color="tab:red", lw=1.4)
        ax.plot(*highlight[0], "o", color="tab:red", ms=4)


def plot_quiver(task: Task, points: np.ndarray, actions: np.ndarray, path: str | Path,
                title: str = "", color=None) -> Path:
    """Policy sampling (Figures 5, 10): an arrow per sample point."""
    fig, ax = plt.subplots(figsize=(8, 6.7))
    canvas_axes(task, ax, title)
    n = np.linalg.norm(actions, axis=1, keepdims=True)
    unit = actions / np.maximum(n, 1e-9)
    ax.quiver(points[:, 0], points[:, 1], unit[:, 0], unit[:, 1], color=color if color is not None else "tab:blue",
              angles="xy", scale_units="xy", scale=1 / 7.0, width=0.0018, headwidth=4)
    return atomic_savefig(path, fig)


__all__ = ["canvas_axes", "plot_demos", "plot_paths", "plot_paths_on", "plot_quiver"]
