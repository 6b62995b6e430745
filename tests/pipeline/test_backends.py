"""The backend seam (issue 20): ``pipeline.backends``.

Every backend answers the same small protocol; the one choice is made by
``open_backend`` from the options; record replay wraps any backend and hands the
wrapped one exactly the frames no manifest proves. The bytes are the same on every
backend (tests/test_cli_farm.py, tests/test_dask_farm.py and the profiles compare them).
"""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from usdskin_wrinkles.pipeline.backends import Backend, open_backend
from usdskin_wrinkles.pipeline.backends.local import InProcess, Processes
from usdskin_wrinkles.pipeline.backends.replay import Replay

PROTOCOL = ("check", "strain_pass", "bake", "close")


def _params(fn) -> list[str]:
    return [p for p in inspect.signature(fn).parameters if p != "self"]


@pytest.mark.parametrize("cls", [InProcess, Processes, Replay])
def test_every_backend_has_the_protocol_s_methods_and_parameters(cls):
    for name in PROTOCOL:
        assert _params(getattr(cls, name)) == _params(getattr(Backend, name)), name


def test_the_dask_backend_has_the_protocol_too():
    pytest.importorskip("distributed")
    from usdskin_wrinkles.pipeline.backends.dask import Dask

    for name in PROTOCOL:
        assert _params(getattr(Dask, name)) == _params(getattr(Backend, name)), name
    assert Dask.records_strain is True  # a layered Dask run records its strain pass


def test_open_backend_picks_in_process_or_processes(tmp_path):
    with open_backend(1, None, tmp_path / "in.usda") as b:
        assert type(b) is InProcess and b.jobs == 1
    with open_backend(3, None, tmp_path / "in.usda") as b:
        assert type(b) is Processes and b.jobs == 3


class _Recorded:
    """A ``records.Recorded`` with a manifest for some frames (no strain records)."""

    def __init__(self, textures: dict) -> None:
        self.textures, self.frames = textures, {}


class _Spy(InProcess):
    """The wrapped backend, recording what it is asked to bake."""

    def __init__(self) -> None:
        self.baked: list = []

    def bake(self, plans, times, heights, strains=None, skip_existing=False, step=None,
             finished=None) -> None:
        self.baked.append((list(times), list(heights),
                           None if strains is None else list(strains)))
        for t in times:
            if finished is not None:
                finished(t)


def test_replay_bakes_exactly_the_frames_no_manifest_proves(tmp_path, monkeypatch):
    from usdskin_wrinkles.pipeline import _records as records

    times = [1.0, 2.0, 3.0, 4.0]
    # frames 1 and 3 listed and verified, 2 listed but its file changed, 4 unlisted
    recorded = _Recorded({repr(t): {} for t in (1.0, 2.0, 3.0)})
    monkeypatch.setattr(records, "verified_frames",
                        lambda root, rec, plans, ts: {1.0, 3.0})
    inner = _Spy()
    done: list = []
    Replay(inner, recorded, tmp_path).bake([], times, ["h1", "h2", "h3", "h4"],
                                           ["s1", "s2", "s3", "s4"], finished=done.append)
    assert inner.baked == [([2.0, 4.0], ["h2", "h4"], ["s2", "s4"])]
    assert sorted(done) == times  # every frame reported finished once
    assert len(done) == len(set(done))


def test_replay_without_a_manifest_hands_everything_on(tmp_path):
    inner = _Spy()
    Replay(inner, _Recorded({}), Path(tmp_path)).bake([], [1.0, 2.0], ["a", "b"])
    assert inner.baked == [([1.0, 2.0], ["a", "b"], None)]


def _state_probe():
    """On a worker: the plugin's thread setting and its INPUT stage cache at work."""
    from usdskin_wrinkles.pipeline.backends._dask_state import worker_state

    st = worker_state()
    opened: list = []
    with st.lock:
        for run in ["a", "b", "a", "c", "d"]:
            st.stage(run, lambda run=run: opened.append(run) or f"stage-{run}")
    return st.threads, opened, list(st._stages)


def test_dask_worker_state_lives_in_a_worker_plugin():
    distributed = pytest.importorskip("distributed")
    import os

    from usdskin_wrinkles.pipeline.backends._dask_state import MAX_RUNS, PLUGIN_NAME, register

    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        register(client)
        register(client)  # idempotent: the state (and its cache) is kept
        threads, opened, kept = client.submit(_state_probe, pure=False).result()
        names = next(iter(client.run(lambda dask_worker: sorted(dask_worker.plugins))
                          .values()))
    assert PLUGIN_NAME in names
    cores = len(os.sched_getaffinity(0))
    assert threads == max(1, cores // 2)  # the host's cores shared by its 2 threads
    assert opened == ["a", "b", "c", "d"]  # INPUT opened once per run
    assert MAX_RUNS == 3 and kept == ["a", "c", "d"]  # the oldest run dropped first
