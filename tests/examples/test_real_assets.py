"""The processor on real third-party assets ($SKIN_WRINKLES_TEST_ASSETS).

- MakeHuman base mesh (OBJ, imported here) with palm lines on one hand: static bake;
- ICT FaceKit neutral face with forehead curves: static bake;
- ICT neutral face + browInnerUp_L/R as UsdSkel blend shapes built here: forehead
  curves bulge at full weight and not at rest;
- CesiumMan (UsdSkel walk, 48 frames): a curve behind a knee gets heights that rise
  and fall with the knee bend.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from fixtures_meshes import one_joint_blend_shape_rig
from ict_face import read_obj as parse_obj  # the example's OBJ reader
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.authoring import new_sublayer
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

pytestmark = pytest.mark.assets


def obj_mesh(stage, path: str, obj: Path, group: str, mpu_scale=None):
    """Define a Mesh from the faces of one OBJ group (all points kept)."""
    v, vt, counts, fv, ft, groups = parse_obj(obj)
    off = np.concatenate([[0], np.cumsum(counts)[:-1]])
    keep = np.flatnonzero(groups == group)
    corner = np.concatenate([off[f] + np.arange(counts[f]) for f in keep])
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts[keep].astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(fv[corner].astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr("none")
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray.FromNumpy(vt.astype(np.float32)))
    st.SetIndices(Vt.IntArray.FromNumpy(ft[corner].astype(np.int32)))
    used = np.unique(fv[corner])
    return mesh, v, used


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def add_curve(prim, name, points, kind="static", band=0.4, depth=0.02, bulge=0.05, gain=1.0):
    c = SkinWrinkleCurveAPI.Apply(prim, name)
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(points, np.float32)))
    c.CreateTypeAttr(kind)
    c.CreateBandSizeAttr(band)
    c.CreateDepthAttr(depth)
    c.CreateBulgeHeightAttr(bulge)
    c.CreateGainAttr(gain)
    return c


def surface_points_on(v: np.ndarray, used: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Nearest mesh vertex (among ``used``) to each target: exactly on the surface."""
    from scipy.spatial import cKDTree

    _, i = cKDTree(v[used]).query(targets)
    return v[used][i]


# ---------------------------------------------------------------------------------
# ICT FaceKit
# ---------------------------------------------------------------------------------


def forehead_curves(v, used):
    """Two horizontal curves on the forehead (front surface, above the brows)."""
    face = v[used]
    front = face[face[:, 2] > np.percentile(face[:, 2], 60)]
    top = np.percentile(front[:, 1], 97)
    curves = []
    for dy in (0.8, 1.6):  # above the brows, where browInnerUp compresses the skin
        y = top - dy
        xs = np.linspace(-3.5, 3.5, 5)
        tgt = []
        for x in xs:
            near = front[(np.abs(front[:, 1] - y) < 0.4) & (np.abs(front[:, 0] - x) < 0.4)]
            tgt.append(near[np.argmax(near[:, 2])])
        curves.append(np.array(tgt))
    return curves


@pytest.mark.slow
def test_ict_face_static_forehead_bake(assets_dir, tmp_path):
    obj = assets_dir / "ICT_FaceKit" / "generic_neutral_mesh.obj"
    before = digest(obj)
    stage = Usd.Stage.CreateNew(str(tmp_path / "face.usda"))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Y")
    mesh, v, used = obj_mesh(stage, "/Face", obj, "M_Face")
    stage.SetDefaultPrim(mesh.GetPrim())
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateMicroCellSizeAttr(0.4)
    api.CreateMicroLevelsAttr(1)  # keeps the test within its time budget
    for k, pts in enumerate(forehead_curves(v, used)):
        add_curve(mesh.GetPrim(), f"forehead{k}", pts, kind="static", band=0.5)
    stage.GetRootLayer().Save()
    res = 512
    s = process_stage(tmp_path / "face.usda", tmp_path / "out.usda", resolution=res)
    assert s.validation_errors == []
    assert digest(obj) == before
    assert len(s.textures) == 2 and all(p.is_file() for p in s.textures)
    import OpenImageIO as oiio

    h = oiio.ImageBuf(str(s.textures[0])).get_pixels(oiio.FLOAT)[..., 0]
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    for k in range(2):
        poly = np.asarray(out.GetPrimAtPath("/Face").GetAttribute(
            f"skinWrinkles:curve:forehead{k}:polyline").Get())
        px = np.clip((poly * [res, -res] + [0, res]).astype(int), 1, res - 2)
        near = np.min([h[px[:, 1] + dy, px[:, 0] + dx] for dy in (-1, 0, 1)
                       for dx in (-1, 0, 1)], axis=0)
        assert np.median(near) < -0.01  # the furrow (depth 0.02) is at the line
        away = -12 if k == 0 else 12  # ~1.3 bands away, on the side without the other curve
        far = h[np.clip(px[:, 1] + away, 0, res - 1), px[:, 0]]
        assert np.all(far >= 0.0)  # only micro ridges there


