"""Dynamic wrinkles: strain across each wrinkle and the bulge height (paper §3.2.1).

Each expressive wrinkle is a polyline in texture space. Every polyline sample
has "the corresponding triangle reference of the 3D skin surface" (paper
§3.2.1). The texture-space direction across the wrinkle is carried into 3D by
that triangle's UV Jacobian, once on the rest surface and once on the deformed
surface; the ratio of lengths is the real stretch λ across the wrinkle (exact,
because the map from texture space to a triangle is linear).

The paper's bulge relation (Figure 13) is ``l0² = l² + d²``: a strip of rest
width ``l0`` compressed to ``l = λ·l0`` bulges out by ``d = l0·sqrt(1 − λ²)``
(zero when λ ≥ 1). ``l0`` is the curve's ``bandSize``: half a buckling wavelength
(``core.mechanics.buckling``).

What shortens the strip is not the raw strain across the curve but the skin's
**wrinkling strain** (``core.mechanics.tension_field``): the membrane carries no
compression, so only the contraction beyond Poisson, ``drive = max(0, −(ε2 + ν·ε1))``,
is taken up by wrinkles, and a curve whose across direction is ``n`` sees
``drive·(n·e2)²``. :meth:`CurveProbe.wrinkle_stretch` gives ``λ = 1 −`` that, from the
strain tensor interpolated over the surface: per face, averaged to the vertices
(area-weighted) and sampled barycentrically at each polyline sample, so that the
height varies continuously along the curve instead of stepping at mesh edges.

Pure numpy; no USD.
"""

from __future__ import annotations

import numpy as np

from usdskin_wrinkles.core.geometry import (
    barycentric,
    inverse_2x2,
    solve_2x2,
    twice_areas,
    uv_jacobians,
)

__all__ = [
    "locate_samples",
    "across_directions",
    "across_stretch",
    "across_strain",
    "bulge_height",
    "softened_excess",
    "smooth_over_frames",
    "CurveProbe",
    "TensorInterpolator",
]


def locate_samples(uv_samples: np.ndarray, tri_uv: np.ndarray, k: int = 24,
                   valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Find the triangle under each texture-space sample (point-in-UV-triangle).

    Args:
        uv_samples: ``(M, 2)`` (s, t) samples.
        tri_uv: ``(F, 3, 2)`` texture coordinates of each triangle corner.
        k: number of nearest triangle centroids tested per sample.
        valid: optional ``(F,)`` bool mask of usable triangles (e.g. non-degenerate).

    Returns:
        ``face (M,)`` int triangle index (-1 where no triangle contains the sample
        within a small tolerance) and ``bary (M, 3)`` barycentric coordinates.
    """
    from scipy.spatial import cKDTree

    samples = np.asarray(uv_samples, dtype=np.float64).reshape(-1, 2)
    tri_uv = np.asarray(tri_uv, dtype=np.float64)
    ids = np.arange(len(tri_uv)) if valid is None else np.flatnonzero(valid)
    if len(ids) == 0 or len(samples) == 0:
        return np.full(len(samples), -1), np.zeros((len(samples), 3))
    cent = tri_uv[ids].mean(axis=1)
    kk = min(k, len(ids))
    _, cand = cKDTree(cent).query(samples, k=kk)
    cand = ids[np.asarray(cand).reshape(len(samples), kk)]
    corners = tri_uv[cand]  # (M, k, 3, 2)
    bary = barycentric(samples[:, None, :], corners[..., 0, :], corners[..., 1, :],
                       corners[..., 2, :])
    score = bary.min(axis=-1)  # >= 0 inside
    score[np.isnan(score)] = -np.inf  # degenerate triangles never hold a sample
    best = np.argmax(score, axis=1)
    rows = np.arange(len(samples))
    face = cand[rows, best]
    b = bary[rows, best]
    span = np.linalg.norm(tri_uv[:, 1] - tri_uv[:, 0], axis=-1).mean() if len(tri_uv) else 1.0
    tol = -1e-6 * max(span, 1e-12) - 1e-9
    face = np.where(score[rows, best] >= tol * 1e3, face, -1)
    return face, b


def polyline_tangents(uv_polyline: np.ndarray) -> np.ndarray:
    """Unit texture-space tangents ``(M, 2)`` of a polyline ``(M, 2)`` (central differences)."""
    pl = np.asarray(uv_polyline, dtype=np.float64)
    tan = np.gradient(pl, axis=0) if len(pl) > 1 else np.array([[1.0, 0.0]])
    n = np.linalg.norm(tan, axis=1, keepdims=True)
    return tan / np.where(n > 0, n, 1.0)


def across_directions(rest_jac: np.ndarray, tangents_uv: np.ndarray) -> np.ndarray:
    """Texture-space direction whose rest image is perpendicular to the wrinkle.

    The curve's texture-space normal carried into 3D by ``J_rest`` is only
    perpendicular to the 3D wrinkle when the UV map is conformal. This returns
    the texture-space vector ``m`` such that ``J_rest·m`` lies in the surface,
    is perpendicular to ``J_rest·tangent`` and has unit length (so for a
    conformal map it is the texture normal, rescaled).

    Args:
        rest_jac: ``(M, 3, 2)`` rest Jacobians at the samples.
        tangents_uv: ``(M, 2)`` unit tangents in texture space.

    Returns:
        ``(M, 2)`` texture-space across directions (zero where undefined).
    """
    t3 = np.einsum("mij,mj->mi", rest_jac, tangents_uv)
    n2 = np.stack([-tangents_uv[:, 1], tangents_uv[:, 0]], axis=1)
    a3 = np.einsum("mij,mj->mi", rest_jac, n2)
    tt = np.einsum("mi,mi->m", t3, t3)
    a3 = a3 - (np.einsum("mi,mi->m", a3, t3) / np.where(tt > 0, tt, 1.0))[:, None] * t3
    # least-squares preimage of a3: m = (JᵀJ)⁻¹ Jᵀ a3
    jtj = np.einsum("mki,mkj->mij", rest_jac, rest_jac)
    rhs = np.einsum("mki,mk->mi", rest_jac, a3)
    m, ok = solve_2x2(jtj, rhs)
    length = np.linalg.norm(np.einsum("mij,mj->mi", rest_jac, m), axis=1)
    m = m / np.where(length > 0, length, 1.0)[:, None]
    m[~ok | (length <= 0)] = 0.0
    return m


def across_stretch(rest_jac: np.ndarray, def_jac: np.ndarray, across_uv: np.ndarray
                   ) -> np.ndarray:
    """Real stretch λ = |J_def·m| / |J_rest·m| across the wrinkle, ``(M,)``.

    Exact for the linear texture → triangle map. Samples with an undefined
    direction get λ = 1 (no strain).
    """
    r = np.linalg.norm(np.einsum("mij,mj->mi", rest_jac, across_uv), axis=1)
    d = np.linalg.norm(np.einsum("mij,mj->mi", def_jac, across_uv), axis=1)
    return np.where(r > 0, d / np.where(r > 0, r, 1.0), 1.0)


def across_strain(rest_jac: np.ndarray, def_jac: np.ndarray, across_uv: np.ndarray
                  ) -> np.ndarray:
    """Engineering strain λ − 1 across the wrinkle at each sample, ``(M,)``."""
    return across_stretch(rest_jac, def_jac, across_uv) - 1.0


def softened_excess(compression: np.ndarray, threshold: float, softening: float) -> np.ndarray:
    """The compression beyond the buckling threshold, with a smooth onset.

    ``e = max(c − c0, 0)``; with a softening width ``w > 0`` the excess is
    ``e_s = e²/(2w)`` for ``e < w`` and ``e − w/2`` beyond (C¹: slope 0 at the
    threshold, slope 1 from ``e = w`` on); ``w = 0`` gives ``e_s = e``.

    Args:
        compression: ``(...)`` compressive engineering strain ``c = 1 − λ``.
        threshold: buckling threshold ``c0`` (≥ 0).
        softening: onset width ``w`` (≥ 0), in the same strain units.

    Returns:
        ``(...)`` ``e_s`` ≥ 0, exactly 0 wherever ``c ≤ c0``.
    """
    e = np.clip(np.asarray(compression, np.float64) - max(float(threshold), 0.0), 0.0, None)
    w = max(float(softening), 0.0)
    if w == 0.0:
        return e
    return np.where(e < w, e * e / (2.0 * w), e - 0.5 * w)


def bulge_height(stretch: np.ndarray, band_size: float, gain: float = 1.0,
                 threshold: float = 0.0, cap: float | None = None,
                 softening: float = 0.0) -> np.ndarray:
    """Bulge height from the stretch across a wrinkle (paper §3.2.1, l0² = l² + d²).

    The model (docs/macro.md, "The bulge response"): a strip of rest width
    ``l0 = band_size`` is compressed to ``λ·l0``. It stays flat (d = 0) until the
    compression ``c = 1 − λ`` reaches the buckling threshold ``c0 = threshold``,
    at length ``l_b = (1 − c0)·l0``. Beyond it the strip buckles at constant
    arc length ``l_b``: with the (softened) excess compression ``e_s``
    (:func:`softened_excess`) its chord is ``l = l_b − e_s·l0`` and the paper's
    relation ``l_b² = l² + d²`` gives::

        d = l0·sqrt((1 − c0)² − (1 − c0 − e_s)²)

    With ``c0 = 0`` and no softening this is the paper's ``d = l0·sqrt(1 − λ²)``.
    ``d`` is exactly 0 for ``c ≤ c0``, grows monotonically up to full compression
    (c = 1, where ``d ≈ l0·(1 − c0)``), and, with ``softening = w > 0``, has the
    finite slope ``∂d/∂c → l0·sqrt((1 − c0)/w)`` just above the threshold (the
    unsoftened law has an infinite slope there). Finally ``gain`` scales and
    ``cap`` limits the result.

    Args:
        stretch: ``(...)`` real stretch λ.
        band_size: l0 in scene units (> 0).
        gain: scale of the height.
        threshold: buckling threshold ``c0`` of compressive engineering strain (≥ 0).
        cap: maximum height (None for no cap).
        softening: onset width ``w`` of the excess compression (≥ 0).

    Returns:
        heights ``(...)`` in scene units, finite and ≥ 0.
    """
    lam = np.asarray(stretch, dtype=np.float64)
    lam = np.where(np.isfinite(lam), lam, 1.0)
    c0 = min(max(float(threshold), 0.0), 1.0)
    lb = 1.0 - c0
    # e = c − c0 = l_b/l0 − λ, written on λ so that λ = 1 − c0 gives exactly 0
    es = softened_excess(np.clip(lb - lam, 0.0, lb), 0.0, softening)
    es = np.minimum(es, lb)  # the chord l = l_b − e_s·l0 ≥ 0
    # l_b² − l² = e_s·(2·l_b − e_s)·l0², written without the cancellation
    d = float(band_size) * np.sqrt(es * (2.0 * lb - es))
    d = d * float(gain)
    if cap is not None:
        d = np.minimum(d, float(cap))
    return np.clip(d, 0.0, None)


def smooth_over_frames(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over frames of ``(T, M)`` values (window in frames).

    Ends use a shrinking window (no padding bias). ``window <= 1`` returns the
    input. Computed once over all frames in a cheap pass before baking, so the
    result does not depend on how frames are split over processes.
    """
    v = np.asarray(values, dtype=np.float64)
    if window <= 1 or len(v) <= 1:
        return v.copy()
    half = window // 2
    cs = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v, axis=0)])
    idx = np.arange(len(v))
    lo = np.clip(idx - half, 0, len(v))
    hi = np.clip(idx + half + 1, 0, len(v))
    return (cs[hi] - cs[lo]) / (hi - lo).reshape((-1,) + (1,) * (v.ndim - 1))


