"""Triangle geometry kernel (pure numpy/scipy): the one place for barycentric
coordinates, 2×2 inverses and solves, UV/triangle Jacobians and closest points on
triangles and meshes.

Degenerate triangles (one convention for every function here)
-------------------------------------------------------------
A triangle ``(a, b, c)`` (2D or 3D) is **degenerate** when its doubled area is at most
``DEGENERATE_REL`` (``1e-12``) times its longest edge squared, or is not finite
(:func:`degenerate_triangles`); the test is scale-free, so a well-shaped triangle of
any size passes and only slivers and collapsed triangles fail. For such a triangle:

* :func:`barycentric` returns ``NaN`` in all three coordinates (there are none); a
  ``min`` over them is ``NaN``, so "is inside" tests (``>= tol``) are False;
* :func:`uv_jacobians` returns a zero Jacobian and ``valid = False``;
* :func:`inverse_2x2` and :func:`solve_2x2` return zeros and ``valid = False`` for a
  matrix whose determinant is at most ``DEGENERATE_REL`` times its largest entry
  squared (a degenerate triangle's edge matrix), or that the caller marks invalid;
* :func:`closest_point_on_triangles` still returns a point of the (collapsed)
  triangle: the closest point of its vertices and edges.

Formulas are written once so that every caller gets the same bits: barycentrics by
the 2×2 normal equations in any dimension (:func:`barycentric`), and for many 2D
points in prepared triangles by signed-area ratios (:class:`TriangleFrames`, the
rasteriser and point location); inverses and solves by the closed form, cofactors
over the determinant.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "DEGENERATE_REL",
    "twice_areas",
    "degenerate_triangles",
    "barycentric",
    "TriangleFrames",
    "inverse_2x2",
    "solve_2x2",
    "uv_jacobians",
    "closest_point_on_triangles",
    "closest_point_on_mesh",
]

DEGENERATE_REL = 1e-12  # doubled area <= DEGENERATE_REL * (longest edge)² is degenerate


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", u, v)


def twice_areas(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Doubled areas ``(...)`` of triangles with corners ``(..., D)``, ``D`` 2 or 3
    (signed in 2D: positive counter-clockwise in a y-up frame).

    Example (the unit right triangle both ways round, then a 2 × 3 right triangle in
    3D: twice its area is the product of its legs)::

        >>> import numpy as np
        >>> from usdskin_wrinkles.core.geometry import twice_areas
        >>> a = np.zeros((2, 2))
        >>> b = np.array([[1.0, 0.0], [0.0, 1.0]])
        >>> c = np.array([[0.0, 1.0], [1.0, 0.0]])
        >>> twice_areas(a, b, c).tolist()
        [1.0, -1.0]
        >>> float(twice_areas(np.zeros(3), np.array([2.0, 0, 0]), np.array([0, 0, 3.0])))
        6.0
    """
    e1, e2 = b - a, c - a
    if np.shape(e1)[-1] == 2:
        return e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    return np.linalg.norm(np.cross(e1, e2), axis=-1)


def degenerate_triangles(tri: np.ndarray, rel: float = DEGENERATE_REL) -> np.ndarray:
    """``(...)`` bool: triangles ``tri`` ``(..., 3, D)`` (``D`` 2 or 3) that are degenerate
    (module docstring: ``|2·area| <= rel·longest²`` or not finite)."""
    t = np.asarray(tri, dtype=np.float64)
    a, b, c = t[..., 0, :], t[..., 1, :], t[..., 2, :]
    area2 = np.abs(twice_areas(a, b, c))
    longest2 = np.maximum(np.maximum(_dot(b - a, b - a), _dot(c - b, c - b)), _dot(a - c, a - c))
    return ~np.isfinite(area2) | ~np.isfinite(longest2) | (area2 <= rel * longest2)


