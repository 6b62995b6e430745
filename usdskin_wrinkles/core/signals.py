"""Deferring SIGINT/SIGTERM around work that must not be cut in two (issue 11, item 2).

Used around the heavy imports of the CLI (an exception raised inside a boost.python
module's initialisation leaves it half registered, and the import goes on as if nothing
happened), around an image file's open/write/close (an interrupted codec prints to
stderr) and around the start of the ``--jobs`` worker pool.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["signals_deferred"]


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT/SIGTERM that arrive inside the block are delivered right after it, to the
    handlers installed before it (each distinct signal once, in arrival order; the first
    handler that raises ends the delivery). In a thread other than the main one, where
    Python cannot install handlers, the block just runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def defer(signum, frame) -> None:  # noqa: ARG001
        pending.append(signum)

    old = {sig: signal.signal(sig, defer) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        for sig in dict.fromkeys(pending):
            signal.raise_signal(sig)  # runs the restored handler now
