"""Error types shared by every subcommand.

A :class:`WrinkleError` carries one clear line that names the prim, the
attribute (or file) and what is wrong; the CLI prints it and exits non-zero.
"""

from __future__ import annotations

__all__ = ["WrinkleError", "UsageError", "Interrupted"]


class WrinkleError(Exception):
    """A user-facing problem: bad input, unwritable output, invalid schema values."""

    exit_code = 1

    def __init__(self, message: str, *, prim: str | None = None, attr: str | None = None,
                 frame: float | None = None) -> None:
        where = []
        if prim:
            where.append(str(prim))
        if attr:
            where.append(attr)
        if frame is not None:
            where.append(f"frame {frame:g}")
        prefix = (".".join(where[:2]) if len(where) > 1 else (where[0] if where else ""))
        if frame is not None and len(where) > 1:
            prefix = ", ".join([prefix, where[-1]]) if prim or attr else where[-1]
        self.prim = prim
        self.attr = attr
        self.frame = frame
        super().__init__(f"{prefix}: {message}" if prefix else message)


class UsageError(WrinkleError):
    """Bad command-line arguments (exit status 2, like argparse)."""

    exit_code = 2


class Interrupted(BaseException):  # noqa: N818 - an interruption, not an error
    """SIGINT or SIGTERM, raised by the CLI's signal handlers (issue 11, item 2).

    Not a ``KeyboardInterrupt``: CPython kills itself with SIGINT at exit when a
    ``KeyboardInterrupt`` once went through ``PyRun_String`` (boost.python's ``exec``
    during the pxr imports), which would turn the clean exit status into -2. Every
    cleanup path catches ``BaseException``, so temporary files are removed the same way.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum
