"""The Dask backend (``--scheduler``): the strain pass as frame-chunk tasks
(:mod:`usdskin_wrinkles.pipeline._dask_strain`) and the bake as frame tasks
(:mod:`usdskin_wrinkles.pipeline._dask_backend`), on workers sharing the filesystem."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

__all__ = ["Dask"]


class Dask:
    """Both passes on ``client``'s workers, which read ``input_path`` themselves.

    Args:
        client: a connected ``distributed.Client``.
        input_path: INPUT, on the shared filesystem.
        owned: what :meth:`close` exits (the connection opened by :meth:`connect`).
    """

    name = "dask"
    records_strain = True

    def __init__(self, client, input_path: Path,
                 owned: contextlib.ExitStack | None = None) -> None:
        self.client, self.input = client, str(input_path)
        self._owned = owned

    @classmethod
    def connect(cls, spec: str, input_path: Path) -> Dask:
        """Connect to ``spec`` (``dask_backend.connect``: ``local:N``, an address or a
        scheduler file); :meth:`close` disconnects (and shuts a local cluster down)."""
        from usdskin_wrinkles.pipeline._dask_backend import connect

        stack = contextlib.ExitStack()
        client = stack.enter_context(connect(spec))
        return cls(client, input_path, stack)

    def check(self, read_paths: Sequence[Path], write_dirs: Sequence[Path]) -> None:
        """``dask_backend.check_workers``: one line naming the path and the worker."""
        from usdskin_wrinkles.pipeline._dask_backend import check_workers

        check_workers(self.client, list(read_paths), list(write_dirs))

    def strain_pass(self, mechs: Sequence, ptimes: Sequence, kept, fields: bool = True,
                    static: bool = False, step: Callable[[], None] | None = None
                    ) -> Iterator:
        """``dask_strain.dask_strain_pass`` (looked up when called)."""
        from usdskin_wrinkles.pipeline import _dask_strain as dask_strain

        run = dask_strain.dask_strain_pass(self.client, self.input)
        return run(mechs, ptimes, kept, fields=fields, static=static, step=step)

    def bake(self, plans: Sequence, times: Sequence, heights: Sequence,
             strains: Sequence | None = None, skip_existing: bool = False,
             step: Callable[[], None] | None = None,
             finished: Callable[[object], None] | None = None) -> None:
        """``dask_backend.bake_frames_dask``: one task per frame."""
        from usdskin_wrinkles.pipeline._dask_backend import bake_frames_dask

        bake_frames_dask(self.client, plans, times, heights, skip_existing=skip_existing,
                         step=step, strains=strains, finished=finished)

    def close(self) -> None:
        """Disconnect what :meth:`connect` opened (a client given is left open)."""
        if self._owned is not None:
            self._owned.close()
            self._owned = None
