"""Reading meshes, rest poses and deformed points from USD (DESIGN §5)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.usd.deform import Deformer
from usdskin_wrinkles.usd.mesh_data import read_mesh, read_points, read_topology

# ---------------------------------------------------------------------------------
# topology and UVs
# ---------------------------------------------------------------------------------


def _quad_mesh(stage, path="/M", uv_mode="vertex"):
    """2x1 quads in the xy plane (6 points) with UVs authored in several ways."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr([4, 4])
    fvi = [0, 1, 4, 3, 1, 2, 5, 4]
    mesh.CreateFaceVertexIndicesAttr(fvi)
    uv_v = pts[:, :2] / 2.0
    pv_api = UsdGeom.PrimvarsAPI(mesh)
    if uv_mode == "vertex":
        pv = pv_api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex")
        pv.Set(Vt.Vec2fArray.FromNumpy(uv_v.astype(np.float32)))
    elif uv_mode == "faceVarying":
        pv = pv_api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "faceVarying")
        pv.Set(Vt.Vec2fArray.FromNumpy(uv_v[fvi].astype(np.float32)))
    elif uv_mode == "indexed":
        pv = pv_api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "faceVarying")
        pv.Set(Vt.Vec2fArray.FromNumpy(uv_v.astype(np.float32)))
        pv.SetIndices(Vt.IntArray(fvi))
    return mesh, pts


@pytest.mark.parametrize("mode", ["vertex", "faceVarying", "indexed"])
def test_uvs_resolve_to_triangle_corners(mode):
    stage = Usd.Stage.CreateInMemory()
    mesh, pts = _quad_mesh(stage, uv_mode=mode)
    md = read_mesh(mesh.GetPrim())
    assert md.uv.shape == (4, 3, 2)
    # every corner's UV is its point's (x, y) / 2
    assert np.allclose(md.uv, pts[md.tris][..., :2] / 2.0)
    assert md.tri_face.tolist() == [0, 0, 1, 1]


def test_tri_to_face_is_area_weighted():
    stage = Usd.Stage.CreateInMemory()
    mesh, _ = _quad_mesh(stage)
    md = read_mesh(mesh.GetPrim())
    vals = np.array([[1.0], [3.0], [5.0], [7.0]])
    out = md.tri_to_face(vals, np.array([1.0, 3.0, 1.0, 1.0]))
    assert np.allclose(out[:, 0], [(1 + 9) / 4.0, 6.0])


def test_no_uvs_with_projection_uv_is_one_clear_error():
    stage = Usd.Stage.CreateInMemory()
    mesh, _ = _quad_mesh(stage, uv_mode="none")
    with pytest.raises(WrinkleError) as exc:
        read_mesh(mesh.GetPrim())
    msg = str(exc.value)
    assert "/M" in msg and "primvars:st" in msg and "no UVs" in msg
    assert "\n" not in msg


def test_planar_projection_when_asked():
    stage = Usd.Stage.CreateInMemory()
    mesh, pts = _quad_mesh(stage, uv_mode="none")
    md = read_mesh(mesh.GetPrim(), projection="planar", projection_axis="z")
    assert md.projected
    # planar along z: texture space is (x, y) up to one uniform scale and offset
    corners = md.uv.reshape(-1, 2)
    xy = pts[md.tris].reshape(-1, 3)[:, :2]
    scale = (corners[:, 0].max() - corners[:, 0].min()) / 2.0
    assert np.allclose(corners - corners.min(0), (xy - xy.min(0)) * scale, atol=1e-9)


# ---------------------------------------------------------------------------------
# rest pose order and time samples
# ---------------------------------------------------------------------------------


def _animated(stage, with_default=True):
    mesh, pts = _quad_mesh(stage)
    attr = mesh.GetPointsAttr()
    if not with_default:
        attr.Clear()
    for t in (1, 2, 3):
        attr.Set(Vt.Vec3fArray.FromNumpy((pts * [1, 1 - 0.1 * t, 1]).astype(np.float32)), t)
    return mesh, pts


