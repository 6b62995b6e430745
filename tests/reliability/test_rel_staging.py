"""Issue 11, item 2: a failed or interrupted run leaves the previous output complete.

A rerun over an existing OUTPUT writes its textures into the mesh's other folder
(``<mesh>/`` <-> ``<mesh>.1/``), where the old layer does not point; the old layer and
every texture it names stay byte-identical until the new layer commits, and only then
are the old run's textures (the ones this OUTPUT's claims name) removed. On 06b708d a
rerun overwrote the old layer's textures in place before its own layer was written.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from checks import assert_output_complete
from pxr import Usd
from stages import digest_tree, patch

from usdskin_wrinkles.pipeline import process
from usdskin_wrinkles.pipeline.process import process_stage


def _named(out) -> set:
    stage = Usd.Stage.Open(str(out))
    attr = stage.GetPrimAtPath("/World/Patch").GetAttribute("skinWrinkles:heightMap")
    return {(out.parent / attr.Get(t).path).parent.name
            for t in (attr.GetTimeSamples() or [Usd.TimeCode.Default()])}


def test_interrupted_rerun_leaves_the_old_output_byte_identical(tmp_path, monkeypatch):
    src = patch(tmp_path / "in.usda", frames=3)
    out = tmp_path / "out.usda"
    process_stage(src, out)
    before = digest_tree(tmp_path)
    real = process._save_layer

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(process, "_save_layer", interrupted)
    with pytest.raises(KeyboardInterrupt):
        process_stage(src, out, resolution=32)  # different textures
    after = digest_tree(tmp_path)
    # every file of the old output (layers, textures, claims) is unchanged, and an
    # interruption at the commit leaves no new file (issue 24: the textures the run
    # baked into the other folder, out_textures/Patch.1/, went with it)
    assert after == before
    assert_output_complete(out)
    monkeypatch.setattr(process, "_save_layer", real)


def test_stale_textures_are_removed_only_after_the_commit(tmp_path):
    src = patch(tmp_path / "in.usda", frames=3)
    out = tmp_path / "out.usda"
    tex = tmp_path / "out_textures"
    process_stage(src, out)
    assert _named(out) == {"Patch"}
    process_stage(src, out, resolution=32)
    assert _named(out) == {"Patch.1"}
    assert not (tex / "Patch").exists()  # the old run's textures (and claim) removed
    assert_output_complete(out)
    process_stage(src, out, frames="0:1")  # fewer frames, back to the first folder
    assert _named(out) == {"Patch"} and not (tex / "Patch.1").exists()
    assert len(list((tex / "Patch").glob("height.*"))) == 2
    assert_output_complete(out)


def test_cleanup_never_removes_files_it_did_not_write(tmp_path):
    src = patch(tmp_path / "in.usda")
    out = tmp_path / "out.usda"
    process_stage(src, out)
    keep = tmp_path / "out_textures" / "Patch" / "notes.txt"
    keep.write_text("mine")
    process_stage(src, out, resolution=32)
    assert keep.read_text() == "mine"


def test_cleanup_never_removes_another_outputs_textures(tmp_path):
    """Two OUTPUTs sharing one --textures folder (other frames: no file is claimed by
    both, issue 24): each run removes only what its own OUTPUT's earlier runs claimed."""
    src = patch(tmp_path / "in.usda", frames=2)
    shared = tmp_path / "tex"
    a, b = tmp_path / "a.usda", tmp_path / "b.usda"
    process_stage(src, a, textures_dir=shared, frames="0:0")
    process_stage(src, b, textures_dir=shared, resolution=32, frames="1:1")
    process_stage(src, b, textures_dir=shared, resolution=24, frames="1:1")
    assert_output_complete(a)
    assert_output_complete(b)


def test_sweeping_temporaries_removes_only_those_of_the_given_files(tmp_path):
    """A writer killed mid-write leaves ``atomic_path``'s temporary; the sweep after a
    failed texture pass removes those of this run's files only (farm chunks share a
    folder), whatever the suffix and UDIM tile."""
    import os
    import tempfile

    from usdskin_wrinkles.core.atomic import atomic_path, sweep_temporaries

    def left_behind(dest):  # what atomic_path leaves when its process is killed
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}.", suffix=dest.suffix,
                                   dir=dest.parent)
        os.close(fd)
        return Path(tmp)

    ours = [tmp_path / "height.0004.exr", tmp_path / "normal.0004.1001.png"]
    theirs = [tmp_path / "height.0005.exr", tmp_path / "height.0004.png"]
    dead = [left_behind(p) for p in ours]
    alive = [left_behind(p) for p in theirs]
    with atomic_path(tmp_path / "height.0005.exr") as tmp:  # a finished write
        Path(tmp).write_bytes(b"done")
    assert sweep_temporaries(ours) == 2
    assert not any(p.exists() for p in dead)
    assert all(p.exists() for p in alive) and (tmp_path / "height.0005.exr").exists()
