"""Read a ``UsdGeom.Mesh`` into a :class:`~usdskin_wrinkles.core.mesh.MeshData`.

The USD side only: topology, points and the UV primvar are read here, then handed to
the pure helpers of :mod:`usdskin_wrinkles.core.mesh` (fan triangulation, seam
welding). UVs of any interpolation (vertex, varying, faceVarying, uniform, constant,
indexed or not) are resolved to one ``(s, t)`` per triangle corner, shape
``(F, 3, 2)``; without UVs they are projected (paper §3.1.2,
:mod:`usdskin_wrinkles.core.macro.projection`).
"""

from __future__ import annotations

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.mesh import MeshData, triangulate, weld_by_position

__all__ = ["read_mesh", "read_points", "read_topology"]


def read_points(prim, time=None) -> np.ndarray | None:
    """``(V, 3)`` float64 ``points`` of a mesh prim (scene units, mesh local space) at
    ``time`` (default: the default value), else at its earliest time sample; None when
    ``points`` has neither."""
    from pxr import Usd, UsdGeom

    attr = UsdGeom.Mesh(prim).GetPointsAttr()
    value = attr.Get(Usd.TimeCode.Default() if time is None else time)
    if value is None:
        samples = attr.GetTimeSamples()
        if samples:
            value = attr.Get(samples[0])
    return None if value is None else np.asarray(value, np.float64).reshape(-1, 3)


def read_topology(prim, time=None) -> tuple[np.ndarray, np.ndarray]:
    """``(faceVertexCounts (P,), faceVertexIndices (N,))`` int64 of a mesh prim at
    ``time`` (default: the default value); empty arrays where unauthored."""
    from pxr import Usd, UsdGeom

    mesh = UsdGeom.Mesh(prim)
    t = Usd.TimeCode.Default() if time is None else time
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(t) or [], dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(t) or [], dtype=np.int64)
    return counts, indices


def _resolve_uv(mesh, name: str, counts, indices, tris, tri_face, tri_corner, n_points,
                time) -> np.ndarray | None:
    from pxr import UsdGeom

    pv = UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar(name)
    if not pv or not pv.HasAuthoredValue():
        return None
    values = pv.ComputeFlattened(time)
    if values is None:
        return None
    vals = np.asarray(values, dtype=np.float64).reshape(-1, 2)
    interp = pv.GetInterpolation()
    path = mesh.GetPath()
    if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        need, idx = n_points, tris
    elif interp == UsdGeom.Tokens.faceVarying:
        need, idx = int(len(indices)), tri_corner
    elif interp == UsdGeom.Tokens.uniform:
        need, idx = int(len(counts)), np.repeat(tri_face[:, None], 3, axis=1)
    else:  # constant
        need, idx = 1, np.zeros_like(tris)
    if len(vals) < need:
        raise WrinkleError(
            f"{interp} primvar has {len(vals)} values, needs {need}",
            prim=str(path), attr=f"primvars:{name}",
        )
    return vals[idx]


def read_mesh(prim, uv_primvar: str | None = None, projection: str | None = None,
              projection_axis: str | None = None, time=None,
              rest_points: np.ndarray | None = None) -> MeshData:
    """Read a mesh prim into :class:`MeshData`.

    Args:
        prim: a ``Usd.Prim`` of type Mesh.
        uv_primvar: primvar name (default: ``skinWrinkles:uvPrimvar`` or its fallback).
        projection: "uv" | "planar" | "cylindrical" (default: the schema attribute).
        projection_axis: axis for projections (default: the schema attribute).
        time: time code for topology/UVs (default: ``Usd.TimeCode.Default()``).
        rest_points: ``(V, 3)`` points used for projections (default: the read points).

    Raises:
        WrinkleError: no UVs with projection=uv, empty mesh, bad primvar sizes.
    """
    from pxr import Usd, UsdGeom

    mesh = UsdGeom.Mesh(prim)
    path = str(prim.GetPath())
    if not mesh:
        raise WrinkleError("is not a UsdGeom.Mesh", prim=path)
    t = Usd.TimeCode.Default() if time is None else time

    from usdskin_wrinkles.usd.params import read_value
    from usdskin_wrinkles.usd.schema import SkinWrinklesAPI

    uv_name = uv_primvar or str(read_value(prim, SkinWrinklesAPI, "uvPrimvar"))
    proj = projection or str(read_value(prim, SkinWrinklesAPI, "projection"))
    axis = projection_axis or str(read_value(prim, SkinWrinklesAPI, "projectionAxis"))

    counts, indices = read_topology(prim, t)
    points = read_points(prim, t)
    if points is None:
        points = np.zeros((0, 3))
    if len(counts) == 0 or len(points) == 0:
        raise WrinkleError("mesh has no faces or no points", prim=path, attr="points")
    if len(counts) and counts.min() < 3:  # before the sum: the real problem first
        bad = int(np.flatnonzero(counts < 3)[0])
        raise WrinkleError(f"faceVertexCounts[{bad}] is {int(counts[bad])}: every face "
                           "needs at least 3 vertices", prim=path, attr="faceVertexCounts")
    if counts.sum() != len(indices):
        raise WrinkleError(
            f"faceVertexCounts sum to {counts.sum()} but there are {len(indices)} indices",
            prim=path, attr="faceVertexIndices",
        )
    if len(indices) and (indices.min() < 0 or indices.max() >= len(points)):
        raise WrinkleError("face vertex index out of range of points", prim=path,
                           attr="faceVertexIndices")
    tris, tri_face, tri_corner = triangulate(counts, indices)

    projected = False
    if proj == "uv":
        uv = _resolve_uv(mesh, uv_name, counts, indices, tris, tri_face, tri_corner,
                         len(points), t)
        if uv is None:
            raise WrinkleError(
                "mesh has no UVs and skinWrinkles:projection is 'uv' "
                "(author the primvar or set projection to planar/cylindrical)",
                prim=path, attr=f"primvars:{uv_name}",
            )
    elif proj in ("planar", "cylindrical"):
        from usdskin_wrinkles.core.macro.projection import (
            cylindrical_projection,
            planar_projection,
        )

        base = points if rest_points is None else np.asarray(rest_points, np.float64)
        try:
            if proj == "cylindrical":
                # per corner, with the triangles that straddle the seam unwrapped
                uv = np.asarray(cylindrical_projection(base, axis, faces=tris), np.float64)
            else:
                uv = planar_projection(base, axis)[tris]
        except ValueError as exc:
            raise WrinkleError(str(exc), prim=path, attr="skinWrinkles:projection") from None
        projected = True
    else:
        raise WrinkleError(f"unknown projection {proj!r}", prim=path,
                           attr="skinWrinkles:projection")
    if not np.all(np.isfinite(uv)):
        raise WrinkleError("texture coordinates contain NaN or inf", prim=path,
                           attr=f"primvars:{uv_name}")

    xf = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(
        Usd.TimeCode.EarliestTime() if time is None else t)
    mpu = float(UsdGeom.GetStageMetersPerUnit(prim.GetStage()))
    return MeshData(
        path=path, name=prim.GetName(), points=points, face_counts=counts,
        face_indices=indices, tris=tris, tri_face=tri_face, tri_corner=tri_corner,
        uv=uv, uv_primvar=uv_name, weld=weld_by_position(points),
        local_to_world=np.array(xf, dtype=np.float64), meters_per_unit=mpu,
        projected=projected,
    )
