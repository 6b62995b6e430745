"""The texture pass over frames, in this process or in ``jobs`` worker processes.

A frame's textures depend only on the static plans and that frame's per-curve
heights (:func:`.bake.bake_frame`), so frames are independent and the bytes are the
same whatever the number of workers.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Sequence

from usdskin_wrinkles.core.signals import signals_deferred
from usdskin_wrinkles.pipeline.bake import bake_frame

__all__ = ["bake_frames", "sweep_run_temporaries"]

#: Workers are forked from a fork server: a fresh single-purpose interpreter that has
#: imported this module (numpy, OpenImageIO, the macro band code) once, so a worker
#: starts in milliseconds instead of re-importing everything as "spawn" does. The
#: server never touches USD or writes an image, so no pxr state, no TBB task and no
#: OpenImageIO/OpenEXR thread pool is inherited ("fork" from the parent would inherit
#: those and can deadlock in OpenEXR's pool). The plans workers receive
#: (``MeshPlan.for_frames``) unpickle to numpy arrays and core classes, so the modules
#: preloaded here never import pxr. The server lives as long as the parent, so later
#: runs in the same process pay nothing.
MP_CONTEXT = "forkserver"
_PRELOAD = ["__main__", __name__, "usdskin_wrinkles.core.macro",
            "usdskin_wrinkles.pipeline.compose"]

_WORKER_PLANS: list | None = None


def _worker_term(signum, frame):  # noqa: ARG001
    raise SystemExit(128 + signum)


#: seconds between a worker's checks that the run that started it is still alive
ORPHAN_POLL_S = 0.5


def _parent_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _silence_and_stop() -> None:
    """The run that started this worker is gone (killed outright): stderr and stdout go
    to /dev/null (an orphan prints nothing, issue 24) and the worker stops as on
    SIGTERM (the texture being written removes its temporary file)."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
    except OSError:
        pass
    os.kill(os.getpid(), signal.SIGTERM)


class _WhileParentLives:
    """A worker's ``sys.stderr``/``sys.stdout``: writes pass through while the run that
    started the worker lives, and are dropped once it is gone (multiprocessing's own
    "Process ForkServerPoolWorker" traceback of a broken result pipe included)."""

    def __init__(self, stream, pid: int) -> None:
        self._stream, self._pid = stream, pid

    def write(self, text: str) -> int:
        if _parent_alive(self._pid):
            return self._stream.write(text)
        return len(text)

    def flush(self) -> None:
        if _parent_alive(self._pid):
            self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _watch_parent(pid: int) -> None:
    """A daemon thread: stop this worker once the run ``pid`` no longer exists (with
    the forkserver context the worker's own parent is the server, so the run is
    watched by pid; ``PR_SET_PDEATHSIG`` would fire on the server's death only)."""
    import threading
    import time

    def watch() -> None:
        while _parent_alive(pid):
            time.sleep(ORPHAN_POLL_S)
        _silence_and_stop()

    threading.Thread(target=watch, name="usdskin-wrinkles-orphan-watch",
                     daemon=True).start()


def _worker_init(plans: list, threads: int, ready=None, parent: int | None = None
                 ) -> None:
    global _WORKER_PLANS
    _WORKER_PLANS = plans
    if parent is not None:
        import sys

        sys.stderr = _WhileParentLives(sys.stderr, parent)
        sys.stdout = _WhileParentLives(sys.stdout, parent)
        _watch_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Pool.terminate() sends SIGTERM: raise, so that the texture being written removes
    # its temporary file (atomic_path) before the worker exits (issue 11, item 2)
    signal.signal(signal.SIGTERM, _worker_term)
    import OpenImageIO as oiio

    # N workers share the cores: one OpenImageIO/OpenEXR thread pool each would
    # oversubscribe them (the bytes written do not depend on the thread count)
    oiio.attribute("threads", int(threads))
    oiio.attribute("exr_threads", int(threads))
    if ready is not None:
        ready.put(os.getpid())


