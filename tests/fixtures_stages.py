"""Stage builders shared by several test folders (importable from any test file: the
``pythonpath`` option in pyproject.toml puts ``tests/`` and ``examples/`` on
``sys.path``).

- :func:`patch_stage`: a flat 4x4 cm patch with UVs, SkinWrinklesAPI and one curve;
- :func:`muscle_patch_stage`: a curved patch with one muscle for ``simulate``;
- :func:`dynamic_forehead_stage`: the forehead example with dynamic micro structure;
- :func:`read_pixels`: an image file as a float32 array.
"""

from __future__ import annotations

from pathlib import Path

import forehead
import numpy as np
import OpenImageIO as oiio
from fixtures_meshes import define_grid_mesh
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

import usdskin_wrinkles.usd  # noqa: F401  (registers the schema plugin)
from usdskin_wrinkles.usd.schema import SkinMuscleAPI, SkinWrinkleCurveAPI, SkinWrinklesAPI

PATCH_RES = 64  # the resolution patch_stage authors
MUSCLE_GRID = (13, 9, 4.0, 3.0)  # muscle_patch_stage: vertices along x and y, width, height (cm)
_NX, _NY, _W, _H = MUSCLE_GRID


def read_pixels(path) -> np.ndarray:
    """The pixels of an image file as float32 ``(rows, cols, channels)``."""
    buf = oiio.ImageBuf(str(path))
    return buf.get_pixels(oiio.FLOAT)


def patch_stage(path: Path, *, material=True, uv_span=1.0, curve_uv=None, band=0.4,
                kind="static", animate=False, n=21, micro_levels=0, extra=None) -> Path:
    """A flat 4x4 patch (cm) with UVs, SkinWrinklesAPI and one horizontal curve."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Y")
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    mesh, pts, xx, yy = define_grid_mesh(stage, "/World/Patch", n, 4.0)
    uv = np.stack([xx.reshape(-1) / 4.0 * 0.98 * uv_span + 0.01,
                   yy.reshape(-1) / 4.0 * 0.98 + 0.01], 1)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    if animate:
        for t in range(5):
            s = 1.0 - 0.1 * t
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
                (pts * [1, s, 1]).astype(np.float32)), t)
    if material:
        mat = UsdShade.Material.Define(stage, "/World/Looks/Mat")
        sh = UsdShade.Shader.Define(stage, "/World/Looks/Mat/Surface")
        sh.CreateIdAttr("UsdPreviewSurface")
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.7, 0.5, 0.4))
        sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.42)
        sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateResolutionAttr(PATCH_RES)
    api.CreateMicroLevelsAttr(max(micro_levels, 1))
    if micro_levels == 0:
        api.CreateMicroRidgeHeightAttr(0.0)  # no micro structure: exact macro heights
    curve = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "line")
    cu = curve_uv if curve_uv is not None else np.array([[0.15, 0.5], [0.5, 0.5], [0.85, 0.5]])
    curve.CreateUvPointsAttr(Vt.Vec2fArray.FromNumpy(np.asarray(cu, np.float32)))
    curve.CreateTypeAttr(kind)
    curve.CreateBandSizeAttr(band)
    curve.CreateDepthAttr(0.02)
    curve.CreateBulgeHeightAttr(0.05)
    if extra:
        extra(stage, mesh)
    stage.GetRootLayer().Save()
    return path


def muscle_patch_stage(path, frames=6, contraction=None, radius=0.8, path_points=None,
                       attachment="default", curves=True, time_range=True):
    """A small curved patch (Y up) with one vertical muscle and two horizontal curves;
    returns ``(path, rest points (V,3))``."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("upAxis", "Y")
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    if time_range:
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(frames)
    UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Root"))
    x = np.linspace(0, _W, _NX)
    y = np.linspace(0, _H, _NY)
    xx, yy = np.meshgrid(x, y)
    pts = np.stack([xx, yy, -0.02 * (xx - _W / 2) ** 2], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(_NY - 1), np.arange(_NX - 1), indexing="ij")
    v0 = (i * _NX + j).ravel()
    quads = np.stack([v0, v0 + 1, v0 + _NX + 1, v0 + _NX], 1)
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Skin")
    prim = mesh.GetPrim()
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateSubdivisionSchemeAttr("none")
    pv = UsdGeom.PrimvarsAPI(mesh)
    uv = np.stack([xx.ravel() / _W, yy.ravel() / _H], 1)
    pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    if isinstance(attachment, str):
        att = np.where(pts[:, 1] >= _H - 0.3, 1.0, 1e-3)
    else:
        att = attachment
    if att is not None:
        pv.CreatePrimvar("skinWrinkles:attachment", Sdf.ValueTypeNames.FloatArray,
                         UsdGeom.Tokens.vertex).Set(
            Vt.FloatArray.FromNumpy(np.asarray(att, np.float32)))
    api = SkinWrinklesAPI.Apply(prim)
    api.CreateResolutionAttr(64)
    api.CreateMicroLevelsAttr(1)
    if curves:
        for name, t, horizontal in (("low", 0.4, True), ("high", 0.6, True),
                                    ("along", 0.5, False)):
            c = SkinWrinkleCurveAPI.Apply(prim, name)
            if horizontal:
                uvp = [(0.2, t), (0.5, t), (0.8, t)]
            else:  # a vertical curve, parallel to the muscle fibres
                uvp = [(t, 0.25), (t, 0.5), (t, 0.75)]
            c.CreateUvPointsAttr(Vt.Vec2fArray(uvp))
            c.CreateTypeAttr("expressive")
            c.CreateBandSizeAttr(0.2)
            c.CreateBulgeHeightAttr(0.1)
    m = SkinMuscleAPI.Apply(prim, "frontalis")
    fibre = path_points if path_points is not None else [(_W / 2, _H + 0.2, 0.0),
                                                         (_W / 2, 0.5, 0.0)]
    m.CreatePathAttr(Vt.Vec3fArray(fibre))
    m.CreateRadiusAttr(radius)
    m.CreateFalloffAttr(0.4)
    m.CreateMaxStrainAttr(0.3)
    ca = m.CreateContractionAttr()
    values = contraction if contraction is not None else [
        float(np.sin(np.pi * f / frames) ** 2) for f in range(frames + 1)]
    for f, v in enumerate(values):
        ca.Set(v, f)
    stage.GetRootLayer().Save()
    return path, pts


def dynamic_forehead_stage(tmp: Path) -> Path:
    """The forehead example (2 frames, 128² texels) with ``micro:dynamic`` on and
    frame 1 squeezed along x where x > 1 cm only: ``tmp/in/...``."""
    src = forehead.build(tmp / "in", frames=2, resolution=128)
    stage = Usd.Stage.Open(str(src))
    prim = stage.GetPrimAtPath("/Forehead/Skin")
    prim.GetAttribute("skinWrinkles:micro:dynamic").Set(True)
    pa = UsdGeom.Mesh(prim).GetPointsAttr()
    rest = np.asarray(pa.Get(0), np.float64)
    for t in (0, 1, 2):  # frame 1: only x > 1 cm moves (squeezed along x)
        p = rest.copy()
        if t == 1:
            right = p[:, 0] > 1.0
            p[right, 0] = 1.0 + 0.7 * (p[right, 0] - 1.0)
        pa.Set(p.astype(np.float32), t)
    stage.GetRootLayer().Save()
    return src
