"""The texture pass on Dask distributed (issue 15): frames as tasks across machines.

``process --scheduler tcp://HOST:PORT`` connects to a running ``dask scheduler``;
``--scheduler local:N`` starts a :class:`distributed.LocalCluster` of N worker
processes (one thread each) for this run. The static plans (:meth:`.compose.MeshPlan.
for_frames`: numpy arrays and core classes, no pxr) are shipped to every worker once
with ``client.scatter(..., broadcast=True)``; each frame is one task that bakes that
frame's textures of every mesh (:func:`.bake.bake_frame`) into the texture folder,
which workers see on a shared filesystem (the farm norm). The strain pass runs on the
workers too, as frame-chunk tasks (:mod:`.dask_strain`); the client writes the layer.

A frame's bytes depend only on the plan and its heights, so the output is byte-identical
to ``--jobs 1`` whatever worker bakes it. A worker that dies mid-task is restarted by
its nanny and the scheduler reruns the task elsewhere (``distributed.scheduler.
allowed-failures``); a half-written texture is a temporary file (atomic writes), swept
after the run, so the result is still identical.

Dask is optional (``pip install 'usdskin-wrinkles[dask]'``): nothing here imports it
at module level, and without it :func:`connect` raises one line saying how to install it.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["INSTALL_HINT", "parse_scheduler", "connect", "check_workers",
           "bake_frames_dask", "task_result"]

INSTALL_HINT = ("--scheduler needs Dask distributed: pip install 'usdskin-wrinkles[dask]' "
                "(or pip install 'dask[distributed]')")

#: seconds to wait for a remote scheduler before the run is refused (default; the
#: environment variable SKIN_WRINKLES_DASK_TIMEOUT overrides it)
CONNECT_TIMEOUT = 10.0


def _connect_timeout() -> float:
    raw = os.environ.get("SKIN_WRINKLES_DASK_TIMEOUT")
    if raw is None:
        return CONNECT_TIMEOUT
    try:
        value = float(raw)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise WrinkleError(f"SKIN_WRINKLES_DASK_TIMEOUT must be seconds > 0, got {raw!r}")
    return value

_LOCAL = re.compile(r"^local:(\d+)$")


_FORMS = "local:N, tcp://HOST:PORT or a scheduler file (dask scheduler --scheduler-file)"


def parse_scheduler(spec: str) -> tuple[str, int | str]:
    """``("local", N)`` for ``local:N`` (N >= 1), ``("remote", address)`` for
    ``tcp://HOST:PORT`` (or ``tls://``, ``ws://``…), ``("file", path)`` for a scheduler
    file (``*.json``, as ``dask scheduler --scheduler-file`` and dask-jobqueue write
    on a shared filesystem); one-line error otherwise."""
    if not isinstance(spec, str) or not spec.strip():
        raise WrinkleError(f"--scheduler must be {_FORMS}", attr="--scheduler")
    spec = spec.strip()
    if spec.endswith(".json"):
        path = os.path.abspath(spec)
        if not os.path.isfile(path):
            raise WrinkleError(f"scheduler file {path} does not exist (is the scheduler "
                               "started, and the file on a filesystem this machine sees?)",
                               attr="--scheduler")
        return "file", path
    m = _LOCAL.match(spec)
    if m:
        n = int(m.group(1))
        if n < 1:
            raise WrinkleError(f"--scheduler local:N needs N >= 1 workers, got {n}",
                               attr="--scheduler")
        return "local", n
    if re.match(r"^[a-z]+://[^:/]+:\d+/?$", spec):
        return "remote", spec
    raise WrinkleError(f"--scheduler must be {_FORMS}, got {spec!r}", attr="--scheduler")


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise WrinkleError(INSTALL_HINT) from None
    return distributed


def require_dask() -> None:
    """Raise the one-line install hint when ``distributed`` cannot be imported."""
    _import_distributed()


@contextlib.contextmanager
def worker_environment() -> Iterator[None]:
    """Dask's nannies start workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand memory
    back to the system early). Setting it switches off glibc's adaptive mmap threshold,
    so every frame's large arrays are mapped and faulted in afresh: measured, the same
    bake loop ran 14 % slower in such a worker (7.16 s vs 6.23 s for 10 frames at 2048²;
    6.11 s without the variable). Workers of ``local:N`` start without it (the numpy
    thread limits stay); docs/farm.md gives the setting for a cluster started by hand."""
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    with dask.config.set({"distributed.nanny.pre-spawn-environ": env}):
        yield


@contextlib.contextmanager
def connect(spec: str) -> Iterator[object]:
    """A ``distributed.Client`` for ``spec`` (:func:`parse_scheduler`), closed (and a
    local cluster shut down) on exit. An unreachable scheduler is one line, raised
    before any work."""
    kind, value = parse_scheduler(spec)
    distributed = _import_distributed()
    import logging

    # the scheduler's and workers' own INFO chatter is not our log
    for name in ("distributed", "distributed.scheduler", "distributed.nanny",
                 "distributed.worker", "distributed.core", "distributed.http.proxy"):
        logging.getLogger(name).setLevel(logging.WARNING)
    cluster = None
    env = contextlib.ExitStack()  # local workers' environment, for the cluster's life
    try:
        if kind == "local":
            env.enter_context(worker_environment())  # (nannies restart workers too)
            cluster = distributed.LocalCluster(
                n_workers=int(value), threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.WARNING)
            client = distributed.Client(cluster)
        else:
            address = _scheduler_file_address(value) if kind == "file" else value
            _handshake(address, _connect_timeout())  # bounded: a silent peer gives up
            where = ({"scheduler_file": value} if kind == "file" else {"address": value})
            try:
                client = distributed.Client(**where, timeout=_connect_timeout())
            except (OSError, TimeoutError, ValueError, KeyError) as exc:
                why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise WrinkleError(f"Dask scheduler {value} is unreachable ({why[:120]})",
                                   attr="--scheduler") from None
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
        env.close()


def _scheduler_file_address(path: str) -> str:
    """The scheduler address a scheduler file names; one line for a file that is not
    one (binary, truncated, not JSON, no ``address``)."""
    import json

    try:
        with open(path, "rb") as f:
            raw = f.read(1 << 20)
        body = json.loads(raw.decode("utf-8"))
    except OSError as exc:
        raise WrinkleError(f"cannot read the scheduler file ({exc.strerror or exc})",
                           attr=path) from None
    except (UnicodeDecodeError, ValueError) as exc:
        why = exc.msg if isinstance(exc, json.JSONDecodeError) else "not UTF-8 text"
        raise WrinkleError(f"the scheduler file is not JSON ({why}): is it a Dask "
                           "scheduler file, and complete?", attr=path) from None
    addr = body.get("address") if isinstance(body, dict) else None
    if not isinstance(addr, str) or "://" not in addr:
        raise WrinkleError('the scheduler file names no scheduler "address"', attr=path)
    return addr


def _handshake(address: str, timeout: float) -> None:
    """Ask the scheduler at ``address`` who it is, giving up after ``timeout`` seconds
    in all (a peer that accepts the connection but never answers would otherwise hang
    the client's handshake): one line, raised before any work."""
    import asyncio
    import socket
    from urllib.parse import urlsplit

    from distributed.core import rpc

    parts = urlsplit(address)
    if parts.scheme == "tcp" and parts.hostname and parts.port:
        # a refused or unroutable address is unreachable at once (Dask's own connect
        # retries until its timeout, which would read as a silent peer)
        try:
            socket.create_connection((parts.hostname, parts.port), timeout=timeout).close()
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
            raise WrinkleError(f"Dask scheduler {address} is unreachable ({why})",
                               attr="--scheduler") from None

    async def ask() -> None:
        r = rpc(address, timeout=timeout)
        try:
            await r.identity()
        finally:
            await r.close_rpc()

    try:
        asyncio.run(asyncio.wait_for(ask(), timeout))
    except TimeoutError:
        raise WrinkleError(f"Dask scheduler {address} did not answer in {timeout:g} s "
                           "(SKIN_WRINKLES_DASK_TIMEOUT sets the limit)",
                           attr="--scheduler") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise WrinkleError(f"Dask scheduler {address} is unreachable ({why[:120]})",
                           attr="--scheduler") from None


# --------------------------------------------------------------------------- workers

def _probe_paths(read_paths: Sequence[str], write_dirs: Sequence[str]
                 ) -> list[tuple[str, str]]:
    """Run on every worker: the problems it has with the shared paths and the package
    (empty: none). Importing the bake here also warms the worker before the first task."""
    import tempfile

    out = []
    try:  # the bake, and the strain pass's USD side (pxr, the schema plugin)
        import usdskin_wrinkles.pipeline.bake  # noqa: F401
        import usdskin_wrinkles.usd.deform  # noqa: F401
    except ImportError as exc:
        out.append(("usdskin_wrinkles", f"cannot import usdskin_wrinkles ({exc}); install "
                    "the same version on every worker"))
    for p in read_paths:
        if not os.access(p, os.R_OK):
            out.append((p, "cannot read INPUT (workers need the shared filesystem)"))
    for d in write_dirs:
        try:
            fd, tmp = tempfile.mkstemp(prefix=".worker-test.", dir=d)
            os.close(fd)
            os.unlink(tmp)
        except OSError as exc:
            out.append((d, f"cannot write the texture folder ({exc.strerror}; workers need "
                           "the shared filesystem)"))
    return out


def check_workers(client, read_paths: Sequence[Path], write_dirs: Sequence[Path],
                  wait_s: float = 60.0) -> int:
    """Refuse, with one line naming the path and the worker, a worker that cannot read
    ``read_paths`` (INPUT) or write in ``write_dirs`` (the texture folders). Waits up to
    ``wait_s`` for a first worker; returns the number of workers."""
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except (TimeoutError, OSError):
        raise WrinkleError(f"no Dask worker joined the scheduler in {wait_s:.0f} s",
                           attr="--scheduler") from None
    problems = client.run(_probe_paths, [str(p) for p in read_paths],
                          [str(d) for d in write_dirs])
    for worker, lines in sorted(problems.items()):
        if lines:
            path, why = lines[0]
            raise WrinkleError(f"Dask worker {worker}: {why}", attr=path)
    return len(problems)


def _bake_task(t, heights_per_mesh, plans, skip: bool, strains=None) -> int:
    """One frame of every mesh (runs on a worker, whose OpenImageIO threads the
    worker's ``backends._dask_state.WorkerState`` set once); returns the number of
    meshes baked."""
    import distributed

    from usdskin_wrinkles.pipeline.bake import bake_frame

    # several threads on this worker bake from the same scattered plans at once
    worker = distributed.get_worker()
    nthreads = getattr(getattr(worker, "state", None), "nthreads", None) or \
        getattr(worker, "nthreads", 1)
    shared = int(nthreads or 1) > 1
    strains = strains if strains is not None else [None] * len(plans)
    for plan, heights, st in zip(plans, heights_per_mesh, strains, strict=True):
        bake_frame(plan, t, heights, skip, st, shared=shared)
    return len(plans)


def task_result(fut):
    """``fut.result()``, with Dask's own failures as one line: a task whose workers kept
    dying (``KilledWorker``: out of memory, a crash in native code) names the task."""
    distributed = _import_distributed()
    try:
        return fut.result()
    except distributed.KilledWorker as exc:
        last = getattr(getattr(exc, "last_worker", None), "address", None)
        where = f"; last on {last}" if last else ""
        raise WrinkleError(f"Dask task {fut.key} was lost with its worker too many times "
                           f"(out of memory, or a crash in native code?){where}",
                           attr="--scheduler") from None


def bake_frames_dask(client, plans: Sequence, times: Sequence,
                     heights: Sequence[Sequence[Sequence]], skip_existing: bool = False,
                     step: Callable[[], None] | None = None,
                     strains: Sequence[Sequence] | None = None,
                     finished: Callable[[object], None] | None = None) -> None:
    """Bake every frame of every mesh as Dask tasks (one task per frame).

    Args:
        client: a connected ``distributed.Client`` (:func:`connect`).
        plans: static plans (:class:`.compose.MeshPlan`), one per mesh; shipped once to
            every worker.
        times: the frames' time codes (``[None]`` for a static bake).
        heights: ``heights[frame][mesh][curve]`` ``(M_c,)`` bulge heights.
        skip_existing: leave frames whose files exist (farm merges).
        step: called once per finished frame (progress).
        strains: ``strains[frame][mesh]`` ``(F, 3)`` texture-space strain tensors
            (dynamic micro structure) or None; sent with the frame's task.
        finished: called with the time of every frame whose textures are all written
            (what a failed run records for its resume, ``records.ResumeRecorder``).
    """
    import uuid

    from usdskin_wrinkles.pipeline._workers import sweep_run_temporaries

    distributed = _import_distributed()
    shipped = [p.for_frames() for p in plans]
    [plans_f] = client.scatter([shipped], broadcast=True, hash=False)  # a key per run
    run = uuid.uuid4().hex[:12]
    from usdskin_wrinkles.pipeline.backends._dask_state import register, threads_per_host

    register(client)  # the per-worker state: OpenImageIO threads set once (per cluster)
    # a bounded window of frames in flight: a frame's strain tensors are read
    # (strain_pass.UVStrains) and sent when its task is submitted, so the client's
    # memory stays flat in the number of frames
    window = max(4, 4 * sum(threads_per_host(client).values()))
    frame_of: dict = {}
    pending: set = set()

    def submit(fi: int):
        fut = client.submit(_bake_task, times[fi], heights[fi], plans_f, skip_existing,
                            strains[fi] if strains is not None else None,
                            key=f"bake-frame-{fi}-{run}", pure=False)
        frame_of[fut.key] = times[fi]
        pending.add(fut)
        return fut

    nxt = min(window, len(times))
    done = distributed.as_completed()
    try:
        for fi in range(nxt):
            done.add(submit(fi))
        for fut in done:
            pending.discard(fut)
            task_result(fut)  # a task's WrinkleError (NaN, unwritable) re-raised here
            if nxt < len(times):
                done.add(submit(nxt))
                nxt += 1
            if finished is not None:
                finished(frame_of.pop(fut.key))
            if step:
                step()
    except BaseException:
        client.cancel(list(pending))
        raise
    finally:
        sweep_run_temporaries(plans, times)
