"""Matplotlib figures in the style of the paper's Figures 3–10 (saved as PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from kgrl.io import atomic_savefig
from kgrl.task import Task
from kgrl.task.render import reward_image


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


def plot_paths(
    task: Task,
    paths: np.ndarray,
    path: str | Path,
    title: str = "",
    highlight: np.ndarray | None = None,
    max_paths: int = 600,
) -> Path:
    """Trajectory set (Figures 7–8): ``paths (n, T, 2)`` in thin lines, one highlighted."""
    fig, ax = plt.subplots(figsize=(7, 6))
    plot_paths_on(task, ax, paths, title, highlight, max_paths)
    return atomic_savefig(path, fig)


def plot_paths_on(
    task: Task, ax, paths: np.ndarray, title: str = "", highlight: np.ndarray | None = None, max_paths: int = 600
) -> None:
    from matplotlib.collections import LineCollection

    canvas_axes(task, ax, title)
    # one collection for all paths: ~50x faster to draw than a Line2D each
    ax.add_collection(LineCollection(np.asarray(paths[:max_paths]), colors="tab:blue", linewidths=0.3, alpha=0.35))
    if highlight is not None:
        ax.plot(highlight[:, 0], highlight[:, 1], color="tab:red", lw=1.4)
        ax.plot(*highlight[0], "o", color="tab:red", ms=4)


INK_COLOURS = ("tab:blue", "tab:orange", "tab:red")
"""A drawing's ink on the stroke (within the line's half-width), beside it (within the near
band) and stray (farther): the second and third colours show what else the pen drew."""


def plot_ink_on(task: Task, ax, drawn: np.ndarray, lw: float = 0.9) -> None:
    """``drawn (n, 2)`` coloured by its distance to the stroke (:data:`INK_COLOURS`;
    evaluation figures read the standard, as coverage does)."""
    from matplotlib.collections import LineCollection

    from kgrl.task.line import resample

    p = resample(drawn, 1.0)
    if len(p) < 2:
        return
    seg = np.stack([p[:-1], p[1:]], axis=1)
    d = task.standard.distance((p[:-1] + p[1:]) / 2)
    band = np.digitize(d, [task.config.line_halfwidth, task.config.near_halfwidth])
    ax.add_collection(LineCollection(seg, colors=[INK_COLOURS[b] for b in band], linewidths=lw))


def plot_quiver(
    task: Task, points: np.ndarray, actions: np.ndarray, path: str | Path, title: str = "", color=None
) -> Path:
    """Policy sampling (Figures 5, 10): an arrow per sample point."""
    fig, ax = plt.subplots(figsize=(8, 6.7))
    canvas_axes(task, ax, title)
    n = np.linalg.norm(actions, axis=1, keepdims=True)
    unit = actions / np.maximum(n, 1e-9)
    ax.quiver(
        points[:, 0],
        points[:, 1],
        unit[:, 0],
        unit[:, 1],
        color=color if color is not None else "tab:blue",
        angles="xy",
        scale_units="xy",
        scale=1 / 7.0,
        width=0.0018,
        headwidth=4,
    )
    return atomic_savefig(path, fig)


def plot_density(task: Task, density: np.ndarray, area: float, points: np.ndarray, path: str | Path) -> Path:
    """Figure 4: demonstration points per area, with the sampled states."""
    cfg = task.config
    fig, ax = plt.subplots(figsize=(8, 6.7))
    im = ax.imshow(
        density, origin="lower", cmap="Greys", extent=(0, density.shape[1] * area, 0, density.shape[0] * area), vmin=0
    )
    fig.colorbar(im, ax=ax, shrink=0.7, label="demonstration points per area")
    ax.plot(points[:, 0], points[:, 1], ".", color="tab:orange", ms=2.2, label=f"{len(points)} sample points")
    ax.set_xlim(0, cfg.width)
    ax.set_ylim(0, cfg.height)
    ax.set_aspect("equal")
    ax.legend(loc="lower left", fontsize=7)
    ax.set_title(f"demonstration density per {area:g}x{area:g} area and sampled states", fontsize=9)
    return atomic_savefig(path, fig)


def plot_stages(task: Task, knowledge, path: str | Path, grid: float = 5.0) -> Path:
    """Figure 6: the time stage of every point of the canvas (shaded lighter far from the
    demonstrations), the ProMP mean and the stage boundaries."""
    cfg = task.config
    xs = np.arange(grid / 2, cfg.width, grid)
    ys = np.arange(grid / 2, cfg.height, grid)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    st = knowledge.stage_of(pts).reshape(gx.shape)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(knowledge.aligned.reshape(-1, 2)).query(pts)
    shade = np.clip(1.0 - dist.reshape(gx.shape) / 150.0, 0.25, 1.0)
    rgba = plt.get_cmap("hsv")(st / max(knowledge.stages.n, 1))
    rgba[..., :3] = 1 - (1 - rgba[..., :3]) * shade[..., None]
    fig, ax = plt.subplots(figsize=(8, 6.7))
    ax.imshow(rgba, origin="lower", extent=(0, cfg.width, 0, cfg.height), interpolation="nearest")
    m = knowledge.stages.mean_traj
    ax.plot(m[:, 0], m[:, 1], color="k", lw=1.2, label="ProMP mean")
    b = m[knowledge.stages.t_start]
    ax.plot(b[:, 0], b[:, 1], "o", color="k", ms=3, label=f"{knowledge.stages.n} stage starts")
    ax.set_xlim(0, cfg.width)
    ax.set_ylim(0, cfg.height)
    ax.set_aspect("equal")
    ax.legend(loc="lower left", fontsize=7)
    ax.set_title(f"time stages (rule: {knowledge.config.stage_rule}); lighter = far from demos", fontsize=9)
    return atomic_savefig(path, fig)


def plot_records(task: Task, run_dir: Path, records: dict, title: str, path: str | Path) -> Path | None:
    """Figure 7: the 600 evaluation trajectories at each recorded iteration."""
    from kgrl.io import load_npz

    its = sorted(int(k) for k in records)
    if not its:
        return None
    fig, axes = plt.subplots(1, len(its), figsize=(4.2 * len(its), 3.8), squeeze=False)
    for ax, it in zip(axes[0], its):
        d = load_npz(Path(run_dir) / "records" / f"iter_{it:03d}.npz")
        r = records[str(it)]
        plot_paths_on(
            task,
            ax,
            d["paths"],
            f"iteration {it}: mean {r['mean_return']:.0f}, cov {r['coverage']:.2f}",
            d["start_path"],
        )
    fig.suptitle(title, fontsize=10)
    return atomic_savefig(path, fig)


def plot_bc(task: Task, bc_paths: dict, bc_metrics: dict, path: str | Path, method: str) -> Path:
    """Figure 8: trajectories of each cloned network, and its drawing from its learned pen-down
    point to its learned stop coloured by distance to the stroke (:func:`plot_ink_on`)."""
    fig, axes = plt.subplots(1, len(bc_paths), figsize=(4.6 * len(bc_paths), 4.2), squeeze=False)
    for ax, (style, (paths, _, drawn)) in zip(axes[0], bc_paths.items()):
        m = bc_metrics[style]
        d = m["drawn"]
        whole = ("closed" if task.standard.closed else "no gap") if d["closed"] else ""
        plot_paths_on(
            task,
            ax,
            paths,
            f"BC {style} ({m['fit']['params']} weights): mean {m['mean_return']:.0f}\n"
            f"drawn: cov {d['coverage']:.2f}{', ' + whole if whole else ''}, precision {d['precision']:.3f}, "
            f"stray {d['stray_length']:.0f}",
        )
        plot_ink_on(task, ax, drawn, lw=1.4)
        ax.plot(*drawn[0], "o", color="tab:green", ms=4)
    fig.suptitle(f"{method}: behaviour-cloned policies", fontsize=10)
    return atomic_savefig(path, fig)


def plot_shapes(path: str | Path, names=None) -> Path:
    """Contact sheet of the shape suite: each stroke on its canvas, start dot, direction arrow."""
    from kgrl.task import Task
    from kgrl.task.shapes import SHAPES, standard

    names = list(names or SHAPES)
    cols = 4
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.9 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, name in zip(axes.ravel(), names):
        std = standard(name)
        task = Task(standard=std)
        canvas_axes(task, ax, f"{name} ({'closed' if std.closed else 'open'}, {std.length():.0f} units)")
        p = std.polyline()
        ax.plot(p[:, 0], p[:, 1], color="k", lw=1.0)
        ax.plot(*p[0], "o", color="tab:green", ms=5)
        k = min(12, len(p) - 1)
        ax.annotate("", xy=p[k], xytext=p[0], arrowprops=dict(arrowstyle="->", color="tab:green"))
        ax.set_axis_on()
    return atomic_savefig(path, fig)


def plot_drawings(panels: list[tuple[str, Task, np.ndarray]], path: str | Path) -> Path:
    """Contact sheet of drawings: per panel ``(title, task, path (n, 2))``, the stroke (black),
    the drawing coloured by its distance to the stroke (:func:`plot_ink_on`: blue on it,
    orange beside it, red stray; pen-down point green) and the stroke's undrawn coverage
    points (red crosses)."""
    from kgrl.task.scoring import polyline_drawn

    cols = 4
    rows = max(1, int(np.ceil(len(panels) / cols)))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, (title, task, drawn) in zip(axes.ravel(), panels):
        canvas_axes(task, ax, title, reward=False)
        ax.set_axis_on()
        p = task.standard.polyline()
        ax.plot(p[:, 0], p[:, 1], color="k", lw=0.8)
        missed = ~polyline_drawn(task, drawn)
        plot_ink_on(task, ax, drawn, lw=0.8)
        ax.plot(*drawn[0], "o", color="tab:green", ms=4)
        cp = task.coverage_points
        ax.plot(cp[missed, 0], cp[missed, 1], "x", color="tab:red", ms=3)
        lo = np.minimum(p.min(0), drawn.min(0)) - 15
        hi = np.maximum(p.max(0), drawn.max(0)) + 15
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    return atomic_savefig(path, fig)


def plot_reward_curve(
    history: list[dict], knowledge_only: float, reference: float, path: str | Path, method: str
) -> Path:
    """Figure 9: mean return per iteration; dashed: knowledge only (experiment 5)."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    points = [(h["iteration"], h["mean_return"]) for h in history if h.get("mean_return") is not None]
    if points:
        it, ret = zip(*points)
        ax.plot(it, ret, color="tab:blue", marker="." if len(points) < len(history) else None, label=method)
    ax.axhline(knowledge_only, color="tab:orange", ls="--", label="knowledge only (exp. 5)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean return (600 starts x 200 steps)")
    ax.set_title(f"reward curve (tracing the standard trajectory: {reference:.0f})", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return atomic_savefig(path, fig)


__all__ = [
    "canvas_axes",
    "plot_demos",
    "plot_paths",
    "plot_paths_on",
    "plot_quiver",
    "plot_density",
    "plot_stages",
    "plot_records",
    "plot_bc",
    "plot_reward_curve",
    "plot_shapes",
]