@pytest.mark.slow
def test_ict_blend_shapes_drive_forehead_wrinkles(assets_dir, tmp_path):
    ict = assets_dir / "ICT_FaceKit"
    stage = Usd.Stage.CreateNew(str(tmp_path / "brow.usda"))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Y")
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)
    stage.SetTimeCodesPerSecond(24)
    root = UsdSkel.Root.Define(stage, "/Head")
    stage.SetDefaultPrim(root.GetPrim())
    names = ["browInnerUp_L", "browInnerUp_R"]
    skel, _anim = one_joint_blend_shape_rig(stage, "/Head/Skel", names,
                                            {0: 0.0, 1: 0.5, 2: 1.0})
    mesh, v, used = obj_mesh(stage, "/Head/Face", ict / "generic_neutral_mesh.obj", "M_Face")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    targets = []
    for nm in names:
        sv, *_ = parse_obj(ict / f"{nm}.obj")
        off = sv - v
        moved = np.flatnonzero(np.linalg.norm(off, axis=1) > 1e-6)
        shape = UsdSkel.BlendShape.Define(stage, f"/Head/Face/{nm}")
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(off[moved].astype(np.float32)))
        shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moved.astype(np.int32)))
        targets.append(shape.GetPath())
    binding.CreateBlendShapesAttr(names)
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroRidgeHeightAttr(0.0)
    for k, pts in enumerate(forehead_curves(v, used)):
        add_curve(mesh.GetPrim(), f"forehead{k}", pts, kind="expressive", band=0.3,
                  bulge=0.2)
    stage.GetRootLayer().Save()
    s = process_stage(tmp_path / "brow.usda", tmp_path / "out.usda", resolution=128)
    assert s.validation_errors == []
    assert s.frames == [0.0, 1.0, 2.0]
    # issue 21: a curve bulges where the wrinkling strain across it (the contraction
    # beyond Poisson) passes the skin layer's onset strain, ¼(3/r)^⅔ at r = 10
    onset = 0.25 * (3 / 10) ** (2 / 3)
    out_stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    out = out_stage.GetPrimAtPath("/Head/Face")
    bulged = 0
    for k in range(2):
        h = s.curve_heights[("/Head/Face", f"forehead{k}")]
        w = -np.asarray(out.GetAttribute(f"skinWrinkles:curve:forehead{k}:strains").Get(2))
        assert np.max(h[0]) == 0.0  # rest
        assert np.all(np.asarray(h[2]) >= np.asarray(h[1]) - 1e-6)
        if w.max() > onset + 0.005:
            assert np.max(h[2]) > 0.005  # full weight: compressed forehead skin bulges
            bulged += 1
        elif w.max() <= onset:
            assert np.max(h[2]) == 0.0  # below the onset the skin stays flat
    assert bulged >= 1  # the lower line, just above the brows


