"""Issue 15 item 3: a merge over finished farm chunks reuses their recorded per-frame
results (pipeline/_records.py): no strain measured, no texture written when every
manifest matches (counted, not timed); a changed texture is baked again; records of
other inputs are not reused; the merged output equals one run."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import forehead
import pytest

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline import bake, strain_pass
from usdskin_wrinkles.pipeline._records import RECORD_GLOB
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.tools.compare_outputs import compare_dirs

RES = 32
IGNORE = ["*/.usdskin-wrinkles.*"]  # the chunks' records (and claims): not output


class Counter:
    """Counts the strain measurements (one per mesh and visited frame) and the texture
    files written."""

    def __init__(self, monkeypatch) -> None:
        self.strain = 0
        self.writes: list[str] = []
        real_frame, real_write = strain_pass._mesh_frame, bake.write_texture

        def mesh_frame(*a, **k):
            self.strain += 1
            return real_frame(*a, **k)

        def write_texture(path, *a, **k):
            self.writes.append(Path(path).name)
            return real_write(path, *a, **k)

        monkeypatch.setattr(strain_pass, "_mesh_frame", mesh_frame)
        monkeypatch.setattr(bake, "write_texture", write_texture)


@pytest.fixture()
def farm(tmp_path):
    src = forehead.build(tmp_path / "in", frames=6, resolution=RES)
    one = tmp_path / "one"
    one.mkdir()
    process_stage(src, one / "out.usda", resolution=RES, smooth=3, validate=False)
    out = tmp_path / "farm"
    out.mkdir()
    tex = out / "out_textures"
    for frames in ("0:2", "3:6"):
        process_stage(src, None, textures_dir=tex, frames=frames, resolution=RES,
                      write_layer=False, smooth=3, validate=False)
    assert len(list(tex.glob(RECORD_GLOB))) == 2
    return src, one, out


def _merge(src, out, monkeypatch, smooth: int = 3) -> Counter:
    """The final ``--reuse-textures`` run (``smooth``: the chunks' window), counted."""
    c = Counter(monkeypatch)
    process_stage(src, out / "out.usda", resolution=RES, smooth=smooth,
                  reuse_textures=True, validate=False, jobs=1)
    return c


def _failing_at(frame: float):
    """``workers.bake_frame`` that raises at ``frame`` (a bad frame mid-bake)."""
    from usdskin_wrinkles.core.errors import WrinkleError

    real = bake.bake_frame

    def bake_frame(plan, t, *a, **k):
        if t == frame:
            raise WrinkleError("injected failure", prim=plan.path, frame=t)
        return real(plan, t, *a, **k)

    return bake_frame


def test_merge_recomputes_nothing_when_every_manifest_matches(farm, monkeypatch):
    src, one, out = farm
    c = _merge(src, out, monkeypatch)
    assert c.strain == 0 and c.writes == []
    cmp = compare_dirs(one, out, ignore=IGNORE)
    assert cmp.ok, cmp.differences[:5]
    assert cmp.samples > 0


def test_without_records_the_merge_measures_every_frame(farm, monkeypatch, caplog):
    src, one, out = farm
    for p in (out / "out_textures").glob(RECORD_GLOB):
        p.unlink()
    caplog.set_level("WARNING", logger="usdskin_wrinkles")
    c = _merge(src, out, monkeypatch)
    assert "no manifest proves a texture the same" in caplog.text
    # 7 frames, 1 mesh: no manifest proves the existing textures the same (issue 11,
    # item 4), so every frame is measured and baked again, to the same bytes
    assert c.strain == 7 and len(c.writes) == 14
    assert compare_dirs(one, out, ignore=IGNORE).ok


def test_a_changed_texture_is_baked_again(farm, monkeypatch, caplog):
    src, one, out = farm
    victim = out / "out_textures" / "Skin" / "normal.0004.exr"
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])  # truncated
    caplog.set_level("INFO", logger="usdskin_wrinkles")
    c = _merge(src, out, monkeypatch)
    assert c.strain == 0
    assert sorted(c.writes) == ["height.0004.exr", "normal.0004.exr"]
    assert "normal.0004.exr does not match the farm manifest" in caplog.text
    assert victim.read_bytes() == data
    assert compare_dirs(one, out, ignore=IGNORE).ok


