"""Everything under the defaultPrim (issue 23, item 3): a processed root mesh (the mesh
is itself the defaultPrim) keeps its material, guides and views when the output is
referenced into another stage, and ``validate`` reports what a reference would drop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fixtures_meshes import define_grid_mesh
from fixtures_stages import PATCH_RES as RES
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI
from usdskin_wrinkles.usd.validation import REFERENCE_CHECKER, reference_issues


def root_mesh_stage(path: Path, *, animate: bool = True, looks: str | None = None) -> Path:
    """A flat 4x4 patch that is itself the root prim and the defaultPrim, with one
    expressive curve; ``looks``: also bind a PreviewSurface material at this path."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Y")
    mesh, pts, xx, yy = define_grid_mesh(stage, "/Patch", 21, 4.0)
    stage.SetDefaultPrim(mesh.GetPrim())
    uv = np.stack([xx.reshape(-1) / 4.0 * 0.98 + 0.01, yy.reshape(-1) / 4.0 * 0.98 + 0.01], 1)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    if animate:
        for t in range(3):
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
                (pts * [1, 1.0 - 0.1 * t, 1]).astype(np.float32)), t)
    if looks:
        mat = UsdShade.Material.Define(stage, looks)
        sh = UsdShade.Shader.Define(stage, f"{looks}/Surface")
        sh.CreateIdAttr("UsdPreviewSurface")
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.7, 0.5, 0.4))
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateResolutionAttr(RES)
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroRidgeHeightAttr(0.0)
    curve = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "line")
    curve.CreateUvPointsAttr(Vt.Vec2fArray([(0.15, 0.5), (0.5, 0.5), (0.85, 0.5)]))
    curve.CreateTypeAttr("expressive")
    curve.CreateBandSizeAttr(0.4)
    curve.CreateDepthAttr(0.02)
    curve.CreateBulgeHeightAttr(0.05)
    stage.GetRootLayer().Save()
    return path


def _referenced(out: Path, tmp_path: Path) -> Usd.Stage:
    """A new stage on disk whose /Asset references ``out`` through its defaultPrim."""
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot" / "shot.usda"))
    shot.DefinePrim("/Asset").GetReferences().AddReference(
        str(Path("..") / out.relative_to(tmp_path)))
    shot.GetRootLayer().Save()
    return Usd.Stage.Open(str(tmp_path / "shot" / "shot.usda"))


@pytest.mark.parametrize("looks", [None, "/Patch/Looks/Skin"])
def test_root_mesh_output_referenced_keeps_binding_and_textures(tmp_path, looks):
    src = root_mesh_stage(tmp_path / "in.usda", looks=looks)
    out = tmp_path / "out" / "out.usda"
    s = process_stage(src, out, resolution=RES)
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(out))
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Patch")
    # every prim the output adds is under the defaultPrim, but the guide curves (a gprim
    # may not nest under the mesh): they stay a root prim beside it
    assert [str(p.GetPath()) for p in stage.GetPseudoRoot().GetChildren()] == [
        "/Patch", "/Patch_skinWrinkleGuides"]
    assert [(i.prim, i.error_name) for i in reference_issues(stage)] == [
        ("/Patch_skinWrinkleGuides", "PrimOutsideDefaultPrim")]
    # without the guides nothing is outside
    process_stage(src, tmp_path / "none" / "out.usda", resolution=RES, guides="none")
    none = Usd.Stage.Open(str(tmp_path / "none" / "out.usda"))
    assert [str(p.GetPath()) for p in none.GetPseudoRoot().GetChildren()] == ["/Patch"]
    assert reference_issues(none) == []

    shot = _referenced(out, tmp_path)
    mesh = shot.GetPrimAtPath("/Asset")
    assert "SkinWrinklesAPI" in mesh.GetAppliedSchemas()
    for purpose in (UsdShade.Tokens.allPurpose, UsdShade.Tokens.preview):
        mat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial(purpose)
        assert mat and mat.GetPath().HasPrefix("/Asset")
        surf = mat.ComputeSurfaceSource()[0]
        assert surf and surf.GetIdAttr().Get() == "UsdPreviewSurface"
        ntex = surf.GetInput("normal").GetConnectedSources()[0][0].source
        assert UsdShade.Shader(ntex).GetIdAttr().Get() == "UsdUVTexture"
        f = ntex.GetPrim().GetAttribute("inputs:file")
        for t in (Usd.TimeCode.Default(), 0.0, 2.0):
            asset = f.Get(t)
            assert asset.resolvedPath and Path(asset.resolvedPath).is_file(), (t, asset)
    if looks:  # the derived material still specializes the input's
        assert mat.GetBaseMaterialPath() == Sdf.Path("/Asset/Looks/Skin")
    assert not [p for p in Usd.PrimRange(mesh) if p.IsA(UsdGeom.BasisCurves)]
    views = mesh.GetVariantSet("skinWrinklesView")
    assert views.SetVariantSelection("compression")
    vmat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial(UsdShade.Tokens.preview)
    assert vmat and vmat.GetPath().HasPrefix("/Asset") and vmat.ComputeSurfaceSource()[0]


def test_validate_reports_what_a_reference_drops(tmp_path):
    """A root mesh bound to a material in another root prim: its binding, and the base
    of the wrinkle material derived from it, are outside the defaultPrim."""
    src = root_mesh_stage(tmp_path / "in.usda", animate=False, looks="/Looks/Skin")
    stage = Usd.Stage.Open(str(src))
    issues = reference_issues(stage)
    assert [(i.prim, i.property, i.error_name) for i in issues] == [
        ("/Patch", "material:binding", "TargetOutsideDefaultPrim")]
    assert "</Looks/Skin>" not in issues[0].message and "/Looks/Skin" in issues[0].message
    assert issues[0].name.startswith(REFERENCE_CHECKER) and issues[0].severity == "warning"
    out = tmp_path / "out.usda"
    process_stage(src, out, resolution=RES)
    found = {(i.prim, i.error_name) for i in reference_issues(Usd.Stage.Open(str(out)))}
    # the output binds its own material under the mesh; only its base points out of it
    # (and the guide curves, which may not nest under the mesh, lie beside it)
    assert found == {("/Patch/SkinWrinklesMaterials/Skin_Patch_skinWrinkles",
                      "ArcOutsideDefaultPrim"),
                     ("/Patch_skinWrinkleGuides", "PrimOutsideDefaultPrim")}
    # a processed mesh outside the defaultPrim is reported too
    stage = Usd.Stage.Open(str(src))
    stage.DefinePrim("/Other", "Xform")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Other"))
    assert ("/Patch", "PrimOutsideDefaultPrim") in {
        (i.prim, i.error_name) for i in reference_issues(stage)}
