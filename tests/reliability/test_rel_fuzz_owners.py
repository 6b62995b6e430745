"""Issue 24: property tests of the ownership, staging and record promises
(docs/reliability.md, sections 3, 4 and 8). Hypothesis draws pairs of OUTPUTs that share
texture and view folders, user files planted where the tool's folders go, corrupted
farm records and curves files, and referenced assets changed between a chunk and its
merge. The number of examples is bounded (at most 8 per property by default; the
``long`` profile of conftest.py raises it with ``SKIN_WRINKLES_FUZZ_EXAMPLES``)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from checks import assert_output_complete, temp_files
from hypothesis import given, settings
from hypothesis import strategies as st
from stages import digest_tree, patch

from usdskin_wrinkles.cli import main

pytestmark = pytest.mark.slow

_FEW = settings(max_examples=min(8, settings().max_examples)
                if os.environ.get("SKIN_WRINKLES_FUZZ_PROFILE") != "long"
                else settings().max_examples)


def _run(capsys, *argv) -> tuple[int, list[str]]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err.strip().splitlines()


def _one_line_or_success(rc: int, err: list[str]) -> None:
    assert not any("Traceback" in ln for ln in err), err
    if rc != 0:
        assert len(err) == 1 and err[0].startswith("usdskin-wrinkles: error:"), err


def _files_of(root: Path, names: list[str]) -> dict[str, str]:
    tree = digest_tree(root)
    return {k: v for k, v in tree.items() if any(k == n or k.startswith(n + "/")
                                                  for n in names)}


_OUTPUTS = st.sampled_from(["a.usda", "a.usdc", "b.usda", "sub/a.usda", "a.usd"])
_TEXTURES = st.sampled_from([None, "shared", "a_textures"])


@_FEW
@given(first=_OUTPUTS, second=_OUTPUTS, tex1=_TEXTURES, tex2=_TEXTURES,
       frames2=st.sampled_from([None, "0:0", "1:1"]))
def test_a_second_output_never_changes_the_first(capsys, first, second, tex1, tex2,
                                                 frames2):
    """Promise 8.1: a run owns exactly the files its own OUTPUT's claims list. Whatever
    a second OUTPUT shares with the first (texture folder, default folders of one
    stem), every file of the first output is byte-identical after the second run, which
    either succeeds or is refused in one line naming the first OUTPUT."""
    root = Path(tempfile.mkdtemp(prefix="owners."))
    try:
        src = patch(root / "in.usda", frames=2)
        a, b = root / first, root / second
        a.parent.mkdir(parents=True, exist_ok=True)
        b.parent.mkdir(parents=True, exist_ok=True)
        args1 = ["-q", "process", src, "-o", a] + (["--textures", root / tex1] if tex1
                                                   else [])
        assert _run(capsys, *args1)[0] == 0
        before = digest_tree(root)
        args2 = ["-q", "process", src, "-o", b] + (["--textures", root / tex2] if tex2
                                                   else [])
        args2 += ["--frames", frames2] if frames2 else []
        rc, err = _run(capsys, *args2)
        _one_line_or_success(rc, err)
        after = digest_tree(root)
        if a == b:
            assert rc == 0
            assert_output_complete(a)
            return
        changed = {k for k in before if after.get(k) != before[k]}
        assert not changed, (rc, err, sorted(changed)[:5])
        if rc != 0:
            assert str(a) in err[0] or "no claim of this OUTPUT" in err[0] or \
                "not written by usdskin-wrinkles" in err[0], err
            assert after == before  # refused: no new file either
        else:
            assert_output_complete(b)
        assert_output_complete(a)
        assert not temp_files(root)
    finally:
        shutil.rmtree(root, ignore_errors=True)


_PLANTS = st.sampled_from(["out.clips", "out.clips.partial", "out_views",
                           "out_views/Patch/bands.png", "out_textures/Patch/height.exr",
                           "out.data.usdc", "out.guides.usdc", "out.usda"])


@_FEW
@given(plant=_PLANTS, as_dir=st.booleans(), clips=st.booleans(),
       guides=st.sampled_from(["output", "layer"]))
def test_a_planted_user_file_is_never_touched_without_force(capsys, plant, as_dir, clips,
                                                            guides):
    """Promise 8.2: nothing beside OUTPUT is removed or replaced unless this OUTPUT
    claims it. A user's file or folder where the tool's would go is byte-identical after
    the run; a refused run leaves no new file."""
    root = Path(tempfile.mkdtemp(prefix="plant."))
    try:
        src = patch(root / "in.usda", frames=3)
        p = root / plant
        if as_dir and not plant.endswith((".usda", ".usdc", ".png", ".exr")):
            p.mkdir(parents=True)
            (p / "mine.txt").write_text("the user's own")
        else:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(b"the user's own bytes")
        before = digest_tree(root)
        args = ["-q", "process", src, "-o", root / "out.usda", "--guides", guides]
        args += ["--clips", "2"] if clips else []
        rc, err = _run(capsys, *args)
        _one_line_or_success(rc, err)
        after = digest_tree(root)
        for k, v in before.items():
            assert after.get(k) == v, (k, rc, err)
        if rc != 0:
            assert after == before
        else:
            assert_output_complete(root / "out.usda")
    finally:
        shutil.rmtree(root, ignore_errors=True)


@_FEW
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.integers(0, 10**9), max_size=8),
       which=st.integers(0, 3))
def test_corrupted_records_never_give_wrong_textures(capsys, cut, flips, which):
    """Promise 4 (records): a record truncated or with flipped bytes is unreadable or
    still proves only what its manifest hashes; the merge exits 0 with the textures of a
    clean run, byte for byte, and no traceback."""
    root = Path(tempfile.mkdtemp(prefix="records."))
    try:
        src = patch(root / "in.usda", frames=3)
        tex = root / "t"
        assert _run(capsys, "-q", "process", src, "--no-layer", "--textures", tex)[0] == 0
        recs = sorted(tex.glob(".usdskin-wrinkles.frames.*.npz"))
        rec = recs[which % len(recs)]
        data = bytearray(rec.read_bytes())
        for f in flips:
            data[f % len(data)] ^= 0xFF
        rec.write_bytes(bytes(data[:max(1, int(len(data) * cut))]) if cut < 1 else data)
        rc, err = _run(capsys, "-q", "process", src, "-o", root / "m.usda", "--textures",
                       tex, "--reuse-textures")
        assert rc == 0, err
        assert err == [], err  # -q: the unreadable record is a warning, not shown
        assert _run(capsys, "-q", "process", src, "-o", root / "c.usda", "--textures",
                    root / "clean")[0] == 0
        a = {k: v for k, v in digest_tree(tex).items() if "/.usdskin" not in "/" + k
             and not Path(k).name.startswith(".")}
        b = {k: v for k, v in digest_tree(root / "clean").items()
             if not Path(k).name.startswith(".")}
        assert a == b
    finally:
        shutil.rmtree(root, ignore_errors=True)


_GOOD_CURVES = json.dumps({"curves": [{"name": "brow", "uv_points": "0.2,0.5;0.5,0.5;0.8,0.5"}]})


@_FEW
@given(cut=st.integers(0, len(_GOOD_CURVES)), junk=st.binary(max_size=24),
       suffix=st.sampled_from([".json", ".csv"]))
def test_a_damaged_curves_file_is_one_line_and_writes_nothing(capsys, cut, junk, suffix):
    """Promise 6 (apply): a truncated, binary or foreign curves file is one line, exit
    non-zero, no OUTPUT, the input byte-identical; a file that still parses applies."""
    root = Path(tempfile.mkdtemp(prefix="curves."))
    try:
        src = patch(root / "in.usda")
        f = root / f"curves{suffix}"
        f.write_bytes(_GOOD_CURVES.encode()[:cut] + junk)
        before = digest_tree(root)
        rc, err = _run(capsys, "-q", "apply", src, "/World/Patch", "--curves-file", f,
                       "-o", root / "out.usda")
        _one_line_or_success(rc, err)
        if rc != 0:
            assert digest_tree(root) == before
        else:
            assert (root / "out.usda").is_file()
            assert digest_tree(root)["in.usda"] == before["in.usda"]
    finally:
        shutil.rmtree(root, ignore_errors=True)


@settings(max_examples=min(4, settings().max_examples))
@given(change=st.sampled_from(["none", "content", "touch"]))
def test_a_changed_referenced_asset_is_baked_again(capsys, change):
    """Promise 4 (the key covers every file the bake reads): whatever happens to a
    wrinkle map between the chunks and their merge, the merged textures are those of a
    clean run over the map as it is at the merge."""
    import numpy as np
    from fixtures_stages import patch_stage
    from pxr import Sdf

    from usdskin_wrinkles.core.imagefiles import write_height
    from usdskin_wrinkles.pipeline.process import process_stage
    from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

    root = Path(tempfile.mkdtemp(prefix="assets."))
    try:
        res = 32
        s = (np.arange(res) + 0.5) / res

        def image(freq):
            return np.broadcast_to((0.01 + 0.005 * np.sin(2 * np.pi * freq * s))[None, :],
                                   (res, res)).astype(np.float32)

        write_height(root / "sculpt.exr", image(6))

        def extra(stage, mesh):
            c = SkinWrinkleCurveAPI(mesh.GetPrim(), "line")
            c.GetBulgeHeightAttr().Set(1.0)
            c.GetThresholdAttr().Set(0.01)
            mesh.GetPrim().GetAttribute("skinWrinkles:curve:line:wrinkleMap").Set(
                Sdf.AssetPath("./sculpt.exr"))

        src = patch_stage(root / "in.usda", kind="expressive", animate=True, extra=extra)
        tex = root / "farm"
        process_stage(src, None, write_layer=False, textures_dir=tex, resolution=res,
                      quiet=True)
        m = root / "sculpt.exr"
        if change == "content":
            write_height(m, image(2))
        if change != "none":
            st_ = os.stat(m)
            os.utime(m, ns=(st_.st_atime_ns, st_.st_mtime_ns + 10**9))
        process_stage(src, root / "m.usda", textures_dir=tex, resolution=res,
                      reuse_textures=True, quiet=True)
        process_stage(src, root / "c.usda", textures_dir=root / "clean", resolution=res,
                      quiet=True)

        def textures(d):
            return {k: v for k, v in digest_tree(d).items()
                    if not Path(k).name.startswith(".")}

        assert textures(tex) == textures(root / "clean")
    finally:
        shutil.rmtree(root, ignore_errors=True)


@_FEW
@given(content=st.one_of(
    st.binary(max_size=64),
    st.fixed_dictionaries({"pid": st.sampled_from(["self-parent", "dead", "alive-other",
                                                   "string"]),
                           "host": st.sampled_from(["here", "elsewhere"])})),
       old=st.booleans())
def test_a_lock_is_refused_exactly_when_its_holder_may_be_alive(content, old):
    """Promise 2 (the lock): whatever an existing lock file holds, a new run takes it
    only when it is provably stale (its pid is gone on this host, or it is unreadable
    and over a minute old); otherwise it is refused in one line naming the holder and
    the lock file is byte-identical."""
    import socket
    import subprocess
    import sys

    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.pipeline._lock import OutputLock, lock_path

    root = Path(tempfile.mkdtemp(prefix="lock."))
    try:
        out = root / "out.usda"
        lp = lock_path(out)
        if isinstance(content, bytes):
            raw, stale = content, None
        else:
            dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                                  capture_output=True, text=True).stdout.strip()
            pid = {"self-parent": os.getppid(), "dead": int(dead),
                   "alive-other": os.getppid(), "string": "x"}[content["pid"]]
            host = socket.gethostname() if content["host"] == "here" else "farm-elsewhere"
            raw = json.dumps({"pid": pid, "host": host, "start": 0}).encode()
            stale = content["host"] == "here" and content["pid"] == "dead"
        lp.write_bytes(raw)
        try:
            info = json.loads(raw.decode("utf-8"))
            readable = isinstance(info, dict) and bool(info)
        except ValueError:
            readable = False
        if not readable:
            stale = old
        if old:
            os.utime(lp, (0, 0))
        lock = OutputLock(out)
        try:
            lock.acquire()
            took = True
        except WrinkleError as exc:
            took = False
            assert "another run is writing this OUTPUT" in str(exc)
            assert "\n" not in str(exc)
            assert lp.read_bytes() == raw
        assert took == bool(stale), (raw, old)
        if took:
            lock.release()
            assert not lp.exists()
    finally:
        shutil.rmtree(root, ignore_errors=True)
