"""Issue 11, item 1: the input is never written, whatever the paths are.

``apply -o``, ``simulate -o`` and ``process -o`` refuse, before any work, an OUTPUT (or
data layer) that is or resolves to a file of the input: a sublayer, a reference, a
payload, a value clip, a path through a symlink, and INPUT being the ``.data.usdc`` an
OUTPUT would write. Every case fails on commit 06b708d (the file was overwritten or the
run exited 0) and passes now: the command exits 1 with one line, and every input file
is byte-identical afterwards.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fixtures_stages import muscle_patch_stage
from pxr import Sdf, Usd
from stages import digest_tree, patch

from usdskin_wrinkles.cli import main

CASES = ("sublayer", "reference", "payload", "clip", "symlink", "data_layer")
COMMANDS = ("process", "simulate", "apply")


def _content(cmd: str, path: Path) -> tuple[Path, str]:
    """The stage the command works on, and its root prim."""
    if cmd == "simulate":
        src, _ = muscle_patch_stage(path, frames=2)
        return src, "/Root"
    return patch(path), "/World"


def _args(cmd: str, top: Path, out: Path) -> list:
    if cmd == "process":
        return ["-q", "process", top, "-o", out, "--no-validate"]
    if cmd == "simulate":
        return ["-q", "simulate", top, "-o", out]
    return ["-q", "apply", top, "/World/Patch", "--set", "resolution=32", "-o", out]


def scenario(tmp: Path, cmd: str, case: str) -> tuple[Path, Path]:
    """``(INPUT, OUTPUT)`` where OUTPUT is (or resolves to) a file of INPUT."""
    if case == "data_layer":  # INPUT is the data layer an OUTPUT.usda would write
        src, _ = _content(cmd, tmp / "c.usda")
        data = tmp / "shot.data.usdc"
        Sdf.Layer.FindOrOpen(str(src)).Export(str(data))
        return data, tmp / "shot.usda"
    src, root = _content(cmd, tmp / "c.usda")
    top = tmp / "top.usda"
    if case == "sublayer":
        top.write_text("#usda 1.0\n(\n    subLayers = [@./c.usda@]\n)\n")
        return top, src
    if case in ("reference", "payload"):
        arc = "references" if case == "reference" else "payload"
        top.write_text(f'#usda 1.0\n(\n    defaultPrim = "{root[1:]}"\n)\n'
                       f'def Xform "{root[1:]}" (\n    {arc} = @./c.usda@<{root}>\n)\n{{\n}}\n')
        return top, src
    if case == "clip":
        clip = tmp / "clip.usda"
        clip.write_text('#usda 1.0\ndef Xform "C"\n{\n    double x = 1\n}\n')
        top.write_text(
            "#usda 1.0\n(\n    subLayers = [@./c.usda@]\n)\n"
            'def Xform "Clipped" (\n    clips = {\n        dictionary default = {\n'
            "            asset[] assetPaths = [@./clip.usda@]\n"
            '            string primPath = "/C"\n'
            "            double2[] active = [(0, 0)]\n"
            "            double2[] times = [(0, 0)]\n        }\n    }\n)\n{\n}\n")
        return top, clip
    if case == "symlink":  # OUTPUT is a link (in a linked folder) to the sublayer
        top.write_text("#usda 1.0\n(\n    subLayers = [@./c.usda@]\n)\n")
        (tmp / "linked").symlink_to(tmp, target_is_directory=True)
        return top, tmp / "linked" / "c.usda"
    raise AssertionError(case)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("cmd", COMMANDS)
def test_output_that_is_a_file_of_the_input_is_refused(tmp_path, capsys, cmd, case):
    if cmd == "apply" and case == "data_layer":
        pytest.skip("apply writes one layer (no data layer)")
    work = tmp_path / "w"
    work.mkdir()
    src, out = scenario(work, cmd, case)
    if cmd == "apply" and case != "sublayer":
        # apply edits the mesh through the composed stage: it must reach the mesh
        assert Usd.Stage.Open(str(src)).GetPrimAtPath("/World/Patch")
    before = digest_tree(work)
    rc = main([str(a) for a in _args(cmd, src, out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1, err
    assert len(err) == 1 and "never written" in err[0], err
    assert digest_tree(work) == before  # every input file byte-identical, nothing added


def test_missing_layer_the_input_names_is_refused_as_output(tmp_path, capsys):
    """Writing a sublayer the input names but that does not exist yet would change
    what the input composes: refused (the missing sublayer is named first)."""
    src = patch(tmp_path / "in.usda")
    layer = Sdf.Layer.FindOrOpen(str(src))
    layer.subLayerPaths.append("./later.usda")
    layer.Save()
    rc = main(["-q", "apply", str(src), "/World/Patch", "--set", "resolution=32", "-o",
               str(tmp_path / "later.usda")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "missing layer the input stage names" in err[0]
    assert not (tmp_path / "later.usda").exists()


def test_texture_file_that_resolves_to_an_input_layer_is_refused(tmp_path, capsys):
    """A texture path that is a symlink to a file of the input: refused, even with
    --force."""
    src = patch(tmp_path / "in.usda")
    tex = tmp_path / "out_textures" / "Patch"
    tex.mkdir(parents=True)
    (tex / "height.exr").symlink_to(src)
    before = digest_tree(tmp_path)
    rc = main(["-q", "process", str(src), "-o", str(tmp_path / "out.usda"), "--force"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "a texture file must differ from INPUT" in err[0]
    assert digest_tree(tmp_path) == before


def test_refusal_comes_before_any_work(tmp_path, monkeypatch):
    """The check runs before the plan: no plan is built when OUTPUT is a sublayer."""
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.pipeline import process

    work = tmp_path / "w"
    work.mkdir()
    src, out = scenario(work, "process", "sublayer")
    monkeypatch.setattr(process, "_read", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(WrinkleError, match="layer of the input stage"):
        process.process_stage(src, out)


def test_hard_link_to_an_input_layer_is_refused(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    os.link(src, tmp_path / "hard.usda")
    rc = main(["-q", "simulate", str(src), "-o", str(tmp_path / "hard.usda")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and "never written" in err[-1]
