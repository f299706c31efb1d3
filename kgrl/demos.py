"""Human-like demonstrations: a seeded generator, and CSV/NPZ files validated at the boundary.

File format (documented for users bringing their own demonstrations):

* **CSV** — one trajectory per file: a header line ``x,y`` then one point per line, canvas
  units, drawing order. Lines starting with ``#`` are comments.
* **NPZ** — one or several trajectories: each array of shape ``(n, 2)`` is one trajectory,
  read in sorted key order (``save_demos`` writes ``demo_000``, ``demo_001``, ...).
* A **directory** holds either ``demos.npz`` (read if present) or ``*.csv`` files (sorted).

Every trajectory must have at least 2 points, finite values and lie on the canvas.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, DemoFileError
from kgrl.task import StandardTrajectory, Task, TaskConfig


@dataclass(frozen=True)
class DemoConfig:
    """How the synthetic human demonstrations deviate from the standard trajectory."""

    n_demos: int = 10
    """Number of demonstrations."""
    min_points: int = 300
    """Shortest demonstration, in points."""
    max_points: int = 480
    """Longest demonstration, in points."""
    offset: float = 6.0
    """Systematic offset along the stroke's right-hand normal (outward for a counter-clockwise
    closed stroke), in units: puts the demonstrations' mean in the near band, off the line."""
    deviation: float = 2.0
    """Amplitude (units) of each demonstrator's smooth personal deviation (3 harmonics)."""
    speed_variation: float = 0.5
    """Amplitude in [0, 1) of the speed modulation along the stroke (0 = constant speed)."""
    tremor: float = 0.25
    """Standard deviation (units) of the lightly smoothed hand tremor."""
    seed: int = 0
    """Seed of every random draw of the generator."""

    def __post_init__(self) -> None:
        if self.n_demos < 1:
            raise ConfigError(f"n_demos must be >= 1, got {self.n_demos}")
        if not 2 <= self.min_points <= self.max_points:
            raise ConfigError(f"need 2 <= min_points <= max_points, got "
                              f"{self.min_points}, {self.max_points}")
        if not 0 <= self.speed_variation < 1:
            raise ConfigError(f"speed_variation must be in [0, 1), got {self.speed_variation}")


def generate_demos(standard: StandardTrajectory, config: DemoConfig = DemoConfig(),
                   task_config: TaskConfig = TaskConfig()) -> list[np.ndarray]:
    r"""Seeded human-like demonstrations of ``standard``.

    Demonstration :math:`i` with :math:`n_i` points follows the stroke's arc length
    :math:`s = L\,w_i(u)`, :math:`u \in [0, 1]`, with the monotone speed profile
    :math:`w(u) = u + a\,(\sin(2\pi f u + \phi) - \sin\phi)/(2\pi f)` (:math:`a` <
    ``speed_variation``), and is displaced along the right-hand normal by
    ``offset`` + a smooth deviation + tremor.

    Returns:
        list of ``(n_i, 2)`` arrays, clipped to the canvas.
    """
    rng = np.random.default_rng(config.seed)
    poly = standard.polyline()
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    length = s_knots[-1]
    demos = []
    for _ in range(config.n_demos):
        n = int(rng.integers(config.min_points, config.max_points + 1))
        u = np.linspace(0.0, 1.0, n)
        f = int(rng.integers(1, 4))
        a = rng.uniform(0.3, 1.0) * config.speed_variation
        phi = rng.uniform(0, 2 * np.pi)
        w = u + a * (np.sin(2 * np.pi * f * u + phi) - np.sin(phi)) / (2 * np.pi * f)
        s = length * w
        x = np.interp(s, s_knots, poly[:, 0])
        y = np.interp(s, s_knots, poly[:, 1])
        # tangent from the polyline segments, right-hand normal (tx, ty) -> (ty, -tx)
        k = np.clip(np.searchsorted(s_knots, s, side="right") - 1, 0, len(seg) - 1)
        tang = (poly[k + 1] - poly[k]) / np.maximum(seg[k], 1e-12)[:, None]
        normal = np.stack([tang[:, 1], -tang[:, 0]], axis=1)
        harmonics = np.arange(1, 4)
        amp = rng.normal(0.0, config.deviation / harmonics)
        ph = rng.uniform(0, 2 * np.pi, 3)
        dev = (amp * np.sin(2 * np.pi * harmonics * (s / length)[:, None] + ph)).sum(axis=1)
        pts = np.stack([x, y], axis=1) + normal * (config.offset + dev)[:, None]
        noise = rng.normal(0.0, config.tremor, (n + 4, 2))
        pts += np.stack([np.convolve(noise[:, j], np.ones(5) / np.sqrt(5), "valid")
                         for j in range(2)], axis=1)
        demos.append(np.clip(pts, 0.0, [task_config.width, task_config.height]))
    return demos


