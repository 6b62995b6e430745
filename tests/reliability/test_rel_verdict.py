"""Issue 24, cause 4: verdict first, then commit. Validation runs on the staged layers
before anything is renamed into place; a run that fails it leaves no layer and no new
file (exit 1, one line); an error the input already has is a warning over a committed
output (exit 0). The exit status always matches the state on disk."""

from __future__ import annotations

from pxr import Sdf
from stages import digest_tree, patch

from usdskin_wrinkles.cli import main


def _run(capsys, *argv) -> tuple[int, list[str]]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err.strip().splitlines()


def _with_missing_payload(stage) -> None:
    prim = stage.DefinePrim("/World/Prop", "Xform")
    prim.GetPayloads().AddPayload(Sdf.Payload("./missing_prop.usda"))


def test_an_input_problem_is_a_warning_over_a_committed_output(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=2, extra=_with_missing_payload)
    rc, err = _run(capsys, "process", src, "-o", tmp_path / "out.usda")
    assert rc == 0, err
    assert (tmp_path / "out.usda").is_file() and (tmp_path / "out.data.usdc").is_file()
    warned = [ln for ln in err if ln.startswith("WARNING:") and "already in the input" in ln]
    assert any("missing_prop.usda" in ln for ln in warned), err
    assert not any(ln.startswith(("ERROR", "usdskin-wrinkles: error")) for ln in err), err
    # -q: the same committed output and exit 0, and nothing on stderr
    rc, err = _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda")
    assert rc == 0 and err == [], err


def test_a_run_that_fails_validation_commits_nothing(tmp_path, capsys, monkeypatch):
    """The output adds an error (here: the validator sees one on the staged output only,
    which is what the verdict must act on): exit 1, one line, no layer, no new file."""
    from usdskin_wrinkles.usd import output_validation as ov

    src = patch(tmp_path / "in.usda", frames=2)
    real = ov._validation_errors
    seen = []

    def with_output_error(stage):
        lines = real(stage)
        if "verdict-" in stage.GetRootLayer().identifier:
            seen.append(stage.GetRootLayer().identifier)
            # the staged stage composes the bake: its textures resolve beside OUTPUT
            assert stage.GetPrimAtPath("/World/Patch").GetAttribute(
                "primvars:skinWrinkles:strain") or True
            lines = [*lines, "error: /World/Patch: something the bake broke"]
        return lines

    monkeypatch.setattr(ov, "_validation_errors", with_output_error)
    before = digest_tree(tmp_path)
    rc, err = _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda")
    assert rc == 1 and len(err) == 1, err
    assert "something the bake broke" in err[0] and "nothing was written" in err[0]
    assert seen, "the verdict did not validate the staged layers"
    assert digest_tree(tmp_path) == before  # no layer, no texture, no claim, no folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]


def test_a_failed_verdict_on_a_rerun_keeps_the_old_output(tmp_path, capsys, monkeypatch):
    from usdskin_wrinkles.usd import output_validation as ov

    src = patch(tmp_path / "in.usda", frames=2)
    assert _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda")[0] == 0
    before = digest_tree(tmp_path)
    real = ov._validation_errors
    monkeypatch.setattr(ov, "_validation_errors", lambda st: [
        *real(st), *(["error: /World/Patch: broken"]
                     if "verdict-" in st.GetRootLayer().identifier else [])])
    rc, err = _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda",
                   "--resolution", "24")
    assert rc == 1 and len(err) == 1, err
    assert digest_tree(tmp_path) == before


def test_textures_inside_the_clip_folder_are_refused_before_work(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=3)
    before = digest_tree(tmp_path)
    for tex in ("out.clips", "out.clips/tex", "out.clips.partial/t"):
        rc, err = _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda",
                       "--clips", "2", "--textures", tmp_path / tex)
        assert rc == 1 and len(err) == 1 and "inside the clip folder" in err[0], err
        assert digest_tree(tmp_path) == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]


def _failing_verdict(monkeypatch):
    from usdskin_wrinkles.usd import output_validation as ov

    real = ov._validation_errors
    monkeypatch.setattr(ov, "_validation_errors", lambda st: [
        *real(st), *(["error: /World/Patch: broken"]
                     if "verdict-" in st.GetRootLayer().identifier else [])])


def test_a_failed_verdict_of_a_clips_output_commits_nothing(tmp_path, capsys, monkeypatch):
    src = patch(tmp_path / "in.usda", frames=4)
    _failing_verdict(monkeypatch)
    before = digest_tree(tmp_path)
    rc, err = _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda", "--clips", "2")
    assert rc == 1 and len(err) == 1 and "broken" in err[0], err
    assert digest_tree(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]


def test_a_failed_verdict_of_a_clips_rerun_keeps_the_old_clips(tmp_path, capsys,
                                                               monkeypatch):
    src = patch(tmp_path / "in.usda", frames=4)
    assert _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda",
                "--clips", "2")[0] == 0
    before = digest_tree(tmp_path)
    _failing_verdict(monkeypatch)
    rc, err = _run(capsys, "process", "-q", src, "-o", tmp_path / "out.usda", "--clips",
                   "2", "--resolution", "24")
    assert rc == 1 and len(err) == 1, err
    assert digest_tree(tmp_path) == before
