"""Hydra proof of the processor with real Storm, headless (issues #4 and #5).

- static bake: the furrow and bulges show where the curve is, and a stage with the
  curve removed differs from it only inside the band;
- dynamic bake: the compressed frame differs from the relaxed one inside the
  wrinkle band and nowhere outside it.

The patches are flat and the deformation is in their plane, so without wrinkles
every frame would shade the same: any change in the image comes from the baked
textures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt
from render_utils import (  # noqa: F401  (storm_fixture provides the storm fixture)
    changed_mask,
    coverage,
    load_image,
    luminance,
    points_mask,
    storm_fixture,
)

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

pytestmark = [pytest.mark.render, pytest.mark.slow]

N = 41
SIZE = 4.0  # cm
BAND = 0.35
Y0 = 2.0  # the curve's height on the patch
SIGMA = 0.5  # width of the in-plane compression field
IMG = 192
TEX = 256


def uv_of(xy: np.ndarray) -> np.ndarray:
    return xy / SIZE * 0.98 + 0.01


def moved_y(y: np.ndarray, c: float) -> np.ndarray:
    """In-plane field y' = y − c (y − Y0) exp(−((y − Y0)/σ)²): stretch λ = 1 − c at Y0."""
    d = y - Y0
    return y - c * d * np.exp(-((d / SIGMA) ** 2))


def patch(path: Path, with_curve: bool, frames: dict[int, float] | None, kind: str) -> Path:
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("upAxis", "Y")
    stage.SetMetadata("metersPerUnit", 0.01)
    if frames:
        stage.SetStartTimeCode(min(frames))
        stage.SetEndTimeCode(max(frames))
        stage.SetTimeCodesPerSecond(24)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    x = np.linspace(0, SIZE, N)
    xx, yy = np.meshgrid(x, x)
    rest = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(N - 1), np.arange(N - 1), indexing="ij")
    v0 = (i * N + j).reshape(-1)
    quads = np.stack([v0, v0 + 1, v0 + N + 1, v0 + N], 1)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Patch")
    pts = mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(rest.astype(np.float32)))
    for t, c in (frames or {}).items():
        p = rest.copy()
        p[:, 1] = moved_y(rest[:, 1], c)
        pts.Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)), t)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.reshape(-1).astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr("none")
    mesh.CreateExtentAttr([(0, 0, 0), (SIZE, SIZE, 0)])
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv_of(rest[:, :2]).astype(np.float32)))
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateResolutionAttr(TEX)
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroRidgeHeightAttr(0.0)  # flat outside the bands
    if with_curve:
        c = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "wrinkle")
        ctrl = uv_of(np.array([[0.6, Y0], [2.0, Y0], [3.4, Y0]]))
        c.CreateUvPointsAttr(Vt.Vec2fArray.FromNumpy(ctrl.astype(np.float32)))
        c.CreateTypeAttr(kind)
        c.CreateBandSizeAttr(BAND)
        c.CreateDepthAttr(0.08 if kind == "static" else 0.0)
        c.CreateBulgeHeightAttr(0.12)
    stage.GetRootLayer().Save()
    return path


CELL = SIZE / (N - 1)


def band_points(c: float) -> np.ndarray:
    """World points densely covering the band at compression c.

    With ``--displacement height`` the output connects ``inputs:displacement``, which
    Storm applies per vertex, so the triangles that touch a vertex inside the band
    may move too: the region is the band grown by one mesh cell (kept for that case).
    """
    m = BAND + CELL
    xs = np.linspace(0.6 - m, 3.4 + m, 140)
    ys = np.linspace(Y0 - m, Y0 + m, 50)
    xx, yy = np.meshgrid(xs, ys)
    return np.stack([xx.ravel(), moved_y(yy.ravel(), c), np.zeros(xx.size)], 1)


def interior(ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
    """Pixels fully covered in both images. Storm's displacement path (with
    ``--displacement height``) can change the sub-pixel coverage of a few
    silhouette pixels of the coarse mesh; the shading claims are about the surface."""
    return (ia[..., 3] > 0.999) & (ib[..., 3] > 0.999)


def render(storm, stage: Path, out: Path, times):
    return storm(stage, out, times=times, width=IMG, height=IMG, view_dir=(0.0, 0.0, 1.0),
                 light_dir=(-0.5, 0.6, 0.62), color_correction="disabled")


def test_static_bake_shows_the_curve_and_only_inside_the_band(storm, tmp_path):
    with_c = patch(tmp_path / "with.usda", True, None, "static")
    without = patch(tmp_path / "without.usda", False, None, "static")
    s1 = process_stage(with_c, tmp_path / "with_out.usda")
    s2 = process_stage(without, tmp_path / "without_out.usda")
    assert s1.validation_errors == [] and s2.validation_errors == []
    (a,) = render(storm, tmp_path / "with_out.usda", tmp_path / "r1", [None])
    (b,) = render(storm, tmp_path / "without_out.usda", tmp_path / "r2", [None])
    ia, ib = load_image(a), load_image(b)
    assert coverage(ia).mean() > 0.3
    changed = changed_mask(ia, ib)
    band = points_mask(band_points(0.0), a, ia.shape[:2], radius_px=2.5)
    assert changed[band].mean() > 0.2  # the furrow and bulges show along the curve
    inner = interior(ia, ib)
    assert not changed[~band & inner].any()  # and nowhere else on the surface
    assert (changed & ~inner & ~band).sum() <= 16  # at most a few silhouette pixels
    diff = np.abs(luminance(ia) - luminance(ib))
    assert diff[band].max() > 0.05


def test_dynamic_bake_changes_the_band_between_relaxed_and_compressed(storm, tmp_path):
    frames = {0: 0.0, 1: 0.25, 2: 0.5}
    src = patch(tmp_path / "dyn.usda", True, frames, "expressive")
    s = process_stage(src, tmp_path / "dyn_out.usda")
    assert s.validation_errors == []
    h = s.curve_heights[("/World/Patch", "wrinkle")]
    assert h[0] == 0.0 and h[2] > 0.05
    relaxed, compressed = render(storm, tmp_path / "dyn_out.usda", tmp_path / "r", [0, 2])
    ia, ib = load_image(relaxed), load_image(compressed)
    changed = changed_mask(ia, ib)
    band = points_mask(np.concatenate([band_points(0.0), band_points(0.5)]), compressed,
                       ia.shape[:2], radius_px=2.5)
    assert changed[band].mean() > 0.1  # the wrinkle band got darker or lighter
    inner = interior(ia, ib)
    assert not changed[~band & inner].any()  # and nothing changed outside it
    diff = luminance(ib) - luminance(ia)
    assert np.abs(diff[band]).max() > 0.05

