"""Macro structure: the bulge bands of wrinkle curves (paper section 3.1.2, eq. 4).

Pure numpy/scipy. Every texture-space quantity is in **pixel coordinates** of one
texture tile (``x = s*W``, ``y = (1 - t)*H``; texel ``[i, j]`` has its centre at
``(j + 0.5, i + 0.5)``), see ``docs/architecture.md``. Heights are in scene units.

Pipeline (paper 3.1.2):

1. control points (3D on the rest surface, or UV) -> B-spline by interpolation or
   approximation, parameterised by chord length (:func:`fit_bspline`,
   :func:`fit_curve`);
2. the 3D curve is mapped to texture space: closest point on the rest mesh, face
   barycentrics -> UV (:func:`project_to_surface`), or a planar / cylindrical
   projection for meshes without UVs (:func:`planar_projection`,
   :func:`cylindrical_projection`);
3. the polyline is resampled at about one sample per texel (:func:`sample_polyline`)
   and given a smooth seeded random deviation (:func:`add_deviation`);
4. a quad strip of half-width ``bandSize`` is laid along the polyline; every texel in
   a quad gets the inverse-bilinear ``(u, v)`` of eq. 4 (:func:`band_coordinates`);
5. a bulge shape function of ``v`` (Fig. 9, :func:`bulge_profile`) times the per-sample
   bulge height, minus a furrow of depth ``depth`` at the line, gives the macro height
   (:func:`macro_height`, :class:`BandGeometry`, :class:`MacroBands`).

Profile across the band (the paper: "macro lines bulge between the furrow lines"):
the furrow *is* the line (``v = 0``); on each side the skin bulges between the furrow
line (``|v| = 0``) and the band edge (``|v| = 1``, the next furrow line of a family
of parallel wrinkles, one ``bandSize`` away). With a shape function ``S`` on
``[-1, 1]`` (``S(0) = 1``, ``S(±1) = 0``)::

    bulge(v)  = S(2|v| - 1)                                for |v| <= 1, else 0
    furrow(v) = (1 + cos(pi |v| / w_f)) / 2                for |v| <  w_f, else 0
    macro(v)  = taper * (height * bulge(v) - depth * furrow(v))

so the bulge crest lies at ``|v| = 0.5`` (half a band from the line), the line itself
sits at ``-depth`` and the band edge at exactly 0. ``w_f`` (``furrow_width``, default
0.5) is the furrow's half-width as a fraction of the band. Closed forms of ``S``:

=========  =====================================================================
cosine     ``S(x) = (1 + cos(pi x)) / 2``
gaussian   ``S(x) = (exp(-x^2 / (2 sigma^2)) - e1) / (1 - e1)``, ``sigma = 1/3``,
           ``e1 = exp(-1 / (2 sigma^2))`` (shifted so it reaches 0 at ``|x| = 1``)
parabolic  ``S(x) = 1 - x^2``
triangle   ``S(x) = 1 - |x|``
box        ``S(x) = 1`` for ``|x| < 1``, else 0
=========  =====================================================================

``crease`` (the default of expressive curves) is not a bulge between furrows but one
buckled wavelength centred on the line (``docs/look.md``)::

    crease(v) = -k (1 - v^2)^2 (1 - 7 v^2)   for |v| <= 1, else 0,   k = sqrt(154)/32

Its valley on the line (``-k = -0.388``) is the deepest point; the shoulders at
``|v| = sqrt(3/7)`` rise to ``+32k/49 = 0.253`` and meet the band edge with zero height
and slope; its mean over the band is 0 (the buckled skin keeps its volume: what the
valley loses the shoulders gain). ``k`` makes ``∫ crease'(v)² dv = 2`` over [-1, 1],
the value of the paper's straight-sided fold of rise 1 (``l0² = l² + d²`` on each half
of the band): at small slopes a crease of height ``d`` is exactly as much longer than
its chord as that fold, so it takes up the same compression.

Crossing curves combine without spikes: the bulge image is the texel-wise **max** of
the curves' bulges and the furrow image the max of their furrow depths, and the macro
height is ``bulge - furrow`` (never a sum of two bulges). Outside every band the macro
contribution is exactly ``0.0``.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from usdskin_wrinkles.core.macro.curves import arc_length, polyline_normals
from usdskin_wrinkles.core.raster import hull_texels

__all__ = [
    "PROFILES",
    "CREASE_PROFILES",
    "MacroCurve",
    "BandCoordinates",
    "BandGeometry",
    "MacroBands",
    "shape_function",
    "bulge_profile",
    "furrow_profile",
    "crease_profile",
    "band_coordinates",
    "macro_height",
]

log = logging.getLogger("usdskin_wrinkles.core.macro.bands")

PROFILES = ("cosine", "gaussian", "parabolic", "triangle", "box", "crease")
#: profiles that are a whole wrinkle (valley and shoulders), not a bulge between furrows
CREASE_PROFILES = ("crease",)
CREASE_SCALE = float(np.sqrt(154.0)) / 32.0
GAUSSIAN_SIGMA = 1.0 / 3.0


# ----------------------------------------------------------------------------------
# bulge shape functions (paper Fig. 9)
# ----------------------------------------------------------------------------------

def shape_function(name: str, x: np.ndarray) -> np.ndarray:
    """Shape function ``S(x)`` on [-1, 1]: ``S(0) = 1``, ``S(±1) = 0``, 0 outside.

    Closed forms in the module docstring (cosine, gaussian, parabolic, triangle, box).
    """
    x = np.abs(np.asarray(x, dtype=np.float64))
    inside = x < 1.0
    if name in CREASE_PROFILES:
        raise ValueError(f"{name!r} is a whole-wrinkle profile, not a bulge shape "
                         "function: use bulge_profile")
    if name == "cosine":
        y = 0.5 * (1.0 + np.cos(np.pi * x))
    elif name == "gaussian":
        e1 = np.exp(-1.0 / (2 * GAUSSIAN_SIGMA**2))
        y = (np.exp(-(x**2) / (2 * GAUSSIAN_SIGMA**2)) - e1) / (1.0 - e1)
    elif name == "parabolic":
        y = 1.0 - x**2
    elif name == "triangle":
        y = 1.0 - x
    elif name == "box":
        y = np.ones_like(x)
    else:
        raise ValueError(f"unknown bulge shape {name!r}; expected one of {', '.join(PROFILES)}")
    return np.where(inside, y, 0.0)


def bulge_profile(name: str, v: np.ndarray) -> np.ndarray:
    """Bulge weight across the band: ``S(2|v| - 1)`` for ``|v| <= 1``, else 0.

    ``v`` in [-1, 1] is the across-band coordinate (0 on the furrow line, ±1 at the
    band edges). The bulge is 0 on the line and at the edges and 1 at ``|v| = 0.5``:
    "macro lines bulge between the furrow lines" (paper 3.1.2, Figs. 8-10).
    """
    if name in CREASE_PROFILES:
        return crease_profile(v)
    a = np.abs(np.asarray(v, dtype=np.float64))
    return np.where(a <= 1.0, shape_function(name, 2.0 * a - 1.0), 0.0)


def crease_profile(v: np.ndarray) -> np.ndarray:
    """One buckled wavelength across the band (module doc): ``-k(1 - v²)²(1 - 7v²)``
    for ``|v| ≤ 1``, else 0, ``k = sqrt(154)/32``. Valley ``-k`` on the line, shoulders
    ``+32k/49`` at ``|v| = sqrt(3/7)``, zero height and slope at the band edges, zero
    mean, and the arc length of the paper's straight fold (``∫ crease'² = 2``)."""
    a2 = np.asarray(v, dtype=np.float64) ** 2
    return np.where(a2 <= 1.0, -CREASE_SCALE * (1.0 - a2) ** 2 * (1.0 - 7.0 * a2), 0.0)


def furrow_profile(v: np.ndarray, width: float = 0.5) -> np.ndarray:
    """Furrow weight across the band: ``(1 + cos(pi |v| / width)) / 2`` for ``|v| < width``.

    1 on the line (``v = 0``), 0 from ``|v| = width`` on.
    """
    if not 0 < width <= 1:
        raise ValueError(f"furrow width must lie in (0, 1], got {width}")
    a = np.abs(np.asarray(v, dtype=np.float64))
    return np.where(a < width, 0.5 * (1.0 + np.cos(np.pi * a / width)), 0.0)


# ----------------------------------------------------------------------------------
# eq. 4: inverse bilinear band coordinates
# ----------------------------------------------------------------------------------

def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _inverse_bilinear(p: np.ndarray, e00: np.ndarray, e01: np.ndarray, e10: np.ndarray,
                      e11: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve eq. 4, ``P = (1-u)(1-v)E00 + (1-u)v E01 + u(1-v)E10 + uv E11``, for (u, v).

    With ``e = E10-E00``, ``f = E01-E00``, ``g = E00-E10-E01+E11``, ``h = P-E00`` eq. 4 is
    ``h = u e + v f + u v g``. Crossing with ``e + v g`` eliminates ``u``:
    ``(f x g) v^2 + (f x e - h x g) v - h x e = 0``; then
    ``u = (h - v f)·(e + v g) / |e + v g|^2``. Of the (up to) two roots the one with
    (u, v) inside [0,1]² (or nearest to it) is kept. This is the exact inverse of the
    bilinear map. The paper's Fig. 8 construction (lines through P along S and T, their
    edge crossings' (u, v), the crossing of the two chords in uv space) gives the same
    point on parallelograms (tested) and differs by under 0.1 of a quad on the thin
    quads of a bent band, where the chord is only an approximation of the curved
    image of a straight line. Vectorised over all inputs ``(K, 2)``.

    Returns ``u, v`` ``(K,)``; NaN where there is no solution (degenerate quad).
    """
    e = e10 - e00
    f = e01 - e00
    g = e00 - e10 - e01 + e11
    h = p - e00
    qa = _cross(f, g)
    qb = _cross(f, e) - _cross(h, g)
    qc = -_cross(h, e)
    scale = np.maximum(np.abs(qb), np.maximum(np.abs(qa), 1e-300))
    lin = np.abs(qa) <= 1e-12 * scale
    disc = qb * qb - 4 * qa * qc
    sq = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        qq = -0.5 * (qb + np.where(qb >= 0, sq, -sq))
        v1 = np.where(lin, -qc / qb, qq / qa)
        v2 = np.where(lin, np.nan, qc / qq)
        v1 = np.where(disc < 0, np.nan, v1)
        v2 = np.where(disc < 0, np.nan, v2)

        def u_of(v: np.ndarray) -> np.ndarray:
            d = e + v[:, None] * g
            return np.einsum("ij,ij->i", h - v[:, None] * f, d) / np.einsum("ij,ij->i", d, d)

        u1, u2 = u_of(v1), u_of(v2)

    def outside(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        o = np.maximum(np.maximum(-u, u - 1), np.maximum(-v, v - 1))
        return np.where(np.isfinite(o), o, np.inf)

    pick2 = outside(u2, v2) < outside(u1, v1)
    return np.where(pick2, u2, u1), np.where(pick2, v2, v1)


@dataclass
class BandCoordinates:
    """Texels inside the quad strip of eq. 4 and their band coordinates (all ``(K,)``).

    Attributes:
        rows, cols: texel indices (int32).
        seg: quad index ``i`` (between samples ``i`` and ``i+1``) (int32).
        u: bilinear ``u`` in [0, 1] inside the quad (along the curve).
        v: across coordinate in [-1, 1] (``2 v_eq4 - 1``; 0 on the line, +1 on the
            side of the left normal of :func:`polyline_normals`).
        t: along-curve parameter in [0, 1]: ``(seg + u) / (M - 1)``.
        arc: arc length from the first sample, pixels.
        across_px: across distance ``|v| * half_width`` (pixels) used to pick the
            nearest quad where quads overlap.
        shape: ``(H, W)`` of the grid.
    """

    rows: np.ndarray
    cols: np.ndarray
    seg: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray
    arc: np.ndarray
    across_px: np.ndarray
    shape: tuple[int, int]

    @property
    def index(self) -> np.ndarray:
        """Flat texel indices ``rows * W + cols`` (int64)."""
        return self.rows.astype(np.int64) * self.shape[1] + self.cols


def _as_widths(half_width_px: float | np.ndarray, m: int) -> np.ndarray:
    w = np.broadcast_to(np.asarray(half_width_px, dtype=np.float64), (m,)).copy() \
        if np.ndim(half_width_px) == 0 else np.asarray(half_width_px, dtype=np.float64)
    if w.shape != (m,):
        raise ValueError(f"half_width_px must be a scalar or have shape ({m},), got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("band half width is not finite (bandSize on faces with degenerate "
                         "UVs?)")
    if np.any(w <= 0):
        raise ValueError(f"bandSize must be > 0 (half width in pixels, smallest {w.min():g})")
    return w


def band_coordinates(polyline_px: np.ndarray, half_width_px: float | np.ndarray,
                     shape: tuple[int, int], allowed: np.ndarray | None = None,
                     max_pairs: int = 4_000_000) -> BandCoordinates:
    """Inverse-bilinear band coordinates of every texel in the curve's quad strip (eq. 4).

    The strip (paper Fig. 8) has one quad per polyline segment ``i``:
    ``E00 = P_i - w_i n_i``, ``E01 = P_i + w_i n_i``, ``E10 = P_{i+1} - w_{i+1} n_{i+1}``,
    ``E11 = P_{i+1} + w_{i+1} n_{i+1}`` with ``n`` the unit normals of
    :func:`polyline_normals` and ``w`` the half-width (``bandSize`` in pixels, per
    sample for non-uniform UV scale). Neighbouring quads share an edge, so the strip
    has no gaps. Each texel centre inside a quad gets that quad's (u, v) of eq. 4
    (:func:`_inverse_bilinear`); where quads overlap (the inner side of a bend) the
    quad in which the texel is nearest to the line (smallest ``|v| w``) wins.

    Args:
        polyline_px: ``(M, 2)`` polyline in pixels, ``M >= 2``.
        half_width_px: half-width in pixels, scalar or ``(M,)``, > 0.
        shape: ``(H, W)`` texel grid.
        allowed: optional ``(H, W)`` bool mask; texels where it is False are dropped.
        max_pairs: work-chunk size (candidate texel-quad pairs per batch).

    Returns:
        :class:`BandCoordinates` (one entry per covered texel, unique texels).
    """
    p = np.asarray(polyline_px, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"polyline must have shape (M, 2), got {p.shape}")
    if len(p) < 2:
        raise ValueError(f"a curve needs at least 2 points, got {len(p)}")
    if not np.all(np.isfinite(p)):
        raise ValueError("polyline contains NaN or infinite values")
    h_img, w_img = int(shape[0]), int(shape[1])
    m = len(p)
    w = _as_widths(half_width_px, m)
    n = polyline_normals(p)
    left = p + w[:, None] * n
    right = p - w[:, None] * n
    e00, e01, e10, e11 = right[:-1], left[:-1], right[1:], left[1:]
    seg_len = np.linalg.norm(np.diff(p, axis=0), axis=1)
    arc = arc_length(p)
    quads = np.nonzero(seg_len > 0)[0]
    corners = np.stack([e00, e01, e10, e11], axis=1)[quads]  # (Q,4,2)
    out: list[tuple[np.ndarray, ...]] = []
    for qi, ys, xs in hull_texels(corners, (h_img, w_img), max_pairs):
        pt = np.stack([xs + 0.5, ys + 0.5], axis=1)
        seg = quads[qi]
        u, vb = _inverse_bilinear(pt, e00[seg], e01[seg], e10[seg], e11[seg])
        eps = 1e-9
        ok = (u >= -eps) & (u <= 1 + eps) & (vb >= -eps) & (vb <= 1 + eps)
        if allowed is not None:
            ok &= np.asarray(allowed, dtype=bool)[ys, xs]
        u = np.clip(u[ok], 0.0, 1.0)
        vv = np.clip(2.0 * vb[ok] - 1.0, -1.0, 1.0)
        seg = seg[ok]
        width = (1 - u) * w[seg] + u * w[seg + 1]
        out.append((ys[ok], xs[ok], seg, u, vv, np.abs(vv) * width))
    if out:
        rows, cols, seg, u, vv, across = (np.concatenate(c) for c in zip(*out, strict=True))
    else:
        rows = cols = seg = np.zeros(0, np.int64)
        u = vv = across = np.zeros(0)
    flat = rows * w_img + cols
    order = np.lexsort((across, flat))
    flat_sorted = flat[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = flat_sorted[1:] != flat_sorted[:-1]
    keep = order[first]
    seg, u = seg[keep], u[keep]
    return BandCoordinates(
        rows=rows[keep].astype(np.int32), cols=cols[keep].astype(np.int32),
        seg=seg.astype(np.int32), u=u, v=vv[keep], t=(seg + u) / (m - 1),
        arc=(1 - u) * arc[seg] + u * arc[seg + 1], across_px=across[keep],
        shape=(h_img, w_img))


# ----------------------------------------------------------------------------------
# macro height
# ----------------------------------------------------------------------------------

@dataclass
class MacroCurve:
    """One curve (or one per-island run of a curve) to bake, in one tile's pixels.

    Attributes:
        polyline_px: ``(M, 2)`` samples in pixels (about one per texel).
        half_width_px: band half-width (``bandSize`` converted to pixels), scalar or
            ``(M,)``, > 0.
        depth: furrow depth at the line, scene units (>= 0).
        heights: bulge height per sample, scene units (>= 0), scalar or ``(n,)``
            indexed through ``sample_index`` (time-varying heights of the dynamic
            model go in per frame, see :class:`BandGeometry`).
        profile: bulge shape name (:data:`PROFILES`).
        sample_index: ``(M,)`` index of each polyline sample in the full curve's
            samples (the array ``heights`` is indexed with); default ``arange(M)``. A
            run of a seam-crossing curve uses this to share the curve's heights.
        taper_start, taper_end: fade the band to 0 at this end (True for real curve
            ends, False where a run is cut at a UV seam).
        taper_px: taper length in pixels at each end (smoothstep over this arc
            length); default: the half-width at that end.
        furrow_width: furrow half-width as a fraction of the band (0, 1].
        allowed: optional ``(H, W)`` bool mask of texels this curve may touch (its UV
            island, so an extended run does not paint over another island).
    """

    polyline_px: np.ndarray
    half_width_px: float | np.ndarray
    depth: float = 0.0
    heights: float | np.ndarray = 0.0
    profile: str = "cosine"
    sample_index: np.ndarray | None = None
    taper_start: bool = True
    taper_end: bool = True
    taper_px: float | None = None
    furrow_width: float = 0.5
    allowed: np.ndarray | None = field(default=None, repr=False)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class BandGeometry:
    """Per-curve band geometry, computed once; per frame only heights change.

    All arrays ``(K,)`` over the texels of the band (unique texels).

    Attributes:
        index: flat texel index ``row * W + col`` (int64).
        lo, hi: indices into the curve's ``heights`` of the two samples bracketing
            the texel (``sample_index[seg]``, ``sample_index[seg + 1]``).
        frac: ``u`` of eq. 4 between them (linear interpolation weight of ``hi``).
        v: across coordinate in [-1, 1].
        bulge_w: ``taper * bulge_profile(profile, v)``.
        furrow: ``taper * depth * furrow_profile(v)`` (scene units, static).
        shape: ``(H, W)``.
        n_heights: length the heights array must have (``max(sample_index) + 1``).
    """

    index: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    frac: np.ndarray
    v: np.ndarray
    bulge_w: np.ndarray
    furrow: np.ndarray
    shape: tuple[int, int]
    n_heights: int
    default_heights: np.ndarray
    #: the profile is negative somewhere (a crease's valley)
    has_valley: bool = False

    @classmethod
    def build(cls, curve: MacroCurve | dict, shape: tuple[int, int]) -> BandGeometry:
        """Rasterise one curve's band (eq. 4) into ``shape`` and precompute its weights."""
        c = curve if isinstance(curve, MacroCurve) else MacroCurve(**curve)
        if c.profile not in PROFILES:
            raise ValueError(f"unknown bulge shape {c.profile!r}; expected one of "
                             f"{', '.join(PROFILES)}")
        if not np.isfinite(c.depth) or c.depth < 0:
            raise ValueError(f"depth must be >= 0, got {c.depth}")
        p = np.asarray(c.polyline_px, dtype=np.float64)
        m = len(p)
        bc = band_coordinates(p, c.half_width_px, shape, allowed=c.allowed)
        w = _as_widths(c.half_width_px, m)
        sidx = np.arange(m) if c.sample_index is None else np.asarray(c.sample_index, np.int64)
        if sidx.shape != (m,):
            raise ValueError(f"sample_index must have shape ({m},), got {sidx.shape}")
        arc = arc_length(p)
        taper = np.ones(len(bc.u))
        if c.taper_start:
            tl = c.taper_px if c.taper_px is not None else w[0]
            taper *= _smoothstep(bc.arc / tl)
        if c.taper_end:
            tl = c.taper_px if c.taper_px is not None else w[-1]
            taper *= _smoothstep((arc[-1] - bc.arc) / tl)
        n_heights = int(sidx.max()) + 1
        heights = np.asarray(c.heights, dtype=np.float64)
        if heights.ndim == 0:
            heights = np.full(n_heights, float(heights))
        return cls(
            index=bc.index,
            lo=sidx[bc.seg], hi=sidx[bc.seg + 1], frac=bc.u.astype(np.float32),
            v=bc.v.astype(np.float32),
            bulge_w=(taper * bulge_profile(c.profile, bc.v)).astype(np.float32),
            furrow=(taper * c.depth * furrow_profile(bc.v, c.furrow_width)).astype(np.float32),
            shape=(int(shape[0]), int(shape[1])), n_heights=n_heights,
            default_heights=_check_heights(heights, n_heights),
            has_valley=c.profile in CREASE_PROFILES)

    def bulge(self, heights: float | np.ndarray | None = None) -> np.ndarray:
        """Bulge value per band texel ``(K,)`` for per-sample ``heights`` (scene units)."""
        h = self.default_heights if heights is None else np.asarray(heights, np.float64)
        if h.ndim == 0:
            return self.bulge_w * np.float32(h)
        h = _check_heights(h, self.n_heights).astype(np.float32)
        return self.bulge_w * ((1 - self.frac) * h[self.lo] + self.frac * h[self.hi])


def _check_heights(h: np.ndarray, n: int) -> np.ndarray:
    if h.ndim != 1 or len(h) < n:
        raise ValueError(f"heights must be a scalar or have at least {n} values (one per "
                         f"polyline sample), got shape {h.shape}")
    if not np.all(np.isfinite(h)) or np.any(h < 0):
        raise ValueError("bulge heights must be finite and >= 0")
    return h


class MacroBands:
    """All curves of one tile: static furrow image once, bulges per frame.

    Per frame only the texels inside some band are touched: :meth:`add_bulge` adds
    the texel-wise max of the curves' bulges into an image that already holds the
    static part (e.g. ``micro + static_height()``), at a cost proportional to the band
    texels, not the image.

    Example::

        bands = MacroBands((512, 512), [MacroCurve(poly, 12.0, depth=0.02, heights=0.05)])
        h0 = bands.height()                    # static heights, (H, W)
        base = micro_h + bands.static_height() # once
        frame = base.copy(); bands.add_bulge(frame, [new_heights])  # per frame
    """

    def __init__(self, shape: tuple[int, int],
                 curves: Iterable[MacroCurve | dict | BandGeometry]) -> None:
        self.shape = (int(shape[0]), int(shape[1]))
        #: one geometry per curve; a :class:`BandGeometry` passed in is used as is
        #: (built by the caller, e.g. to name the curve in an error)
        self.geometries = [c if isinstance(c, BandGeometry) else BandGeometry.build(c, self.shape)
                           for c in curves]
        for g in self.geometries:
            if g.shape != self.shape:
                raise ValueError(f"band geometry of shape {g.shape} in bands of shape "
                                 f"{self.shape}")
        idx = [g.index for g in self.geometries]
        #: sorted flat indices of every texel inside some band
        self.union = np.unique(np.concatenate(idx)) if idx else np.zeros(0, np.int64)
        self._pos = [np.searchsorted(self.union, i) for i in idx]
        furrow = np.zeros(len(self.union), np.float32)
        for g, pos in zip(self.geometries, self._pos, strict=True):
            furrow[pos] = np.maximum(furrow[pos], g.furrow)
        #: max furrow depth per union texel (static)
        self.furrow_union = furrow

    def _check(self, heights: Sequence[float | np.ndarray | None] | None) -> None:
        if heights is not None and len(heights) != len(self.geometries):
            raise ValueError(f"need one heights entry per curve ({len(self.geometries)}), "
                             f"got {len(heights)}")

    def bulge_union(self, heights: Sequence[float | np.ndarray | None] | None = None
                    ) -> np.ndarray:
        """Texel-wise max of the curves' bulges on :attr:`union` texels ``(U,)`` float32.

        A crease (:func:`crease_profile`) is negative at its valley: the positive parts
        combine by max and the valleys by the max of their depths, subtracted (like the
        furrows), so crossing creases never add up and a valley is never lost under
        another curve's zero."""
        self._check(heights)
        out = np.zeros(len(self.union), np.float32)
        valley = None
        for k, (g, pos) in enumerate(zip(self.geometries, self._pos, strict=True)):
            vals = g.bulge(None if heights is None else heights[k])
            if g.has_valley:
                if valley is None:
                    valley = np.zeros(len(self.union), np.float32)
                valley[pos] = np.maximum(valley[pos], -vals)
            out[pos] = np.maximum(out[pos], vals)
        if valley is not None:
            out -= valley
        return out

    def bulge(self, heights: Sequence[float | np.ndarray | None] | None = None) -> np.ndarray:
        """Texel-wise max of the curves' bulges, flat ``(H*W,)`` float32."""
        out = np.zeros(self.shape[0] * self.shape[1], np.float32)
        out[self.union] = self.bulge_union(heights)
        return out

    @property
    def furrow(self) -> np.ndarray:
        """Max furrow depth per texel, flat ``(H*W,)`` float32 (static)."""
        out = np.zeros(self.shape[0] * self.shape[1], np.float32)
        out[self.union] = self.furrow_union
        return out

    def static_height(self) -> np.ndarray:
        """The frame-independent part ``-max furrow`` as ``(H, W)`` float32."""
        return (-self.furrow).reshape(self.shape)

    def add_bulge(self, image: np.ndarray,
                  heights: Sequence[float | np.ndarray | None] | None = None) -> np.ndarray:
        """Add the bulges (max over curves) into ``image`` ``(H, W)`` in place; returns it."""
        if image.shape[:2] != self.shape:
            raise ValueError(f"image shape {image.shape[:2]} does not match {self.shape}")
        flat = image.reshape(-1)
        flat[self.union] += self.bulge_union(heights)
        return image

    def height(self, heights: Sequence[float | np.ndarray | None] | None = None) -> np.ndarray:
        """Macro height ``(H, W)`` float32 = max of bulges - max of furrow depths."""
        out = np.zeros(self.shape[0] * self.shape[1], np.float32)
        out[self.union] = self.bulge_union(heights) - self.furrow_union
        return out.reshape(self.shape)

    @property
    def mask(self) -> np.ndarray:
        """``(H, W)`` bool: texels inside any band."""
        m = np.zeros(self.shape[0] * self.shape[1], bool)
        m[self.union] = True
        return m.reshape(self.shape)


def macro_height(shape: tuple[int, int], curves: Iterable[MacroCurve | dict],
                 heights: Sequence[float | np.ndarray | None] | None = None) -> np.ndarray:
    """Macro furrows and bulge bands of all curves (paper 3.1.2, eq. 4) ``(H, W)`` float32.

    ``macro = max_c(bulge_c) - max_c(furrow_c)`` with, per curve,
    ``bulge_c = taper * height(u) * bulge_profile(v)`` and
    ``furrow_c = taper * depth * furrow_profile(v)`` (module docstring). Exactly 0
    outside every band. For per-frame work build :class:`MacroBands` once instead.

    Args:
        shape: ``(H, W)``.
        curves: :class:`MacroCurve` objects or dicts of their fields.
        heights: optional per-curve heights overriding ``MacroCurve.heights``.
    """
    return MacroBands(shape, curves).height(heights)
