"""Helpers for tests that render with real Storm (headless), importable from any
test file (``from render_utils import storm_fixture, load_image, ...``; ``tests/`` is on
``sys.path`` under pytest).

- ``storm`` (pytest fixture, import ``storm_fixture``) / :func:`require_storm`: the render venv must
  work. ``make test`` installs it, so under CI (``CI`` set) a missing venv FAILS
  the test; on a developer machine without it the test is skipped.
- :func:`load_image`, :func:`luminance`: PNGs via OpenImageIO into float32 numpy.
- :func:`changed_mask`, :func:`region_mean`, :func:`inside_outside_means`: image
  comparisons.
- :func:`project`, :func:`pixel_box`, :func:`points_mask`, :func:`polygon_mask`:
  world points → pixels with the camera the worker rendered with (from its
  manifest), so a test can ask whether a change lies "inside the band".
- :func:`write_texture`, :func:`quad_stage`: small textured stages for tests.

Pixel conventions follow docs/architecture.md: images are ``[row, col]``, row 0
at the top; pixel ``[i, j]`` has its centre at ``(x, y) = (j + 0.5, i + 0.5)``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

import usdskin_wrinkles.usd  # noqa: F401  (schema plugin before pxr)
from usdskin_wrinkles.render import camera_for, project_points, render_available, render_stage

# --------------------------------------------------------------------------- availability


def in_ci() -> bool:
    """True when the ``CI`` environment variable is set to something truthy."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def require_storm() -> None:
    """Fail (under CI) or skip (elsewhere) unless headless Storm works."""
    ok, why = render_available()
    if ok:
        return
    if in_ci():
        pytest.fail(f"headless Storm is required under CI: {why}", pytrace=False)
    pytest.skip(f"headless Storm unavailable: {why}")


@pytest.fixture(scope="session", name="storm")
def storm_fixture() -> Callable[..., list[Path]]:
    """Fixture ``storm``: :func:`usdskin_wrinkles.render.render_stage`, after
    :func:`require_storm`. Import ``storm_fixture`` into a test module (with
    ``# noqa: F401``) and ask for ``storm`` in a test's parameters.

    Its framing camera frames the whole stage (``frame="all"``) unless the test
    passes ``frame``: the default, the wrinkled skin, depends on what is baked, and
    tests compare renders of stages with and without wrinkles pixel for pixel."""
    require_storm()
    return functools.partial(render_stage, frame="all")


# --------------------------------------------------------------------------- images


def load_image(path: str | os.PathLike) -> np.ndarray:
    """An image as float32 ``(H, W, C)`` in [0, 1] (8-bit PNG) or as stored (EXR)."""
    buf = oiio.ImageBuf(str(path))
    pixels = buf.get_pixels(oiio.FLOAT)
    if buf.has_error or pixels is None or pixels.size == 0:
        raise AssertionError(f"cannot read image {path}: {buf.geterror()}")
    return np.asarray(pixels, dtype=np.float32).reshape(
        buf.spec().height, buf.spec().width, buf.spec().nchannels)


def luminance(img: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance ``(H, W)`` of an ``(H, W, C>=3)`` image."""
    return (img[..., 0] * 0.2126 + img[..., 1] * 0.7152 + img[..., 2] * 0.0722).astype(
        np.float32)


def coverage(img: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """Pixels covered by geometry: alpha above ``threshold`` ``(H, W)`` bool (Storm
    clears to transparent black)."""
    if img.shape[-1] < 4:
        raise ValueError("image has no alpha channel")
    return img[..., 3] > threshold


def changed_mask(a: np.ndarray, b: np.ndarray, tol: float = 2.5 / 255) -> np.ndarray:
    """``(H, W)`` bool: pixels whose colour differs by more than ``tol`` in any channel."""
    if a.shape != b.shape:
        raise ValueError(f"images differ in shape: {a.shape} vs {b.shape}")
    return np.any(np.abs(a.astype(np.float32) - b.astype(np.float32)) > tol, axis=-1)


def region_mean(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean of ``values`` ``(H, W)`` over ``mask`` ``(H, W)`` bool (must be non-empty)."""
    if not mask.any():
        raise ValueError("empty region")
    return float(values[mask].mean())


def inside_outside_means(values: np.ndarray, region: np.ndarray,
                         within: np.ndarray | None = None) -> tuple[float, float]:
    """Mean of ``values`` inside ``region`` and outside it (optionally only over
    ``within``, e.g. the covered pixels)."""
    within = np.ones(values.shape, bool) if within is None else within
    return region_mean(values, region & within), region_mean(values, ~region & within)


# --------------------------------------------------------------------------- projection


def project(points: np.ndarray, image: str | os.PathLike) -> np.ndarray:
    """``(N, 3)`` world points → ``(N, 2)`` pixel ``(x, y)`` in ``image``, with the
    camera the worker rendered that image with (its manifest)."""
    pixels, _ = project_points(np.asarray(points, dtype=np.float64), camera_for(image))
    return pixels


def pixel_box(corners_world: np.ndarray, image: str | os.PathLike, shape: tuple[int, int],
              inset: float = 1.0) -> np.ndarray:
    """``(H, W)`` bool: pixels whose centres lie inside the projected axis-aligned
    box of ``corners_world``, shrunk by ``inset`` pixels on each side."""
    px = project(corners_world, image)
    (x0, y0), (x1, y1) = px.min(axis=0) + inset, px.max(axis=0) - inset
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]] + 0.5
    return (xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1)


