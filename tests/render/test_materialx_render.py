"""Storm renders of the MaterialX network against the UsdPreviewSurface one (issue 23,
deliverable 5), headless.

- The MaterialX network renders like the UsdPreviewSurface network of the same bake
  on a patch tilted away from the world axes (where a tangent-space normal and a
  world-space one differ): ``ND_UsdPreviewSurface_surfaceshader``'s ``normal`` is a
  tangent-space normal, like UsdPreviewSurface's; a normal map node in front of it
  hands it a world-space normal and tilts every flat normal towards a tangent.
- ``--material both``: a host without the ``mtlx`` render context gets the
  UsdPreviewSurface network through the universal ``outputs:surface`` (USD's
  render-context resolution).

One known gap is kept as a strict xfail, so that it flags when fixed: inside the
wrinkle band Storm's MaterialX texture path (bpy 5.0.1's USD 25.08 on llvmpipe) samples
the normal map at wrong mip levels in the pixel quads that straddle a triangle edge (a
grid along the edges, a checker where the triangles are a few pixels wide; the
UsdUVTexture path of the same file, sampler and texture coordinates does not). Storm
with MaterialX support but without the standard libraries would pick
``outputs:mtlx:surface`` and render grey: ``render`` then blocks that output in its
session layer where the material also has a universal ``outputs:surface``.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdShade
from render_utils import (  # noqa: F401  (storm_fixture provides the storm fixture)
    changed_mask,
    load_image,
    luminance,
    points_mask,
    storm_fixture,
)
from test_process_render import band_points, patch
from test_process_render import render as render_patch

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline.process import process_stage

render = pytest.mark.render
slow = pytest.mark.slow

TILT = 55.0  # degrees about X: the patch's normal leaves the world Z axis


def tilted_patch(path, with_curve=True):
    """The static test patch, its root rotated ``TILT`` degrees about X."""
    src = patch(path, with_curve, None, "static")
    stage = Usd.Stage.Open(str(src))
    UsdGeom.Xformable(stage.GetPrimAtPath("/World")).AddRotateXOp().Set(-TILT)
    stage.GetRootLayer().Save()
    return src


def tilted_band(image):
    """Pixels of the band (grown by 2.5 px) of the tilted patch in ``image``."""
    rot = np.asarray(Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), -TILT)))[:3, :3]
    pts = band_points(0.0) @ rot  # row vectors: p' = p · R (USD's convention)
    return points_mask(pts, image, load_image(image).shape[:2], radius_px=2.5)


def render_pair(storm, tmp_path, material_a="materialx", material_b="preview"):
    """Process the tilted patch with two ``--material`` modes and render both."""
    src = tilted_patch(tmp_path / "in.usda")
    out = {}
    for mode in (material_a, material_b):
        s = process_stage(src, tmp_path / f"{mode}.usda", material=mode)
        assert s.validation_errors == []
        (png,) = render_patch(storm, tmp_path / f"{mode}.usda", tmp_path / f"r_{mode}",
                              [None])
        out[mode] = png
    return out[material_a], out[material_b]


def _pair_images(storm, tmp_path):
    mx_png, pv_png = render_pair(storm, tmp_path)
    mx, pv = load_image(mx_png), load_image(pv_png)
    inner = (mx[..., 3] > 0.999) & (pv[..., 3] > 0.999)
    assert inner.mean() > 0.2
    band = tilted_band(pv_png) & inner
    return mx, pv, inner, band


@render
@slow
def test_materialx_renders_like_the_preview_surface(storm, tmp_path):
    from scipy import ndimage

    mx, pv, inner, band = _pair_images(storm, tmp_path)
    diff = np.abs(luminance(mx) - luminance(pv))
    out = inner & ~band
    # Outside the band the normal map is flat: both networks shade the tilted skin
    # with the same normal, light and BRDF inputs; what is left is the difference of
    # Storm's two UsdPreviewSurface implementations (previewSurface.glslfx and the
    # MaterialX node graph), measured: mean 0.003, p99 0.007, max 0.012 in luminance.
    # A world-space normal fed to the tangent-space input (the old network) renders
    # this patch black: mean 0.58.
    assert diff[out].mean() < 0.01
    assert np.percentile(diff[out], 99) < 0.02
    assert not changed_mask(mx, pv, tol=6 / 255)[out].any()
    # Inside the band the wrinkle shows in both where it shows, with the same shading
    # at the scale of a few pixels (Gaussian σ = 2 px; measured: mean 0.026, correlation
    # of the band's luminance 0.54), though not pixel for pixel (below).
    blur = np.abs(ndimage.gaussian_filter(luminance(mx), 2.0)
                  - ndimage.gaussian_filter(luminance(pv), 2.0))
    assert blur[band].mean() < 0.05
    lp, lm = luminance(pv)[band], luminance(mx)[band]
    assert lp.std() > 0.05 and lm.std() > 0.5 * lp.std()
    assert np.corrcoef(lp, lm)[0, 1] > 0.4


@render
@slow
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="Storm's MaterialX texture path samples the normal map at wrong "
                   "mip levels in pixel quads that straddle a triangle edge (llvmpipe, "
                   "USD 25.08; docs/processor.md, MaterialX)")
def test_materialx_band_matches_the_preview_surface_pixel_for_pixel(storm, tmp_path):
    mx, pv, inner, band = _pair_images(storm, tmp_path)
    diff = np.abs(luminance(mx) - luminance(pv))
    # the same bound as outside the band, at the 99th percentile (measured: 0.37)
    assert np.percentile(diff[band], 99) < 0.02


def test_both_keeps_the_preview_surface_for_hosts_without_materialx(tmp_path):
    """USD's render contexts: the universal ``outputs:surface`` resolves the
    UsdPreviewSurface with the wrinkle normal map, ``mtlx`` the MaterialX surface; both
    read the same normal file."""
    pytest.importorskip("MaterialX")
    src = patch(tmp_path / "in.usda", True, None, "static")
    s = process_stage(src, tmp_path / "out.usda", material="both")
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mat, _ = UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/World/Patch")
                                         ).ComputeBoundMaterial()
    universal = mat.ComputeSurfaceSource()[0]
    assert universal.GetIdAttr().Get() == "UsdPreviewSurface"
    for context in ("glslfx", "ri", "arnold"):  # hosts without mtlx
        assert mat.ComputeSurfaceSource(context)[0].GetPath() == universal.GetPath()
    (src_n,) = universal.GetInput("normal").GetConnectedSources()[0]
    tex = UsdShade.Shader(src_n.source.GetPrim())
    assert tex.GetIdAttr().Get() == "UsdUVTexture"
    mx = mat.ComputeSurfaceSource("mtlx")[0]
    assert mx.GetIdAttr().Get() == "ND_UsdPreviewSurface_surfaceshader"
    assert mx.GetPath() != universal.GetPath()
    mx_tex = UsdShade.Shader(stage.GetPrimAtPath(
        mat.GetPath().AppendChild("skinWrinkles_mtlx_normalTex")))
    assert mx_tex.GetInput("file").Get().path == tex.GetInput("file").Get().path


@render
@slow
def test_both_renders_the_preview_surface_in_storm_without_materialx_libraries(
        storm, tmp_path, monkeypatch):
    src = patch(tmp_path / "in.usda", True, None, "static")
    for mode in ("both", "preview"):
        assert process_stage(src, tmp_path / f"{mode}.usda", material=mode
                             ).validation_errors == []
    (pv_png,) = render_patch(storm, tmp_path / "preview.usda", tmp_path / "r_pv", [None])
    empty = tmp_path / "no_mtlx_libraries"
    empty.mkdir()
    monkeypatch.setenv("PXR_MTLX_STDLIB_SEARCH_PATHS", str(empty))
    (both_png,) = render_patch(storm, tmp_path / "both.usda", tmp_path / "r_both", [None])
    pv, both = load_image(pv_png), load_image(both_png)
    inner = (pv[..., 3] > 0.999) & (both[..., 3] > 0.999)
    # the UsdPreviewSurface network, rendered by the same Storm: the same pixels
    assert np.abs(luminance(both) - luminance(pv))[inner].max() < 2 / 255
