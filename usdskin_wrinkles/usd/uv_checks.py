"""UV overlap and ``skinWrinkles:faceSubset`` on a USD mesh (issue 13).

:func:`uv_overlaps` runs :func:`usdskin_wrinkles.core.uv_overlap.find_overlaps` on a
mesh's triangulated UVs (restricted to the ``faceSubset`` when one is named) and
describes each overlapping pair of face sets by the GeomSubsets they belong to, else
by face-index ranges::

    UV triangles overlap in tile 1001 (2304 of 65536 texels at 256²): GeomSubset
    'Eyes' (faces 4000-4099) and GeomSubset 'Skin' (faces 812-955, ...)

:func:`subset_faces` resolves the ``faceSubset`` name to USD polygon indices.
"""

from __future__ import annotations

import numpy as np
from pxr import UsdGeom

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["face_subsets", "subset_faces", "face_ranges", "describe_faces", "uv_overlaps",
           "OVERLAP_RESOLUTION"]

#: raster texels per tile side of the overlap check
OVERLAP_RESOLUTION = 256


def face_subsets(prim) -> dict[str, np.ndarray]:
    """``{name: sorted polygon indices}`` of the mesh's face GeomSubsets (child prims)."""
    out = {}
    for sub in UsdGeom.Subset.GetAllGeomSubsets(UsdGeom.Imageable(prim)):
        if sub.GetElementTypeAttr().Get() != UsdGeom.Tokens.face:
            continue
        idx = sub.GetIndicesAttr().Get()
        out[sub.GetPrim().GetName()] = np.unique(np.asarray(idx if idx is not None else [],
                                                            np.int64))
    return out


def subset_faces(prim, name: str, n_faces: int) -> np.ndarray | None:
    """Polygon indices of the GeomSubset ``name`` (``skinWrinkles:faceSubset``), or None
    for an empty name. Raises :class:`WrinkleError` for a missing, empty or
    out-of-range subset."""
    if not name:
        return None
    attr = "skinWrinkles:faceSubset"
    subs = face_subsets(prim)
    if name not in subs:
        have = ", ".join(sorted(subs)) or "none"
        raise WrinkleError(f"{name!r} is not a face GeomSubset of the mesh (subsets: {have})",
                           prim=str(prim.GetPath()), attr=attr)
    faces = subs[name]
    if len(faces) == 0:
        raise WrinkleError(f"GeomSubset {name!r} has no faces", prim=str(prim.GetPath()),
                           attr=attr)
    if faces.min() < 0 or faces.max() >= n_faces:
        raise WrinkleError(f"GeomSubset {name!r} names face {int(faces.max())}, the mesh has "
                           f"{n_faces}", prim=str(prim.GetPath()), attr=attr)
    return faces


def face_ranges(faces: np.ndarray, limit: int = 4) -> str:
    """``"faces 0-99, 120, 200-210, ..."`` of sorted unique indices."""
    f = np.unique(np.asarray(faces, np.int64))
    if len(f) == 0:
        return "no faces"
    cut = np.flatnonzero(np.diff(f) > 1)
    starts = np.r_[f[0], f[cut + 1]]
    ends = np.r_[f[cut], f[-1]]
    parts = [f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts[:limit], ends[:limit],
                                                              strict=True)]
    more = f", ... ({len(f)} faces)" if len(starts) > limit else ""
    return ("face " if len(f) == 1 else "faces ") + ", ".join(parts) + more


def describe_faces(polys: np.ndarray, subsets: dict[str, np.ndarray]) -> str:
    """The GeomSubset(s) holding every polygon of ``polys`` (with ranges), else ranges."""
    p = np.unique(polys)
    names = [n for n, idx in subsets.items() if np.isin(p, idx).all()]
    if names:
        best = min(names, key=lambda n: len(subsets[n]))
        return f"GeomSubset {best!r} ({face_ranges(p)})"
    return face_ranges(p)


def uv_overlaps(prim, md, face_subset: str = "", resolution: int = OVERLAP_RESOLUTION
                ) -> list[str]:
    """One message per pair of face sets of ``md``
    (:class:`~usdskin_wrinkles.core.mesh.MeshData` of ``prim``) whose UV triangles
    overlap in a tile (empty: none). With ``face_subset`` only the faces of that
    GeomSubset are checked."""
    from usdskin_wrinkles.core.texspace import uv_islands
    from usdskin_wrinkles.core.uv_overlap import find_overlaps

    if md.uv is None:
        return []
    faces = subset_faces(prim, face_subset, md.n_faces)
    tri_sel = None if faces is None else np.flatnonzero(np.isin(md.tri_face, faces))
    islands = uv_islands(md.uv, md.tris)
    found = find_overlaps(md.uv, islands, resolution, faces=tri_sel,
                          same_polygon=md.tri_face)
    subsets = face_subsets(prim)
    # island pairs inside the same two GeomSubsets are one report (a subset is
    # usually several islands); sides outside every subset stay per island pair
    merged: dict[tuple, list] = {}
    for o in found:
        pa, pb = md.tri_face[o.faces_a], md.tri_face[o.faces_b]
        na, nb = _subset_name(pa, subsets), _subset_name(pb, subsets)
        key = (o.tile, na or f"island {o.island_a}", nb or f"island {o.island_b}")
        if na and nb and na == nb:
            key = key + (o.island_a, o.island_b)
        m = merged.setdefault(key, [o.tile, [], [], 0])
        m[1].append(pa)
        m[2].append(pb)
        m[3] = max(m[3], o.texels)
    out = []
    for tile, pa, pb, texels in sorted(merged.values(), key=lambda m: -m[3]):
        a = describe_faces(np.concatenate(pa), subsets)
        b = describe_faces(np.concatenate(pb), subsets)
        out.append(f"UV triangles overlap in tile {tile} ({texels} of "
                   f"{resolution * resolution} texels at {resolution}²): {a} and {b}; "
                   "move one chart to another UDIM tile or bake one part with "
                   "skinWrinkles:faceSubset")
    return out


def _subset_name(polys: np.ndarray, subsets: dict[str, np.ndarray]) -> str:
    names = [n for n, idx in subsets.items() if np.isin(np.unique(polys), idx).all()]
    return min(names, key=lambda n: len(subsets[n])) if names else ""
