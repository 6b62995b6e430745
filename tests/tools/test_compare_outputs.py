"""tools/compare_outputs: two output folders compared (layers by value, files by bytes)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.tools.compare_outputs import main


def _write(root, heights_at_2=(0.1, 0.2), texture=b"\x00\x01exr", absolute_asset=True):
    """A small output folder: a layer with time samples and asset paths, a texture."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "tex").mkdir(exist_ok=True)
    (root / "tex" / "height.0001.exr").write_bytes(texture)
    stage = Usd.Stage.CreateNew(str(root / "out.usda"))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Skin")
    prim = mesh.GetPrim()
    h = prim.CreateAttribute("skinWrinkles:curve:a:heights", Sdf.ValueTypeNames.FloatArray)
    h.Set(Vt.FloatArray([0.0, 0.0]), 1.0)
    h.Set(Vt.FloatArray(list(heights_at_2)), 2.0)
    f = prim.CreateAttribute("skinWrinkles:heightMap", Sdf.ValueTypeNames.Asset)
    f.Set(Sdf.AssetPath("./tex/height.0001.exr"), 1.0)
    if absolute_asset:  # a path naming the folder itself: equal across folders
        g = prim.CreateAttribute("skinWrinkles:normalMap", Sdf.ValueTypeNames.Asset)
        g.Set(Sdf.AssetPath(str(root / "tex" / "normal.exr")))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.eye(3, dtype=np.float32)))
    stage.GetRootLayer().Save()


def test_equal_folders_compare_equal_whatever_their_names(tmp_path, capsys):
    _write(tmp_path / "a")
    _write(tmp_path / "b")
    assert main([str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert "no differences" in out
    assert "layers equivalent: 1" in out and "3 time samples" in out
    assert "byte-identical: 1" in out


@pytest.mark.parametrize("change, needle", [
    (dict(heights_at_2=(0.1, 0.25)), "skinWrinkles:curve:a:heights at t=2"),
    (dict(texture=b"\x00\x02exr"), "tex/height.0001.exr: bytes differ"),
    (dict(absolute_asset=False), "skinWrinkles:normalMap only in A"),
])
def test_any_difference_is_named_and_fails(tmp_path, capsys, change, needle):
    _write(tmp_path / "a")
    _write(tmp_path / "b", **change)
    assert main([str(tmp_path / "a"), str(tmp_path / "b")]) == 1
    assert needle in capsys.readouterr().out


def test_missing_file_fails_and_ignore_leaves_it_out(tmp_path, capsys):
    _write(tmp_path / "a")
    _write(tmp_path / "b")
    (tmp_path / "a" / "preview").mkdir()
    (tmp_path / "a" / "preview" / "x.json").write_text("{}")
    assert main([str(tmp_path / "a"), str(tmp_path / "b")]) == 1
    assert "preview/x.json: only in A" in capsys.readouterr().out
    assert main([str(tmp_path / "a"), str(tmp_path / "b"), "--ignore", "preview/*"]) == 0
