"""Where the strain pass and the bake run: the one backend seam (issue 20).

A backend is a small protocol (:class:`Backend`): the strain pass yielding
``strain_pass.FrameRecord`` s in frame order, the bake of the static plans over frames,
a check of the shared paths before the work, and ``close``. Three implementations:

- :class:`.local.InProcess`: both passes in this process (``--jobs 1``);
- :class:`.local.Processes`: the bake in ``--jobs N`` worker processes
  (:mod:`..workers`), the strain pass here;
- :class:`.dask.Dask`: both passes as Dask tasks (``--scheduler``:
  :mod:`..dask_strain`, :mod:`..dask_backend`).

Record replay (a farm merge, or a failed run resumed with ``--reuse-textures``) is a
wrapper around any of them, :class:`.replay.Replay`. :func:`open_backend` picks one
from the options. A frame's bytes depend only on the static plans and the frame's
heights (and strain tensors), so every backend writes the same bytes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Protocol

__all__ = ["Backend", "open_backend"]


class Backend(Protocol):
    """What :func:`.process.process_stage` asks of the machinery running its passes.

    Attributes:
        name: what it is, for the log.
        records_strain: a layered run records its strain results for a resume (the
            strain pass is spread over a farm, so it is worth keeping).
    """

    name: str
    records_strain: bool

    def check(self, read_paths: Sequence[Path], write_dirs: Sequence[Path]) -> None:
        """One line, before the plan, when a worker cannot read INPUT or write the
        texture folders."""

    def strain_pass(self, mechs: Sequence, ptimes: Sequence, kept, fields: bool = True,
                    static: bool = False, step: Callable[[], None] | None = None
                    ) -> Iterator:
        """Pass 1 (:func:`..strain_pass.strain_pass`'s arguments): one ``FrameRecord``
        per visited frame, in frame order; closing the iterator stops the pass."""

    def bake(self, plans: Sequence, times: Sequence, heights: Sequence,
             strains: Sequence | None = None, skip_existing: bool = False,
             step: Callable[[], None] | None = None,
             finished: Callable[[object], None] | None = None) -> None:
        """Every frame's textures of every plan (``heights[frame][mesh][curve]``,
        ``strains[frame][mesh]`` or None); ``finished(t)`` per finished frame."""

    def close(self) -> None:
        """Release the workers (a local Dask cluster is shut down)."""


@contextlib.contextmanager
def open_backend(jobs: int, scheduler: str | None, input_path: Path) -> Iterator[Backend]:
    """The backend of a run: Dask with a ``scheduler`` (connected now: an unreachable
    one is one line before any work), else ``jobs`` worker processes (1: in process);
    closed on exit."""
    if scheduler is not None:
        from usdskin_wrinkles.pipeline.backends.dask import Dask

        backend: Backend = Dask.connect(scheduler, input_path)
    else:
        from usdskin_wrinkles.pipeline.backends.local import InProcess, Processes

        backend = InProcess() if jobs <= 1 else Processes(jobs)
    try:
        yield backend
    finally:
        backend.close()