class TensorInterpolator:
    """Green–Lagrange strain tensors of a mesh's faces, interpolated at surface points.

    The tensor of face ``f`` in rest 3D coordinates is ``E_f = ½·P_f·(G_def − G_rest)·P_fᵀ``
    with the edge matrices ``E_r = [x1 − x0, x2 − x0]`` (rest, ``(3, 2)``), their metrics
    ``G = EᵀE`` and ``P_f = E_r·G_rest⁻¹`` (so ``aᵀ·E_f·a = ½(|F a|² − |a|²)`` for a rest
    tangent ``a``: exact for large deformations, frame-free). The values at the query
    points are ``S @ E`` with one sparse ``(Q, K)`` matrix built once: the area-weighted
    vertex average of the faces around each corner (the same weights as
    :func:`..strain.vertex_average_matrix`), then the barycentric weights of the query
    point in its face. Only the ``K`` faces that touch a query face's corners are
    evaluated per frame.

    Args:
        rest: ``(V, 3)`` rest points.
        tris: ``(F, 3)`` triangles.
        faces: ``(Q,)`` face of each query point (``-1``: none, its row is 0).
        bary: ``(Q, 3)`` barycentric coordinates in those faces.
        weights: optional precomputed ``(W (Q, K) csr, cols (K,))`` replacing ``S``
            (a spatial smoothing kernel over faces, :meth:`CurveProbe.set_smoothing`).
        weld: optional ``(V,)`` representative of each vertex (vertices split at UV
            seams welded by position), so that the vertex average crosses seams.
    """

    def __init__(self, rest: np.ndarray, tris: np.ndarray, faces: np.ndarray,
                 bary: np.ndarray, weights: tuple | None = None,
                 weld: np.ndarray | None = None) -> None:
        import scipy.sparse as sp

        rest = np.asarray(rest, np.float64)
        tris = np.asarray(tris, np.int64)
        faces = np.asarray(faces)
        found = faces >= 0
        if weights is None:
            p = rest[tris]
            area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
            nv = rest.shape[0]
            vt = tris if weld is None or len(weld) != nv else np.asarray(weld)[tris]
            inc = sp.csr_matrix((np.repeat(area, 3), (vt.ravel(),
                                 np.repeat(np.arange(len(tris)), 3))), shape=(nv, len(tris)))
            q = np.flatnonzero(found)
            corner = vt[faces[q]]  # (Qf, 3) (welded) vertices
            bsel = sp.csr_matrix((np.asarray(bary, np.float64)[q].ravel(),
                                  (np.repeat(q, 3), corner.ravel())), shape=(len(faces), nv))
            total = np.asarray(inc.sum(axis=1)).ravel()
            norm = sp.diags(np.where(total > 0, 1.0 / np.where(total > 0, total, 1.0), 0.0))
            s_mat = (bsel @ norm @ inc).tocsr()
            cols = np.unique(s_mat.indices)
            s_mat = s_mat[:, cols].tocsr()
        else:
            s_mat, cols = weights
        self.matrix = s_mat
        self.cols = np.asarray(cols, np.int64)
        self.tris = tris[self.cols]
        p = rest[self.tris]
        er = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)  # (K, 3, 2)
        self.g_rest = np.einsum("kia,kib->kab", er, er)
        g_inv, ok = inverse_2x2(self.g_rest)
        self.proj = np.einsum("kia,kab->kib", er, g_inv)  # (K, 3, 2)
        self.proj[~ok] = 0.0

    def tensors(self, points: np.ndarray) -> np.ndarray:
        """``(Q, 3, 3)`` interpolated Green–Lagrange tensors (rest 3D coordinates) for
        deformed ``points (V, 3)``."""
        q = np.asarray(points, np.float64)[self.tris]
        ed = np.stack([q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]], axis=2)
        dg = np.einsum("kia,kib->kab", ed, ed) - self.g_rest
        e3 = 0.5 * np.einsum("kia,kab,kjb->kij", self.proj, dg, self.proj)
        return np.asarray(self.matrix @ e3.reshape(-1, 9)).reshape(-1, 3, 3)