def test_rest_pose_order(caplog):
    stage = Usd.Stage.CreateInMemory()
    mesh, pts = _animated(stage, with_default=False)
    prim = mesh.GetPrim()
    caplog.set_level(logging.INFO, logger="usdskin_wrinkles")
    d = Deformer(prim)
    assert np.allclose(d.rest_points(), pts * [1, 0.9, 1])
    assert "earliest time sample" in caplog.text
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    d = Deformer(prim)
    assert np.allclose(d.rest_points(), pts) and d.rest_source == "default value of points"
    rest_pv = pts * 2.0
    UsdGeom.PrimvarsAPI(prim).CreatePrimvar("rest", Sdf.ValueTypeNames.Point3fArray,
                                            "vertex").Set(
        Vt.Vec3fArray.FromNumpy(rest_pv.astype(np.float32)))
    d = Deformer(prim)
    assert np.allclose(d.rest_points(), rest_pv) and d.rest_source == "primvars:rest"
    rp = pts * 3.0
    prim.CreateAttribute("skinWrinkles:restPoints", Sdf.ValueTypeNames.Point3fArray).Set(
        Vt.Vec3fArray.FromNumpy(rp.astype(np.float32)))
    d = Deformer(prim)
    assert np.allclose(d.rest_points(), rp) and d.rest_source == "skinWrinkles:restPoints"
    assert f"rest pose from {d.rest_source}" in caplog.text


def test_time_sampled_points_stream_per_frame():
    stage = Usd.Stage.CreateInMemory()
    mesh, pts = _animated(stage)
    d = Deformer(mesh.GetPrim())
    assert d.animated_times() == [1.0, 2.0, 3.0]
    got = list(d.frames([1.0, 2.5]))
    assert np.allclose(got[0][1], pts * [1, 0.9, 1])
    assert np.allclose(got[1][1], pts * [1, 0.75, 1], atol=1e-6)  # linear interpolation


def test_point_count_change_and_nan_name_prim_and_frame():
    stage = Usd.Stage.CreateInMemory()
    mesh, pts = _animated(stage)
    attr = mesh.GetPointsAttr()
    attr.Set(Vt.Vec3fArray.FromNumpy(pts[:5].astype(np.float32)), 2)
    with pytest.raises(WrinkleError, match=r"/M.*frame 2.*point count changed"):
        list(Deformer(mesh.GetPrim()).frames([1.0, 2.0]))
    bad = pts.copy()
    bad[2, 1] = np.nan
    attr.Set(Vt.Vec3fArray.FromNumpy(bad.astype(np.float32)), 2)
    with pytest.raises(WrinkleError, match=r"/M.*frame 2.*NaN"):
        list(Deformer(mesh.GetPrim()).frames([1.0, 2.0]))


def test_no_rest_pose_is_an_error():
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/Empty")
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    with pytest.raises(WrinkleError, match=r"/Empty.*no rest pose"):
        Deformer(mesh.GetPrim()).rest_points()


def test_value_clips(tmp_path):
    """Points that come through a real value-clip set resolve per frame."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    clip_paths = []
    for k in range(2):
        layer = Sdf.Layer.CreateNew(str(tmp_path / f"clip{k}.usda"))
        st = Usd.Stage.Open(layer)
        m = UsdGeom.Mesh.Define(st, "/Clip")
        for t in (0, 1, 2):
            frame = 3 * k + t
            m.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
                (pts * [1, 1 - 0.05 * frame, 1]).astype(np.float32)), t)
        layer.Save()
        clip_paths.append(f"./clip{k}.usda")
    stage = Usd.Stage.CreateNew(str(tmp_path / "main.usda"))
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    # no local points opinion: a default in the layer stack would beat the clips
    clips = Usd.ClipsAPI(mesh.GetPrim())
    clips.SetClipAssetPaths([Sdf.AssetPath(p) for p in clip_paths])
    clips.SetClipPrimPath("/Clip")
    clips.SetClipActive([(0, 0), (3, 1)])
    clips.SetClipTimes([(0, 0), (2, 2), (3, 0), (5, 2)])
    stage.GetRootLayer().Save()
    stage = Usd.Stage.Open(str(tmp_path / "main.usda"))
    d = Deformer(stage.GetPrimAtPath("/M"))
    times = d.animated_times()
    assert 4.0 in times and 0.0 in times
    assert np.allclose(d.rest_points(), pts) and "earliest time sample" in d.rest_source
    for t, p in d.frames([1.0, 4.0, 5.0]):
        assert np.allclose(p, pts * [1, 1 - 0.05 * t, 1], atol=1e-6)


# ---------------------------------------------------------------------------------
# UsdSkel
# ---------------------------------------------------------------------------------


def _world(prim, pts, t):
    m = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t))
    return pts @ m[:3, :3] + m[3, :3]


def _check_against_bake(stage):
    """Our skinned points equal UsdSkel.BakeSkinning's on a copy, in world space."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.TransferContent(stage.GetRootLayer())
    baked = Usd.Stage.Open(layer)
    assert UsdSkel.BakeSkinning(baked.Traverse())
    checked = 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        d = Deformer(prim)
        if not d.skin:
            continue
        bp = baked.GetPrimAtPath(prim.GetPath())
        for t in d.animated_times()[::3] or [stage.GetStartTimeCode()]:  # static pose too
            m = d.to_world(t)
            ours = d.points(t) @ m[:3, :3] + m[3, :3]
            ref = _world(bp, np.asarray(UsdGeom.Mesh(bp).GetPointsAttr().Get(t), float), t)
            assert np.allclose(ours, ref, atol=1e-4), (prim.GetPath(), t)
            checked += 1
    assert checked > 0


