"""A lock on OUTPUT: one run at a time writes a layer (issue 11, item 2).

The lock is a file ``.<output name>.lock`` beside OUTPUT holding one JSON line
``{"pid", "host", "start", "argv"}``. It is created complete and atomically: the
content goes to a private temporary file that is then hard-linked to the lock name
(``os.link`` fails with ``EEXIST`` when the lock exists, like ``O_EXCL``, and a reader
never sees a half-written lock).

A second run on the same OUTPUT is refused with one line naming the holder. A lock
whose holder is a process of this host that no longer exists (killed with ``kill -9``,
power loss) is stale and taken over: it is renamed aside atomically (only one of two
racing runs wins the rename), checked to still be the stale lock, and removed. A lock
from another host is never taken over (its pid means nothing here); the message says
how to remove it.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["OutputLock", "lock_path", "pid_alive"]


def lock_path(output: str | os.PathLike) -> Path:
    """``<folder>/.<OUTPUT name>.lock`` (hidden, beside OUTPUT)."""
    p = Path(os.path.abspath(os.fspath(output)))
    return p.with_name(f".{p.name}.lock")


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (a zombie counts as dead)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    try:  # a zombie (killed, not yet reaped) holds nothing
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            return f.read().rsplit(")", 1)[-1].split()[0] != "Z"
    except OSError:
        return True


def _read(path: Path) -> dict | None:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError):  # unreadable, or binary (issue 24)
        return {}
    try:
        data = json.loads(text)
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


def _describe(info: dict) -> str:
    if not info:
        return "an unreadable lock"
    start = info.get("start")
    when = (time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(start))
            if isinstance(start, int | float) else "?")
    return f"pid {info.get('pid', '?')} on {info.get('host', '?')}, started {when}"


class OutputLock:
    """Hold the lock on OUTPUT for a ``with`` block (see the module docstring).

    Args:
        output: the OUTPUT layer path.
    """

    def __init__(self, output: str | os.PathLike) -> None:
        self.output = Path(os.path.abspath(os.fspath(output)))
        self.path = lock_path(self.output)
        self.info = {"pid": os.getpid(), "host": socket.gethostname(),
                     "start": time.time(), "argv": sys.argv[:8]}
        self.held = False

    def acquire(self) -> None:
        """Take the lock or raise :class:`WrinkleError` naming the holder."""
        fd, tmp = tempfile.mkstemp(prefix=f".{self.output.name}.lock.", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(json.dumps(self.info) + "\n")
                f.flush()
                os.fsync(f.fileno())
            for _ in range(3):
                try:
                    os.link(tmp, self.path)
                    self.held = True
                    return
                except FileExistsError:
                    pass
                info = _read(self.path)
                if info is None:  # released meanwhile: try again
                    continue
                if not self._stale(info):
                    raise WrinkleError(
                        f"another run is writing this OUTPUT ({_describe(info)}); wait for "
                        f"it, or remove {self.path} if it is gone", attr=str(self.output))
                self._take_over(info)
            raise WrinkleError(f"could not take the lock {self.path}", attr=str(self.output))
        finally:
            try:
                os.unlink(tmp)
            except OSError:
                pass

    def _stale(self, info: dict) -> bool:
        if not info:
            # unreadable: stale only when old (a lock is written before it is linked,
            # so a live run's lock is always complete)
            try:
                return time.time() - self.path.stat().st_mtime > 60
            except OSError:
                return False
        if info.get("host") != socket.gethostname():
            return False
        pid = info.get("pid")
        return isinstance(pid, int) and pid != os.getpid() and not pid_alive(pid)

    def _take_over(self, info: dict) -> None:
        aside = self.path.with_name(f"{self.path.name}.stale.{os.getpid()}")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return  # another run took it over first
        if _read(aside) != info:  # a fresh lock replaced the stale one: put it back
            try:
                os.link(aside, self.path)
            except FileExistsError:
                pass
        try:
            os.unlink(aside)
        except OSError:
            pass

    def release(self) -> None:
        """Remove the lock if this run still holds it."""
        if not self.held:
            return
        self.held = False
        if _read(self.path) == json.loads(json.dumps(self.info)):
            try:
                os.unlink(self.path)
            except OSError:
                pass

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
