"""Issue 24, cause 7: resource and input checks before work. Each bad input: one line,
a non-zero exit, nothing written, no traceback, done within its timeout."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt
from stages import digest_tree, patch

from usdskin_wrinkles.cli import main


def _run(capsys, *argv) -> tuple[int, list[str]]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err.strip().splitlines()


def _refused(tmp_path, capsys, *argv, needle: str, status: int | None = None) -> str:
    before = digest_tree(tmp_path)
    rc, err = _run(capsys, "-q", *argv)
    assert rc != 0 and (status is None or rc == status), (rc, err)
    assert len(err) == 1 and err[0].startswith("usdskin-wrinkles: error:"), err
    assert needle in err[0], err[0]
    assert digest_tree(tmp_path) == before
    return err[0]


# ---- resources ------------------------------------------------------------------------


def test_output_name_near_the_file_system_limit_is_refused(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    for n in (250, 230):  # the name itself fits, the names derived from it would not
        line = _refused(tmp_path, capsys, "process", src, "-o",
                        tmp_path / ("o" * (n - 5) + ".usda"), needle="leave room")
        assert f"{n} bytes" in line


def test_output_name_under_the_limit_bakes(tmp_path, capsys):
    from usdskin_wrinkles.pipeline.preflight import OUTPUT_NAME_MAX

    src = patch(tmp_path / "in.usda", frames=2)
    out = tmp_path / ("o" * (OUTPUT_NAME_MAX - 5) + ".usda")
    rc, err = _run(capsys, "-q", "process", src, "-o", out)
    assert rc == 0 and err == [] and out.is_file()


def test_a_resolution_that_cannot_fit_in_memory_is_refused_before_work(
        tmp_path, capsys, monkeypatch):
    from usdskin_wrinkles.pipeline import preflight

    gib = 1024 ** 3
    monkeypatch.setattr(preflight, "mem_available", lambda: gib)
    src = patch(tmp_path / "in.usda")
    res = 8192  # one tile: 8192² texels × (28 plan + 28 frame) bytes = 3.5 GiB > 1 GiB
    line = _refused(tmp_path, capsys, "process", src, "-o", tmp_path / "out.usda",
                    "--resolution", res, "--jobs", 1, needle="GiB of memory")
    need = res * res * (preflight.PLAN_BYTES_PER_TEXEL + preflight.FRAME_BYTES_PER_TEXEL)
    assert f"at least {need / gib:.1f} GiB" in line and "1.0 GiB are available" in line
    # the same stage at a resolution that fits bakes
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda",
                "--resolution", 64, "--jobs", 1)[0] == 0


def test_the_real_memory_limit_refuses_the_largest_resolution(tmp_path, capsys):
    from usdskin_wrinkles.pipeline.preflight import mem_available

    avail = mem_available()
    if avail is None or avail > 65536 ** 2 * 56:
        pytest.skip("no /proc/meminfo, or more memory than the largest resolution needs")
    src = patch(tmp_path / "in.usda")
    _refused(tmp_path, capsys, "process", src, "-o", tmp_path / "out.usda",
             "--resolution", 65536, "--jobs", 1, needle="GiB of memory")


# ---- files that are read --------------------------------------------------------------


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe",
                                     b'{"curves": [{"name": "a", "uv_po',
                                     b"curve,u,v\na,0.1,0.2\nb,0.3"],
                         ids=["binary", "truncated-json", "truncated-csv"])
def test_a_bad_curves_file_is_one_line(tmp_path, capsys, content):
    src = patch(tmp_path / "in.usda")
    suffix = ".csv" if content.startswith(b"curve") else ".json"
    f = tmp_path / f"curves{suffix}"
    f.write_bytes(content)
    _refused(tmp_path, capsys, "apply", src, "/World/Patch", "--curves-file", f,
             "-o", tmp_path / "out.usda", needle=str(f))


@pytest.mark.parametrize("content", [b"\x00\x01\x02\xff\xfe binary", b'{"address": "tcp:',
                                     b'{"type": "Scheduler"}'],
                         ids=["binary", "truncated", "no-address"])
def test_a_bad_scheduler_file_is_one_line(tmp_path, capsys, content):
    pytest.importorskip("distributed")
    src = patch(tmp_path / "in.usda", frames=2)
    f = tmp_path / "scheduler.json"
    f.write_bytes(content)
    _refused(tmp_path, capsys, "process", src, "-o", tmp_path / "out.usda", "--scheduler",
             f, needle="scheduler file")


def test_a_scheduler_that_accepts_but_never_answers_gives_up(tmp_path, capsys,
                                                            monkeypatch):
    """A plain socket server on 127.0.0.1 that accepts and never replies: the run gives
    up after SKIN_WRINKLES_DASK_TIMEOUT seconds with one line (the bound of this test is
    the subprocess timeout, far above it)."""
    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    port = server.getsockname()[1]
    held = []

    def accept() -> None:
        while True:
            try:
                held.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    src = patch(tmp_path / "in.usda", frames=2)
    before = digest_tree(tmp_path)
    import os

    env = dict(os.environ, SKIN_WRINKLES_DASK_TIMEOUT="2")
    try:
        r = subprocess.run([sys.executable, "-m", "usdskin_wrinkles", "-q", "process",
                            str(src), "-o", str(tmp_path / "out.usda"), "--scheduler",
                            f"tcp://127.0.0.1:{port}"], env=env, capture_output=True,
                           text=True, timeout=60)
    finally:
        server.close()
        for c in held:
            c.close()
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert "did not answer in 2 s" in lines[0]
    assert digest_tree(tmp_path) == before


def test_corrupt_farm_records_are_one_warning_each_and_baked_again(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=3)
    tex = tmp_path / "t"
    assert _run(capsys, "-q", "process", src, "--no-layer", "--textures", tex)[0] == 0
    recs = sorted(tex.glob(".usdskin-wrinkles.frames.*.npz"))
    assert recs
    recs[0].write_bytes(recs[0].read_bytes()[:100])  # truncated
    (tex / ".usdskin-wrinkles.frames.x.0_1.npz").write_bytes(b"\x00\xff" * 64)  # binary
    rc, err = _run(capsys, "process", src, "-o", tmp_path / "m.usda", "--textures", tex,
                   "--reuse-textures")
    assert rc == 0, err
    bad = [ln for ln in err if "unreadable record" in ln]
    assert len(bad) == 2 and all(ln.startswith("WARNING:") for ln in bad), err
    assert not any("Traceback" in ln for ln in err)


# ---- stage content --------------------------------------------------------------------


def test_a_negative_face_count_names_the_count(tmp_path, capsys):
    def extra(stage):
        c = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Patch")).GetFaceVertexCountsAttr()
        v = np.array(c.Get(), np.int32)
        v[3], v[4] = -2, v[4] + 6  # the sum still matches the indices
        c.Set(Vt.IntArray(v.tolist()))
    src = patch(tmp_path / "in.usda", extra=extra)
    line = _refused(tmp_path, capsys, "process", src, "-o", tmp_path / "out.usda",
                    needle="faceVertexCounts[3] is -2")
    assert "/World/Patch" in line


def test_a_mesh_inside_an_instanceable_prim_is_named(tmp_path, capsys):
    asset = patch(tmp_path / "asset.usda")
    stage = Usd.Stage.CreateNew(str(tmp_path / "in.usda"))
    ref = stage.DefinePrim("/Char", "Xform")
    ref.GetReferences().AddReference(Sdf.Reference(str(asset), Sdf.Path("/World")))
    ref.SetInstanceable(True)
    stage.GetRootLayer().Save()
    line = _refused(tmp_path, capsys, "process", tmp_path / "in.usda", "-o",
                    tmp_path / "out.usda", needle="inside an instanceable prim")
    assert "/Char/Patch" in line and "instanceable = false" in line


def test_the_scheduler_file_parser_reads_a_good_file(tmp_path):
    from usdskin_wrinkles.pipeline._dask_backend import _scheduler_file_address

    f = tmp_path / "s.json"
    f.write_text(json.dumps({"type": "Scheduler", "address": "tcp://10.0.0.1:8786"}))
    assert _scheduler_file_address(str(f)) == "tcp://10.0.0.1:8786"
