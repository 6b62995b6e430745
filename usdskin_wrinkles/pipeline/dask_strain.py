"""The strain pass on Dask distributed (issue 15): frame chunks as tasks.

``process --scheduler`` runs pass 1 (:func:`.strain_pass.strain_pass`) as Dask tasks,
one task per chunk of consecutive frames. The client ships each mesh's mechanics once
(``client.scatter(..., broadcast=True)``): the strain analyzer, curve probes and mesh
data, numpy arrays, with the deformer replaced by a :class:`DeformerRef` (the input
path, the prim path and the rest pose). A worker opens INPUT itself (the shared
filesystem, as the bake's textures) once per run, rebuilds each prim's
``usd.deform.Deformer`` and reads the chunk's deformed points there, so the points of
a frame never cross the network.

State carried between chunks: a frame's strain results depend only on that frame's
points, so chunks are independent; the one state that spans frames is the temporal
smoothing of curve heights (``--smooth``, a centred moving average). It is kept per
mesh and curve by the client's :class:`.strain_pass.CurveHeights`, whose running sums
are carried from one chunk's frames to the next: the chunks' records are yielded in
frame order (a bounded window of chunks in flight), exactly as the local pass yields
them, so the smoothed heights, the layer and the textures are byte-identical to
``--jobs 1`` whatever the chunking. Spatial smoothing (``--smooth-radius``) acts within
a frame and travels inside the probes.

A worker that dies mid-chunk is restarted by its nanny and the scheduler reruns the
chunk elsewhere; the chunk writes nothing, so the rerun's results are the same.
"""

from __future__ import annotations

import math
import threading
import uuid
from collections import OrderedDict, deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["DeformerRef", "chunk_size", "dask_strain_pass", "MAX_CHUNK"]

#: at most this many frames in one strain task (a chunk's results cross the network
#: once; more, smaller chunks balance the load)
MAX_CHUNK = 16


@dataclass(frozen=True)
class DeformerRef:
    """What a worker needs to rebuild a mesh's deformer from INPUT.

    Attributes:
        input: the input stage file (absolute, on the shared filesystem).
        prim: the mesh prim path.
        rest: ``(V, 3)`` float64 rest points the client read (scene units), so that
            every worker uses the client's rest pose and its source.
        rest_source: where the rest pose came from (``Deformer.rest_source``).
    """

    input: str
    prim: str
    rest: np.ndarray
    rest_source: str


def chunk_size(n_frames: int, n_workers: int) -> int:
    """Frames per strain task: about four chunks per worker, 1 to :data:`MAX_CHUNK`."""
    return max(1, min(MAX_CHUNK, math.ceil(n_frames / max(1, 4 * n_workers))))


def _shippable(mechs: Sequence, input_path: str) -> list:
    """The mechanics with each deformer replaced by its :class:`DeformerRef`."""
    return [replace(m, deformer=DeformerRef(str(input_path), m.deformer.path,
                                            m.deformer.rest_points(),
                                            m.deformer.rest_source))
            for m in mechs]


#: per worker process: ``{run token: (the open INPUT stage, mechanics with live
#: deformers)}`` of the latest runs (a stage is held: its prims expire with it); a few,
#: so that runs of several shots sharing one cluster do not reopen INPUT every task
_WORKER_RUNS: OrderedDict[str, tuple[object, list]] = OrderedDict()
_MAX_RUNS = 3


_RUNS_LOCK = threading.Lock()  # a worker may run several threads


def _resolved(run: str, mechs: Sequence) -> list:
    """The mechanics with live deformers on this worker (INPUT opened once per run)."""
    with _RUNS_LOCK:
        return _resolved_locked(run, mechs)


def _resolved_locked(run: str, mechs: Sequence) -> list:
    if run in _WORKER_RUNS:
        _WORKER_RUNS.move_to_end(run)
        return _WORKER_RUNS[run][1]
    while len(_WORKER_RUNS) >= _MAX_RUNS:  # drop the oldest stage before opening one
        _WORKER_RUNS.popitem(last=False)
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.stages import open_stage

    stage = open_stage(mechs[0].deformer.input)
    live = []
    for m in mechs:
        ref = m.deformer
        prim = stage.GetPrimAtPath(ref.prim)
        if not prim:
            raise WrinkleError("not found on the worker's INPUT (a different file under "
                               "the same path?)", prim=ref.prim, attr=ref.input)
        d = Deformer(prim)
        d._rest, d.rest_source = ref.rest, ref.rest_source
        live.append(replace(m, deformer=d))
    _WORKER_RUNS[run] = (stage, live)
    return live


def _strain_task(run: str, mechs: Sequence, times: Sequence, kept: Sequence[bool],
                 fields: bool, static: bool) -> list:
    """One chunk of frames on a worker: its :class:`.strain_pass.FrameRecord` s
    (indexed within the chunk)."""
    from usdskin_wrinkles.pipeline import strain_pass as sp

    live = _resolved(run, mechs)
    local = {i for i, k in enumerate(kept) if k}
    return list(sp.strain_pass(live, list(times), local, fields=fields, static=static))


def dask_strain_pass(client, input_path: str, chunk: int | None = None
                     ) -> Callable[..., Iterator]:
    """A drop-in for :func:`.strain_pass.strain_pass` that runs the frames as Dask tasks
    on ``client``'s workers reading ``input_path``; same arguments, same records in the
    same order. ``chunk``: frames per task (default :func:`chunk_size`)."""

    def run_pass(meshes: Sequence, ptimes: Sequence, kept, fields: bool = True,
                 static: bool = False, step: Callable[[], None] | None = None
                 ) -> Iterator:
        return _run(client, input_path, meshes, ptimes, kept, fields, static, step, chunk)

    return run_pass


def _run(client, input_path: str, meshes: Sequence, ptimes: Sequence, kept, fields: bool,
         static: bool, step, chunk: int | None = None) -> Iterator:
    from usdskin_wrinkles.pipeline.strain_pass import strain_pass

    ptimes = list(ptimes)
    if static or not ptimes:  # one rest-pose frame: nothing to spread
        yield from strain_pass(meshes, ptimes, kept, fields=fields, static=static,
                               step=step)
        return
    n_workers = max(1, len(client.scheduler_info()["workers"]))
    size = int(chunk) if chunk else chunk_size(len(ptimes), n_workers)
    starts = list(range(0, len(ptimes), size))
    run = uuid.uuid4().hex[:12]
    # hash=False: a unique key per run (an equal payload of a run just finished would
    # share its content-hashed key while the scheduler is forgetting it: lost data)
    [mechs_f] = client.scatter([_shippable(meshes, input_path)], broadcast=True,
                               hash=False)
    window = max(2, 2 * n_workers)  # chunks in flight: bounds the client's memory
    pending: deque = deque()
    submitted = 0

    def submit_next() -> None:
        nonlocal submitted
        lo = starts[submitted]
        hi = min(lo + size, len(ptimes))
        fut = client.submit(_strain_task, run, mechs_f, ptimes[lo:hi],
                            [fi in kept for fi in range(lo, hi)], fields, static,
                            key=f"strain-{lo}-{run}", pure=False)
        pending.append((lo, fut))
        submitted += 1

    try:
        while submitted < len(starts) and len(pending) < window:
            submit_next()
        while pending:
            lo, fut = pending.popleft()
            records = fut.result()  # a chunk's WrinkleError (NaN points) re-raised here
            if submitted < len(starts):
                submit_next()
            for rec in records:
                if step:
                    step()
                yield replace(rec, index=lo + rec.index)
    finally:
        client.cancel([f for _, f in pending])
