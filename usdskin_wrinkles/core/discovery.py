"""Automatic wrinkle discovery: wrinkle lines from a deformation (docs/discovery.md).

Arrays in, polylines out (pure numpy/scipy). The paper's skin is a plane-stress
membrane that cannot carry compressive stress (§3.2.1, tension-field theory): it
wrinkles where the minor principal stress ``∝ ε2 + ν·ε1`` would be compressive, and
the folds run *perpendicular* to that compression, at the skin's buckling wavelength
(DESIGN.md §2: a wide compressed zone holds many parallel furrows). Given a rest
surface and one or more deformed poses:

1. **Drive.** Per triangle and pose, the engineering principal strains ``ε1 ≥ ε2``
   (rosette strain, :mod:`.mechanics.strain`) give the wrinkle drive
   ``max(0, −(ε2 + ν·ε1))`` (the contraction beyond the Poisson contraction of a
   stretch: 0 on uniaxially stretched skin, ``−ε2`` under pure compression) and the
   direction of ``ε2`` in the rest configuration. The pose of largest drive gives the
   triangle's value and direction; the field is smoothed twice (area-weighted).
2. **Fields on vertices.** The drive is averaged to the vertices; the direction as
   the sign-free structure tensor ``Σ drive·A·d dᵀ`` projected into the tangent
   plane (its principal eigenvector ``d``). The wrinkle direction is ``t = n × d``.
3. **Evenly spaced lines.** A line is a streamline of ``t`` (midpoint steps of
   ``step``), traced both ways from a seed on the mesh *connectivity*: every step is
   projected onto the faces within two rings of the current face, so a line never
   jumps across a gap in 3D (closed lips, eyelids) that the surface does not cross.
   It stops where the drive falls below ``max(min_drive, stop_fraction·drive_seed)``,
   at the border, where the field turns by more than 60° in one step, when it closes
   into a ring, or when it comes within half a ``spacing`` (geodesic, along the
   mesh) of an earlier line. The first seed of a zone is its vertex of largest
   drive; every accepted line then proposes seeds one ``spacing`` away on both sides
   (walked along ``±d`` on the surface), taken strongest first (Jobard & Lefer's
   evenly spaced streamlines), so a zone ``W`` wide gets about ``W / spacing``
   parallel lines. Seed order depends on the drive and the position only (ties by
   position), never on vertex order or on the sign of a coordinate.
4. **What is kept.** Lines at least ``min_length`` long (default 2 spacings) or
   closed; the band size is half the spacing (a band is half a wavelength wide).
   Everything dropped is counted with its reason (:class:`Discovery`).

The result lists :class:`WrinkleLine` (rest positions, triangle and barycentric
coordinates of every sample, so the USD layer can map them to UVs).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from usdskin_wrinkles.core.mechanics.tension_field import wrinkle_drive

__all__ = ["WrinkleLine", "Discovery", "DriveField", "drive_field", "discover",
           "discover_lines", "SurfaceLocator"]


@dataclass
class WrinkleLine:
    """One discovered wrinkle line.

    Attributes:
        points: ``(N, 3)`` rest-surface samples (scene units), in order.
        faces: ``(N,)`` triangle of each sample.
        bary: ``(N, 3)`` barycentric coordinates of each sample in its triangle.
        drive: ``(N,)`` smoothed wrinkle drive (over all poses) at the samples.
        across: ``(N, 3)`` unit compression direction at the samples (rest).
        band: band size (scene units): half the spacing.
        full_drive: ``(N,)`` unsmoothed drive at the samples in the pose of largest
            mean drive (per vertex, area-weighted, sampled barycentrically): the
            reference drive of the line at the target's full weight.
        closed: the line closes into a ring.
    """

    points: np.ndarray
    faces: np.ndarray
    bary: np.ndarray
    drive: np.ndarray
    across: np.ndarray
    band: float
    full_drive: np.ndarray
    closed: bool = False

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    @property
    def reference_drive(self) -> float:
        """Mean full-weight drive along the line (``skinWrinkles:curve:<n>:fullDrive``)."""
        return float(np.mean(self.full_drive))

    def tangents(self) -> np.ndarray:
        """``(N, 3)`` unit tangents (central differences)."""
        t = np.gradient(self.points, axis=0) if len(self.points) > 1 else np.zeros((1, 3))
        return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)


@dataclass
class Discovery:
    """What :func:`discover` found.

    Attributes:
        lines: kept lines, strongest (largest mean drive) first.
        dropped: ``{reason: count}`` of the lines traced but not kept.
        peak_drive: largest per-vertex drive (unsmoothed, area-weighted) of any pose.
        peak_at: ``(3,)`` rest position of that vertex.
    """

    lines: list[WrinkleLine]
    dropped: dict[str, int] = field(default_factory=dict)
    peak_drive: float = 0.0
    peak_at: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class DriveField:
    """Per-triangle drive and direction, and the per-pose vertex drives.

    Attributes:
        face: ``(F,)`` smoothed largest drive over the poses.
        direction: ``(F, 3)`` unit ε2 direction (rest) of the pose of largest drive.
        pose_vertex: ``(P, V)`` unsmoothed area-weighted vertex drive of every pose.
    """

    face: np.ndarray
    direction: np.ndarray
    pose_vertex: np.ndarray


class SurfaceLocator:
    """Closest points on a fixed triangle mesh (KD-tree over centroids, built once).

    Approximate for far queries (the ``k`` nearest centroids are tested exactly),
    exact for points near the surface. Global (in space): the tracer does not use it
    (it walks on the connectivity, :class:`_Surface`).
    """

    def __init__(self, points: np.ndarray, tris: np.ndarray, k: int = 12) -> None:
        from scipy.spatial import cKDTree

        self.tri = np.asarray(points, np.float64)[np.asarray(tris)]
        self.tree = cKDTree(self.tri.mean(axis=1))
        self.k = min(k, len(self.tri))

    def project(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(closest (K,3), face (K,), bary (K,3))`` for query points ``q (K, 3)``."""
        from usdskin_wrinkles.core.geometry import closest_point_on_triangles

        q = np.asarray(q, np.float64).reshape(-1, 3)
        _, cand = self.tree.query(q, k=self.k)
        cand = np.asarray(cand).reshape(len(q), self.k)
        qi = np.repeat(np.arange(len(q)), self.k)
        fi = cand.ravel()
        t = self.tri[fi]
        cp, bary = closest_point_on_triangles(q[qi], t[:, 0], t[:, 1], t[:, 2])
        d = np.linalg.norm(cp - q[qi], axis=1).reshape(len(q), self.k)
        best = np.argmin(d, axis=1)
        sel = np.arange(len(q)) * self.k + best
        return cp[sel], fi[sel], bary[sel]