def _small_skel_stage(geom_bind=None):
    """A 2-joint bending strip with a blend shape, built here."""
    stage = Usd.Stage.CreateInMemory()
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(4)
    root = UsdSkel.Root.Define(stage, "/Root")
    skel = UsdSkel.Skeleton.Define(stage, "/Root/Skel")
    skel.CreateJointsAttr(["a", "a/b"])
    bind = [Gf.Matrix4d(1), Gf.Matrix4d().SetTranslate(Gf.Vec3d(2, 0, 0))]
    skel.CreateBindTransformsAttr(bind)
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1), Gf.Matrix4d().SetTranslate(Gf.Vec3d(2, 0, 0))])
    anim = UsdSkel.Animation.Define(stage, "/Root/Skel/Anim")
    anim.CreateJointsAttr(["a", "a/b"])
    anim.CreateBlendShapesAttr(["raise"])
    for t in range(5):
        ang = 15.0 * t
        rot = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), ang).GetQuat())
        anim.CreateRotationsAttr().Set([Gf.Quatf(1), rot], t)
        anim.CreateTranslationsAttr().Set([Gf.Vec3f(0), Gf.Vec3f(2, 0, 0)], t)
        anim.CreateScalesAttr().Set([Gf.Vec3h(1, 1, 1)] * 2, t)
        anim.CreateBlendShapeWeightsAttr().Set([t / 4.0], t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Strip")
    xs = np.linspace(0, 4, 9)
    pts = np.array([[x, y, 0] for y in (0.0, 0.5) for x in xs], float)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    n = len(xs)
    counts, idx = [], []
    for i in range(n - 1):
        counts.append(4)
        idx += [i, i + 1, n + i + 1, n + i]
    mesh.CreateFaceVertexCountsAttr(counts)
    mesh.CreateFaceVertexIndicesAttr(idx)
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    w = np.clip((pts[:, 0] - 1.0) / 2.0, 0.0, 1.0)
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray([j for _ in pts for j in (0, 1)]))
    binding.CreateJointWeightsPrimvar(False, 2).Set(
        Vt.FloatArray([v for wi in w for v in (1 - wi, wi)]))
    binding.CreateGeomBindTransformAttr(geom_bind or Gf.Matrix4d(1))
    shape = UsdSkel.BlendShape.Define(stage, "/Root/Strip/raise")
    shape.CreateOffsetsAttr([Gf.Vec3f(0, 0, 0.3)] * 3)
    shape.CreatePointIndicesAttr([3, 4, 5])
    binding.CreateBlendShapesAttr(["raise"])
    binding.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    del root
    return stage


def test_skinned_points_match_bake_skinning_small_stage():
    stage = _small_skel_stage()
    d = Deformer(stage.GetPrimAtPath("/Root/Strip"))
    assert d.skin and d.rest_source == ""
    assert d.rest_points().shape == (18, 3)
    assert d.rest_source == "skinned bind pose"
    assert d.animated_times() == [0.0, 1.0, 2.0, 3.0, 4.0]
    _check_against_bake(stage)
    # the blend shape moved the three points (plus skinning) at t = 4
    p4 = d.points(4.0)
    assert np.allclose(p4[[3, 4, 5], 2], 0.3, atol=1e-6)


@pytest.mark.parametrize("name", ["testUsdSkelBakeSkinning__lbs.usda",
                                  "testUsdSkelBakeSkinning__blendshapes.usda",
                                  "testUsdImagingGLUsdSkel__arm.usda",
                                  "testUsdImagingGLUsdSkel__twoBends.usda",
                                  "testUsdImagingGLSkelBlendShapes__blendshapes.usda"])
def test_skinned_points_match_bake_skinning_pixar_assets(assets_dir, name):
    path = assets_dir / "OpenUSD_skel" / name
    stage = Usd.Stage.Open(str(path))
    _check_against_bake(stage)


