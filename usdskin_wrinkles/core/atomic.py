"""Atomic file writes (docs/architecture.md: "Writes are atomic").

One helper for every file the package writes (textures, layers): the content goes to a
temporary file in the destination folder, gets the ordinary permissions of a new file
(``0o666 & ~umask``, not ``mkstemp``'s ``0o600``) and is moved into place with
``os.replace``, so a reader never sees a half-written file and an interrupted write
leaves nothing behind. The file is fsynced before the rename and the folder after it,
so a crash or power loss never leaves a renamed but empty file (issue 11, item 2).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from usdskin_wrinkles.core.signals import signals_deferred

__all__ = ["atomic_path", "new_file_mode", "fsync_file", "fsync_dir", "temp_pattern",
           "sweep_temporaries"]


def _read_umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


#: the process umask when the package was imported (reading it means setting it, which
#: is not thread-safe, so it is read once)
_UMASK = _read_umask()


def new_file_mode() -> int:
    """Permission bits of a newly created file: ``0o666 & ~umask`` (0o644 for 022)."""
    return 0o666 & ~_UMASK


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a written file's data to the disk (``fsync``)."""
    fd = os.open(os.fspath(path), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (a rename) to the disk; a no-op where folders cannot
    be opened."""
    try:
        fd = os.open(os.fspath(folder) or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def temp_pattern(dest: str | os.PathLike) -> str:
    """The glob pattern of :func:`atomic_path`'s temporary files for ``dest``."""
    p = Path(dest)
    return f".{p.stem}.*{p.suffix}"


def sweep_temporaries(dests: Iterable[str | os.PathLike]) -> int:
    """Remove the temporary files :func:`atomic_path` left beside any of ``dests`` (a
    writer killed mid-write: ``.<stem>.XXXXXXXX<suffix>``); every folder is listed once.
    Files of other destinations are left alone. Returns the number removed."""
    by_dir: dict[Path, set[tuple[str, str]]] = {}
    for d in dests:
        p = Path(d)
        by_dir.setdefault(p.parent, set()).add((f".{p.stem}.", p.suffix))
    n = 0
    for folder, stems in by_dir.items():
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            if not name.startswith("."):
                continue
            suffix = os.path.splitext(name)[1]
            # mkstemp's 8 random characters sit between the prefix and the suffix
            base = name[: len(name) - len(suffix) - 8]
            if (base, suffix) in stems:
                try:
                    os.unlink(folder / name)
                    n += 1
                except OSError:
                    pass
    return n


@contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path beside ``dest``; on success it replaces ``dest``.

    The caller writes the whole file to the yielded path (any writer that takes a file
    name: OpenImageIO, ``Sdf.Layer.Export``). On normal exit the temporary file gets
    :func:`new_file_mode` and is renamed to ``dest`` with ``os.replace``; on any
    exception (KeyboardInterrupt included) it is removed and the exception propagates.
    The data is fsynced before the rename and the folder after it.
    """
    p = Path(dest)
    tmp = None
    try:
        # signals wait until mkstemp has returned, its name is held here and its
        # descriptor closed: an interrupt after it made the file but before it returned
        # would leave the file behind
        with signals_deferred():
            fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=p.suffix,
                                       dir=p.parent or ".")
            os.close(fd)
        yield tmp
        # after the write: some writers replace the file themselves (own mode)
        os.chmod(tmp, new_file_mode())
        fsync_file(tmp)
        os.replace(tmp, p)
        fsync_dir(p.parent)
    except BaseException:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        raise
