"""A triangulated mesh with per-corner UVs (:class:`MeshData`) and its pure helpers.

Everything downstream of the USD reader (texture space, strain, bulges) works on
triangles: polygons are fan-triangulated (:func:`triangulate`) and every triangle keeps
the index of the polygon it came from (``tri_face``) so that uniform primvars can be
mapped back, area-weighted, to the USD faces. UVs are one ``(s, t)`` per triangle
corner, shape ``(F, 3, 2)`` (authored, or projected by
:mod:`usdskin_wrinkles.core.macro.projection`, paper §3.1.2).

Vertices split at UV seams are welded by position (:func:`weld_by_position`) so that
the mechanics sees one continuous surface.

numpy and scipy only: :func:`usdskin_wrinkles.usd.mesh_data.read_mesh` fills a
:class:`MeshData` from a ``UsdGeom.Mesh``; texture workers unpickle it without pxr.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MeshData", "triangulate", "weld_by_position"]


@dataclass
class MeshData:
    """A triangulated mesh with per-corner UVs.

    Attributes:
        path: prim path of the mesh.
        name: prim name (used for texture folders).
        points: ``(V, 3)`` float64 points (scene units, mesh local space) at the
            time the mesh was read (the default value, or the earliest sample).
        face_counts: ``(P,)`` int polygon vertex counts (USD faces).
        face_indices: ``(N,)`` int face-vertex indices.
        tris: ``(F, 3)`` int vertex index per triangle corner.
        tri_face: ``(F,)`` int USD polygon of each triangle.
        tri_corner: ``(F, 3)`` int face-vertex (corner) index of each triangle corner.
        uv: ``(F, 3, 2)`` float64 texture coordinates per triangle corner, or None.
        uv_primvar: primvar name of the texture space (without ``primvars:``).
        weld: ``(V,)`` int representative vertex of each vertex after welding
            coincident vertices (UV seams); ``weld[i] == i`` for representatives.
        local_to_world: ``(4, 4)`` float64 row-vector matrix (USD convention).
        meters_per_unit: stage metersPerUnit.
        projected: True when ``uv`` came from planar/cylindrical projection.
    """

    path: str
    name: str
    points: np.ndarray
    face_counts: np.ndarray
    face_indices: np.ndarray
    tris: np.ndarray
    tri_face: np.ndarray
    tri_corner: np.ndarray
    uv: np.ndarray | None
    uv_primvar: str = "st"
    weld: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    local_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    meters_per_unit: float = 0.01
    projected: bool = False

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of USD polygons."""
        return int(self.face_counts.shape[0])

    def face_varying_uv(self) -> np.ndarray:
        """``(N, 2)`` UV per face-vertex (USD corner order) from the per-triangle UVs."""
        out = np.zeros((len(self.face_indices), 2))
        out[self.tri_corner.reshape(-1)] = self.uv.reshape(-1, 2)
        return out

    @property
    def welded_tris(self) -> np.ndarray:
        """``(F, 3)`` triangles over welded (representative) vertices."""
        return self.weld[self.tris]

    def tri_to_face(self, values: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """Map per-triangle values ``(F, ...)`` to per-polygon values ``(P, ...)``.

        Weighted means (``weights`` ``(F,)``, e.g. triangle areas) over the
        triangles of each polygon; a polygon whose weights are all zero takes the
        plain mean.
        """
        values = np.asarray(values, dtype=np.float64)
        w = np.ones(len(self.tri_face)) if weights is None else np.asarray(weights, np.float64)
        flat = values.reshape(len(values), -1)
        n, f = self.n_faces, self.tri_face
        num = np.stack([np.bincount(f, weights=flat[:, k] * w, minlength=n)
                        for k in range(flat.shape[1])], axis=1)
        den = np.bincount(f, weights=w, minlength=n)
        safe = den > 0
        out = num / np.where(safe, den, 1.0)[:, None]
        if not safe.all():
            cnt = np.maximum(np.bincount(f, minlength=n), 1).astype(np.float64)
            plain = np.stack([np.bincount(f, weights=flat[:, k], minlength=n)
                              for k in range(flat.shape[1])], axis=1) / cnt[:, None]
            out = np.where(safe[:, None], out, plain)
        return out.reshape((n,) + values.shape[1:])

    def largest_triangle(self, area: np.ndarray) -> np.ndarray:
        """``(P,)`` index of the largest-area triangle of each polygon (``area (F,)``)."""
        order = np.lexsort((-np.asarray(area), self.tri_face))
        first = np.ones(len(order), bool)
        first[1:] = self.tri_face[order][1:] != self.tri_face[order][:-1]
        out = np.zeros(self.n_faces, np.int64)
        out[self.tri_face[order[first]]] = order[first]
        return out


def triangulate(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """Fan-triangulate polygons.

    Args:
        counts: ``(P,)`` vertex count per polygon (polygons with < 3 are dropped).
        indices: ``(N,)`` face-vertex indices.

    Returns:
        ``tris (F,3)`` vertex indices, ``tri_face (F,)`` polygon index,
        ``tri_corner (F,3)`` face-vertex (corner) indices.

    Example (a quad fans into two triangles from its first corner, a triangle stays)::

        >>> from usdskin_wrinkles.core.mesh import triangulate
        >>> tris, tri_face, tri_corner = triangulate([4, 3], [5, 6, 7, 8, 0, 1, 2])
        >>> tris.tolist(), tri_face.tolist()
        ([[5, 6, 7], [5, 7, 8], [0, 1, 2]], [0, 0, 1])
        >>> tri_corner.tolist()
        [[0, 1, 2], [0, 2, 3], [4, 5, 6]]
    """
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else counts
    ntri = np.maximum(counts - 2, 0)
    tri_face = np.repeat(np.arange(len(counts)), ntri)
    # k = 1 .. n-2 within each polygon
    first = np.concatenate([[0], np.cumsum(ntri)[:-1]]) if len(ntri) else ntri
    k = np.arange(int(ntri.sum())) - np.repeat(first, ntri) + 1
    base = offsets[tri_face]
    tri_corner = np.stack([base, base + k, base + k + 1], axis=1)
    tris = indices[tri_corner] if len(tri_corner) else np.zeros((0, 3), dtype=np.int64)
    return tris.reshape(-1, 3), tri_face, tri_corner.reshape(-1, 3)


def weld_by_position(points: np.ndarray, tolerance: float | None = None) -> np.ndarray:
    """Representative vertex of each vertex, merging vertices closer than ``tolerance``.

    Args:
        points: ``(V, 3)`` positions.
        tolerance: merge distance in scene units (default: 1e-6 of the bounding
            box diagonal).

    Returns:
        ``(V,)`` int array, ``rep[i]`` = smallest index of the group of ``i``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if tolerance is None:
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
        tolerance = max(diag * 1e-6, 1e-12)
    pairs = cKDTree(pts).query_pairs(tolerance, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n, dtype=np.int64)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    rep = np.full(labels.max() + 1, n, dtype=np.int64)
    np.minimum.at(rep, labels, np.arange(n))
    return rep[labels]
