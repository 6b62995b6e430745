"""The per-worker state of the Dask backend, in a ``distributed.WorkerPlugin``.

A Dask worker process keeps, between the tasks of a run (and of the next runs sharing
the cluster), what is costly to rebuild: INPUT opened once per run, and each worker
thread's mechanics with live deformers (the strain analyzer's scratch buffers are per
object, so two threads never share one). :class:`WorkerState` holds them from
``setup`` to ``teardown`` (the worker closing, or the plugin replaced), and sets the
OpenImageIO/OpenEXR thread count once, in ``setup``: the host's usable cores shared by
the worker threads on that host (the bytes written do not depend on it).

Tasks reach it with :func:`worker_state`; the client registers it with
:func:`register` (idempotent: once per cluster). Importing this module imports
``distributed`` (only the Dask backend does).
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from collections.abc import Callable

import distributed

__all__ = ["WorkerState", "PLUGIN_NAME", "MAX_RUNS", "register", "worker_state",
           "oiio_threads", "threads_per_host"]

PLUGIN_NAME = "usdskin-wrinkles"
#: INPUT stages kept per worker: a few, so that runs of several shots sharing one
#: cluster do not reopen INPUT every task (a stage is held: its prims expire with it)
MAX_RUNS = 3


def oiio_threads(per_host: dict[str, int], address: str) -> int:
    """OpenImageIO/OpenEXR threads for the worker at ``address``: its host's usable
    cores shared by the worker threads on that host (``per_host``: worker threads per
    host, from the scheduler), so one worker on a node compresses with every core and
    N workers do not oversubscribe it."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    host = address.rsplit(":", 1)[0]
    return max(1, cores // max(1, per_host.get(host, 1)))


class WorkerState(distributed.WorkerPlugin):
    """One worker's state (the module docstring).

    Args:
        per_host: ``{host: worker threads on it}`` (for :func:`oiio_threads`).
    """

    name = PLUGIN_NAME
    idempotent = True  # registered once per cluster (a second registration is a no-op)

    def __init__(self, per_host: dict[str, int] | None = None) -> None:
        self.per_host = dict(per_host or {})
        self.threads: int | None = None

    def setup(self, worker) -> None:
        import OpenImageIO as oiio

        self._lock = threading.Lock()  # a worker may run several threads
        #: ``{run token: the open INPUT stage}``, the latest :data:`MAX_RUNS` runs
        self._stages: OrderedDict[str, object] = OrderedDict()
        #: per run: which threads hold their own mechanics (``threading.local``)
        self._live: dict[str, threading.local] = {}
        self._users: dict[str, int] = {}
        self.threads = oiio_threads(self.per_host, str(worker.address))
        oiio.attribute("threads", self.threads)
        oiio.attribute("exr_threads", self.threads)

    def teardown(self, worker) -> None:  # noqa: ARG002
        with self._lock:
            self._stages.clear()
            self._live.clear()
            self._users.clear()

    def stage(self, run: str, open_input: Callable[[], object]) -> object:
        """Run ``run``'s INPUT stage, opened by ``open_input()`` on first use (the
        oldest run's stage, and its threads' mechanics, dropped beyond
        :data:`MAX_RUNS`). Call with :attr:`lock` held."""
        stage = self._stages.get(run)
        if stage is None:
            while len(self._stages) >= MAX_RUNS:  # drop the oldest run first
                old, _ = self._stages.popitem(last=False)
                self._live.pop(old, None)
                self._users.pop(old, None)
            stage = self._stages[run] = open_input()
        self._stages.move_to_end(run)
        return stage

    @property
    def lock(self) -> threading.Lock:
        return self._lock

    def live(self, run: str) -> list | None:
        """This thread's mechanics of ``run`` (None: not built yet)."""
        local = self._live.get(run)
        return getattr(local, "mechs", None) if local is not None else None

    def keep_live(self, run: str, mechs: list) -> None:
        """Keep ``mechs`` as this thread's of ``run``. Call with :attr:`lock` held."""
        local = self._live.setdefault(run, threading.local())
        local.mechs = mechs
        self._users[run] = self._users.get(run, 0) + 1

    def shared(self, run: str) -> bool:
        """Whether some thread of this worker already uses ``run``'s shipped
        mechanics (so this thread must copy them)."""
        return self._users.get(run, 0) > 0


def threads_per_host(client) -> dict[str, int]:
    """``{worker address without port: worker threads on that host}``."""
    out: dict[str, int] = {}
    for addr, w in client.scheduler_info()["workers"].items():
        host = addr.rsplit(":", 1)[0]
        out[host] = out.get(host, 0) + int(w.get("nthreads", 1) or 1)
    return out


def register(client) -> None:
    """Register :class:`WorkerState` on every worker of ``client`` (and those joining
    later), once per cluster (the worker threads per host as the scheduler knows them
    then)."""
    client.register_plugin(WorkerState(threads_per_host(client)), name=PLUGIN_NAME)


def worker_state() -> WorkerState:
    """This worker's :class:`WorkerState` (inside a task)."""
    worker = distributed.get_worker()
    state = worker.plugins.get(PLUGIN_NAME)
    if state is None:  # pragma: no cover - every client path registers it first
        raise RuntimeError("usdskin-wrinkles worker plugin not registered")
    return state
