"""Issue 15 item 1: the texture pass as Dask tasks (pipeline/_dask_backend.py).

A real ``dask scheduler`` with two ``dask worker`` processes, a LocalCluster whose
worker is SIGKILLed mid-bake, and the refusals (no Dask installed, an unreachable
scheduler, a worker that cannot write the texture folder, bad addresses): the output is
compared with ``--jobs 1`` file by file, bytes and layers
(``tools.compare_outputs``)."""

from __future__ import annotations

import hashlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import forehead
import pytest

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.tools.compare_outputs import compare_dirs

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.dask

RES = 32
BIN = Path(sys.executable).parent


#: texture claims (pipeline/_claims.py) are named after OUTPUT's path: not output data
CLAIMS = "*/.usdskin-wrinkles.*.claim"


def _files(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and not p.name.endswith(".claim")}


def _same_as_jobs1(src: Path, one: Path, other: Path) -> None:
    cmp = compare_dirs(one, other, ignore=[CLAIMS])
    assert cmp.ok, cmp.differences[:5]
    a, b = _files(one), _files(other)
    assert a == b  # every file, layers included, byte for byte; no stray temporaries
    assert sum(k.endswith(".exr") for k in a) == 2 * 5


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    root = tmp_path_factory.mktemp("dask")
    src = forehead.build(root / "in", frames=4, resolution=RES)
    one = root / "jobs1"
    one.mkdir()
    process_stage(src, one / "out.usda", resolution=RES, jobs=1, validate=False)
    return src, one


