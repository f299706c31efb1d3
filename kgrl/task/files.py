"""Trajectory files — demonstrations and standard trajectories alike — validated at the boundary.

File format (documented for users bringing their own demonstrations):

* **CSV** — one trajectory per file: a header line ``x,y`` then one point per line, canvas
  units (x right, y up), drawing order. Further named columns may follow x and y — ``kgrl
  record`` writes ``x,y,t,pressure`` (seconds from the stroke's first point, pen pressure
  0..1) — and are ignored by learning. Lines starting with ``#`` are comments.
* **NPZ** — one or several trajectories: each array of shape ``(n, 2)`` is one trajectory,
  read in sorted key order (``save_demos`` writes ``demo_000``, ``demo_001``, ...).
* A **directory** holds either ``demos.npz`` (read if present) or ``*.csv`` files (sorted).

Every trajectory must have at least 2 points, finite values and lie on the canvas.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from kgrl.errors import DemoFileError
from kgrl.task.canvas import TaskConfig


def validate_trajectory(
    points, source: str, config: TaskConfig = TaskConfig(), lines: np.ndarray | None = None
) -> np.ndarray:
    """Check one trajectory and return it as float64 ``(n, 2)``.

    Args:
        source: names the trajectory in errors (a file, or ``file[key]``).
        lines: the file line number of each point (CSV), so errors point at the line; else
            errors name the 0-based row.
    """
    where = (lambda i: f"line {int(lines[i])}") if lines is not None else (lambda i: f"row {i}")
    if np.iscomplexobj(points):
        raise DemoFileError(f"{source}: complex values; a trajectory is real x, y in canvas units")
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DemoFileError(f"{source}: not numeric ({exc})") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise DemoFileError(f"{source}: expected shape (n, 2) with columns x, y; got shape {pts.shape}")
    if len(pts) < 2:
        raise DemoFileError(f"{source}: expected at least 2 points, got {len(pts)}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise DemoFileError(
            f"{source}: {bad.sum()} point(s) are NaN or infinite (first at {where(int(np.argmax(bad)))})"
        )
    out = (pts[:, 0] < 0) | (pts[:, 0] > config.width) | (pts[:, 1] < 0) | (pts[:, 1] > config.height)
    if out.any():
        i = int(np.argmax(out))
        raise DemoFileError(
            f"{source}: {out.sum()} point(s) outside the canvas "
            f"[0, {config.width:g}] x [0, {config.height:g}], first at {where(i)}: "
            f"({pts[i, 0]:g}, {pts[i, 1]:g})"
        )
    if np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() <= 0:
        raise DemoFileError(
            f"{source}: all {len(pts)} points are the same ({pts[0, 0]:g}, "
            f"{pts[0, 1]:g}): a trajectory needs a length > 0"
        )
    return pts


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(n, 2)`` and the file line number (1-based) of each."""
    raw = path.read_bytes()
    if b"\0" in raw[:4096]:
        raise DemoFileError(
            f"{path}: a binary file, not CSV text (expected a header 'x,y' and one 'x,y' point per line)"
        )
    try:
        text = raw.decode("utf-8-sig")  # a UTF-8 byte-order mark (Excel) is accepted
    except UnicodeDecodeError as exc:
        raise DemoFileError(
            f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); save it as UTF-8 CSV"
        ) from None
    rows = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise DemoFileError(f"{path}: empty file (expected a header 'x,y' and points)")
    head_line, head = rows[0]
    names = [h.strip().lower() for h in head.split(",")]
    if names[:2] != ["x", "y"] or not all(names[2:]):
        raise DemoFileError(
            f"{path}, line {head_line}: expected the header 'x,y' (further named "
            f"columns such as t,pressure are allowed), got {head!r}"
        )
    if len(rows) == 1:
        raise DemoFileError(f"{path}: expected at least 2 points, got 0")
    data = np.empty((len(rows) - 1, 2))
    for k, (line, text_) in enumerate(rows[1:]):
        parts = text_.split(",")
        try:
            if len(parts) != len(names):
                raise ValueError
            data[k] = float(parts[0]), float(parts[1])
        except ValueError:
            want = "two numbers" if len(names) == 2 else f"{len(names)} numbers"
            raise DemoFileError(
                f"{path}, line {line}: expected {want} '{','.join(names)}', got {text_.strip()!r}"
            ) from None
    return data, np.array([line for line, _ in rows[1:]])


def _csv_trajectory(path: Path, config: TaskConfig) -> np.ndarray:
    data, lines = _read_csv(path)
    return validate_trajectory(data, str(path), config, lines)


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
        if path.is_symlink():
            raise DemoFileError(f"{path}: a symbolic link that leads nowhere (missing target, or a loop)")
        raise DemoFileError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "demos.npz").exists():
            return load_demos(path / "demos.npz", config)
        files = sorted(path.glob("*.csv"))
        if not files:
            raise DemoFileError(f"{path}: directory holds neither demos.npz nor *.csv files")
        return [_csv_trajectory(f, config) for f in files]
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return [_csv_trajectory(path, config)]
    if suffix == ".npz":
        if path.stat().st_size == 0:
            raise DemoFileError(f"{path}: empty file")
        from kgrl.io import npz_problem

        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in sorted(data.files)}
        except Exception as exc:  # BadZipFile, EOFError, zlib.error, ValueError, OSError, ...
            raise DemoFileError(f"{path}: {npz_problem(path, exc)}") from None
        if not arrays:
            raise DemoFileError(f"{path}: NPZ holds no arrays")
        return [validate_trajectory(v, f"{path}[{k}]", config) for k, v in arrays.items()]
    raise DemoFileError(f"{path}: unknown extension {suffix!r}, expected .csv or .npz")


def demo_sources(path: str | Path) -> list[str]:
    """The name of each trajectory :func:`load_demos` reads from ``path``, in its order
    (``file.csv`` or ``file.npz[key]``), for messages about single demonstrations."""
    path = Path(path)
    if path.is_dir():
        if (path / "demos.npz").exists():
            return demo_sources(path / "demos.npz")
        return [str(f) for f in sorted(path.glob("*.csv"))]
    if path.suffix.lower() == ".npz":
        with np.load(path, allow_pickle=False) as data:
            return [f"{path}[{k}]" for k in sorted(data.files)]
    return [str(path)]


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


__all__ = ["validate_trajectory", "load_trajectory_file", "load_demos", "save_demos", "demo_sources"]