def wrinkling_across(tensor3: np.ndarray, tangent3: np.ndarray, across3: np.ndarray,
                     poisson: float) -> tuple[np.ndarray, np.ndarray]:
    """Wrinkling strain across a curve from 3D Green–Lagrange tensors.

    The tensor is restricted to the rest tangent plane spanned by the curve's unit
    tangent ``t`` and across direction ``n`` (orthonormal), its principal values become
    engineering strains ``sqrt(1 + 2E) − 1``, and the wrinkling strain across the
    curve is ``drive·(n·e2)²`` (:func:`..tension_field.wrinkle_drive`,
    :func:`..tension_field.across_drive`).

    Args:
        tensor3: ``(M, 3, 3)``; tangent3, across3: ``(M, 3)`` unit vectors.
        poisson: ν.

    Returns:
        ``(across (M,), drive (M,))``, both ≥ 0.
    """
    from usdskin_wrinkles.core.mechanics.tension_field import wrinkle_drive

    ett = np.einsum("mi,mij,mj->m", tangent3, tensor3, tangent3)
    enn = np.einsum("mi,mij,mj->m", across3, tensor3, across3)
    etn = np.einsum("mi,mij,mj->m", tangent3, tensor3, across3)
    half = 0.5 * (ett - enn)
    rad = np.hypot(half, etn)
    mean = 0.5 * (ett + enn)
    e1 = np.sqrt(np.maximum(1.0 + 2.0 * (mean + rad), 0.0)) - 1.0
    e2 = np.sqrt(np.maximum(1.0 + 2.0 * (mean - rad), 0.0)) - 1.0
    drive = wrinkle_drive(e1, e2, poisson)
    # the major axis makes the angle φ with t, cos 2φ = half/rad; the minor one the same
    # angle with n: (n·e2)² = cos²φ = ½(1 + half/rad) (isotropic: any direction, 1)
    cos2 = np.where(rad > 1e-15, 0.5 * (1.0 + half / np.where(rad > 1e-15, rad, 1.0)), 1.0)
    return drive * np.clip(cos2, 0.0, 1.0), drive


