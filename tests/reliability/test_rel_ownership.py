"""Issue 24, causes 1-3 and 5: one owner per file, folders beside OUTPUT owned by proof
(a claim naming them, never a layer's comment), and no new file left by a refused or
interrupted run. Each refusal is one line, exit 1, every file in the folder
byte-identical afterwards."""

from __future__ import annotations

import shutil

import pytest
from stages import digest_tree, patch

from usdskin_wrinkles.cli import main


def _run(capsys, *argv) -> tuple[int, list[str]]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err.strip().splitlines()


def _refused_keeping(tmp_path, capsys, *argv, needle: str) -> None:
    before = digest_tree(tmp_path)
    rc, err = _run(capsys, "-q", *argv)
    assert rc == 1 and len(err) == 1, err
    assert needle in err[0], err[0]
    assert "Traceback" not in err[0]
    assert digest_tree(tmp_path) == before


def test_two_outputs_with_one_textures_folder(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=2)
    tex = tmp_path / "shared"
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda",
                "--textures", tex)[0] == 0
    _refused_keeping(tmp_path, capsys, "process", src, "-o", tmp_path / "b.usda",
                     "--textures", tex, needle=str(tmp_path / "a.usda"))
    assert not (tmp_path / "b.usda").exists()
    # --force takes the files over: b owns them, a's claims no longer name them
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "b.usda",
                "--textures", tex, "--force")[0] == 0
    from usdskin_wrinkles.pipeline._claims import claimants

    for f in (tex / "Patch").glob("height.*"):
        assert claimants(f) == {str(tmp_path / "b.usda")}


def test_usda_and_usdc_of_one_stem_share_default_folders(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=2)
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda")[0] == 0
    assert (tmp_path / "a_views").is_dir()
    _refused_keeping(tmp_path, capsys, "process", src, "-o", tmp_path / "a.usdc",
                     needle=str(tmp_path / "a.usda"))


def test_output_naming_another_outputs_data_layer_is_refused(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=2)
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda")[0] == 0
    # a.data.usdc carries our comment: the comment proves nothing, the claim does
    _refused_keeping(tmp_path, capsys, "process", src, "-o", tmp_path / "a.data.usdc",
                     needle=str(tmp_path / "a.usda"))


@pytest.mark.parametrize("folder", ["out.clips", "out.clips.partial", "out_views"])
def test_users_folder_beside_output_is_refused_then_replaced_with_force(
        tmp_path, capsys, folder):
    src = patch(tmp_path / "in.usda", frames=3)
    mine = tmp_path / folder
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's own work")
    _refused_keeping(tmp_path, capsys, "process", src, "-o", tmp_path / "out.usda",
                     "--clips", "2", needle="no claim of this OUTPUT")
    assert (mine / "notes.txt").read_text() == "the user's own work"
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda", "--clips",
                   "2", "--force")
    assert rc == 0, err
    assert (tmp_path / "out.clips").is_dir() and not (tmp_path / "out.clips.partial").exists()
    if folder != "out_views":  # the clip folders are replaced as a whole
        assert not (mine / "notes.txt").exists()


def test_rerun_over_its_own_folders_needs_no_force(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=3)
    for _ in range(2):
        rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda",
                       "--clips", "2")
        assert rc == 0, err


def test_refused_run_leaves_no_view_file(tmp_path, capsys):
    """A run that fails after the views were written (here: a texture somebody else
    wrote, found only when the textures are claimed) leaves no ``_views/`` file."""
    src = patch(tmp_path / "in.usda", frames=2)
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda")[0] == 0
    shutil.rmtree(tmp_path / "a_views")
    before = digest_tree(tmp_path)
    from usdskin_wrinkles.pipeline import process as proc

    real = proc._bake

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    proc._bake = interrupted
    try:
        with pytest.raises(KeyboardInterrupt):
            proc.process_stage(src, tmp_path / "a.usda", quiet=True)
    finally:
        proc._bake = real
    assert digest_tree(tmp_path) == before
    assert not (tmp_path / "a_views").exists()


def test_simulate_over_a_process_outputs_data_layer_is_refused(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=2)
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda")[0] == 0
    _refused_keeping(tmp_path, capsys, "simulate", src, "-o", tmp_path / "a.data.usdc",
                     needle=str(tmp_path / "a.usda"))


def test_an_output_written_before_layer_claims_is_proved_by_its_texture_claims(
        tmp_path, capsys):
    """An OUTPUT written before issue 24 (no claim beside it) is still its own: the
    texture claims in the folders its layers name say so. A layer of that name with no
    such claim (a user's, whatever its comment) is refused."""
    from usdskin_wrinkles.pipeline._claims import CLAIM_GLOB

    src = patch(tmp_path / "in.usda", frames=2)
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda")[0] == 0
    for c in tmp_path.glob(CLAIM_GLOB):  # as the code before issue 24 left it
        c.unlink()
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "a.usda")[0] == 0
    # without the texture claims, nothing proves the layers ours
    for c in tmp_path.glob(CLAIM_GLOB):
        c.unlink()
    for c in (tmp_path / "a_textures").rglob(CLAIM_GLOB):
        c.unlink()
    _refused_keeping(tmp_path, capsys, "process", src, "-o", tmp_path / "a.usda",
                     needle="no claim of this OUTPUT")