def test_records_of_other_inputs_are_not_reused(farm, monkeypatch):
    src, one, out = farm
    st = os.stat(src)
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the input "changed"
    c = _merge(src, out, monkeypatch)
    assert c.strain == 7
    assert compare_dirs(one, out, ignore=IGNORE).ok


@pytest.mark.dask
@pytest.mark.slow
def test_dynamic_micro_chunks_merge_and_dask_equal_one_run(tmp_path, monkeypatch):
    """Dynamic micro structure (texture-space strain tensors per frame, issue 16): the
    chunks record the tensors, the merge replays them (no strain measured, nothing
    baked), and Dask workers get them with each frame's task: the same bytes."""
    from fixtures_stages import dynamic_forehead_stage

    src = dynamic_forehead_stage(tmp_path)
    one = tmp_path / "one"
    process_stage(src, one / "out.usda", validate=False)
    farm = tmp_path / "farm"
    for frames in ("0:0", "1:2"):
        process_stage(src, None, textures_dir=farm / "out_textures", frames=frames,
                      write_layer=False, validate=False)
    c = Counter(monkeypatch)
    process_stage(src, farm / "out.usda", reuse_textures=True, validate=False)
    assert c.strain == 0 and c.writes == []
    assert compare_dirs(one, farm, ignore=IGNORE).ok
    monkeypatch.undo()
    pytest.importorskip("distributed")
    dask = tmp_path / "dask"
    process_stage(src, dask / "out.usda", scheduler="local:2", validate=False)
    cmp = compare_dirs(one, dask, ignore=IGNORE)
    assert cmp.ok, cmp.differences[:3]


def test_a_failed_local_run_resumes_baking_only_the_unfinished_frames(tmp_path,
                                                                      monkeypatch,
                                                                      caplog):
    """A ``--jobs 1`` run that fails at frame 4 leaves the manifest of frames 0-3; the
    same command with --reuse-textures bakes frames 4-6 only (counted), to the bytes
    of one clean run, and leaves no record once its layer commits."""
    from usdskin_wrinkles.core.errors import WrinkleError

    src = forehead.build(tmp_path / "in", frames=6, resolution=RES)
    one = tmp_path / "one"
    one.mkdir()
    process_stage(src, one / "out.usda", resolution=RES, validate=False)
    out = tmp_path / "resume"
    out.mkdir()
    caplog.set_level("WARNING", logger="usdskin_wrinkles")
    with monkeypatch.context() as m:
        from usdskin_wrinkles.pipeline import _workers as workers

        m.setattr(workers, "bake_frame", _failing_at(4.0))
        with pytest.raises(WrinkleError, match="injected failure"):
            process_stage(src, out / "out.usda", resolution=RES, validate=False, jobs=1)
    assert "4 frame(s) finished" in caplog.text and not (out / "out.usda").exists()
    tex = out / "out_textures"
    assert [p.name for p in tex.glob(RECORD_GLOB)] and \
        all(".resume." in p.name for p in tex.glob(RECORD_GLOB))
    c = _merge(src, out, monkeypatch, smooth=0)
    assert sorted(c.writes) == sorted(f"{k}.{f:04d}.exr" for k in ("height", "normal")
                                      for f in (4, 5, 6))
    assert c.strain == 7  # a local run records no strain: measured again (< 1 % of a bake)
    assert not list(tex.glob(RECORD_GLOB))
    cmp = compare_dirs(one, out, ignore=IGNORE)
    assert cmp.ok, cmp.differences[:5]


