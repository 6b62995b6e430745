"""The preview's look in real Storm (issue 21, deliverable 7): the default light rig
crushes no skin to black, processed meshes shade smoothly, the camera frames the
wrinkled skin, and across a crease the furrow's valley is the darkest feature.

Closed forms used: under one distant light L, a sphere's points with n.L <= 0 are
unlit (black without other light), and the camera sees those with n.(eye - p) > 0; a
static furrow of depth d (docs/macro.md) has its valley on the curve and its walls
within ``furrow_width * bandSize`` of it, so the light's far wall, the darkest
shading across it, lies there too.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt
from render_utils import (  # noqa: F401  (storm_fixture provides the storm fixture)
    coverage,
    load_image,
    luminance,
    points_mask,
    project,
    storm_fixture,
)

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.render.framing import wrinkle_region
from usdskin_wrinkles.render.storm import read_manifest
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

SKIN = (0.78, 0.57, 0.47)
NEAR_BLACK = 0.05        # sRGB-encoded luminance, about 13/255

# the crease patch: 8 x 4 cm, one static crease along y = Y0 from x = X0 to X1
W, H, CELL = 8.0, 4.0, 0.25
Y0, X0, X1 = 2.0, 2.5, 5.5
BAND, DEPTH, FURROW_WIDTH = 0.4, 0.06, 0.5   # FURROW_WIDTH: bands.furrow_width default


def _skin_material(stage, mesh) -> None:
    mat = UsdShade.Material.Define(stage, "/World/Looks/Skin")
    surf = UsdShade.Shader.Define(stage, "/World/Looks/Skin/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(SKIN)
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.7)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)


def _new_stage(path: Path):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    return stage


def sphere_stage(path: Path, segments: int = 24, rings: int = 12) -> Path:
    """A faceted UV sphere of radius 1 (``subdivisionScheme none``, skin albedo) with
    ``SkinWrinklesAPI`` applied: a skin mesh, but nothing baked on it."""
    stage = _new_stage(path)
    theta = np.linspace(0.0, math.pi, rings + 1)[1:-1]             # polar, no poles
    phi = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    pts = np.stack([np.sin(tt) * np.cos(pp), np.cos(tt), np.sin(tt) * np.sin(pp)], -1)
    pts = np.concatenate([[(0, 1, 0)], pts.reshape(-1, 3), [(0, -1, 0)]])
    ring = lambda r, s: 1 + r * segments + s % segments  # noqa: E731
    faces = [[0, ring(0, s + 1), ring(0, s)] for s in range(segments)]
    faces += [[ring(r, s), ring(r, s + 1), ring(r + 1, s + 1), ring(r + 1, s)]
              for r in range(rings - 2) for s in range(segments)]
    last = len(pts) - 1
    faces += [[ring(rings - 2, s), ring(rings - 2, s + 1), last] for s in range(segments)]
    mesh = UsdGeom.Mesh.Define(stage, "/World/Skin")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr([len(f) for f in faces])
    mesh.CreateFaceVertexIndicesAttr([i for f in faces for i in f])
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr([(-1, -1, -1), (1, 1, 1)])
    SkinWrinklesAPI.Apply(mesh.GetPrim())
    _skin_material(stage, mesh)
    stage.GetRootLayer().Save()
    return path


def _flat_patch_topology(mesh, quads: np.ndarray, rest: np.ndarray) -> None:
    """Quads, extent and planar ``st`` (x / W, y / W of the ``(V, 3)`` rest points) of a
    flat W x H patch, and its SkinWrinklesAPI at 512² with no micro relief."""
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.reshape(-1).astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr([(0, 0, 0), (W, H, 0)])
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        Vt.Vec2fArray.FromNumpy((rest[:, :2] / W).astype(np.float32)))
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateResolutionAttr(512)
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroRidgeHeightAttr(0.0)


def crease_patch(path: Path, with_curve: bool = True) -> Path:
    """A flat skin patch (W x H cm, facing +Z) with one static crease of depth DEPTH
    and no bulge along y = Y0, x in [X0, X1]; flat elsewhere (no micro relief)."""
    stage = _new_stage(path)
    nx, ny = int(W / CELL) + 1, int(H / CELL) + 1
    xx, yy = np.meshgrid(np.linspace(0, W, nx), np.linspace(0, H, ny))
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    j, i = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1))
    v0 = (i * nx + j).reshape(-1)
    quads = np.stack([v0, v0 + 1, v0 + nx + 1, v0 + nx], 1)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Patch")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    _flat_patch_topology(mesh, quads, pts)
    if with_curve:
        c = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "crease")
        c.CreateUvPointsAttr(Vt.Vec2fArray.FromNumpy(
            (np.array([[X0, Y0], [(X0 + X1) / 2, Y0], [X1, Y0]]) / W).astype(np.float32)))
        c.CreateTypeAttr("static")
        c.CreateBandSizeAttr(BAND)
        c.CreateDepthAttr(DEPTH)
        c.CreateBulgeHeightAttr(0.0)
        c.CreateDeviationAttr(0.0)
    _skin_material(stage, mesh)
    stage.GetRootLayer().Save()
    return path


@pytest.fixture(scope="module")
def crease(tmp_path_factory) -> Path:
    """The crease patch, processed (static bake)."""
    folder = tmp_path_factory.mktemp("crease")
    summary = process_stage(crease_patch(folder / "patch.usda"), folder / "out.usda")
    assert summary.validation_errors == []
    return folder / "out.usda"


def test_wrinkle_region_is_the_band_around_the_curve(crease):
    """The box the camera frames by default is the curve grown by its band on every
    side (the crease runs from X0 to X1 along y = Y0 on the plane z = 0)."""
    region = wrinkle_region(crease, [None])
    assert region is not None and region.meshes == ["/World/Patch"] and region.curves == 1
    tol = 2 * W / 512                                   # two texels of the locating raster
    np.testing.assert_allclose(region.lo, [X0 - BAND, Y0 - BAND, -BAND], atol=tol)
    np.testing.assert_allclose(region.hi, [X1 + BAND, Y0 + BAND, BAND], atol=tol)
    # nothing baked on the patch without a curve: no region (the camera frames it all)
    bare = crease.parent / "bare"
    bare.mkdir()
    process_stage(crease_patch(bare / "patch.usda", with_curve=False), bare / "out.usda")
    assert wrinkle_region(bare / "out.usda", [None]) is None


@pytest.mark.render
def test_default_light_crushes_no_skin_and_shades_smoothly(storm, tmp_path):
    """A skin sphere: under the default rig at most 1 % of its pixels are near-black,
    where one grazing light leaves its unlit crescent black (at least 80 % of the
    crescent's pixels, projected from the sphere with the image's camera). The
    faceted input shades smoothly by default: the largest neighbour-to-neighbour
    steps inside the disc are far below the facet jumps."""
    stage = sphere_stage(tmp_path / "sphere.usda")
    size = dict(width=128, height=128)
    (rig,) = storm(stage, tmp_path / "rig", frame="wrinkles", **size)   # the defaults
    (grazing,) = storm(stage, tmp_path / "grazing", light_dir="grazing", **size)
    (faceted,) = storm(stage, tmp_path / "faceted", smooth=False, **size)
    manifest = read_manifest(tmp_path / "rig", "sphere")
    assert manifest["light_rig"] and manifest["smoothed"] == ["/World/Skin"]

    def dark_fraction(png: Path) -> float:
        img = load_image(png)
        skin = coverage(img, 0.99)
        return float((luminance(img)[skin] < NEAR_BLACK).mean())

    # the unlit share of the sphere as the camera sees it (perspective: the visible
    # cap is smaller than a hemisphere), from points on the sphere and the manifest
    doc = read_manifest(tmp_path / "grazing", "sphere")
    key, eye = np.asarray(doc["light_dir"]), np.asarray(doc["images"][0]["position"])
    rng = np.random.default_rng(0)
    n = rng.normal(size=(200_000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    seen = np.einsum("ij,ij->i", n, eye - n) > 0
    shape = load_image(grazing).shape[:2]
    disc = points_mask(n[seen], grazing, shape, radius_px=0.5)
    unlit = points_mask(n[seen & (n @ key <= 0)], grazing, shape, radius_px=0.5)
    expect = unlit.sum() / disc.sum()
    assert expect > 0.1 and dark_fraction(grazing) >= 0.8 * expect, (
        "the test's black detector works", dark_fraction(grazing), expect)
    assert dark_fraction(rig) <= 0.01, f"{dark_fraction(rig):.1%} of the skin is near-black"

    def steps(png: Path) -> float:
        img = load_image(png)
        from scipy import ndimage

        inner = ndimage.binary_erosion(coverage(img, 0.99), iterations=3)
        lum = luminance(img)
        pairs = inner[:, 1:] & inner[:, :-1]
        return float(np.percentile(np.abs(np.diff(lum, axis=1))[pairs], 98))

    assert steps(rig) < 0.5 * steps(faceted), (steps(rig), steps(faceted))


@pytest.mark.render
def test_camera_frames_the_crease_and_its_valley_is_the_darkest(storm, crease, tmp_path):
    """By default the camera frames the crease (its band spans most of the image);
    with frame="all" the whole patch is in view. Across the crease, under the default
    light, the darkest shading lies in the furrow (within FURROW_WIDTH * BAND of the
    curve), darker than its shoulders and than the flat skin around it."""
    import inspect

    from usdskin_wrinkles.render import render_stage

    defaults = inspect.signature(render_stage).parameters
    assert defaults["frame"].default == "wrinkles" and defaults["light_dir"].default == "auto"
    assert defaults["smooth"].default is True
    (framed,) = storm(crease, tmp_path / "framed", width=320, height=160, frame="wrinkles")
    (whole,) = storm(crease, tmp_path / "whole", width=320, height=160, frame="all")
    manifest = read_manifest(tmp_path / "framed", "out")
    # MaterialX standard libraries found for Storm (from a MaterialX Python package)
    assert Path(manifest["mtlx_stdlib"], "stdlib", "stdlib_defs.mtlx").is_file()

    span = project(np.array([(X0, Y0, 0.0), (X1, Y0, 0.0)]), framed)[:, 0]
    assert span[1] - span[0] > 0.6 * 320, f"the crease spans {span[1] - span[0]:.0f} px"
    corners = project(np.array([(0, 0, 0), (W, H, 0)]), whole)
    assert corners.min() >= 0 and corners[:, 0].max() <= 320 and corners[:, 1].max() <= 160
    whole_span = project(np.array([(X0, Y0, 0.0), (X1, Y0, 0.0)]), whole)[:, 0]
    assert whole_span[1] - whole_span[0] < 0.6 * (span[1] - span[0])

    img = load_image(framed)
    lum = luminance(img)
    # columns over the middle third of the crease, away from its tapered ends
    xm = np.linspace(X0 + (X1 - X0) / 3, X1 - (X1 - X0) / 3, 5)
    cols = np.unique(np.floor(project(np.stack([xm, np.full(5, Y0), np.zeros(5)], 1),
                                      framed)[:, 0]).astype(int))
    cols = np.arange(cols.min(), cols.max() + 1)
    profile = lum[:, cols].mean(axis=1)                          # (rows,)
    # world y of every row centre, through the camera (y decreases down the image)
    ys = np.linspace(Y0 - 3 * BAND, Y0 + 3 * BAND, 400)
    rows_of_y = project(np.stack([np.full(400, (X0 + X1) / 2), ys, np.zeros(400)], 1),
                        framed)[:, 1]
    rows = np.arange(len(profile)) + 0.5
    inside = (rows > rows_of_y.min()) & (rows < rows_of_y.max())
    y_of_row = np.interp(rows[inside], rows_of_y[::-1], ys[::-1])
    prof = profile[inside]
    dy = np.abs(y_of_row - Y0)
    px = BAND / abs(np.interp(Y0 + BAND, ys, rows_of_y) - np.interp(Y0, ys, rows_of_y))
    darkest = int(np.argmin(prof))
    assert dy[darkest] <= FURROW_WIDTH * BAND + px, (
        f"darkest {dy[darkest]:.3f} cm from the curve, furrow {FURROW_WIDTH * BAND:.3f} cm")
    shoulders = (dy > FURROW_WIDTH * BAND + px) & (dy < BAND)
    flat = dy > 1.5 * BAND
    assert prof[darkest] < prof[shoulders].min() - 0.03
    assert prof[darkest] < np.median(prof[flat]) - 0.1
    assert (prof[darkest] > NEAR_BLACK), "the valley is dark, not crushed to black"


def test_render_arguments_are_checked_before_the_worker(tmp_path, capsys):
    """Each bad argument: one line, a non-zero exit, no image folder, and no worker
    (the render venv named here does not exist, so a check made after the worker
    started would say so instead)."""
    stage = sphere_stage(tmp_path / "s.usda")
    a_file = tmp_path / "taken.png"
    a_file.write_bytes(b"x")
    no_venv = ["--render-python", str(tmp_path / "none" / "python")]
    out = str(tmp_path / "out")
    cases = {
        "exists and is not a folder": [str(stage), "-o", str(a_file)],
        "--complexity 3": [str(stage), "-o", out, "--complexity", "3"],
        "--complexity nan": [str(stage), "-o", out, "--complexity", "nan"],
        "--timeout 0": [str(stage), "-o", out, "--timeout", "0"],
        "--frames '4:1'": [str(stage), "-o", out, "--frames", "4:1"],
        "--size '0x8'": [str(stage), "-o", out, "--size", "0x8"],
        "--light-dir '0,0,0'": [str(stage), "-o", out, "--light-dir", "0,0,0"],
        "no such file": [str(tmp_path / "missing.usda"), "-o", out],
    }
    for expect, args in cases.items():
        rc = cli_main(["render", *args, *no_venv])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc != 0 and len(err) == 1, (expect, err)
        assert expect in err[0] and "render venv" not in err[0], (expect, err[0])
        assert not (tmp_path / "out").exists()
    assert a_file.read_bytes() == b"x"


# the compressed sheet: 8 x 4 cm, uniaxial compression across y, largest (C) on y = Y0
SHEET_CELL, C, SIGMA = 0.1, 0.25, 0.6


def _squeezed_y(y: np.ndarray, c: float) -> np.ndarray:
    """In-plane field ``y' = y − c·(y − Y0)·exp(−((y − Y0)/SIGMA)²)``: the stretch across
    y is ``1 − c`` on y = Y0 and 1 far from it; x is unchanged (uniaxial compression)."""
    d = y - Y0
    return y - c * d * np.exp(-((d / SIGMA) ** 2))


def compressed_sheet(path: Path) -> Path:
    """A flat skin patch (W x H cm, facing +Z) at rest at frame 0 and compressed across
    y at frame 1 (drive C on y = Y0), with one expressive curve along y = Y0, x in
    [X0, X1], and nothing else authored: band, profile, onset all default."""
    stage = _new_stage(path)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(1)
    nx, ny = int(round(W / SHEET_CELL)) + 1, int(round(H / SHEET_CELL)) + 1
    xx, yy = np.meshgrid(np.linspace(0, W, nx), np.linspace(0, H, ny))
    rest = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    j, i = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1))
    v0 = (i * nx + j).reshape(-1)
    quads = np.stack([v0, v0 + 1, v0 + nx + 1, v0 + nx], 1)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Sheet")
    pts = mesh.CreatePointsAttr()
    squeezed = rest.copy()
    squeezed[:, 1] = _squeezed_y(rest[:, 1], C)
    for t, p in ((0.0, rest), (1.0, squeezed)):
        pts.Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)), t)
    _flat_patch_topology(mesh, quads, rest)
    c = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "fold")
    c.CreateUvPointsAttr(Vt.Vec2fArray.FromNumpy(
        (np.array([[X0, Y0], [(X0 + X1) / 2, Y0], [X1, Y0]]) / W).astype(np.float32)))
    c.CreateTypeAttr("expressive")
    _skin_material(stage, mesh)
    stage.GetRootLayer().Save()
    return path


@pytest.mark.render
def test_baked_expressive_crease_valley_is_the_darkest_and_no_skin_is_black(storm, tmp_path):
    """An expressive curve across a uniaxially compressed sheet, defaults only: at the
    compressed frame, under the default light and framing, across the crease the
    darkest shading lies in its valley (where the crease is below the surface,
    ``|v| < 1/√7`` of the default band λ/2 in rest coordinates, docs/look.md), darker
    than the shoulders beside it and than the flat skin; at most 1 % of the skin's
    pixels are near-black; the rest frame shows no line."""
    from usdskin_wrinkles.core.mechanics.buckling import half_wavelength

    folder = tmp_path / "sheet"
    folder.mkdir()
    summary = process_stage(compressed_sheet(folder / "sheet.usda"), folder / "out.usda")
    assert summary.validation_errors == []
    heights = summary.curve_heights[("/World/Sheet", "fold")]
    assert heights[0].max() == 0.0 and heights[1].max() > 0.0
    band = float(half_wavelength(0.05, 10.0))           # cm: λ/2 of the default layer
    out = folder / "out.usda"
    (peak, rest) = storm(out, tmp_path / "img", times=[1.0, 0.0], width=320, height=240,
                         frame="wrinkles")
    img = load_image(peak)
    skin = coverage(img, 0.99)
    lum = luminance(img)
    assert skin.mean() > 0.5
    assert float((lum[skin] < NEAR_BLACK).mean()) <= 0.01
    # the rest frame: the sheet is flat and clean, no row stands out
    rest_lum = luminance(load_image(rest))
    xm = np.linspace(X0 + (X1 - X0) / 3, X1 - (X1 - X0) / 3, 5)
    cols = np.floor(project(np.stack([xm, np.full(5, Y0), np.zeros(5)], 1), peak)[:, 0])
    cols = np.arange(int(cols.min()), int(cols.max()) + 1)
    profile = lum[:, cols].mean(axis=1)
    rest_profile = rest_lum[:, cols].mean(axis=1)
    # rows → deformed world y (through the camera) → rest y (the field is monotone)
    ys_rest = np.linspace(Y0 - 6 * band, Y0 + 6 * band, 600)
    ys_def = _squeezed_y(ys_rest, C)
    rows_of = project(np.stack([np.full(600, (X0 + X1) / 2), ys_def, np.zeros(600)], 1),
                      peak)[:, 1]
    rows = np.arange(len(profile)) + 0.5
    inside = (rows > rows_of.min()) & (rows < rows_of.max())
    y_rest = np.interp(rows[inside], rows_of[::-1], ys_rest[::-1])
    prof, rest_prof = profile[inside], rest_profile[inside]
    v = np.abs(y_rest - Y0) / band
    px = band / abs(np.interp(Y0 + band, ys_rest, rows_of) - np.interp(Y0, ys_rest, rows_of))
    darkest = int(np.argmin(prof))
    assert v[darkest] <= 1 / math.sqrt(7) + px, f"darkest at v = {v[darkest]:.2f}"
    shoulders = (v > 1 / math.sqrt(7) + 2 * px) & (v < 1.0)
    flat = v > 3.0
    assert prof[darkest] < prof[shoulders].min() - 2 / 255   # beyond 8-bit steps
    assert prof[darkest] < np.median(prof[flat]) - 0.05
    assert prof[darkest] > NEAR_BLACK, "the valley is dark, not crushed to black"
    assert np.ptp(rest_prof) < 0.02, "the rest frame shows a line"
