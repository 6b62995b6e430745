"""Small stages for the reliability suite (issue 11): a flat patch with UVs,
SkinWrinklesAPI and one curve, optionally animated, built in a few milliseconds."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from fixtures_meshes import define_grid_mesh
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401  (registers the schema plugin)
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

RES = 16


def patch(path: Path, *, n: int = 5, frames: int = 0, res: int = RES, prim: str = "/World/Patch",
          scale: float = 1.0, extra=None) -> Path:
    """A flat n x n patch (4 units wide) at ``prim`` with UVs, SkinWrinklesAPI (no micro
    structure) and one horizontal static curve; ``frames`` > 0 animates its points
    (compression along y) at time codes 0..frames-1."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    parts = prim.strip("/").split("/")
    for k in range(1, len(parts)):
        UsdGeom.Xform.Define(stage, "/" + "/".join(parts[:k]))
    if len(parts) > 1:
        stage.SetDefaultPrim(stage.GetPrimAtPath("/" + parts[0]))
    add_mesh(stage, prim, n=n, frames=frames, res=res, scale=scale)
    if extra:
        extra(stage)
    stage.GetRootLayer().Save()
    return path


def add_mesh(stage, prim: str, *, n: int = 5, frames: int = 0, res: int = RES,
             scale: float = 1.0, offset=(0.0, 0.0, 0.0)):
    mesh, pts, xx, yy = define_grid_mesh(stage, prim, n, 4.0, scale, offset)
    uv = np.stack([xx.reshape(-1) / 4.0 * 0.98 + 0.01, yy.reshape(-1) / 4.0 * 0.98 + 0.01], 1)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    for t in range(frames):
        s = 1.0 - 0.1 * t / max(frames - 1, 1)
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
            ((pts - offset) * [1, s, 1] + offset).astype(np.float32)), t)
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateResolutionAttr(res)
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroRidgeHeightAttr(0.0)
    curve = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "line")
    curve.CreateUvPointsAttr(Vt.Vec2fArray([(0.15, 0.5), (0.5, 0.5), (0.85, 0.5)]))
    curve.CreateTypeAttr("static")
    curve.CreateBandSizeAttr(0.4)
    curve.CreateDepthAttr(0.02)
    curve.CreateBulgeHeightAttr(0.05)
    return mesh


def digest_tree(folder: Path) -> dict[str, str]:
    """``{relative path: sha256}`` of every file under ``folder`` (symlinks as links)."""
    out = {}
    for p in sorted(Path(folder).rglob("*")):
        if p.is_symlink():
            out[str(p.relative_to(folder))] = "link:" + str(p.readlink())
        elif p.is_file():
            out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out
