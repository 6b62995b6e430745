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

import contextlib
import math
import uuid
from collections import deque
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
        layers: the client's ``usd.stages.layer_fingerprints`` of INPUT (path, size,
            mtime of every layer file): a worker whose INPUT differs is refused (an
            INPUT edited between runs is reloaded, :func:`_open_input`).
    """

    input: str
    prim: str
    rest: np.ndarray
    rest_source: str
    layers: tuple = ()


def chunk_size(n_frames: int, n_workers: int) -> int:
    """Frames per strain task: about four chunks per worker, 1 to :data:`MAX_CHUNK`."""
    return max(1, min(MAX_CHUNK, math.ceil(n_frames / max(1, 4 * n_workers))))


def _shippable(mechs: Sequence, input_path: str, layers: Sequence[tuple]) -> list:
    """The mechanics with each deformer replaced by its :class:`DeformerRef`."""
    return [replace(m, deformer=DeformerRef(str(input_path), m.deformer.path,
                                            m.deformer.rest_points(),
                                            m.deformer.rest_source, tuple(layers)))
            for m in mechs]


def _same_files(a: Sequence[tuple], b: Sequence[tuple]) -> tuple | None:
    """The first layer whose (path, size, mtime to the second) differs, or None (whole
    seconds: some network filesystems show other clients coarser times)."""
    def norm(fps):
        return {(p, s, None if m is None else m // 1_000_000_000) for p, s, m in fps}

    diff = norm(a) ^ norm(b)
    return min(diff, key=str) if diff else None


def _worker_name() -> str:
    """This worker's address (``"this worker"`` outside a Dask worker)."""
    try:
        import distributed

        return str(distributed.get_worker().address)
    except (ImportError, ValueError):
        return "(this worker)"


def _open_input(ref: DeformerRef):
    """INPUT opened on this worker, checked to be the client's (layer by layer).

    A stage of an earlier run still held here shares its layers, which a plain open
    serves as they were loaded even if the files changed since: ``Reload`` re-reads
    every layer whose file changed (a stat per layer otherwise)."""
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.usd.stages import layer_fingerprints, open_stage

    stage = open_stage(ref.input)
    stage.Reload()
    if ref.layers:
        bad = _same_files(layer_fingerprints(stage), ref.layers)
        if bad is not None:
            raise WrinkleError(f"Dask worker {_worker_name()} does not see the client's "
                               "INPUT (a missing, different or changed layer file: "
                               "workers need the shared filesystem under the same paths)",
                               attr=str(bad[0]))
    return stage


def _resolved(run: str, mechs: Sequence) -> list:
    """This thread's mechanics with live deformers (INPUT opened once per run and
    worker; the scattered mechanics deep-copied for a second thread), held by the
    worker's ``backends._dask_state.WorkerState``."""
    import copy

    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.pipeline.backends._dask_state import worker_state
    from usdskin_wrinkles.usd.deform import Deformer

    state = worker_state()
    live = state.live(run)
    if live is not None:
        return live
    with state.lock:
        stage = state.stage(run, lambda: _open_input(mechs[0].deformer))
        shared = state.shared(run)  # another thread uses the scattered ones
        live = []
        for m in mechs:
            ref = m.deformer
            prim = stage.GetPrimAtPath(ref.prim)
            if not prim:
                raise WrinkleError(f"not found on the INPUT Dask worker {_worker_name()} "
                                   "reads (a different file under the same path?)",
                                   prim=ref.prim, attr=ref.input)
            d = Deformer(prim)
            d._rest, d.rest_source = ref.rest, ref.rest_source
            own = copy.deepcopy(replace(m, deformer=None)) if shared else m
            live.append(replace(own, deformer=d))
        state.keep_live(run, live)
        return live


def _strain_task(run: str, mechs: Sequence, times: Sequence, kept: Sequence[bool],
                 fields: bool, static: bool) -> list:
    """One chunk of frames on a worker: its :class:`.strain_pass.FrameRecord` s
    (indexed within the chunk)."""
    from usdskin_wrinkles.pipeline import strain_pass as sp
    from usdskin_wrinkles.usd.stages import usd_errors_as

    live = _resolved(run, mechs)
    local = {i for i, k in enumerate(kept) if k}
    # one line on the client, not a remote traceback
    with usd_errors_as("USD error on a Dask worker", attr=str(mechs[0].deformer.input)):
        return list(sp.strain_pass(live, list(times), local, fields=fields,
                                   static=static))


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
    from usdskin_wrinkles.pipeline._dask_backend import task_result
    from usdskin_wrinkles.pipeline.strain_pass import strain_pass

    ptimes = list(ptimes)
    if static or not ptimes:  # one rest-pose frame: nothing to spread
        yield from strain_pass(meshes, ptimes, kept, fields=fields, static=static,
                               step=step)
        return
    from usdskin_wrinkles.pipeline.backends._dask_state import register

    register(client)  # the per-worker state (once per cluster)
    n_workers = max(1, len(client.scheduler_info()["workers"]))
    size = int(chunk) if chunk else chunk_size(len(ptimes), n_workers)
    starts = list(range(0, len(ptimes), size))
    run = uuid.uuid4().hex[:12]
    # hash=False: a unique key per run (an equal payload of a run just finished would
    # share its content-hashed key while the scheduler is forgetting it: lost data)
    from usdskin_wrinkles.usd.stages import layer_fingerprints

    layers = layer_fingerprints(meshes[0].deformer.prim.GetStage())
    [mechs_f] = client.scatter([_shippable(meshes, input_path, layers)], broadcast=True,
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
            records = task_result(fut)  # a chunk's WrinkleError (NaN points) re-raised
            if submitted < len(starts):
                submit_next()
            for rec in records:
                if step:
                    step()
                yield replace(rec, index=lo + rec.index)
    finally:  # done, failed or closed early: no chunk left running for nothing
        if pending:
            with contextlib.suppress(Exception):  # the client may be closing already
                client.cancel([f for _, f in pending])