def test_cylindrical_projection_unwraps_the_seam():
    stage = Usd.Stage.CreateInMemory()
    n, m = 16, 4
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.array([[np.cos(a), np.sin(a), z] for z in np.linspace(0, 2, m) for a in ang])
    counts, idx = [], []
    for r in range(m - 1):
        for k in range(n):
            a, b = r * n + k, r * n + (k + 1) % n
            counts.append(4)
            idx += [a, b, b + n, a + n]
    mesh = UsdGeom.Mesh.Define(stage, "/Cyl")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(counts)
    mesh.CreateFaceVertexIndicesAttr(idx)
    md = read_mesh(mesh.GetPrim(), projection="cylindrical", projection_axis="z")
    s = md.uv[..., 0]
    assert np.all(s.max(1) - s.min(1) < 0.2)  # no triangle spans the seam
    assert np.all((md.uv >= 0) & (md.uv <= 1))
    # t follows the height along the axis
    z = pts[md.tris][..., 2]
    assert np.allclose(md.uv[..., 1], z / 2.0)


def test_skinned_points_live_in_the_bind_space_of_the_points():
    """With a scaling, moving geomBindTransform, the rest pose is the mesh's points
    and a frame at the bind pose gives back exactly those points (no spurious strain)."""
    gb = Gf.Matrix4d().SetScale(Gf.Vec3d(2.0, 2.0, 2.0)) * Gf.Matrix4d().SetTranslate(
        Gf.Vec3d(1.0, -3.0, 0.5))
    stage = _small_skel_stage(gb)
    prim = stage.GetPrimAtPath("/Root/Strip")
    d = Deformer(prim)
    pts = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), float)
    assert np.allclose(d.rest_points(), pts)
    assert np.allclose(d.points(0.0), pts, atol=1e-5)  # t = 0: bind pose, weight 0
    _check_against_bake(stage)


@pytest.mark.parametrize("kwargs,expected", [
    ({}, "Written by usdskin-wrinkles process; sublayers the input."),
    ({"tool": "simulate"}, "Written by usdskin-wrinkles simulate; sublayers the input."),
    ({"comment": "farm merge 3"}, "farm merge 3"),
])
def test_output_layer_comment_names_the_tool(tmp_path, kwargs, expected):
    from usdskin_wrinkles.usd.output_layer import OutputLayer

    src = tmp_path / "in.usda"
    stage = Usd.Stage.CreateNew(str(src))
    UsdGeom.Xform.Define(stage, "/World")
    stage.GetRootLayer().Save()
    out = OutputLayer(src, tmp_path / "out.usda", stage, **kwargs)
    out.save()
    layer = Sdf.Layer.OpenAsAnonymous(str(tmp_path / "out.usda"))
    assert layer.comment == expected


# ---------------------------------------------------------------------------------
# the usd/ functions the pipeline calls instead of pxr
# ---------------------------------------------------------------------------------


def test_read_points_takes_the_default_then_the_earliest_sample():
    stage = Usd.Stage.CreateInMemory()
    mesh, pts = _animated(stage, with_default=False)
    first = (pts * [1, 0.9, 1]).astype(np.float32)  # the sample at t=1
    got = read_points(mesh.GetPrim())
    assert got.dtype == np.float64 and got.shape == (6, 3) and np.array_equal(got, first)
    assert np.array_equal(read_points(mesh.GetPrim(), 3.0),
                          (pts * [1, 0.7, 1]).astype(np.float32))
    stage2 = Usd.Stage.CreateInMemory()
    mesh2, pts2 = _animated(stage2)  # a default value wins over the samples
    assert np.array_equal(read_points(mesh2.GetPrim()), pts2.astype(np.float32))
    empty = UsdGeom.Mesh.Define(stage, "/NoPoints")
    assert read_points(empty.GetPrim()) is None


def test_read_topology_returns_the_authored_arrays_or_empty_ones():
    stage = Usd.Stage.CreateInMemory()
    mesh, _ = _quad_mesh(stage)
    counts, indices = read_topology(mesh.GetPrim())
    assert counts.dtype == indices.dtype == np.int64
    assert counts.tolist() == [4, 4] and indices.tolist() == [0, 1, 4, 3, 1, 2, 5, 4]
    counts, indices = read_topology(UsdGeom.Mesh.Define(stage, "/Bare").GetPrim())
    assert counts.shape == indices.shape == (0,)


