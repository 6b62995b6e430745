"""Small meshes and rigs shared by several test files (importable: pytest puts tests/
on ``sys.path``)."""

from __future__ import annotations

import numpy as np


def cylinder(n_around: int = 24, n_up: int = 6, radius: float = 1.0, height: float = 3.0):
    """Cylinder about z with a UV seam at angle 0 (x = +radius): vertex columns
    0..n_around, the last duplicating the first. UV s = angle / 2π, t = z / height.

    Returns ``(points (V,3), tris (F,3), tri_uv (F,3,2))``.
    """
    ang = np.linspace(0, 2 * np.pi, n_around + 1)
    z = np.linspace(0, height, n_up + 1)
    aa, zz = np.meshgrid(ang, z)
    pts = np.stack([radius * np.cos(aa), radius * np.sin(aa), zz], -1).reshape(-1, 3)
    uv = np.stack([aa / (2 * np.pi), zz / height], -1).reshape(-1, 2)
    cols = n_around + 1
    i, j = np.meshgrid(np.arange(n_up), np.arange(n_around), indexing="ij")
    v0 = (i * cols + j).ravel()
    quads = np.stack([v0, v0 + 1, v0 + cols + 1, v0 + cols], 1)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return pts, tris, uv[tris]


def one_joint_blend_shape_rig(stage, skel_path: str, shapes: list[str],
                              weights: dict[float, float]):
    """A one-joint identity UsdSkel.Skeleton at ``skel_path`` with an Animation child
    that animates every blend shape in ``shapes`` by ``weights`` ``{time: weight}``.

    Returns ``(skeleton, animation)``; bind meshes to the skeleton yourself.
    """
    from pxr import Gf, UsdSkel, Vt

    skel = UsdSkel.Skeleton.Define(stage, skel_path)
    skel.CreateJointsAttr(["root"])
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1)])
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1)])
    anim = UsdSkel.Animation.Define(stage, f"{skel_path}/Anim")
    anim.CreateJointsAttr(["root"])
    anim.CreateTranslationsAttr([Gf.Vec3f(0)])
    anim.CreateRotationsAttr([Gf.Quatf(1)])
    anim.CreateScalesAttr([Gf.Vec3h(1, 1, 1)])
    anim.CreateBlendShapesAttr(shapes)
    attr = anim.CreateBlendShapeWeightsAttr()
    for t, w in weights.items():
        attr.Set(Vt.FloatArray([w] * len(shapes)), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [anim.GetPath()])
    return skel, anim


def define_grid_mesh(stage, prim_path: str, n: int, size: float, scale: float = 1.0,
                     offset=(0.0, 0.0, 0.0)):
    """A flat ``n × n``-vertex quad grid in z = 0, ``size`` scene units a side (times
    ``scale``, moved by ``offset``), defined at ``prim_path`` with points, face counts
    and indices. Returns ``(mesh, pts (n², 3) float64, xx, yy)``, ``xx``/``yy`` the
    ``(n, n)`` unscaled grid coordinates (for UVs)."""
    from pxr import UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, prim_path)
    x = np.linspace(0.0, size, n)
    xx, yy = np.meshgrid(x, x)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3) * scale + offset
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    v0 = (i * n + j).reshape(-1)
    quads = np.stack([v0, v0 + 1, v0 + n + 1, v0 + n], 1)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(
        Vt.IntArray.FromNumpy(quads.reshape(-1).astype(np.int32)))
    return mesh, pts, xx, yy


def bind_squash_blend_shape(stage, mesh, skel, squash: float):
    """Skin ``mesh`` (a Usd.Prim with default ``points``) rigidly to the one joint of
    ``skel`` (:func:`one_joint_blend_shape_rig`) and give it the blend shape ``squash``:
    y scaled about y = 2 by ``1 + squash`` at full weight (every point indexed)."""
    from pxr import UsdGeom, UsdSkel, Vt

    pts = np.asarray(UsdGeom.Mesh(mesh).GetPointsAttr().Get(), np.float64)
    binding = UsdSkel.BindingAPI.Apply(mesh)
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild("squash"))
    off = np.zeros_like(pts)
    off[:, 1] = squash * (pts[:, 1] - 2.0)
    shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(off.astype(np.float32)))
    shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(np.arange(len(pts), dtype=np.int32)))
    binding.CreateBlendShapesAttr(["squash"])
    binding.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    return shape
