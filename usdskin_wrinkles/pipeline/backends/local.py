"""The local backends: in this process, and ``--jobs N`` worker processes
(:mod:`usdskin_wrinkles.pipeline._workers`: a fork server's pool)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

__all__ = ["InProcess", "Processes"]


class InProcess:
    """Both passes in this process (``--jobs 1``)."""

    name = "in-process"
    records_strain = False
    jobs = 1

    def check(self, read_paths: Sequence[Path], write_dirs: Sequence[Path]) -> None:
        """Nothing to check: this process already read INPUT and wrote the folders."""

    def strain_pass(self, mechs: Sequence, ptimes: Sequence, kept, fields: bool = True,
                    static: bool = False, step: Callable[[], None] | None = None
                    ) -> Iterator:
        """:func:`..strain_pass.strain_pass` (looked up when called)."""
        from usdskin_wrinkles.pipeline import strain_pass as sp

        return sp.strain_pass(mechs, ptimes, kept, fields=fields, static=static, step=step)

    def bake(self, plans: Sequence, times: Sequence, heights: Sequence,
             strains: Sequence | None = None, skip_existing: bool = False,
             step: Callable[[], None] | None = None,
             finished: Callable[[object], None] | None = None) -> None:
        """:func:`..workers.bake_frames` with :attr:`jobs` workers."""
        from usdskin_wrinkles.pipeline._workers import bake_frames

        bake_frames(plans, times, heights, jobs=self.jobs, skip_existing=skip_existing,
                    step=step, strains=strains, finished=finished)

    def close(self) -> None:
        """Nothing held between runs (the fork server lives with the process)."""


class Processes(InProcess):
    """The bake in ``jobs`` worker processes; the strain pass in this process."""

    name = "processes"

    def __init__(self, jobs: int) -> None:
        self.jobs = int(jobs)