def _vertex_matrix(rest: np.ndarray, tris: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Row-normalised area-weighted face → vertex averaging ``(V, F)`` and face
    normals × 2·area ``(F, 3)``."""
    p = rest[tris]
    cr = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    m = sp.csr_matrix((np.repeat(area, 3), (tris.ravel(), np.repeat(np.arange(len(tris)), 3))),
                      shape=(len(rest), len(tris)))
    tot = np.asarray(m.sum(axis=1)).ravel()
    inv = np.where(tot > 0, 1.0 / np.where(tot > 0, tot, 1.0), 0.0)
    return sp.diags(inv) @ m, cr


def drive_field(rest: np.ndarray, tris: np.ndarray, poses: Sequence[np.ndarray],
                poisson: float, smooth: int = 2) -> DriveField:
    """Wrinkle drive over ``poses``.

    Args:
        rest: ``(V, 3)`` rest points.
        tris: ``(F, 3)`` triangles (welded: one surface across UV seams).
        poses: deformed ``(V, 3)`` point arrays (frames, or rest + one blend-shape
            target group each).
        poisson: the skin's Poisson ratio ν (``skinWrinkles:poissonRatio``).
        smooth: area-weighted smoothing iterations of the per-triangle drive.
    """
    from usdskin_wrinkles.core.mechanics.strain import StrainAnalyzer

    rest = np.asarray(rest, np.float64)
    tris = np.asarray(tris, np.int64)
    an = StrainAnalyzer(rest, tris, warn=False)
    avg, _ = _vertex_matrix(rest, tris)
    n = len(an.faces)
    best = np.zeros(n)
    dirs = np.zeros((n, 3))
    per_pose = []
    for pts in poses:
        r = an.analyze(np.asarray(pts, np.float64), direction=False, rest_direction=True,
                       state=False)
        pr = np.asarray(r.principal, np.float64)
        drv = wrinkle_drive(pr[:, 0], pr[:, 1], poisson)
        per_pose.append(avg @ drv)
        take = drv > np.maximum(best, 1e-9)  # rounding noise has no direction
        best = np.where(take, drv, best)
        dirs[take] = np.asarray(r.rest_direction, np.float64)[take]
    if smooth:
        best = np.asarray(an.smooth(best, iterations=int(smooth)), np.float64)
    pv = np.array(per_pose) if per_pose else np.zeros((0, len(rest)))
    return DriveField(np.clip(best, 0.0, None), dirs, pv)


def _align(vectors: np.ndarray, ref: np.ndarray) -> np.ndarray:
    s = np.sign(np.einsum("...i,...i->...", vectors, ref))
    return vectors * np.where(s == 0, 1.0, s)[..., None]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


class _Surface:
    """The rest mesh as connectivity: local projection (two face rings), vertex
    fields sampled barycentrically, geodesic distance to lines along the edges."""

    def __init__(self, rest, tris, cv, dv):
        from usdskin_wrinkles.core.geometry import closest_point_on_triangles

        self._closest = closest_point_on_triangles
        self.rest, self.tris = rest, tris
        nvert, nf = len(rest), len(tris)
        avg, cr = _vertex_matrix(rest, tris)
        normal = _unit(avg @ _unit(cr))
        self.cv, self.dv, self.nv = cv, dv, normal
        fv = sp.csr_matrix((np.ones(3 * nf), (np.repeat(np.arange(nf), 3), tris.ravel())),
                           shape=(nf, nvert))
        ring1 = (fv @ fv.T).tocsr()
        ring1.data[:] = 1.0
        ring2 = (ring1 @ ring1).tocsr()
        ring2.sort_indices()
        self.r_ptr, self.r_idx = ring2.indptr, ring2.indices
        e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        w = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
        self.g_row = np.r_[e[:, 0], e[:, 1]]
        self.g_col = np.r_[e[:, 1], e[:, 0]]
        self.g_w = np.r_[w, w]
        # one incident face per vertex (the smallest index: any would do)
        vf = np.full(nvert, -1)
        order = np.argsort(tris.ravel(), kind="stable")
        flat = tris.ravel()[order]
        first = np.r_[True, flat[1:] != flat[:-1]]
        vf[flat[first]] = order[first] // 3
        self.vertex_face = vf
        self.face_edge = np.linalg.norm(rest[tris[:, [1, 2, 0]]] - rest[tris], axis=2).max(1)

    def project(self, q: np.ndarray, start: np.ndarray):
        """Closest points of ``q (K,3)`` among the faces within two rings of
        ``start (K,)``; where that is beyond the first ring, once more from there
        (a dense patch): ``(point, face, bary)``."""
        q = np.asarray(q, np.float64).reshape(-1, 3)
        f0 = np.asarray(start, np.int64).reshape(-1)
        p, f, b = self._project(q, f0)
        far = ~(self.tris[f][:, :, None] == self.tris[f0][:, None, :]).any(axis=(1, 2))
        if far.any():
            p[far], f[far], b[far] = self._project(q[far], f[far])
        return p, f, b

    def _project(self, q: np.ndarray, f: np.ndarray):
        """One projection onto the two-ring of ``f``."""
        a, b = self.r_ptr[f], self.r_ptr[f + 1]
        cnt = b - a
        qi = np.repeat(np.arange(len(q)), cnt)
        base = np.repeat(np.cumsum(cnt) - cnt, cnt)
        fi = self.r_idx[np.arange(cnt.sum()) - base + np.repeat(a, cnt)]
        t = self.rest[self.tris[fi]]
        cp, bary = self._closest(q[qi], t[:, 0], t[:, 1], t[:, 2])
        d = np.einsum("ij,ij->i", cp - q[qi], cp - q[qi])
        order = np.lexsort((fi, d, qi))
        pick = order[np.cumsum(cnt) - cnt]
        return cp[pick], fi[pick], bary[pick]

    def sample(self, f: np.ndarray, b: np.ndarray, ref_d: np.ndarray | None = None):
        """Drive ``(K,)``, compression direction ``(K,3)`` (aligned to ``ref_d``) and
        normal ``(K,3)`` at barycentric ``b`` of faces ``f``."""
        corners = self.tris[f]
        c = np.einsum("kj,kj->k", b, self.cv[corners])
        dvs = self.dv[corners]
        ref = dvs[:, 0] if ref_d is None else np.broadcast_to(ref_d, (len(f), 3))
        # weighted by the drive: a vertex without drive has no direction to give
        wd = b * (self.cv[corners] + 1e-12)
        d = _unit(np.einsum("kj,kji->ki", wd, _align(dvs, ref[:, None, :])))
        n = _unit(np.einsum("kj,kji->ki", b, self.nv[corners]))
        d = _unit(d - np.einsum("ki,ki->k", d, n)[:, None] * n)
        return c, d, n

    def walk(self, p: np.ndarray, f: np.ndarray, direction: np.ndarray, dist: float,
             h: float):
        """Walk ``(K,3)`` points on faces ``f`` by ``dist`` along the tangent
        ``direction`` (re-projected into the tangent plane every step ``≤ h``).
        Returns ``(point, face, bary, ok)``; ``ok`` is False where a walker stalled
        at the border."""
        k = max(int(np.ceil(dist / h)), 1)
        s = dist / k
        ok = np.ones(len(p), bool)
        dirn = direction.copy()
        b = None
        for _ in range(k):
            q = p + s * dirn
            p2, f2, b = self.project(q, f)
            moved = np.linalg.norm(p2 - p, axis=1)
            ok &= moved > 0.5 * s
            n = self.sample(f2, b)[2]
            dirn = _unit(dirn - np.einsum("ki,ki->k", dirn, n)[:, None] * n)
            p, f = p2, f2
        return p, f, b, ok

    def distance_from(self, pts: np.ndarray, faces: np.ndarray, limit: float) -> np.ndarray:
        """``(V,)`` geodesic distance (along the edges) of every vertex to the
        polyline samples ``pts`` on ``faces``, ``inf`` beyond ``limit``."""
        from scipy.sparse.csgraph import dijkstra

        nvert = len(self.rest)
        corners = self.tris[faces].ravel()
        w0 = np.linalg.norm(self.rest[corners] - np.repeat(pts, 3, axis=0), axis=1)
        best = np.full(nvert, np.inf)
        np.minimum.at(best, corners, w0)  # one source edge per corner (no summing)
        corners = np.flatnonzero(np.isfinite(best))
        w0 = best[corners]
        g = sp.csr_matrix((np.r_[self.g_w, np.maximum(w0, 1e-12)],
                           (np.r_[self.g_row, np.full(len(corners), nvert)],
                            np.r_[self.g_col, corners])), shape=(nvert + 1, nvert + 1))
        return dijkstra(g, directed=True, indices=nvert, limit=limit)[:nvert]


class _Occupancy:
    """Distance to a set of polylines that only counts what the surface connects:
    the 3D distance to the nearest sample, where the geodesic (edge-graph) distance
    of the query's face corners agrees within the face's longest edge; ``inf``
    elsewhere (the other lip, the other eyelid, a disconnected sheet)."""

    def __init__(self, surf: _Surface, limit: float):
        self.s, self.limit = surf, limit
        self.vertex = np.full(len(surf.rest), np.inf)
        self.samples: list[np.ndarray] = []
        self.tree = None

    def add(self, pts: np.ndarray, faces: np.ndarray) -> None:
        from scipy.spatial import cKDTree

        self.vertex = np.minimum(self.vertex, self.s.distance_from(pts, faces, self.limit))
        self.samples.append(pts)
        self.tree = cKDTree(np.concatenate(self.samples))

    def distance(self, p: np.ndarray, f: np.ndarray) -> np.ndarray:
        """``(K,)`` distance of points ``p (K,3)`` on faces ``f (K,)``."""
        if self.tree is None:
            return np.full(len(p), np.inf)
        d3, _ = self.tree.query(p, k=1)
        geo = self.vertex[self.s.tris[f]].min(axis=1)
        return np.where(geo <= d3 + self.s.face_edge[f], d3, np.inf)


def _vertex_fields(rest, tris, c, d):
    """Vertex drive ``(V,)`` and compression direction ``(V,3)`` (tangent structure
    tensor of ``Σ c·A·d dᵀ``)."""
    avg, cr = _vertex_matrix(rest, tris)
    nv = len(rest)
    normal = _unit(avg @ _unit(cr))
    cv = avg @ c
    tensor = (avg @ ((c[:, None, None] * d[:, :, None] * d[:, None, :]).reshape(-1, 9))
              ).reshape(nv, 3, 3)
    proj = np.eye(3)[None] - normal[:, :, None] * normal[:, None, :]
    return np.asarray(cv), _principal_vector(proj @ tensor @ proj)


def _principal_vector(t: np.ndarray, iterations: int = 40) -> np.ndarray:
    """Unit eigenvector of the largest eigenvalue of symmetric ``t (V,3,3)`` by power
    iteration from the column of the largest diagonal entry: only products and sums,
    so a mirrored tensor gives the mirrored vector to the last bit (a LAPACK
    eigensolver does not), and discovery stays mirror-symmetric."""
    j = np.argmax(np.einsum("vii->vi", t), axis=1)
    v = _unit(t[np.arange(len(t)), :, j])
    for _ in range(iterations):
        v = _unit(np.einsum("vij,vj->vi", t, v))
    return v


def _key(drive: float, p: np.ndarray) -> tuple:
    """Seed order: larger drive first (quantised, so float summation noise does not
    decide), then position (ties only: exact symmetric or uniform fields), ``|x|``
    before ``x`` so that a mirror image in x is ordered alike."""
    x, y, z = np.round(p, 9).tolist()
    return (-np.floor(float(drive) * 1e9), y, z, abs(x), x)


class _Tracer:
    def __init__(self, surf: _Surface, h: float):
        self.s, self.h = surf, h

    def trace_one_way(self, p, f, t0, d0, c_stop, max_steps, occ, near):
        s, h = self.s, self.h
        pts, faces, barys, cs, ds = [], [], [], [], []
        t, d_prev, seed = t0, d0, p
        closed = False
        for _ in range(max_steps):
            pm, fm, bm = s.project((p + 0.5 * h * t)[None], [f])
            _, dm, nm = s.sample(fm, bm, d_prev)
            tm = _unit(np.cross(nm[0], dm[0]))
            tm = tm if np.dot(tm, t) >= 0 else -tm
            q, fq, bq = s.project((p + h * tm)[None], fm)
            c, d, n = s.sample(fq, bq, dm[0])
            q, fq, bq, c, d, n = q[0], int(fq[0]), bq[0], float(c[0]), d[0], n[0]
            move = q - p
            dist = float(np.linalg.norm(move))
            if c < c_stop or dist < 0.25 * h:
                break
            if occ.distance(q[None], np.array([fq]))[0] < near:
                break  # within half a spacing of an earlier line
            tn = _unit(np.cross(n, d))
            tn = tn if np.dot(tn, move) >= 0 else -tn
            if np.dot(tn, move / dist) < 0.5 or np.dot(tn, t) < 0.5:  # turns by > 60°
                break
            pts.append(q)
            faces.append(fq)
            barys.append(bq)
            cs.append(c)
            ds.append(d)
            p, f, t, d_prev = q, fq, tn, d
            if len(pts) > 6 and np.linalg.norm(q - seed) < 0.75 * h:
                closed = True
                break
        return pts, faces, barys, cs, ds, closed


def discover(rest: np.ndarray, tris: np.ndarray, poses: Sequence[np.ndarray],
             spacing: float, poisson: float = 0.45, min_drive: float = 0.05,
             max_curves: int | None = None, step: float | None = None,
             stop_fraction: float = 0.35, min_length: float | None = None,
             field: DriveField | None = None) -> Discovery:
    """Wrinkle lines of a deformation (see the module doc for the algorithm).

    Args:
        rest: ``(V, 3)`` rest points (scene units).
        tris: ``(F, 3)`` triangles (welded across UV seams).
        poses: deformed ``(V, 3)`` point arrays.
        spacing: distance between parallel lines, scene units: the buckling wavelength.
        poisson: the skin's Poisson ratio ν, in [0, 0.5).
        min_drive: least wrinkle drive of a line (0.05 = 5 % excess contraction).
        max_curves: most lines kept (strongest first); None: no limit.
        step: tracing step (default: the smaller of 0.75 × the median rest edge and
            a quarter spacing).
        stop_fraction: a line ends where the drive < stop_fraction × its seed's.
        min_length: shorter open lines are dropped (default: 2 spacings).
        field: precomputed :func:`drive_field` result.

    Returns:
        :class:`Discovery`: the lines (strongest first), what was dropped and why,
        and the largest drive with its position.
    """
    rest = np.asarray(rest, np.float64)
    tris = np.asarray(tris, np.int64)
    if not 0 < min_drive < 1:
        raise ValueError(f"min_drive must be in (0, 1), got {min_drive}")
    if max_curves is not None and max_curves < 1:
        raise ValueError(f"max_curves must be >= 1, got {max_curves}")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing}")
    if not 0 <= poisson < 0.5:
        raise ValueError(f"poisson must be in [0, 0.5), got {poisson}")
    fld = field if field is not None else drive_field(rest, tris, poses, poisson)
    out = Discovery(lines=[])
    if fld.pose_vertex.size:
        pk = np.unravel_index(int(np.argmax(fld.pose_vertex)), fld.pose_vertex.shape)
        out.peak_drive = float(fld.pose_vertex[pk])
        out.peak_at = rest[pk[1]].copy()
    cv, dv = _vertex_fields(rest, tris, fld.face, fld.direction)
    surf = _Surface(rest, tris, cv, dv)
    e = rest[tris]
    edges = np.linalg.norm(e[:, [1, 2, 0]] - e, axis=2).ravel()
    h = float(step) if step else min(0.75 * float(np.median(edges[edges > 0])),
                                     0.25 * float(spacing))
    need = float(min_length) if min_length is not None else 2.0 * float(spacing)
    tracer = _Tracer(surf, h)
    nvert = len(rest)
    slack = 4.0 * float(np.median(edges))
    occ = _Occupancy(surf, 2.0 * spacing + slack)  # the accepted lines
    blocked = _Occupancy(surf, spacing + slack)  # lines too short to keep
    tried = np.zeros(nvert, bool)
    tried[np.setdiff1d(np.arange(nvert), np.unique(tris))] = True
    extent = float(np.linalg.norm(rest.max(0) - rest.min(0)))
    max_steps = int(np.ceil(4.0 * extent / h)) + 8
    heap: list[tuple] = []
    counter = itertools.count()
    lines: list[WrinkleLine] = []
    short = 0

    def trace(p0, f0, b0):
        c0, d0, n0 = surf.sample(np.array([f0]), b0[None])
        c_seed = float(c0[0])
        t0 = _unit(np.cross(n0[0], d0[0]))
        c_stop = max(min_drive, stop_fraction * c_seed)
        near = 0.5 * spacing
        fw = tracer.trace_one_way(p0, f0, t0, d0[0], c_stop, max_steps, occ, near)
        bw = ([], [], [], [], [], False) if fw[5] else tracer.trace_one_way(
            p0, f0, -t0, d0[0], c_stop, max_steps, occ, near)
        pts = np.array(bw[0][::-1] + [p0] + fw[0])
        faces = np.array(bw[1][::-1] + [f0] + fw[1], np.int64)
        if len(pts) >= 5:  # smooth the streamline's jitter, back on the surface
            sm = pts.copy()
            for _ in range(3):
                sm[1:-1] = 0.25 * sm[:-2] + 0.5 * sm[1:-1] + 0.25 * sm[2:]
            pts, faces, _ = surf.project(sm, faces)
        corners = tris[faces]
        bary = _bary(rest[corners], pts)
        cs, ds, _ = surf.sample(faces, bary, d0[0])
        return pts, faces, bary, cs, ds, bool(fw[5])

    for _ in range(100000):
        if heap:
            _k, _n, p0, f0 = heapq.heappop(heap)
            p0, fa, ba = surf.project(p0[None], [f0])
            p0, f0, b0 = p0[0], int(fa[0]), ba[0]
            if (occ.distance(p0[None], np.array([f0]))[0] < 0.9 * spacing
                    or blocked.distance(p0[None], np.array([f0]))[0] < 0.5 * spacing):
                continue
        else:
            free = np.flatnonzero(~tried & (cv >= min_drive))
            if len(free):
                fv = surf.vertex_face[free]
                free = free[(occ.distance(rest[free], fv) >= spacing)
                            & (blocked.distance(rest[free], fv) >= 0.5 * spacing)]
            if len(free) == 0:
                break
            top = free[cv[free] >= np.floor(cv[free].max() * 1e9) / 1e9]
            v = min(top, key=lambda i: _key(cv[i], rest[i]))
            tried[v] = True
            p0, fa, ba = surf.project(rest[v][None], [surf.vertex_face[v]])
            p0, f0, b0 = p0[0], int(fa[0]), ba[0]
        pts, faces, bary, cs, ds, closed = trace(p0, f0, b0)
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        if len(pts) < 3 or (length < need and not closed):
            short += 1
            # no seed again near a line too short to keep
            blocked.add(pts, faces)
            continue
        full = fld.pose_vertex[:, tris[faces]]  # (P, N, 3)
        full = np.einsum("pnk,nk->pn", full, bary)
        full = full[int(np.argmax(full.mean(axis=1)))] if len(full) else np.zeros(len(pts))
        ds = _align(ds, ds[len(ds) // 2])
        lines.append(WrinkleLine(points=pts, faces=faces, bary=bary, drive=cs, across=ds,
                                 band=0.5 * float(spacing), full_drive=full, closed=closed))
        occ.add(pts, faces)
        # seeds one spacing away on both sides, every half spacing along the line
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        at = np.unique(np.searchsorted(arc, np.arange(0.0, arc[-1] + 1e-12, 0.5 * spacing)
                                       ).clip(0, len(pts) - 1))
        for sgn in (-1.0, 1.0):
            q, fq, bq, ok = surf.walk(pts[at], faces[at], sgn * ds[at], float(spacing), h)
            cq = surf.sample(fq, bq)[0]
            for i in np.flatnonzero(ok & (cq >= min_drive)):
                heapq.heappush(heap, (_key(cq[i], q[i]), next(counter), q[i], int(fq[i])))
    lines.sort(key=lambda ln: _key(np.mean(ln.drive), ln.points.mean(0)))
    if short:
        out.dropped[f"shorter than {need:.4g} (2 spacings)" if min_length is None
                    else f"shorter than {need:.4g}"] = short
    if max_curves is not None and len(lines) > max_curves:
        out.dropped[f"beyond the limit of {max_curves} lines"] = len(lines) - max_curves
        lines = lines[:max_curves]
    out.lines = lines
    return out


def _bary(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``(N, 3)`` barycentric coordinates of points ``p (N,3)`` on triangles
    ``tri (N,3,3)`` (clamped, summing to 1)."""
    from usdskin_wrinkles.core.geometry import closest_point_on_triangles

    return closest_point_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])[1]


def discover_lines(rest: np.ndarray, tris: np.ndarray, poses: Sequence[np.ndarray],
                   spacing: float, **kwargs) -> list[WrinkleLine]:
    """The lines of :func:`discover` (same arguments)."""
    return discover(rest, tris, poses, spacing, **kwargs).lines
