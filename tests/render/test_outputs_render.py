"""Storm renders of the portable outputs (issue 14), headless.

- with the default ``--displacement none`` the normal map alone shows the wrinkle:
  the compressed frame differs from the relaxed one inside the band, the coverage
  (no vertex moved out of the plane) is identical;
- DirectX normal maps (green flipped in the file, undone by the material) and 8-bit
  PNG normal maps render like the OpenGL EXR ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdShade
from render_utils import (  # noqa: F401  (storm_fixture provides the storm fixture)
    changed_mask,
    load_image,
    luminance,
    points_mask,
    storm_fixture,
)
from test_process_render import band_points, patch, render

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline.process import process_stage

pytestmark = [pytest.mark.render, pytest.mark.slow]

FRAMES = {0: 0.0, 1: 0.25, 2: 0.5}


def test_normal_map_alone_shows_the_wrinkle(storm, tmp_path):
    src = patch(tmp_path / "dyn.usda", True, FRAMES, "expressive")
    s = process_stage(src, tmp_path / "out.usda")  # default: --displacement none
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mesh = stage.GetPrimAtPath("/World/Patch")
    mat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
    assert not mat.GetDisplacementOutput().HasConnectedSource()
    relaxed, compressed = render(storm, tmp_path / "out.usda", tmp_path / "r", [0, 2])
    ia, ib = load_image(relaxed), load_image(compressed)
    # no displacement: the flat patch covers exactly the same pixels in both frames
    assert np.array_equal(ia[..., 3] > 0, ib[..., 3] > 0)
    changed = changed_mask(ia, ib)
    band = points_mask(np.concatenate([band_points(0.0), band_points(0.5)]), compressed,
                       ia.shape[:2], radius_px=2.5)
    assert changed[band].mean() > 0.1
    assert not changed[~band].any()
    assert np.abs(luminance(ib) - luminance(ia))[band].max() > 0.05


def test_directx_and_png8_render_like_opengl_exr(storm, tmp_path):
    src = patch(tmp_path / "dyn.usda", True, FRAMES, "expressive")
    variants = {"gl": {}, "dx": {"normal_convention": "directx"},
                "png8dx": {"fmt": "png8", "normal_convention": "directx"}}
    images = {}
    for name, kw in variants.items():
        s = process_stage(src, tmp_path / f"{name}.usda", **kw)
        assert s.validation_errors == []
        (png,) = render(storm, tmp_path / f"{name}.usda", tmp_path / f"r_{name}", [2])
        images[name] = load_image(png)
    gl = luminance(images["gl"])
    band = points_mask(band_points(0.5), tmp_path / "r_gl" / "gl.0002.png", gl.shape,
                       radius_px=2.5)
    # unsigned half floats: 0.5 ± 0.5·n round apart by at most 2⁻¹¹ in normal units
    assert np.abs(luminance(images["dx"]) - gl).max() < 2.0 / 255
    # 8 bits: within a few 1/255 steps of the float map
    assert np.abs(luminance(images["png8dx"]) - gl)[band].max() < 0.03
    # the material undoes the flip with a negative green scale
    stage = Usd.Stage.Open(str(tmp_path / "dx.usda"))
    mat, _ = UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/World/Patch")
                                         ).ComputeBoundMaterial()
    tex = UsdShade.Shader(stage.GetPrimAtPath(mat.GetPath().AppendChild(
        "skinWrinkles_normalTex")))
    assert tuple(tex.GetInput("scale").Get()) == (2.0, -2.0, 2.0, 1.0)
    assert tuple(tex.GetInput("bias").Get()) == (-1.0, 1.0, -1.0, 0.0)


def test_compression_view_changes_only_the_compressed_region(storm, tmp_path):
    src = patch(tmp_path / "dyn.usda", True, FRAMES, "expressive")
    s = process_stage(src, tmp_path / "out.usda")
    assert s.validation_errors == []
    rest, squeezed = storm(tmp_path / "out.usda", tmp_path / "r", times=[0, 2], width=192,
                           height=192, view_dir=(0.0, 0.0, 1.0), light_dir=(0.0, 0.0, 1.0),
                           color_correction="disabled", view="compression")
    ia, ib = load_image(rest), load_image(squeezed)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Patch"))
    comp = np.asarray(mesh.GetPrim().GetAttribute("primvars:skinWrinkles:compression").Get(2))
    pts = np.asarray(mesh.GetPointsAttr().Get(2))
    cmax = comp.max()
    assert cmax > 0.1
    changed = changed_mask(ia, ib)
    # where the compression is (vertices above 0.5 % of the largest, grown by a cell)
    region = points_mask(pts[comp > 0.005 * cmax], squeezed, ia.shape[:2], radius_px=6)
    core = points_mask(pts[comp > 0.6 * cmax], squeezed, ia.shape[:2], radius_px=1)
    assert core.any() and changed[core].mean() > 0.9
    assert not changed[~region].any()
    # the ramp: blue at rest, red where the compression is largest
    covered = ia[..., 3] > 0.99
    assert np.all(ia[covered][:, 2] > ia[covered][:, 0])
    assert np.median(ib[core][:, 0] - ib[core][:, 2]) > 0.1
    # the shaded view (the default) is the wrinkle material
    (shaded,) = storm(tmp_path / "out.usda", tmp_path / "s", times=[2], width=192, height=192,
                      view_dir=(0.0, 0.0, 1.0), light_dir=(0.0, 0.0, 1.0),
                      color_correction="disabled")
    assert changed_mask(load_image(shaded), ib).mean() > 0.5


def test_materialx_network_shows_the_wrinkle_in_storm(storm, tmp_path):
    from test_process_render import interior

    with_c = patch(tmp_path / "with.usda", True, None, "static")
    without = patch(tmp_path / "without.usda", False, None, "static")
    images = {}
    for name, src in (("with", with_c), ("without", without)):
        for mode in ("materialx", "preview"):
            s = process_stage(src, tmp_path / f"{name}_{mode}.usda", material=mode)
            assert s.validation_errors == []
            (png,) = render(storm, tmp_path / f"{name}_{mode}.usda",
                            tmp_path / f"r_{name}_{mode}", [None])
            images[(name, mode)] = (png, load_image(png))
    a_png, a = images[("with", "materialx")]
    _, b = images[("without", "materialx")]
    changed = changed_mask(a, b)
    band = points_mask(band_points(0.0), a_png, a.shape[:2], radius_px=2.5)
    assert changed[band].mean() > 0.2  # the MaterialX normal map shows the curve
    inner = interior(a, b)
    out = changed & ~band & inner
    diff = np.abs(luminance(a) - luminance(b))
    assert diff[band].max() > 0.2
    # outside the band only faint changes (measured: up to 0.028 in luminance; Storm's
    # MaterialX texture path filters the normal map more widely than UsdUVTexture's,
    # whose render changes nothing outside the band)
    assert not out.any() or diff[out].max() < 0.05
    # where the preview network shows the wrinkle, the MaterialX one does too
    _, pa = images[("with", "preview")]
    _, pb = images[("without", "preview")]
    pchanged = changed_mask(pa, pb)
    assert (changed & pchanged).sum() > 0.7 * pchanged.sum()  # measured: 79 %


def test_an_unprocessed_mesh_sharing_the_material_renders_unchanged(storm, tmp_path):
    """Issue 21 item 6: an unprocessed mesh beside the patch, with the patch's UVs
    (overlapping, like a rig's eyes) and the patch's material, renders the same pixels
    from the input and from the output at the compressed frame, while the patch shows
    its wrinkle."""
    from fixtures_meshes import define_grid_mesh
    from pxr import Gf, Sdf
    from test_process_render import SIZE

    src = patch(tmp_path / "dyn.usda", True, FRAMES, "expressive")
    stage = Usd.Stage.Open(str(src))
    patch_prim = stage.GetPrimAtPath("/World/Patch")
    mat = UsdShade.Material.Define(stage, "/World/Looks/Skin")
    surf = UsdShade.Shader.Define(stage, "/World/Looks/Skin/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.8, 0.6, 0.5))
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.5)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    eye, eye_pts, _, _ = define_grid_mesh(stage, "/World/Eye", 41, SIZE,
                                          offset=(SIZE + 0.5, 0.0, 0.0))
    eye.CreateSubdivisionSchemeAttr("none")
    st = UsdGeom.PrimvarsAPI(patch_prim).GetPrimvar("st")
    UsdGeom.PrimvarsAPI(eye).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                           st.GetInterpolation()).Set(st.Get())
    for prim in (patch_prim, eye.GetPrim()):
        UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)
    stage.GetRootLayer().Save()
    s = process_stage(src, tmp_path / "out.usda")
    assert s.validation_errors == [] and s.meshes == ["/World/Patch"]
    (before,) = render(storm, src, tmp_path / "in", [2])
    (after,) = render(storm, tmp_path / "out.usda", tmp_path / "out", [2])
    ia, ib = load_image(before), load_image(after)
    eye_px = points_mask(eye_pts, after, ia.shape[:2], radius_px=1.0) & (ia[..., 3] > 0.999)
    assert eye_px.mean() > 0.05  # the eye is in view
    assert np.array_equal(ia[eye_px], ib[eye_px])  # unchanged, to the last bit
    band = points_mask(band_points(0.5), after, ia.shape[:2], radius_px=2.5)
    assert changed_mask(ia, ib)[band].mean() > 0.1  # the patch shows its wrinkle