class CurveProbe:
    """Precomputed per-sample data of one wrinkle polyline on one mesh.

    Args:
        uv_polyline: ``(M, 2)`` polyline samples in texture space.
        rest_points: ``(V, 3)`` rest pose.
        tris: ``(F, 3)`` triangles.
        tri_uv: ``(F, 3, 2)`` per-corner UVs.
        faces: optional ``(M,)`` precomputed triangle per sample.
        jacobians: optional precomputed rest ``(J (F, 3, 2), ok (F,))`` of every
            triangle (:func:`uv_jacobians`, or the mesh's texture-space Jacobians),
            so that the probes of one mesh share one computation.
        poisson: the skin's Poisson ratio ν for :meth:`wrinkle_stretch` (None: that
            method is unavailable; :meth:`stretch` does not need it).
        weld: optional ``(V,)`` representative vertex of each vertex (UV seams), for
            the vertex average of :class:`TensorInterpolator`.
    """

    def __init__(self, uv_polyline: np.ndarray, rest_points: np.ndarray, tris: np.ndarray,
                 tri_uv: np.ndarray, faces: np.ndarray | None = None,
                 jacobians: tuple[np.ndarray, np.ndarray] | None = None,
                 poisson: float | None = None, weld: np.ndarray | None = None) -> None:
        self.poisson = poisson
        self._weld = weld
        self._rest = rest_points
        self._interp: TensorInterpolator | None = None
        self.uv = np.asarray(uv_polyline, dtype=np.float64)
        self.tris = np.asarray(tris)
        self.tri_uv = np.asarray(tri_uv, dtype=np.float64)
        jac_all, ok = (uv_jacobians(self.tri_uv, np.asarray(rest_points, np.float64)[self.tris])
                       if jacobians is None else jacobians)
        if faces is None:
            faces, self.bary = locate_samples(self.uv, self.tri_uv, valid=ok)
        else:
            self.bary = None
        self.faces = np.asarray(faces)
        self.found = self.faces >= 0
        f = np.where(self.found, self.faces, 0)
        self.rest_jac = jac_all[f]
        self.rest_jac[~self.found] = 0.0
        self.tangent_uv = polyline_tangents(self.uv)
        self.across = across_directions(self.rest_jac, self.tangent_uv)
        self._sub_tris = self.tris[f]
        self._sub_uv = self.tri_uv[f]
        c = self._sub_uv
        # the texture side of the per-frame Jacobian, inverted once
        self._sub_inv, _ = inverse_2x2(np.stack([c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]], axis=2),
                                       ok[f] & self.found)
        self._smooth = None  # (W (M, K) csr, triangles (K,), rest metric (M, 2, 2))

    def set_smoothing(self, rest_points: np.ndarray, radius: float,
                      islands: np.ndarray | None = None) -> None:
        """Average the strain over a disc of ``radius`` scene units of the rest surface.

        The stretch at a sample then uses the area-weighted mean (kernel of
        :func:`..spatial.smoothing_matrix`) of the texture-space metric tensors
        ``G = Jᵀ·J`` of the triangles around it (rest and deformed), restricted to
        the sample's UV island ``islands (F,)`` so that charts are never mixed:
        ``λ² = mᵀ·Ḡ_def·m / mᵀ·Ḡ_rest·m``. ``radius <= 0`` turns smoothing off (the
        sample's own triangle, as before).
        """
        from usdskin_wrinkles.core.mechanics.spatial import smoothing_matrix

        if not radius > 0:
            self._smooth = None
            return
        rest = np.asarray(rest_points, np.float64)
        cent = rest[self.tris].mean(axis=1)
        p = rest[self.tris]
        area = 0.5 * twice_areas(p[:, 0], p[:, 1], p[:, 2])
        jac, ok = uv_jacobians(self.tri_uv, rest[self.tris])
        area = np.where(ok, area, 0.0)
        grp = None if islands is None else np.asarray(islands)
        qgrp = None if grp is None else np.where(self.found, grp[np.where(self.found,
                                                                          self.faces, 0)], -1)
        w = smoothing_matrix(self.positions(rest), cent, area, radius,
                             own=np.where(self.found, self.faces, -1),
                             query_group=qgrp, group=grp)
        cols = np.unique(w.indices)
        w = w[:, cols].tocsr()
        g_rest = np.einsum("fki,fkj->fij", jac[cols], jac[cols])
        self._smooth = (w, cols, np.asarray(w @ g_rest.reshape(-1, 4)).reshape(-1, 2, 2))
        # the wrinkle drive averages the faces' tensors with the same kernel
        wn = w.multiply(1.0 / np.maximum(np.asarray(w.sum(axis=1)), 1e-300)).tocsr()
        self._interp = TensorInterpolator(rest, self.tris, self.faces, np.zeros((len(self.uv),
                                          3)), weights=(wn, cols))

    def _frame3(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit rest tangent and across directions ``(M, 3)`` of the samples."""
        a3 = np.einsum("mij,mj->mi", self.rest_jac, self.across)
        t3 = np.einsum("mij,mj->mi", self.rest_jac, self.tangent_uv)
        t3 = t3 - np.einsum("mi,mi->m", t3, a3)[:, None] * a3
        n = np.linalg.norm(t3, axis=1, keepdims=True)
        return t3 / np.where(n > 0, n, 1.0), a3

    def wrinkle_drive(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Wrinkling strain across the curve and the full drive at each sample, ``(M,)``
        each, for deformed ``points (V, 3)`` (module doc): 0 on taut skin, the
        contraction beyond Poisson across the curve elsewhere; continuous along the
        curve (tensors interpolated per vertex, sampled barycentrically)."""
        if self.poisson is None:
            raise ValueError("CurveProbe.wrinkle_drive needs the Poisson ratio (poisson=)")
        if self._interp is None:
            self.positions(self._rest)  # barycentrics of the samples
            self._interp = TensorInterpolator(self._rest, self.tris, self.faces, self.bary,
                                              weld=self._weld)
        ten = self._interp.tensors(points)
        t3, a3 = self._frame3()
        across, drive = wrinkling_across(ten, t3, a3, float(self.poisson))
        ok = self.found & (np.linalg.norm(a3, axis=1) > 0)
        return np.where(ok, across, 0.0), np.where(ok, drive, 0.0)

    def wrinkle_stretch(self, points: np.ndarray) -> np.ndarray:
        """``λ = 1 − (wrinkling strain across the curve)``, ``(M,)``: the stretch that
        :func:`bulge_height` turns into a height (``l = λ·l0``, the strip shortened by
        the wrinkles only). 1 on taut skin (a stretched skin's Poisson contraction
        raises no wrinkle)."""
        return 1.0 - self.wrinkle_drive(points)[0]

    def stretch(self, points: np.ndarray) -> np.ndarray:
        """λ across the wrinkle at each sample for deformed ``points (V, 3)``, ``(M,)``."""
        if self._smooth is not None:
            w, cols, g_rest = self._smooth
            p = np.asarray(points, dtype=np.float64)[self.tris[cols]]
            uv = self.tri_uv[cols]
            inv, _ = inverse_2x2(np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=2))
            dp = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)
            jac = np.einsum("fij,fjk->fik", dp, inv)
            g_def = np.asarray(w @ np.einsum("fki,fkj->fij", jac, jac).reshape(-1, 4)
                               ).reshape(-1, 2, 2)
            m = self.across
            num = np.einsum("mi,mij,mj->m", m, g_def, m)
            den = np.einsum("mi,mij,mj->m", m, g_rest, m)
            lam = np.sqrt(np.clip(num, 0.0, None) / np.where(den > 0, den, 1.0))
            return np.where(self.found & (den > 0), lam, 1.0)
        p = np.asarray(points, dtype=np.float64)[self._sub_tris]
        dp = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)
        jac = np.einsum("fij,fjk->fik", dp, self._sub_inv)
        lam = across_stretch(self.rest_jac, jac, self.across)
        return np.where(self.found, lam, 1.0)

    def positions(self, points: np.ndarray) -> np.ndarray:
        """3D positions ``(M, 3)`` of the samples on the surface ``points (V, 3)``."""
        bary = self.bary
        if bary is None:
            c = self._sub_uv
            bary = barycentric(self.uv, c[:, 0], c[:, 1], c[:, 2])
            self.bary = bary
        p = np.asarray(points, dtype=np.float64)[self._sub_tris]
        return np.einsum("mk,mki->mi", bary, p)
