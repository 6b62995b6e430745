"""Fault injection on Dask workers (tests/test_dask_farm.py): a worker plugin that makes
the first texture bake, across the whole cluster, kill its worker process mid-write.

The marker file makes it happen once: the worker that claims it (``O_EXCL``) leaves a
half-written temporary texture, as a crash inside OpenImageIO would, and SIGKILLs
itself; the nanny restarts it, the scheduler reruns the task, and later bakes run
normally."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin


class KillOnceMidBake(WorkerPlugin):
    name = "kill-once-mid-bake"

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def setup(self, worker) -> None:  # noqa: ARG002
        from usdskin_wrinkles.pipeline import bake

        real = getattr(bake.bake_frame, "__wrapped__", bake.bake_frame)
        marker = self.marker

        def bake_frame(plan, t, heights, *args, **kwargs):
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return real(plan, t, heights, *args, **kwargs)
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            tex = Path(plan.texture("height", t, plan.tiles[0].tile))
            (tex.parent / f".{tex.stem}.deadbeef{tex.suffix}").write_bytes(b"\0" * 100)
            os.kill(os.getpid(), signal.SIGKILL)

        bake_frame.__wrapped__ = real
        bake.bake_frame = bake_frame


class KillOnceMidStrain(WorkerPlugin):
    """The first strain chunk across the cluster SIGKILLs its worker after measuring
    half its frames (``pipeline.strain_pass.strain_pass`` wrapped on the worker): the
    scheduler reruns the chunk on a fresh worker, which opens INPUT again."""

    name = "kill-once-mid-strain"

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def setup(self, worker) -> None:  # noqa: ARG002
        from usdskin_wrinkles.pipeline import strain_pass as sp

        real = getattr(sp.strain_pass, "__wrapped__", sp.strain_pass)
        marker = self.marker

        def strain_pass(meshes, ptimes, kept, *args, **kwargs):
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                yield from real(meshes, ptimes, kept, *args, **kwargs)
                return
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            for i, rec in enumerate(real(meshes, ptimes, kept, *args, **kwargs)):
                if i >= len(ptimes) // 2:
                    os.kill(os.getpid(), signal.SIGKILL)
                yield rec

        strain_pass.__wrapped__ = real
        sp.strain_pass = strain_pass


class FailFrame(WorkerPlugin):
    """Every bake of frame ``time`` raises (a bad frame, not a dead worker: Dask does
    not retry it), so the run fails with some frames finished and some not."""

    name = "fail-frame"

    def __init__(self, time: float) -> None:
        self.time = float(time)

    def setup(self, worker) -> None:  # noqa: ARG002
        from usdskin_wrinkles.core.errors import WrinkleError
        from usdskin_wrinkles.pipeline import bake

        real = getattr(bake.bake_frame, "__wrapped__", bake.bake_frame)
        bad = self.time

        def bake_frame(plan, t, heights, *args, **kwargs):
            if t is not None and float(t) == bad:
                raise WrinkleError("injected failure", prim=plan.path, frame=t)
            return real(plan, t, heights, *args, **kwargs)

        bake_frame.__wrapped__ = real
        bake.bake_frame = bake_frame