def validate_trajectory(points, source: str, config: TaskConfig = TaskConfig()) -> np.ndarray:
    """Check one trajectory and return it as float64 ``(n, 2)``; ``source`` names it in errors."""
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DemoFileError(f"{source}: not numeric ({exc})") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise DemoFileError(f"{source}: expected shape (n, 2) with columns x, y; "
                            f"got shape {pts.shape}")
    if len(pts) < 2:
        raise DemoFileError(f"{source}: expected at least 2 points, got {len(pts)}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise DemoFileError(f"{source}: {bad.sum()} point(s) are NaN or infinite "
                            f"(first at row {int(np.argmax(bad))})")
    out = (pts[:, 0] < 0) | (pts[:, 0] > config.width) | (pts[:, 1] < 0) | (pts[:, 1] > config.height)
    if out.any():
        i = int(np.argmax(out))
        raise DemoFileError(f"{source}: {out.sum()} point(s) outside the canvas "
                            f"[0, {config.width}] x [0, {config.height}], first at row {i}: "
                            f"({pts[i, 0]:g}, {pts[i, 1]:g})")
    return pts


def _read_csv(path: Path) -> np.ndarray:
    text = path.read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise DemoFileError(f"{path}: empty file (expected a header 'x,y' and points)")
    header = [h.strip().lower() for h in lines[0].split(",")]
    if header != ["x", "y"]:
        raise DemoFileError(f"{path}: expected header 'x,y', got {lines[0]!r}")
    if len(lines) == 1:
        raise DemoFileError(f"{path}: expected at least 2 points, got 0")
    try:
        data = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)
    except ValueError as exc:
        raise DemoFileError(f"{path}: cannot parse points as two numbers per line ({exc})") from None
    return data


def load_trajectory_file(path: str | Path, config: TaskConfig = TaskConfig()) -> np.ndarray:
    """One trajectory from a CSV file, or from an NPZ file holding exactly one array."""
    trajs = load_demos(path, config)
    if len(trajs) != 1:
        raise DemoFileError(f"{path}: expected one trajectory, found {len(trajs)}")
    return trajs[0]


def load_demos(path: str | Path, config: TaskConfig = TaskConfig()) -> list[np.ndarray]:
    """Demonstrations from a CSV file, an NPZ file or a directory (see module doc)."""
    path = Path(path)
    if not path.exists():
        raise DemoFileError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "demos.npz").exists():
            return load_demos(path / "demos.npz", config)
        files = sorted(path.glob("*.csv"))
        if not files:
            raise DemoFileError(f"{path}: directory holds neither demos.npz nor *.csv files")
        return [validate_trajectory(_read_csv(f), str(f), config) for f in files]
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return [validate_trajectory(_read_csv(path), str(path), config)]
    if suffix == ".npz":
        if path.stat().st_size == 0:
            raise DemoFileError(f"{path}: empty file")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in sorted(data.files)}
        except (ValueError, OSError) as exc:
            raise DemoFileError(f"{path}: not a readable NPZ of numeric arrays ({exc})") from None
        if not arrays:
            raise DemoFileError(f"{path}: NPZ holds no arrays")
        return [validate_trajectory(v, f"{path}[{k}]", config) for k, v in arrays.items()]
    raise DemoFileError(f"{path}: unknown extension {suffix!r}, expected .csv or .npz")


def save_demos(demos: list[np.ndarray], out_dir: str | Path) -> list[Path]:
    """Write ``demos.npz`` and ``demo_XXX.csv`` files into ``out_dir``; returns the paths."""
    from kgrl.io import atomic_write_bytes, atomic_write_npz

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [atomic_write_npz(out / "demos.npz", {f"demo_{i:03d}": d for i, d in enumerate(demos)})]
    for i, d in enumerate(demos):
        buf = io.StringIO()
        buf.write("x,y\n")
        np.savetxt(buf, d, delimiter=",", fmt="%.6f")
        written.append(atomic_write_bytes(out / f"demo_{i:03d}.csv", buf.getvalue().encode()))
    return written


def demo_stats(task: Task, demos: list[np.ndarray]) -> dict:
    """Return and coverage of each demonstration drawn once as a polyline."""
    from kgrl.scoring import polyline_coverage, polyline_return

    rets = [polyline_return(task, d) for d in demos]
    covs = [polyline_coverage(task, d) for d in demos]
    mean_off = [float(np.mean(task.standard.distance(d))) for d in demos]
    return {"returns": rets, "mean_return": float(np.mean(rets)),
            "coverage": covs, "mean_coverage": float(np.mean(covs)),
            "mean_distance_to_line": float(np.mean(mean_off)),
            "lengths": [int(len(d)) for d in demos]}


__all__ = ["DemoConfig", "generate_demos", "load_demos", "save_demos", "validate_trajectory",
           "load_trajectory_file", "demo_stats"]
