r"""The recording folder's file discipline: one lock, numbers never reused, nothing overwritten.

Several ``kgrl record`` processes (a second page with ``--append``) and several requests of
one server may write one folder at once. Every change goes through :class:`FolderLock`, an
``fcntl.flock`` on ``.record.lock`` in the folder (held by an open file, so a killed
process releases it) together with a lock of this process's threads. Under it:

* a new file is written by :func:`write_new`: to a temporary file, ``fsync``-ed, then
  *linked* to its name — ``os.link`` fails if the name exists, so a file is never
  overwritten, not even by another program;
* a number (``demo_XXX``, ``take_XXX``) is :func:`next_number`: one past every number the
  folder has ever used — in the folder, in ``discarded/``, ``rejected/`` — and past the
  counter kept in ``record.json``, so a number taken back is never given again;
* a file taken back is moved by :func:`move_aside` into a folder where it never replaces a
  file of the same name (a suffix ``-1``, ``-2``, ... is added when one is there already,
  e.g. from a folder recorded before numbers were kept);
* ``record.json`` is read, changed and written back in one hold of the lock
  (:func:`update_json`), so two processes add to it instead of replacing each other's.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

from kgrl.io import atomic_write_json, read_json, temporary_beside

LOCK_FILE = ".record.lock"
"""The lock file in a recording folder (empty; its ``flock`` is the lock)."""


class _Held:
    """One folder's lock in this process: the threads' lock and the ``flock``-ed file."""

    def __init__(self):
        self.rlock = threading.RLock()
        self.depth = 0
        self.fd: int | None = None


_HELD: dict[str, _Held] = {}
_HELD_LOCK = threading.Lock()


class FolderLock:
    """``with FolderLock(folder): ...`` — this process's threads and every other process that
    uses the folder wait for each other. Re-entrant within one thread (every FolderLock of one
    folder shares its hold)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        key = str(self.folder.resolve())
        with _HELD_LOCK:
            self.held = _HELD.setdefault(key, _Held())

    def __enter__(self) -> FolderLock:
        h = self.held
        h.rlock.acquire()
        try:
            if h.depth == 0:
                fd = os.open(self.folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX)
                except BaseException:
                    os.close(fd)
                    raise
                h.fd = fd
            h.depth += 1
        except BaseException:
            h.rlock.release()
            raise
        return self

    def __exit__(self, *exc) -> None:
        h = self.held
        h.depth -= 1
        if h.depth == 0 and h.fd is not None:
            fd, h.fd = h.fd, None
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        h.rlock.release()


def write_new(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to a new file ``path`` atomically; ``FileExistsError`` if it exists.

    A reader sees no file or the whole file; an interrupted write leaves only a hidden
    temporary, removed here.
    """
    path = Path(path)
    tmp = temporary_beside(path, data)
    try:
        os.link(tmp, path)  # fails on an existing name: never overwrites
    except OSError as exc:
        if exc.errno in (errno.EEXIST, errno.ENOSPC, errno.EDQUOT):
            raise
        if path.exists():  # a file system without hard links
            raise FileExistsError(errno.EEXIST, "File exists", str(path)) from None
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def move_aside(src: str | Path, folder: str | Path) -> Path:
    """Move ``src`` into ``folder`` (made if missing), never replacing a file there: the name
    gets ``-1``, ``-2``, ... before its suffix if taken. Returns the new path."""
    src, folder = Path(src), Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(10_000):
        dst = folder / (src.name if k == 0 else f"{src.stem}-{k}{src.suffix}")
        if dst.exists():
            continue
        try:
            os.link(src, dst)
        except FileExistsError:
            continue
        except OSError:  # no hard links here: the lock makes check-then-rename safe
            if dst.exists():
                continue
            os.replace(src, dst)
            return dst
        os.unlink(src)
        return dst
    raise FileExistsError(errno.EEXIST, "no free name", str(folder / src.name))


def numbers(paths: Iterable[Path], prefix: str) -> list[int]:
    """The numbers ``N`` of names ``{prefix}_N`` (any suffix, ``-k`` copies included)."""
    pat = re.compile(rf"^{re.escape(prefix)}_(\d+)(?:-\d+)?$")
    return [int(m.group(1)) for p in paths if (m := pat.match(Path(p).stem))]


def next_number(folders: Iterable[Path], prefix: str, counter: int = 0) -> int:
    """One past every ``{prefix}_N`` in ``folders`` (missing ones skipped) and at least
    ``counter`` (``record.json``'s count of numbers given)."""
    used = [n for f in folders if Path(f).is_dir() for n in numbers(Path(f).iterdir(), prefix)]
    return max([counter, *(n + 1 for n in used)])


def update_json(path: str | Path, change: Callable[[dict], None]) -> dict:
    """Read ``path`` (``{}`` if missing), apply ``change`` to it, write it back atomically.
    Call under the folder's lock."""
    path = Path(path)
    meta = read_json(path) if path.exists() else {}
    change(meta)
    atomic_write_json(path, meta)
    return meta


class Created:
    """Files written by one change, removed again if the change fails part way (a full
    disk between a take's files): ``with Created() as new: new.add(write_new(...))``."""

    def __init__(self):
        self.paths: list[Path] = []

    def add(self, path: Path) -> Path:
        self.paths.append(Path(path))
        return path

    def __enter__(self) -> Created:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:
            for p in reversed(self.paths):
                try:
                    p.unlink()
                except OSError:
                    pass


__all__ = ["FolderLock", "write_new", "move_aside", "next_number", "numbers", "update_json", "Created", "LOCK_FILE"]