def _worker_bake(args: tuple) -> int:
    index, t, heights_per_mesh, skip, strains = args
    for plan, heights, st in zip(_WORKER_PLANS, heights_per_mesh, strains, strict=True):
        bake_frame(plan, t, heights, skip, st)
    return index


def bake_frames(plans: Sequence, times: Sequence, heights: Sequence[Sequence[Sequence]],
                jobs: int = 1, skip_existing: bool = False,
                step: Callable[[], None] | None = None,
                strains: Sequence[Sequence] | None = None,
                finished: Callable[[object], None] | None = None) -> None:
    """Bake every frame of every mesh.

    Args:
        plans: static plans (:class:`.compose.MeshPlan`), one per mesh.
        times: the frames' time codes (``[None]`` for a static bake).
        heights: ``heights[frame][mesh][curve]`` ``(M_c,)`` bulge heights (scene units)
            at the curve's polyline samples.
        jobs: worker processes (1: in this process).
        skip_existing: leave frames whose files exist (farm merges).
        step: called once per finished frame (progress).
        strains: ``strains[frame][mesh]`` ``(F, 3)`` texture-space strain tensors
            (dynamic micro structure) or None.
        finished: called with the time of every frame whose textures are all written
            (what a failed run records for its resume, ``records.ResumeRecorder``).
    """
    none = [None] * len(plans)
    # a generator: a frame's strain tensors are read (strain_pass.UVStrains) when its
    # task is sent, so the memory stays flat in the number of frames
    work = ((fi, t, heights[fi], skip_existing,
             strains[fi] if strains is not None else none) for fi, t in enumerate(times))
    n_frames = len(times)
    if jobs <= 1 or n_frames <= 1:
        for _, t, hs, skip, sts in work:
            for plan, h, st in zip(plans, hs, sts, strict=True):
                bake_frame(plan, t, h, skip, st)
            if finished is not None:
                finished(t)
            if step:
                step()
        return
    import multiprocessing as mp

    ctx = mp.get_context(MP_CONTEXT)
    if MP_CONTEXT == "forkserver":
        ctx.set_forkserver_preload(_PRELOAD)  # only read when the server starts
    n_workers = min(jobs, n_frames)
    per_worker = max(1, (os.cpu_count() or 1) // n_workers)
    # a few contiguous frames per task: fewer round trips, still balanced at the end
    chunk = max(1, n_frames // (4 * n_workers))
    shipped = [p.for_frames() for p in plans]  # pickled once per worker
    ready = ctx.SimpleQueue()
    pool = None
    try:
        with signals_deferred():
            # until every worker has started (unpickled its semaphores and plans) an
            # interrupt waits: a parent that exits meanwhile leaves a half-started
            # worker printing a FileNotFoundError traceback from multiprocessing
            pool = ctx.Pool(n_workers, initializer=_worker_init,
                            initargs=(shipped, per_worker, ready, os.getpid()))
            for _ in range(n_workers):
                ready.get()
        for fi in pool.imap_unordered(_worker_bake, work, chunksize=chunk):
            if finished is not None:
                finished(times[fi])
            if step:
                step()
        pool.close()
    except BaseException:
        if pool is not None:
            pool.terminate()
            pool.join()
            # a worker stopped mid-write removes its temporary file (SIGTERM handler);
            # this sweeps what one killed harder may have left, for this run's frames
            sweep_run_temporaries(plans, times)
        raise
    finally:
        if pool is not None:
            pool.join()


def sweep_run_temporaries(plans: Sequence, times: Sequence) -> int:
    """Remove the atomic-write temporaries a killed writer left beside this run's
    texture files (other runs' frames are left alone: farm chunks share folders);
    returns the number removed."""
    from usdskin_wrinkles.core.atomic import sweep_temporaries

    return sweep_temporaries(p for plan in plans for t in times
                             for p in plan.texture_files(t))