class TriangleFrames:
    """2D triangles ``(a, b, c)`` ``(T, 2)`` prepared for locating many points: the
    rasteriser (every texel centre in its UV triangle) and the micro structure's point
    location ask about many points per triangle.

    Coordinates are signed-area ratios, ``l1 = (d × e2) / (e1 × e2)``,
    ``l2 = (e1 × d) / (e1 × e2)``, ``l0 = 1 − l1 − l2`` (``e1 = b − a``, ``e2 = c − a``,
    ``d = p − a``): in 2D the same coordinates as :func:`barycentric` (which solves the
    normal equations, for any dimension) up to rounding, at about half the arithmetic,
    and exactly the rasteriser's formula of before this kernel, so texel faces and
    barycentrics keep their bits. NaN for degenerate triangles (module docstring).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
        a = np.asarray(a, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 2:
            raise ValueError(f"TriangleFrames takes (T, 2) corners, got {a.shape}")
        e1, e2 = b - a, c - a
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]  # 2·signed area
        d = e2 - e1
        longest2 = np.maximum(np.maximum(_dot(e1, e1), _dot(e2, e2)), _dot(d, d))
        self.bad = ~(np.abs(det) > DEGENERATE_REL * longest2)
        self._any_bad = bool(self.bad.any())
        self._cols = [np.ascontiguousarray(v) for v in (
            a[:, 0], a[:, 1], e1[:, 0], e1[:, 1], e2[:, 0], e2[:, 1], det)]

    def coordinates(self, x: np.ndarray, y: np.ndarray, ids: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(l0, l1, l2)``, each ``(K,)``, of the points ``(x, y)`` (each ``(K,)``) in
        triangles ``ids`` ``(K,)`` (NaN for degenerate triangles)."""
        a0, a1, e1x, e1y, e2x, e2y, det = (c[ids] for c in self._cols)
        dx = x - a0
        dy = y - a1
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = (dx * e2y - dy * e2x) / det
            l2 = (e1x * dy - e1y * dx) / det
            l0 = 1.0 - l1 - l2
        if self._any_bad:
            bad = self.bad[ids]
            l0[bad] = l1[bad] = l2[bad] = np.nan
        return l0, l1, l2

    def barycentric(self, p: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """:meth:`coordinates` of points ``p`` ``(K, 2)``, stacked ``(K, 3)``."""
        q = np.asarray(p, dtype=np.float64)
        return np.stack(self.coordinates(q[:, 0], q[:, 1], ids), axis=-1)


def barycentric(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(..., 3)`` of points ``p`` in triangles ``(a, b, c)``
    (all ``(..., D)``, broadcast; any ``D``, 2 or 3 here). Unbounded (negative outside).

    With ``e1 = b − a``, ``e2 = c − a``, ``d = p − a`` the 2×2 normal equations of
    ``d ≈ l1·e1 + l2·e2`` (Gram matrix ``[[e1·e1, e1·e2], [e1·e2, e2·e2]]``, determinant
    ``(2·area)²``) give ``l1, l2`` by Cramer's rule and ``l0 = 1 − l1 − l2``; in 3D these
    are the coordinates of ``p``'s orthogonal projection onto the triangle's plane.
    ``NaN`` rows for degenerate triangles (module docstring). Many 2D points in given
    triangles: :class:`TriangleFrames`.
    """
    e1, e2, d = b - a, c - a, p - a
    d00, d01, d11 = _dot(e1, e1), _dot(e1, e2), _dot(e2, e2)
    d20, d21 = _dot(d, e1), _dot(d, e2)
    det = d00 * d11 - d01 * d01  # (2·area)²
    longest2 = np.maximum(np.maximum(d00, d11), _dot(e2 - e1, e2 - e1))
    bad = ~(np.sqrt(np.abs(det)) > DEGENERATE_REL * longest2)
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (d11 * d20 - d01 * d21) / det
        l2 = (d00 * d21 - d01 * d20) / det
        out = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)
    if np.any(bad):
        out[np.broadcast_to(bad, out.shape[:-1])] = np.nan
    return out


def _singular(m: np.ndarray, det: np.ndarray) -> np.ndarray:
    scale = np.abs(m).max(axis=(-2, -1)) ** 2
    return ~(np.abs(det) > DEGENERATE_REL * scale)


def inverse_2x2(m: np.ndarray, valid: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form inverses of 2×2 matrices ``m`` ``(..., 2, 2)``.

    Returns ``inv (..., 2, 2)`` (``[[m11, −m01], [−m10, m00]] / det``) and
    ``valid (...)`` bool. Where ``valid`` (given, or by default ``|det| >
    DEGENERATE_REL·max|m|²``) is False the inverse is zero.
    """
    m = np.asarray(m, dtype=np.float64)
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    ok = ~_singular(m, det) if valid is None else np.asarray(valid, dtype=bool)
    sdet = np.where(ok, det, 1.0)
    inv = np.empty_like(m)
    inv[..., 0, 0] = m[..., 1, 1] / sdet
    inv[..., 1, 1] = m[..., 0, 0] / sdet
    inv[..., 0, 1] = -m[..., 0, 1] / sdet
    inv[..., 1, 0] = -m[..., 1, 0] / sdet
    inv[~ok] = 0.0
    return inv, ok


def solve_2x2(m: np.ndarray, rhs: np.ndarray, valid: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``m x = rhs`` for ``m`` ``(..., 2, 2)``, ``rhs`` ``(..., 2)`` by Cramer's rule.

    Returns ``x (..., 2)`` and ``valid (...)``; ``x`` is zero where ``valid`` (given,
    or the default of :func:`inverse_2x2`) is False.
    """
    m = np.asarray(m, dtype=np.float64)
    r = np.asarray(rhs, dtype=np.float64)
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    ok = ~_singular(m, det) if valid is None else np.asarray(valid, dtype=bool)
    sdet = np.where(ok, det, 1.0)
    x = np.stack([(m[..., 1, 1] * r[..., 0] - m[..., 0, 1] * r[..., 1]) / sdet,
                  (m[..., 0, 0] * r[..., 1] - m[..., 1, 0] * r[..., 0]) / sdet], axis=-1)
    x[~ok] = 0.0
    return x, ok


def uv_jacobians(tri_uv: np.ndarray, tri_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face Jacobian ``J = [∂X/∂s, ∂X/∂t]`` of the linear texture → surface map.

    From ``[X1−X0, X2−X0] = J·[uv1−uv0, uv2−uv0]``.

    Args:
        tri_uv: ``(F, 3, 2)`` corner UVs.
        tri_xyz: ``(F, 3, 3)`` corner positions (scene units), e.g. ``points[tris]``.

    Returns:
        ``jac (F, 3, 2)`` scene units per UV unit (zero for faces whose UV triangle is
        degenerate or whose positions are not finite) and ``valid (F,)`` bool.
    """
    uv = np.asarray(tri_uv, dtype=np.float64)
    x = np.asarray(tri_xyz, dtype=np.float64)
    duv = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=2)  # (F,2,2) columns
    dx = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]], axis=2)  # (F,3,2)
    valid = ~degenerate_triangles(uv) & np.all(np.isfinite(dx), axis=(1, 2))
    inv, _ = inverse_2x2(duv, valid)
    jac = np.einsum("fij,fjk->fik", dx, inv)
    jac[~valid] = 0.0
    return jac, valid


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                               c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact closest point of points ``p`` ``(K, 3)`` on triangles ``(a, b, c)`` ``(K, 3)``.

    Ericson, *Real-Time Collision Detection* 5.1.5, vectorised with masks (a point is
    classified by the Voronoi region of a vertex, an edge or the face).
    Returns ``(closest (K, 3), barycentric (K, 3))`` (clamped: all ≥ 0, sum 1).
    """
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    k = len(p)
    bary = np.zeros((k, 3))
    done = np.zeros(k, dtype=bool)

    def take(mask: np.ndarray, w: np.ndarray) -> None:
        m = mask & ~done
        bary[m] = w[m]
        done[m] = True

    one = np.ones(k)
    zero = np.zeros(k)
    with np.errstate(divide="ignore", invalid="ignore"):
        take((d1 <= 0) & (d2 <= 0), np.stack([one, zero, zero], 1))
        take((d3 >= 0) & (d4 <= d3), np.stack([zero, one, zero], 1))
        take((d6 >= 0) & (d5 <= d6), np.stack([zero, zero, one], 1))
        t = d1 / (d1 - d3)
        take((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - t, t, zero], 1))
        t = d2 / (d2 - d6)
        take((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - t, zero, t], 1))
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        take((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([zero, 1 - t, t], 1))
        den = va + vb + vc
        v = vb / den
        w = vc / den
        take(np.ones(k, dtype=bool), np.stack([1 - v - w, v, w], 1))
    bary = np.nan_to_num(bary, nan=1.0 / 3.0)
    closest = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    return closest, bary


def closest_point_on_mesh(points: np.ndarray, rest_points: np.ndarray,
                          tri_faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray]:
    """Exact closest point on a triangle mesh for every query point.

    A cKDTree over triangle centroids gives a first candidate distance ``d0``; every
    triangle whose centroid lies within ``d0 + R`` (``R`` the largest centroid-to-vertex
    distance) is then tested exactly (:func:`closest_point_on_triangles`), which
    provably contains the closest triangle.

    Args:
        points: ``(N, 3)`` query points (scene units).
        rest_points: ``(V, 3)`` mesh vertices.
        tri_faces: ``(F, 3)`` triangle vertex indices.

    Returns:
        ``closest (N,3)``, ``face (N,)`` int64, ``bary (N,3)`` barycentrics in that
        face, ``distance (N,)``.
    """
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(rest_points, dtype=np.float64)
    f = np.asarray(tri_faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"tri_faces must have shape (F, 3) with F >= 1, got {f.shape}")
    tri = v[f]  # (F,3,3)
    cen = tri.mean(axis=1)
    radius = float(np.max(np.linalg.norm(tri - cen[:, None, :], axis=2)))
    tree = cKDTree(cen)
    kq = min(8, len(f))
    _, first = tree.query(q, k=kq)
    first = np.asarray(first).reshape(len(q), kq)
    qi = np.repeat(np.arange(len(q)), kq)
    fi = first.ravel()
    cp, _b = closest_point_on_triangles(q[qi], tri[fi, 0], tri[fi, 1], tri[fi, 2])
    d0 = np.linalg.norm(cp - q[qi], axis=1).reshape(len(q), kq).min(axis=1)
    lists = tree.query_ball_point(q, d0 + radius + 1e-12)
    counts = np.array([len(x) for x in lists], dtype=np.int64)
    cand = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists]) if counts.sum() \
        else np.zeros(0, np.int64)
    owner = np.repeat(np.arange(len(q)), counts)
    cp, bary = closest_point_on_triangles(q[owner], tri[cand, 0], tri[cand, 1], tri[cand, 2])
    dist = np.linalg.norm(cp - q[owner], axis=1)
    order = np.lexsort((dist, owner))
    starts = np.searchsorted(owner[order], np.arange(len(q)))
    best = order[starts]
    return cp[best], cand[best], bary[best], dist[best]