def polygon_mask(polygon_px: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` bool: pixel centres inside the polygon ``(M, 2)`` (x, y) pixels
    (even-odd rule, vectorized over pixels)."""
    poly = np.asarray(polygon_px, dtype=np.float64)
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]] + 0.5
    inside = np.zeros(shape, bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for ax, ay, bx, by in zip(x0, y0, x1, y1, strict=True):   # loop over polygon edges
        crosses = (ay > ys) != (by > ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = ax + (ys - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (xs < x_at)
    return inside


def points_mask(points_world: np.ndarray, image: str | os.PathLike, shape: tuple[int, int],
                radius_px: float = 1.5) -> np.ndarray:
    """``(H, W)`` bool: pixels within ``radius_px`` of any projected world point
    ``(N, 3)``. Sample a region densely in world space (e.g. the texels of a
    wrinkle band, through the mesh) to get its footprint in the image."""
    from scipy import ndimage

    px = project(points_world, image)
    seeds = np.zeros(shape, bool)
    cols = np.floor(px[:, 0]).astype(np.int64)
    rows = np.floor(px[:, 1]).astype(np.int64)
    keep = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    seeds[rows[keep], cols[keep]] = True
    if not seeds.any():
        return seeds
    return ndimage.distance_transform_edt(~seeds) <= radius_px


# --------------------------------------------------------------------------- authoring


def write_texture(path: str | os.PathLike, pixels: np.ndarray) -> Path:
    """Write ``(H, W, C)`` float pixels: ``.exr`` as half float (values as given),
    ``.png`` as 8-bit (values in [0, 1], rounded)."""
    path = Path(path)
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    h, w, c = pixels.shape
    if path.suffix.lower() == ".exr":
        spec = oiio.ImageSpec(w, h, c, oiio.HALF)
        data = pixels
    else:
        spec = oiio.ImageSpec(w, h, c, oiio.UINT8)
        data = np.clip(np.rint(pixels * 255.0), 0, 255).astype(np.uint8)
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise AssertionError(f"cannot write {path}: {oiio.geterror()}")
    out.write_image(data)
    out.close()
    return path


def normal_to_png(normals: np.ndarray) -> np.ndarray:
    """Tangent-space normals ``(H, W, 3)`` in [-1, 1] → 8-bit encoding ``n*0.5+0.5``."""
    return normals * 0.5 + 0.5


def quad_stage(
    path: str | os.PathLike,
    *,
    quads: Sequence[dict] = ({},),
    up_axis: str = "Y",
    start_end: tuple[float, float] | None = None,
) -> Path:
    """Write a stage of flat quads facing +Z, each with a UsdPreviewSurface.

    Each quad dict may hold ``center`` (3,), ``size`` (w, h), ``st`` ((4, 2)
    corner UVs, counter-clockwise from the lower left; default the unit square),
    ``diffuse`` (3,), ``roughness``, ``normal`` (asset path, or a dict
    ``{time: path}`` for time samples), ``png`` (bool: 8-bit encoding, adds
    scale/bias/raw), ``wrap`` (wrapS/wrapT, default "clamp"), ``name``.
    """
    from pxr import Sdf, Usd, UsdGeom, UsdShade

    path = Path(path)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    if start_end is not None:
        stage.SetStartTimeCode(start_end[0])
        stage.SetEndTimeCode(start_end[1])
        stage.SetTimeCodesPerSecond(24)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    for i, q in enumerate(quads):
        name = q.get("name", f"Quad{i}")
        cx, cy, cz = q.get("center", (0.0, 0.0, 0.0))
        w, h = q.get("size", (2.0, 2.0))
        pts = np.array([(cx - w / 2, cy - h / 2, cz), (cx + w / 2, cy - h / 2, cz),
                        (cx + w / 2, cy + h / 2, cz), (cx - w / 2, cy + h / 2, cz)])
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{name}")
        mesh.CreatePointsAttr(pts.tolist())
        mesh.CreateFaceVertexCountsAttr([4])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        mesh.CreateExtentAttr([pts.min(axis=0).tolist(), pts.max(axis=0).tolist()])
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
            "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
        st.Set(q.get("st", [(0, 0), (1, 0), (1, 1), (0, 1)]))

        mat = UsdShade.Material.Define(stage, f"/World/Looks/{name}Mat")
        surf = UsdShade.Shader.Define(stage, f"{mat.GetPath()}/Surface")
        surf.CreateIdAttr("UsdPreviewSurface")
        surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(
            tuple(q.get("diffuse", (0.8, 0.8, 0.8))))
        surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(q.get("roughness", 1.0))
        mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
        normal = q.get("normal")
        if normal is not None:
            reader = UsdShade.Shader.Define(stage, f"{mat.GetPath()}/StReader")
            reader.CreateIdAttr("UsdPrimvarReader_float2")
            reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
            tex = UsdShade.Shader.Define(stage, f"{mat.GetPath()}/NormalTexture")
            tex.CreateIdAttr("UsdUVTexture")
            file_in = tex.CreateInput("file", Sdf.ValueTypeNames.Asset)
            if isinstance(normal, dict):
                for t, value in normal.items():
                    file_in.Set(Sdf.AssetPath(str(value)), t)
            else:
                file_in.Set(Sdf.AssetPath(str(normal)))
            tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
                reader.ConnectableAPI(), "result")
            wrap = q.get("wrap", "clamp")
            tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(wrap)
            tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(wrap)
            if q.get("png", False):
                tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((2.0, 2.0, 2.0, 1.0))
                tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((-1.0, -1.0, -1.0, 0.0))
                tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
            else:
                tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            surf.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
                tex.ConnectableAPI(), "rgb")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    stage.GetRootLayer().Save()
    return path
