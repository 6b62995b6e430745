"""UV overlap is an error the user sees (issue 13): stacked and mirrored charts are
found (core), ``validate`` and ``process`` name the tile and the two face sets by
GeomSubset, and ``skinWrinkles:faceSubset`` bakes one part (the other faces' texels
keep the base height 0)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.texspace import uv_islands
from usdskin_wrinkles.core.uv_overlap import find_overlaps
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinklesAPI
from usdskin_wrinkles.usd.uv_checks import face_ranges


def grid(n, x0, x1, y0, y1):
    """Quads ``(n*n, 4)`` and points of a grid over [x0, x1] x [y0, y1] (z = 0)."""
    x = np.linspace(x0, x1, n + 1)
    y = np.linspace(y0, y1, n + 1)
    xx, yy = np.meshgrid(x, y)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v0 = (i * (n + 1) + j).ravel()
    return pts, np.stack([v0, v0 + 1, v0 + n + 2, v0 + n + 1], 1)


def tri_uv_of(quads, uv):
    t = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return t, uv[t]


def test_stacked_charts():
    p, q = grid(4, 0, 1, 0, 1)
    uv = p[:, :2] * 0.4 + 0.1
    uv2 = np.concatenate([uv, uv])  # a second chart on exactly the same UVs
    ta, ua = tri_uv_of(q, uv2)
    tb, ub = tri_uv_of(q + len(p), uv2)
    tris, tri_uv = np.concatenate([ta, tb]), np.concatenate([ua, ub])
    found = find_overlaps(tri_uv, uv_islands(tri_uv, tris), 128)
    assert len(found) == 1
    o = found[0]
    assert o.tile == 1001 and o.island_a != o.island_b
    assert set(o.faces_a) | set(o.faces_b) == set(range(len(tris)))
    assert set(o.faces_a).isdisjoint(o.faces_b)
    # 0.4 of the tile side at 128 texels: about 51² texels are shared
    assert abs(o.texels - 51 * 51) < 2 * 51 + 4
    # the same two charts side by side do not overlap
    ub2 = ub + [0.45, 0.0]
    assert find_overlaps(np.concatenate([ua, ub2]), uv_islands(
        np.concatenate([ua, ub2]), tris), 128) == []


def test_mirrored_half_sharing_the_centre_seam():
    """x in [-1, 1] mapped by u = 0.1 + 0.4|x|: both halves lie on the same UVs and
    share the centre edge (one island), with opposite orientation."""
    p, q = grid(8, -1, 1, 0, 1)
    uv = np.stack([0.1 + 0.4 * np.abs(p[:, 0]), 0.1 + 0.4 * p[:, 1]], 1)
    tris, tri_uv = tri_uv_of(q, uv)
    isl = uv_islands(tri_uv, tris)
    assert len(np.unique(isl)) == 1
    found = find_overlaps(tri_uv, isl, 128)
    assert len(found) == 1
    cent_x = p[tris].mean(axis=1)[:, 0]
    left, right = set(np.flatnonzero(cent_x < 0)), set(np.flatnonzero(cent_x > 0))
    sides = [set(found[0].faces_a), set(found[0].faces_b)]
    assert sides in ([left, right], [right, left])
    # only one half: no overlap
    half = cent_x > 0
    assert find_overlaps(tri_uv[half], isl[half], 128) == []


def test_face_ranges_text():
    assert face_ranges(np.array([0, 1, 2, 5, 7, 8])) == "faces 0-2, 5, 7-8"
    assert face_ranges(np.array([4])) == "face 4"


def two_part_stage(path, subset: str | None = None, eyes_offset=(0.2, 0.2)):
    """Skin and Eyes, two face GeomSubsets of one mesh whose UVs overlap in 1001."""
    ps, qs = grid(6, 0, 3, 0, 3)
    pe, qe = grid(6, 0, 3, 0, 3)
    pe = pe + [0, 0, 1.0]
    pts = np.concatenate([ps, pe])
    quads = np.concatenate([qs, qe + len(ps)])
    uv_s = ps[:, :2] / 3 * 0.4 + 0.1
    uv_e = pe[:, :2] / 3 * 0.4 + 0.1 + np.asarray(eyes_offset)
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Y")
    mesh = UsdGeom.Mesh.Define(stage, "/Head")
    stage.SetDefaultPrim(mesh.GetPrim())
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(np.concatenate([uv_s, uv_e]).astype(np.float32)))
    UsdGeom.Subset.CreateGeomSubset(mesh, "Skin", UsdGeom.Tokens.face,
                                    Vt.IntArray(list(range(len(qs)))))
    UsdGeom.Subset.CreateGeomSubset(mesh, "Eyes", UsdGeom.Tokens.face,
                                    Vt.IntArray(list(range(len(qs), len(quads)))))
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateMicroLevelsAttr(1)
    api.CreateMicroCellSizeAttr(0.2)  # visible micro ridges on the skin
    api.CreateMicroRidgeHeightAttr(0.01)
    if subset is not None:
        mesh.GetPrim().GetAttribute("skinWrinkles:faceSubset").Set(subset)
    stage.GetRootLayer().Save()
    return path


def test_validate_and_process_name_the_tile_and_the_subsets(tmp_path, capsys):
    src = two_part_stage(tmp_path / "head.usda")
    assert main(["validate", "--ours-only", str(src)]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "UV triangles overlap" in ln)
    assert line.startswith("error: /Head.primvars:st: UV triangles overlap in tile 1001")
    assert "GeomSubset 'Skin' (faces" in line and "GeomSubset 'Eyes' (faces" in line
    # the fast check skips it
    assert main(["validate", "--ours-only", "--no-geometry", str(src)]) == 0
    with pytest.raises(WrinkleError, match=r"^/Head\.primvars:st: UV triangles overlap in "
                       r"tile 1001 .*GeomSubset '(Skin|Eyes)'.* and GeomSubset '(Eyes|Skin)'"):
        process_stage(src, tmp_path / "out.usda", resolution=64)
    assert not (tmp_path / "out.usda").exists()


def test_face_subset_missing_is_reported(tmp_path, capsys):
    src = two_part_stage(tmp_path / "head.usda", subset="Face")
    assert main(["validate", "--ours-only", str(src)]) == 1
    assert "skinWrinkles:faceSubset: 'Face' is not a face GeomSubset of the mesh " \
           "(subsets: Eyes, Skin)" in capsys.readouterr().out
    with pytest.raises(WrinkleError, match="'Face' is not a face GeomSubset"):
        process_stage(src, tmp_path / "out.usda", resolution=64)


def test_face_subset_bake_leaves_other_faces_at_base_height(tmp_path, capsys):
    import OpenImageIO as oiio

    src = two_part_stage(tmp_path / "head.usda", subset="Skin")
    assert main(["validate", "--ours-only", str(src)]) == 0
    res = 128
    s = process_stage(src, tmp_path / "out.usda", resolution=res)
    assert s.validation_errors == []
    h = {p.name: np.asarray(oiio.ImageBuf(str(p)).get_pixels(oiio.FLOAT)) for p in s.textures}
    height, normal = h["height.exr"][..., 0], h["normal.exr"] * 2 - 1  # unsigned EXR
    # texel centres (s, t) of the two charts
    c = (np.arange(res) + 0.5) / res
    ss, tt = np.meshgrid(c, 1.0 - c)
    skin = (ss > 0.11) & (ss < 0.49) & (tt > 0.11) & (tt < 0.49)
    eyes_only = (ss > 0.51) & (ss < 0.69) & (tt > 0.31) & (tt < 0.69)
    assert height[skin].max() > 0.002  # micro ridges on the baked skin
    assert np.all(height[eyes_only] == 0.0)  # base height
    assert np.allclose(normal[eyes_only], [0.0, 0.0, 1.0], atol=1e-3)