def _out(one: Path, name: str) -> Path:
    """An output folder beside ``jobs1`` (the layers sublayer INPUT by a relative path)."""
    out = one.parent / name
    out.mkdir()
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.subprocess
@pytest.mark.slow
def test_real_scheduler_and_two_workers_byte_identical_to_jobs_1(shot, tmp_path):
    src, one = shot
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file",
                               str(sched_file)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        procs += [subprocess.Popen([str(BIN / "dask"), "worker", "--scheduler-file",
                                    str(sched_file), "--nthreads", "1", "--no-dashboard",
                                    "--name", f"w{i}"], env=env,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                  for i in range(2)]
        with distributed.Client(scheduler_file=str(sched_file), timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
            out = _out(one, "two-workers")
            # the scheduler file, as farm queues (dask-jobqueue, dask-mpi) share it
            process_stage(src, out / "out.usda", resolution=RES,
                          scheduler=str(sched_file), validate=False)
            assert len(c.scheduler_info()["workers"]) == 2
        _same_as_jobs1(src, one, out)
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.parametrize("plugin", ["KillOnceMidBake", "KillOnceMidStrain"])
@pytest.mark.slow
def test_worker_killed_mid_task_is_retried_and_bytes_are_the_same(plugin, shot, tmp_path):
    """A worker SIGKILLed inside a bake (leaving a half-written temporary) or inside a
    strain chunk: the task is rerun elsewhere and the output is the bytes of --jobs 1
    (the temporary swept too)."""
    import dask_faults

    src, one = shot
    marker = tmp_path / "killed.pid"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as c:
        c.register_plugin(getattr(dask_faults, plugin)(str(marker)))
        out = _out(one, f"killed-{plugin}")
        process_stage(src, out / "out.usda", resolution=RES,
                      scheduler=cluster.scheduler_address, validate=False)
    pid = int(marker.read_text())  # a worker really died mid-task (pid, then SIGKILL)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    _same_as_jobs1(src, one, out)


@pytest.mark.slow
def test_strain_chunks_run_on_the_workers_with_smoothing_carried_across_chunks(
        shot, tmp_path, monkeypatch):
    """Temporal smoothing spans chunks (one frame per chunk here: 5 frames, 2 workers):
    the same bytes as ``--jobs 1 --smooth 3``, and the client measured no frame (its
    own strain pass is made to fail; the workers are other processes)."""
    from usdskin_wrinkles.pipeline import _dask_strain as dask_strain
    from usdskin_wrinkles.pipeline import strain_pass as sp

    src, one = shot
    ref = _out(one, "smooth-jobs1")
    process_stage(src, ref / "out.usda", resolution=RES, jobs=1, smooth=3, validate=False)
    assert dask_strain.chunk_size(5, 2) == 1  # so every frame is its own chunk

    def no_local_pass(meshes, ptimes, *a, **k):
        if ptimes != [None]:
            raise AssertionError("the client measured strain")
        yield from real(meshes, ptimes, *a, **k)

    real = sp.strain_pass
    monkeypatch.setattr(sp, "strain_pass", no_local_pass)
    out = _out(one, "smooth-dask")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        process_stage(src, out / "out.usda", resolution=RES, smooth=3,
                      scheduler=cluster.scheduler_address, validate=False)
    assert _files(ref) == _files(out)
    assert _files(ref) != _files(one)  # the smoothing changed the heights


def _stamps(folder: Path) -> dict[str, tuple[int, int]]:
    """``{texture name: (inode, mtime ns)}``: a texture written again changes both."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in sorted(folder.glob("*.exr"))}


@pytest.mark.slow
def test_a_failed_dask_run_resumes_without_measuring_or_baking_again(shot, tmp_path,
                                                                     monkeypatch,
                                                                     caplog):
    """Item 3: the Dask run that failed mid-bake recorded its strain pass and its finished
    frames; the same command with --reuse-textures measures no frame (counted at the
    strain pass's seam) and bakes only the frames that had not finished (counted by
    the files written), to the bytes of --jobs 1; once it commits, no record is left."""
    from dask_faults import FailFrame

    from usdskin_wrinkles.pipeline import _dask_strain as dask_strain
    from usdskin_wrinkles.pipeline._records import RECORD_GLOB, load_records

    src, one = shot
    out = _out(one, "resume")
    tex = out / "out_textures"
    caplog.set_level("WARNING", logger="usdskin_wrinkles")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as c:
        c.register_plugin(FailFrame(4.0))
        with pytest.raises(WrinkleError, match="injected failure"):
            process_stage(src, out / "out.usda", resolution=RES,
                          scheduler=cluster.scheduler_address, validate=False)
    assert not (out / "out.usda").exists()
    assert "--reuse-textures resumes" in caplog.text
    records = sorted(tex.glob(RECORD_GLOB))
    assert records and all(".resume." in p.name for p in records)
    rec = load_records(tex, next(iter(_keys(records))))
    assert len(rec.frames) == 5 and "4.0" not in rec.textures
    finished = {f"{kind}.{int(float(t)):04d}.exr" for t in rec.textures
                for kind in ("height", "normal")}
    before = _stamps(tex / "Skin")

    measured = []
    real = dask_strain.dask_strain_pass

    def counting(client, input_path):
        run = real(client, input_path)

        def run_pass(meshes, ptimes, *a, **k):
            measured.extend(ptimes)
            return run(meshes, ptimes, *a, **k)

        return run_pass

    monkeypatch.setattr(dask_strain, "dask_strain_pass", counting)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        process_stage(src, out / "out.usda", resolution=RES, reuse_textures=True,
                      scheduler=cluster.scheduler_address, validate=False)
    assert measured == []  # every frame's strain replayed from the records
    after = _stamps(tex / "Skin")
    rebaked = {n for n in after if before.get(n) != after[n]}
    assert rebaked == set(after) - finished and "height.0004.exr" in rebaked
    assert not list(tex.glob(RECORD_GLOB))  # spent once the layer committed
    _same_as_jobs1(src, one, out)


@pytest.mark.slow
def test_a_failed_rerun_resumes_in_its_own_folder_and_the_old_output_stays_whole(
        shot, tmp_path):
    """A complete OUTPUT exists (textures in Skin/); a Dask rerun writes beside it, in
    Skin.1/, and fails mid-bake: the old output is untouched. The resume writes into
    Skin.1/ too (the records' manifests name it), not over the old output's files, and
    once it commits the old files are removed."""
    from dask_faults import FailFrame

    src, one = shot
    out = _out(one, "resume-slot")
    process_stage(src, out / "out.usda", resolution=RES, jobs=1, validate=False)
    old = out / "out_textures" / "Skin"
    stamps = _stamps(old)
    layer_bytes = (out / "out.usda").read_bytes()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as c:
            c.register_plugin(FailFrame(4.0))
            with pytest.raises(WrinkleError, match="injected failure"):
                process_stage(src, out / "out.usda", resolution=RES,
                              scheduler=cluster.scheduler_address, validate=False)
        assert _stamps(old) == stamps and (out / "out.usda").read_bytes() == layer_bytes
        assert (out / "out_textures" / "Skin.1").is_dir()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        process_stage(src, out / "out.usda", resolution=RES, reuse_textures=True,
                      scheduler=cluster.scheduler_address, validate=False)
    new = out / "out_textures" / "Skin.1"
    ref = one / "out_textures" / "Skin"
    assert {p.name: p.read_bytes() for p in new.glob("*.exr")} == \
        {p.name: p.read_bytes() for p in ref.glob("*.exr")}
    assert _named_folders(out / "out.data.usdc") == {"Skin.1"}
    assert not list(old.glob("*.exr"))  # the old output's files, spent after the commit


def _named_folders(layer_file: Path) -> set[str]:
    """The folder names of every texture asset path a layer holds (any time sample)."""
    from pxr import Sdf

    layer = Sdf.Layer.OpenAsAnonymous(str(layer_file))
    found: set[str] = set()

    def visit(path):
        if path.IsPropertyPath() and layer.GetAttributeAtPath(path) is not None:
            for t in layer.ListTimeSamplesForPath(path):
                v = layer.QueryTimeSample(path, t)
                if isinstance(v, Sdf.AssetPath) and v.path.endswith(".exr"):
                    found.add(Path(v.path).parent.name)

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return found


def _keys(records: list[Path]) -> set[str]:
    import json

    import numpy as np

    out = set()
    for p in records:
        with np.load(p) as z:
            out.add(json.loads(bytes(z["header"]).decode())["key"])
    return out


@pytest.mark.slow
def test_back_to_back_runs_on_one_cluster(shot):
    """A farm wrapper submits shot after shot to one long-lived scheduler and its
    workers (which keep the earlier runs' stages): the same shot twice in quick
    succession gives the bytes of --jobs 1 both times. (Within one client an equal
    payload used to share its content-hashed scatter key with the run before; the
    chunking property test below reproduced that.)"""
    src, one = shot
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        outs = [_out(one, f"back-to-back-{i}") for i in range(2)]
        for out in outs:
            process_stage(src, out / "out.usda", resolution=RES,
                          scheduler=cluster.scheduler_address, validate=False)
    for out in outs:
        _same_as_jobs1(src, one, out)


@pytest.mark.slow
def test_local_cluster_scheduler_same_bytes(shot, tmp_path):
    src, one = shot
    out = _out(one, "local")
    rc = cli_main(["process", str(src), "-o", str(out / "out.usda"), "--resolution",
                   str(RES), "--scheduler", "local:2", "--no-validate", "-q"])
    assert rc == 0
    _same_as_jobs1(src, one, out)


def test_without_dask_one_line_how_to_install(shot, tmp_path, monkeypatch, capsys):
    src, _ = shot
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "o.usda"), "--scheduler",
                   "local:2"])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1
    assert "pip install 'usdskin-wrinkles[dask]'" in err
    assert not (tmp_path / "o.usda").exists() and not (tmp_path / "o_textures").exists()


def test_unreachable_scheduler_one_line_before_any_work(shot, tmp_path, monkeypatch,
                                                         capsys):
    from usdskin_wrinkles.pipeline import _dask_backend as dask_backend

    src, _ = shot
    monkeypatch.setattr(dask_backend, "CONNECT_TIMEOUT", 2.0)
    addr = f"tcp://127.0.0.1:{_free_port()}"
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "o.usda"), "--scheduler", addr])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1
    assert "unreachable" in err and addr in err
    assert not (tmp_path / "o_textures").exists()  # nothing made


def test_scheduler_file_missing_or_stale_is_one_line(shot, tmp_path, monkeypatch, capsys):
    import json

    from usdskin_wrinkles.pipeline import _dask_backend as dask_backend

    src, _ = shot
    missing = tmp_path / "nowhere" / "scheduler.json"
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "o.usda"), "--scheduler",
                   str(missing)])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and str(missing) in err
    stale = tmp_path / "scheduler.json"  # a scheduler that has gone away
    stale.write_text(json.dumps({"address": f"tcp://127.0.0.1:{_free_port()}",
                                 "type": "Scheduler"}))
    monkeypatch.setattr(dask_backend, "CONNECT_TIMEOUT", 2.0)
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "o.usda"), "--scheduler",
                   str(stale)])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "unreachable" in err
    assert not (tmp_path / "o_textures").exists()


@pytest.mark.parametrize("spec", ["local:0", "local:x", "127.0.0.1", "tcp://host", ""])
def test_bad_scheduler_addresses(spec, shot, tmp_path, capsys):
    src, _ = shot
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "o.usda"), "--scheduler", spec])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "--scheduler" in err


def test_worker_that_cannot_write_the_texture_folder_is_named(tmp_path):
    from usdskin_wrinkles.pipeline._dask_backend import check_workers

    missing = tmp_path / "not-shared" / "Skin"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as c:
        with pytest.raises(WrinkleError) as e:
            check_workers(c, [tmp_path], [missing])
        msg = str(e.value)
        worker = next(iter(c.scheduler_info()["workers"]))
        assert str(missing) in msg and worker in msg and "\n" not in msg
        with pytest.raises(WrinkleError, match="cannot read INPUT"):
            check_workers(c, [tmp_path / "in.usda"], [tmp_path])


@pytest.fixture(scope="module")
def mechanics(shot):
    """The shot's mechanics and visited frames, captured from a real run."""
    from usdskin_wrinkles.pipeline import process as proc

    src, one = shot
    got = {}
    real = proc._strain_and_write

    def capture(meshes, times, *a, **k):
        got["mechs"], got["times"] = [m.mech for m in meshes], list(times)
        return real(meshes, times, *a, **k)

    out = one.parent / "capture"
    out.mkdir()
    mp = pytest.MonkeyPatch()
    mp.setattr(proc, "_strain_and_write", capture)
    try:
        process_stage(src, out / "out.usda", resolution=RES, validate=False)
    finally:
        mp.undo()
    return src, got["mechs"], got["times"]


def _same_records(a, b) -> None:
    import numpy as np

    assert [(r.index, r.time, r.kept) for r in a] == [(r.index, r.time, r.kept) for r in b]
    for ra, rb in zip(a, b, strict=True):
        for ma, mb in zip(ra.meshes, rb.meshes, strict=True):
            for name in ("curve_heights", "curve_strains"):
                for x, y in zip(getattr(ma, name), getattr(mb, name), strict=True):
                    assert np.array_equal(x, y)
            for name in ("strain", "strain_direction", "compression", "guides",
                         "uv_strain"):
                x, y = getattr(ma, name), getattr(mb, name)
                assert (x is None) == (y is None), name
                if x is not None:
                    assert x.dtype == y.dtype and np.array_equal(x, y), name


@pytest.mark.slow
def test_strain_records_are_the_same_whatever_the_chunking(mechanics):
    """Property: for any chunk size and any requested sub-range (the rest visited as
    smoothing margins), the Dask pass yields the local pass's records, bit for bit and
    in order (hypothesis draws the cases; two worker processes)."""
    from dataclasses import replace

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from usdskin_wrinkles.pipeline._dask_strain import dask_strain_pass
    from usdskin_wrinkles.pipeline.strain_pass import strain_pass
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.stages import open_stage

    src, mechs, times = mechanics
    stage = open_stage(str(src))  # the run's stage is gone: live deformers for the local pass
    live = []
    for m in mechs:
        d = Deformer(stage.GetPrimAtPath(m.deformer.path))
        d._rest, d.rest_source = m.deformer._rest, m.deformer.rest_source
        live.append(replace(m, deformer=d))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:

        @settings(max_examples=12, deadline=None,
                  suppress_health_check=[HealthCheck.function_scoped_fixture])
        @given(chunk=st.integers(1, 7), lo=st.integers(0, 4), n=st.integers(1, 5),
               fields=st.booleans())
        def check(chunk, lo, n, fields):
            kept = range(lo, min(lo + n, len(times)))
            local = list(strain_pass(live, times, kept, fields=fields))
            steps = []
            remote = list(dask_strain_pass(client, str(src), chunk)(
                live, times, kept, fields=fields, step=lambda: steps.append(1)))
            _same_records(local, remote)
            assert len(steps) == len(times)

        check()


@pytest.mark.slow
def test_long_lived_workers_see_an_edited_input(shot, tmp_path):
    """Workers keep the stages of earlier runs, whose layers a plain reopen would serve
    stale; after INPUT is edited, the next run on the same cluster bakes the edit (the
    bytes of --jobs 1 on the edited input), because each worker checks its layers
    against the client's (path, size, mtime) and reloads."""
    import shutil

    import numpy as np
    from pxr import Usd, UsdGeom

    src, _ = shot
    edit = tmp_path / "in"
    shutil.copytree(src.parent, edit)
    src2 = edit / src.name
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        process_stage(src2, tmp_path / "before" / "out.usda", resolution=RES,
                      scheduler=cluster.scheduler_address, validate=False)
        stage = Usd.Stage.Open(str(src2))
        pa = UsdGeom.Mesh(stage.GetPrimAtPath("/Forehead/Skin")).GetPointsAttr()
        for t in pa.GetTimeSamples():  # a stronger expression: other strains, heights
            rest = np.asarray(pa.Get(0), np.float64)
            p = np.asarray(pa.Get(t), np.float64)
            pa.Set((rest + 1.5 * (p - rest)).astype(np.float32), t)
        stage.GetRootLayer().Save()
        del stage
        process_stage(src2, tmp_path / "after" / "out.usda", resolution=RES,
                      scheduler=cluster.scheduler_address, validate=False)
    process_stage(src2, tmp_path / "ref" / "out.usda", resolution=RES, jobs=1,
                  validate=False)
    ref = {k: v for k, v in _files(tmp_path / "ref").items()}
    assert _files(tmp_path / "after") == ref
    assert _files(tmp_path / "before") != ref  # the edit did change the output


@pytest.mark.slow
def test_workers_with_several_threads_give_the_same_bytes(shot):
    """dask-jobqueue starts workers with several threads: chunks and frames baked at the
    same time on one worker (per-thread mechanics, a copied normal image) give the
    bytes of --jobs 1."""
    src, one = shot
    with distributed.LocalCluster(n_workers=1, threads_per_worker=3, processes=True,
                                  dashboard_address=None) as cluster:
        out = _out(one, "threads")
        process_stage(src, out / "out.usda", resolution=RES, smooth=0,
                      scheduler=cluster.scheduler_address, validate=False)
    _same_as_jobs1(src, one, out)


def test_a_worker_whose_input_differs_is_refused_in_one_line(shot):
    """A worker whose layer files differ from the client's (another copy under the same
    path, a changed sublayer) is refused with one line naming the layer."""
    import numpy as np

    from usdskin_wrinkles.pipeline._dask_strain import DeformerRef, _open_input
    from usdskin_wrinkles.usd.stages import layer_fingerprints, open_stage

    src, _ = shot
    fps = layer_fingerprints(open_stage(str(src)))
    assert fps and all(size is not None for _, size, _ in fps)
    path, size, mtime = fps[0]
    ok = DeformerRef(str(src), "/Forehead/Skin", np.zeros((1, 3)), "x", tuple(fps))
    assert _open_input(ok) is not None
    wrong = DeformerRef(str(src), "/Forehead/Skin", np.zeros((1, 3)), "x",
                        ((path, size + 1, mtime), *fps[1:]))
    with pytest.raises(WrinkleError) as e:
        _open_input(wrong)
    assert path in str(e.value) and "\n" not in str(e.value)


def test_a_task_lost_with_its_workers_is_one_line():
    """Dask gives up on a task whose workers keep dying (KilledWorker: out of memory, a
    native crash): the run ends with one line naming the task, not a traceback."""
    from usdskin_wrinkles.pipeline._dask_backend import task_result

    class Lost:
        key = "bake-frame-3-abc"

        def result(self):
            from types import SimpleNamespace

            raise distributed.KilledWorker(
                "bake-frame-3-abc", SimpleNamespace(address="tcp://10.0.0.7:4000"), 3)

    with pytest.raises(WrinkleError) as e:
        task_result(Lost())
    msg = str(e.value)
    assert "bake-frame-3-abc" in msg and "too many times" in msg and "\n" not in msg
    assert "tcp://10.0.0.7:4000" in msg
