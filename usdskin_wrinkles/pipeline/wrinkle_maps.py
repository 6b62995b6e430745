"""Artist wrinkle maps (issue 14, item 5): ``skinWrinkles:curve:<name>:wrinkleMap``.

A studio that sculpts wrinkle maps per expression (as MetaHuman does) sets a height
map on the curve. Instead of the curve's procedural bulge, the bake then adds, at
every texel of the curve's band,

    h = Σ_c a_c · w_c · m_c / max(1, Σ_c w_c)

over the curves with maps that cover the texel, where ``a_c`` is the curve's
activation at the frame (``pipeline.masks``: the frame's own drive over the curve's
``fullDrive``, 0 at rest, 1 at the reference pose),
``m_c`` the map sampled bilinearly at the texel centre, and ``w_c`` the flat-topped
band weight (1 for ``|v| ≤ 0.75``, a half cosine to 0 at the band's edge ``|v| = 1``,
``v`` the across coordinate of eq. 4). Inside one band the height is exactly
``a · m``; where bands overlap the normalised weights blend the maps continuously
(no seam); outside every band nothing is added.

Map units: float images (EXR, float TIFF) hold scene units; 8/16-bit images hold
``[0, 1]`` × the curve's ``bulgeHeight``. The map covers the mesh's UV tile (for a
UDIM mesh, every tile samples it in its own ``[0, 1]²``). The per-frame sum is
:func:`.compose.apply_maps`. numpy + OpenImageIO only.
"""

from __future__ import annotations

import numpy as np

__all__ = ["band_weight", "load_map", "sample_map", "attach"]

FLAT = 0.75  # |v| up to which the weight is 1


def band_weight(v: np.ndarray) -> np.ndarray:
    """Flat-topped weight ``(K,)`` float32 of the across coordinate ``v``."""
    a = np.abs(np.asarray(v, np.float32))
    x = np.clip((a - FLAT) / (1.0 - FLAT), 0.0, 1.0)
    return (0.5 * (1.0 + np.cos(np.pi * x))).astype(np.float32)


def load_map(path: str, bulge_height: float) -> np.ndarray:
    """The map ``(H, W)`` float32 in scene units (the first channel)."""
    import OpenImageIO as oiio

    from usdskin_wrinkles.core.errors import WrinkleError

    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise WrinkleError(f"cannot read wrinkle map: {buf.geterror()}", attr=str(path))
    fmt = str(buf.spec().format)
    px = buf.get_pixels(oiio.FLOAT)[..., 0].astype(np.float32)
    if fmt not in ("float", "half", "double"):
        px *= np.float32(bulge_height)
    return px


def sample_map(img: np.ndarray, index: np.ndarray, res: int) -> np.ndarray:
    """Bilinear samples ``(K,)`` of ``img`` ``(H, W)`` at the centres of the flat texel
    indices ``index`` of a ``res``² tile (row 0 is t = 1 in both)."""
    h, w = img.shape
    rows, cols = index // res, index % res
    x = (cols + 0.5) / res * w - 0.5
    y = (rows + 0.5) / res * h - 0.5
    x0 = np.clip(np.floor(x).astype(np.int64), 0, w - 1)
    y0 = np.clip(np.floor(y).astype(np.int64), 0, h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx = np.clip(x - x0, 0.0, 1.0).astype(np.float32)
    fy = np.clip(y - y0, 0.0, 1.0).astype(np.float32)
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return (top * (1 - fy) + bot * fy).astype(np.float32)


def attach(plan, curve_maps: dict[int, np.ndarray]) -> None:
    """Store, in every tile of ``plan``, the map terms of the curves with maps:
    ``tp.maps`` = ``[(geometry index, curve index, texel index (K,), weight (K,),
    map values (K,))]``. ``curve_maps``: ``{curve index: map (H, W)}``."""
    for tp in plan.tiles:
        terms = []
        for gi, (geom, ci) in enumerate(zip(tp.bands.geometries, tp.band_curves,
                                            strict=True)):
            if ci in curve_maps and geom.index.size:
                terms.append((gi, ci, geom.index, band_weight(geom.v),
                              sample_map(curve_maps[ci], geom.index, tp.res)))
        tp.maps = terms
    if any(plan.curves[ci].kind != "expressive" for ci in curve_maps):
        # static curves' normals live in the base normal map (the per-frame window
        # covers expressive bands only): recompute it with their maps
        from usdskin_wrinkles.core.shading import height_to_normal
        from usdskin_wrinkles.pipeline.compose import compose_height

        static_h = [c.static_heights for c in plan.curves]
        for tp in plan.tiles:
            height = compose_height(tp, static_h)
            n = height_to_normal(height, tp.texel_size)
            tp.base_normal = n.reshape(-1, 3)[tp.pad_src].reshape(tp.res, tp.res, 3)