def test_a_resume_ignores_records_of_other_inputs_when_choosing_its_folder(
        farm, monkeypatch):
    """OUTPUT comes from a merge into Skin/ (its chunks' records stay). The input is
    edited, a rerun writes beside it in Skin.1/ and fails at frame 4; the resume
    writes into Skin.1/ too: the chunks' records (another key) that name Skin/ do not
    send it over the committed output's files."""
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.pipeline import _workers as workers

    src, one, out = farm
    process_stage(src, out / "out.usda", resolution=RES, smooth=3, reuse_textures=True,
                  validate=False, jobs=1)
    live = out / "out_textures" / "Skin"
    stamps = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in live.glob("*.exr")}
    st = os.stat(src)
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # "edited": a new key
    with monkeypatch.context() as m:
        m.setattr(workers, "bake_frame", _failing_at(4.0))
        with pytest.raises(WrinkleError, match="injected failure"):
            process_stage(src, out / "out.usda", resolution=RES, smooth=3,
                          validate=False, jobs=1)
    assert (out / "out_textures" / "Skin.1" / "height.0003.exr").is_file()
    process_stage(src, out / "out.usda", resolution=RES, smooth=3, reuse_textures=True,
                  validate=False, jobs=1)
    assert {p.name: (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in live.glob("*.exr")} == stamps  # never written over
    from pxr import Usd

    stage = Usd.Stage.Open(str(out / "out.usda"))
    attr = stage.GetPrimAtPath("/Forehead/Skin").GetAttribute("skinWrinkles:heightMap")
    assert {Path(attr.Get(t).path).parent.name for t in attr.GetTimeSamples()} == {"Skin.1"}
    for p in (out / "out_textures" / "Skin.1").glob("*.exr"):
        assert p.read_bytes() == (one / "out_textures" / "Skin" / p.name).read_bytes()


@pytest.mark.subprocess
@pytest.mark.slow
def test_a_run_killed_outright_resumes_from_its_last_batch_of_finished_frames(
        tmp_path, monkeypatch):
    """SIGKILL (a farm's hard preemption, the OOM killer) gives a run no chance to write
    anything: the finished frames noted in batches (here of 2) as the bake went are
    what the resume trusts. Killed while baking frame 5, with frames 0-3 written out
    and frame 4 still in the unwritten batch, the resume bakes frames 4-6 only."""
    import signal
    import subprocess

    src = forehead.build(tmp_path / "in", frames=6, resolution=RES)
    one = tmp_path / "one"
    one.mkdir()
    process_stage(src, one / "out.usda", resolution=RES, validate=False)
    out = tmp_path / "killed"
    out.mkdir()
    code = f"""
import os, signal, sys
sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
import usdskin_wrinkles.usd
from usdskin_wrinkles.pipeline import _records as records, _workers as workers
from usdskin_wrinkles.pipeline.process import process_stage
records.RESUME_STAT_BATCH = 2
real = workers.bake_frame
def bake_frame(plan, t, *a, **k):
    if t == 5.0:
        os.kill(os.getpid(), signal.SIGKILL)
    return real(plan, t, *a, **k)
workers.bake_frame = bake_frame
process_stage({str(src)!r}, {str(out / "out.usda")!r}, resolution={RES}, jobs=1,
              validate=False)
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
    assert not (out / "out.usda").exists()
    c = _merge(src, out, monkeypatch, smooth=0)
    assert sorted(c.writes) == sorted(f"{k}.{f:04d}.exr" for k in ("height", "normal")
                                      for f in (4, 5, 6))
    cmp = compare_dirs(one, out, ignore=IGNORE)
    assert cmp.ok, cmp.differences[:5]


@pytest.mark.subprocess
@pytest.mark.slow
def test_chunks_run_as_separate_processes_are_reused_by_the_merge(tmp_path, monkeypatch):
    """The farm case: each chunk is its own process (here with different string-hash
    seeds, as on different machines). Their records must key the same as the merge's:
    the merge measures no strain and writes no texture. (A key made from the repr of a
    frozenset of authored names differed per process, so this reused nothing.)"""
    import subprocess

    src = forehead.build(tmp_path / "in", frames=6, resolution=RES)
    out = tmp_path / "farm"
    out.mkdir()
    tex = out / "out_textures"
    exe = Path(sys.executable).parent / "usdskin-wrinkles"
    for seed, frames in (("1", "0:2"), ("2", "3:6")):
        r = subprocess.run([str(exe), "process", str(src), "--textures", str(tex),
                            "--frames", frames, "--resolution", str(RES), "--no-layer",
                            "--no-validate", "-q"],
                           env=dict(os.environ, PYTHONHASHSEED=seed),
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
    c = _merge(src, out, monkeypatch, smooth=0)
    assert c.strain == 0 and c.writes == []
