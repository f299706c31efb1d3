"""Atomic file writes: write to a temporary file in the same folder, then ``os.replace``.

An interrupted run never leaves a half-written result behind.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def temporary_beside(path: Path, data: bytes, durable: bool = True) -> str:
    """``data`` written to a hidden temporary file in ``path``'s folder (made if missing),
    with the usual file mode; its name. Removed again if the write fails. ``durable``:
    ``fsync`` it too."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            if durable:
                os.fsync(f.fileno())
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return tmp


def atomic_write_bytes(path: str | Path, data: bytes, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (a reader sees the old file or the new one).

    ``durable=False`` skips the ``fsync``: still atomic against an interrupted or crashed
    process, not against a power cut — for files rewritten every iteration (resume state)."""
    path = Path(path)
    tmp = temporary_beside(path, data, durable)
    try:
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def strict(obj):
    """``obj`` with every non-finite float (NaN, ±inf) replaced by None, so the JSON written
    is strict (``NaN`` is not JSON; strict readers reject it)."""
    if isinstance(obj, float | np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    return obj


def atomic_write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented, strict JSON atomically (numpy scalars and arrays allowed;
    NaN and inf become null)."""
    text = json.dumps(strict(obj), indent=2, default=_default, allow_nan=False)
    return atomic_write_bytes(path, (text + "\n").encode())


def atomic_write_npz(
    path: str | Path, arrays: dict[str, np.ndarray], compress: bool = True, durable: bool = True
) -> Path:
    """Write an NPZ atomically (``compress=False`` for files rewritten often, e.g. resume
    state: zlib dominates their cost)."""
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue(), durable)


def atomic_write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an ``(H, W, 3)`` uint8 image as PNG atomically."""
    import imageio.v3 as iio

    return atomic_write_bytes(path, iio.imwrite("<bytes>", image, extension=".png"))


def atomic_savefig(path: str | Path, fig) -> Path:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    if fig.get_layout_engine() is None:
        fig.set_layout_engine("constrained")  # bbox_inches="tight" would draw it twice
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def npz_problem(path: str | Path, exc: Exception) -> str:
    """Why ``np.load`` could not read ``path`` as an NPZ, in words: not a zip file at all
    (numpy then guesses "pickled data"), a truncated or damaged archive, or object arrays."""
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as e:
        return f"cannot read it ({e.strerror})"
    if head != b"PK\x03\x04":
        return "not an NPZ file (no zip archive header)"
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if "pickle" in text.lower() or "object" in text.lower():
        return "holds object arrays (pickled data), which kgrl never loads"
    return f"a damaged or truncated NPZ archive ({type(exc).__name__}: {text})"


def load_npz(path: str | Path, keys: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Read an NPZ with ``allow_pickle=False`` into a dict.

    Raises:
        RunFolderError: naming the file when it is missing, corrupt, holds object arrays or
            lacks one of ``keys``.
    """
    from kgrl.errors import RunFolderError

    path = Path(path)
    if not path.is_file():
        raise RunFolderError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except Exception as exc:  # ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error
        raise RunFolderError(f"{path}: {npz_problem(path, exc)}") from None
    missing = [k for k in keys if k not in out]
    if missing:
        raise RunFolderError(f"{path}: missing array(s) {missing}; it holds {sorted(out)}")
    return out


def read_json(path: str | Path, kind: type | None = dict):
    """Parse a JSON file strictly (no NaN), checking its top-level type.

    Raises:
        RunFolderError: naming the file when it is missing, not UTF-8, not JSON, or not a
            ``kind``.
    """
    from kgrl.errors import RunFolderError

    path = Path(path)
    if not path.is_file():
        raise RunFolderError(f"{path}: no such file")

    def no_nan(c):
        raise ValueError(f"{c} is not valid JSON")

    try:
        obj = json.loads(path.read_bytes().decode("utf-8"), parse_constant=no_nan)
    except UnicodeDecodeError as exc:
        raise RunFolderError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except ValueError as exc:
        raise RunFolderError(f"{path}: not valid JSON ({exc})") from None
    if kind is not None and not isinstance(obj, kind):
        raise RunFolderError(f"{path}: expected a JSON {kind.__name__}, got {type(obj).__name__}")
    return obj


__all__ = [
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_npz",
    "atomic_write_png",
    "atomic_savefig",
    "load_npz",
    "read_json",
    "strict",
    "npz_problem",
]