# ---------------------------------------------------------------------------------
# MakeHuman hand
# ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_makehuman_palm_lines_static_bake(assets_dir, tmp_path):
    obj = assets_dir / "MakeHuman_base" / "base.obj"
    stage = Usd.Stage.CreateNew(str(tmp_path / "human.usda"))
    stage.SetMetadata("metersPerUnit", 0.1)  # MakeHuman units are decimetres
    stage.SetMetadata("upAxis", "Y")
    mesh, v, used = obj_mesh(stage, "/Human", obj, "body")
    stage.SetDefaultPrim(mesh.GetPrim())
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateMicroCellSizeAttr(0.05)
    api.CreateMicroRidgeHeightAttr(0.002)
    api.CreateMicroLevelsAttr(1)
    # the left hand: principal axes of its vertices (length, width, thickness)
    p = v[used]
    hand = p[p[:, 0] > 4.45]
    c = hand.mean(0)
    _, _, axes = np.linalg.svd(hand - c, full_matrices=False)
    along, across, thick = axes
    lines = []
    for a in (-0.05, 0.05, 0.15):
        tgt = np.array([c + a * along + w * across - 0.3 * thick for w in (-0.2, 0.0, 0.2)])
        lines.append(surface_points_on(v, np.flatnonzero(
            (v[:, 0] > 4.45) & np.isin(np.arange(len(v)), used)), tgt))
    for k, pts in enumerate(lines):
        add_curve(mesh.GetPrim(), f"palm{k}", pts, kind="static", band=0.04, depth=0.004,
                  bulge=0.004)
    stage.GetRootLayer().Save()
    res = 1024  # the hand covers ~45 texels of the atlas: the 0.04 band is ~4 texels wide
    s = process_stage(tmp_path / "human.usda", tmp_path / "out.usda", resolution=res)
    assert s.validation_errors == []
    assert len(s.textures) == 2
    import OpenImageIO as oiio

    height = [p for p in s.textures if p.name.startswith("height")][0]
    h = oiio.ImageBuf(str(height)).get_pixels(oiio.FLOAT)[..., 0]
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    for k in range(3):
        poly = np.asarray(out.GetPrimAtPath("/Human").GetAttribute(
            f"skinWrinkles:curve:palm{k}:polyline").Get(), np.float64)
        xy = poly * [res, -res] + [0, res]  # pixel coordinates (x right, y down)
        # about one sample per texel along the palm (a jump only where a UV seam is
        # crossed; samples projected to far-away faces would jump everywhere)
        assert np.mean(np.linalg.norm(np.diff(xy, axis=0), axis=1) < 2.0) > 0.9
        inner = xy[len(xy) // 5: len(xy) - len(xy) // 5]  # away from the rounded ends
        px = np.clip(inner.astype(int), 1, res - 2)
        near = np.min([h[px[:, 1] + dy, px[:, 0] + dx] for dy in (-1, 0, 1)
                       for dx in (-1, 0, 1)], axis=0)
        assert np.median(near) < -0.002  # the furrow (depth 0.004) is at the line
        # across the line, one band width away on either side: micro ridges (>= 0)
        # and the bulge, never the furrow
        tan = np.gradient(inner, axis=0)
        nrm = np.stack([-tan[:, 1], tan[:, 0]], 1) / np.linalg.norm(tan, axis=1)[:, None]
        band_px = 0.04 / (np.linalg.norm(np.diff(out_points(out, k), axis=0), axis=1).sum()
                          / np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
        for side in (-1.0, 1.0):
            q = np.clip((inner + side * 1.5 * band_px * nrm).astype(int), 0, res - 1)
            assert np.median(h[q[:, 1], q[:, 0]]) > np.median(near) + 0.002


def out_points(stage, k: int) -> np.ndarray:
    """The rest-surface guide samples of palm line ``k`` (scene units)."""
    guides = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Human_skinWrinkleGuides"))
    counts = np.asarray(guides.GetCurveVertexCountsAttr().Get())
    pts = np.asarray(guides.GetPointsAttr().Get(), np.float64)
    start = int(counts[:k].sum())
    return pts[start:start + int(counts[k])]


# ---------------------------------------------------------------------------------
# CesiumMan knee
# ---------------------------------------------------------------------------------


def _knee_angles(stage, times) -> np.ndarray:
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(
        "/CesiumMan/Geom/Z_UP/Armature/Skeleton_torso_joint_1_3/Skeleton"))
    cache = UsdSkel.Cache()
    q = cache.GetSkelQuery(skel)
    joints = [str(j).split("/")[-1] for j in q.GetJointOrder()]
    hip, knee, ankle = (joints.index(n) for n in ("leg_joint_L_1", "leg_joint_L_2",
                                                  "leg_joint_L_3"))
    out = []
    for t in times:
        m = q.ComputeJointSkelTransforms(t)
        p = [np.array(m[i].ExtractTranslation()) for i in (hip, knee, ankle)]
        a, b = p[0] - p[1], p[2] - p[1]
        ang = np.degrees(np.arccos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b)))
        out.append(180.0 - ang)  # knee flexion
    return np.array(out)


def test_cesiumman_knee_curve_follows_the_bend(assets_dir, tmp_path):
    usdz = assets_dir / "CesiumMan_usdz" / "CesiumMan.usdz"
    before = digest(usdz)
    new_sublayer(Sdf.Layer.FindOrOpen(str(usdz)), tmp_path / "cesium.usda").Export(
        str(tmp_path / "cesium.usda"))
    stage = Usd.Stage.Open(str(tmp_path / "cesium.usda"))
    mesh_path = "/CesiumMan/Geom/Z_UP/Armature/Skeleton_torso_joint_1_3/Cesium_Man_2"
    prim = stage.GetPrimAtPath(mesh_path)
    from usdskin_wrinkles.usd.deform import Deformer

    rest = Deformer(prim).rest_points()  # skinned bind pose (skeleton space, Z up)
    # behind the left knee: knee joint at (0.068, 0.082, 0.352), forward is +x
    ring = rest[(np.abs(rest[:, 2] - 0.352) < 0.02) & (np.abs(rest[:, 1] - 0.082) < 0.07)]
    back = ring[ring[:, 0] < np.percentile(ring[:, 0], 25)]
    order = np.argsort(back[:, 1])
    pts = back[order][np.linspace(0, len(back) - 1, 4).astype(int)]
    api = SkinWrinklesAPI.Apply(prim)
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroRidgeHeightAttr(0.0)
    add_curve(prim, "kneeBack", pts, kind="expressive", band=0.03, depth=0.001,
              bulge=0.05)
    stage.GetRootLayer().Save()
    s = process_stage(tmp_path / "cesium.usda", tmp_path / "out.usda", frames="1:48:2",
                      resolution=256)
    assert s.validation_errors == []  # nothing new (the asset's own varname is a token)
    assert digest(usdz) == before
    h = s.curve_heights[(mesh_path, "kneeBack")]
    bend = _knee_angles(Usd.Stage.Open(str(usdz)), s.frames)
    assert h.max() > 0.005 and h.min() < 0.5 * h.max()  # rises and falls
    r = np.corrcoef(h, bend)[0, 1]
    assert r > 0.7, (r, h, bend)