def test_usd_errors_become_one_line_naming_where(tmp_path):
    from usdskin_wrinkles.usd.stages import usd_errors_as

    bad = tmp_path / "broken.usda"
    bad.write_text("#usda 1.0\ndef Xform \"A\" {\n  float x = \n")
    with pytest.raises(WrinkleError) as exc, usd_errors_as("USD error here", attr="INPUT"):
        Usd.Stage.Open(str(bad))
    msg = str(exc.value)
    assert msg.startswith("INPUT: USD error here: ") and "\n" not in msg
    assert "pxrInternal" not in msg and exc.value.__suppress_context__
    with pytest.raises(KeyError), usd_errors_as("unused"):  # other errors pass through
        raise KeyError("x")


def _bound_stage(tmp_path, bound: bool):
    from pxr import UsdShade

    src = tmp_path / "in.usda"
    stage = Usd.Stage.CreateNew(str(src))
    UsdGeom.Xform.Define(stage, "/World")
    mesh, _ = _quad_mesh(stage, "/World/Skin")
    if bound:
        mat = UsdShade.Material.Define(stage, "/World/Looks/Mat")
        shader = UsdShade.Shader.Define(stage, "/World/Looks/Mat/Surface")
        shader.CreateIdAttr("UsdPreviewSurface")
        mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    stage.GetRootLayer().Save()
    return src, stage, mesh.GetPrim()


@pytest.mark.parametrize("bound,shared", [(False, False), (True, False), (True, True)])
def test_output_prims_are_the_prims_the_output_layer_defines(tmp_path, bound, shared):
    """Every prim the output layer defines for a mesh (UsdPreviewSurface material,
    shaders, guides) is among ``output_prims`` with its type: the preflight that refuses
    an input prim of another type at those paths sees all of them."""
    from usdskin_wrinkles.usd.output_footprint import output_prims
    from usdskin_wrinkles.usd.output_layer import OutputLayer

    src, stage, prim = _bound_stage(tmp_path, bound)
    out = OutputLayer(src, tmp_path / "out.usda", stage)
    # a bound material gets a derived one for this mesh, beside it, whether or not
    # another processed mesh shares it (the input's material is never modified)
    out.setup_material(prim, "st", "exr", {"/World/Looks/Mat"} if shared else set())
    out.define_guides(prim, ["a"], [2])
    defined = set()
    out.root.Traverse(Sdf.Path.absoluteRootPath, lambda p: defined.add(p))
    typed = {(str(p), out.root.GetPrimAtPath(p).typeName) for p in defined
             if p.IsPrimPath() and out.root.GetPrimAtPath(p).specifier == Sdf.SpecifierDef
             and out.root.GetPrimAtPath(p).typeName}
    expected = set(output_prims(prim))
    assert typed and typed <= expected, typed - expected
    assert ("/World/Skin_skinWrinkleGuides", "BasisCurves") in typed
    assert any(p.startswith("/World/Looks/Mat_Skin_skinWrinkles") for p, _ in typed) == bound
    assert not any(p.startswith("/World/Looks/Mat/") for p, _ in typed)
    assert any(p.startswith("/World/SkinWrinklesMaterials") for p, _ in typed) == (not bound)


def test_layer_comment_and_the_texture_folders_an_output_names(tmp_path):
    from usdskin_wrinkles.usd.output_footprint import layer_comment, texture_dirs

    layer = Sdf.Layer.CreateNew(str(tmp_path / "out.usda"))
    layer.comment = "Written by usdskin-wrinkles process; sublayers the input."
    prim = Sdf.CreatePrimInLayer(layer, "/World/Skin")
    for name, default, sample in (("skinWrinkles:heightMap", "tex/a/height.exr",
                                   "tex/b/height.0001.exr"),
                                  ("skinWrinkles:normalMap", "", "tex/c/normal.0001.exr"),
                                  ("other:map", "elsewhere/x.exr", None)):
        attr = Sdf.AttributeSpec(prim, name, Sdf.ValueTypeNames.Asset)
        if default:
            attr.default = Sdf.AssetPath(default)
        if sample:
            layer.SetTimeSample(attr.path, 1.0, Sdf.AssetPath(sample))
    layer.Save()
    plain = Sdf.Layer.CreateNew(str(tmp_path / "plain.usda"))
    plain.Save()
    junk = tmp_path / "junk.usda"
    junk.write_text("not a layer\n")
    assert layer_comment(tmp_path / "out.usda") == layer.comment
    assert layer_comment(tmp_path / "plain.usda") == ""
    assert layer_comment(junk) is None
    base = tmp_path / "o"
    got = texture_dirs([tmp_path / "out.usda", None, tmp_path / "missing.usdc", junk], base)
    assert got == {base / "tex" / "a", base / "tex" / "b", base / "tex" / "c"}
