"""Reproduce the paper's macro-structure figures 7, 9 and 10 as small PNGs.

- ``fig7_constrained_triangulation.png``: the two-level micro furrow triangulation
  with macro lines as constrained edges (paper Fig. 7);
- ``fig9_bulge_shapes.png``: the five bulge shape functions across a band, each as
  a profile plot and a shaded band (paper Fig. 9);
- ``fig10_macro_micro.png``: shaded macro + micro height with four bulge shapes
  (paper Fig. 10).

Usage::

    python examples/macro_figures.py [OUT_DIR]     # default docs/images

Pure numpy: lines are drawn by splatting dense samples, shading is Lambert with the
architecture's normal convention (``textures.shade_preview`` when available).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from usdskin_wrinkles.core import macro as M
from usdskin_wrinkles.core import micro

REPO = Path(__file__).resolve().parent.parent
BG = np.array([1.0, 1.0, 1.0])


# ------------------------------------------------------------------ tiny raster kit

def _write_png(path: Path, img: np.ndarray, quantize: int | None = None) -> None:
    """Write an 8-bit PNG atomically (OpenImageIO)."""
    import OpenImageIO as oiio

    levels = 255.0 if quantize is None else float(quantize)
    q = np.round(np.clip(img, 0, 1) * levels) / levels  # fewer levels: smaller PNGs
    a = np.ascontiguousarray(np.clip(q * 255.0 + 0.5, 0, 255).astype(np.uint8))
    if a.ndim == 2:
        a = a[..., None]
    h, w, c = a.shape
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        out = oiio.ImageOutput.create(tmp)
        spec = oiio.ImageSpec(w, h, c, oiio.UINT8)
        spec.attribute("png:compressionLevel", 9)
        if not out.open(tmp, spec) or not out.write_image(a):
            raise RuntimeError(f"cannot write {path}: {oiio.geterror()}")
        out.close()
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _coverage(shape: tuple[int, int], segments: np.ndarray, width: float = 1.0) -> np.ndarray:
    """Anti-aliased coverage ``(H, W)`` in [0, 1] of line segments ``(S, 2, 2)`` (pixels)."""
    h, w = shape
    seg = np.asarray(segments, float).reshape(-1, 2, 2)
    ln = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    n = np.maximum(2, np.ceil(ln * 3).astype(int))
    si = np.repeat(np.arange(len(seg)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n)
    p = seg[si, 0] + t[:, None] * (seg[si, 1] - seg[si, 0])
    wgt = np.repeat(ln / n, n)  # so coverage ~ length per pixel
    x, y = p[:, 0] - 0.5, p[:, 1] - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    acc = np.zeros((h + 2, w + 2))
    for dx, dy, ww in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                       (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = np.clip(x0 + dx + 1, 0, w + 1), np.clip(y0 + dy + 1, 0, h + 1)
        np.add.at(acc, (yi, xi), ww * wgt)
    acc = acc[1:-1, 1:-1]
    if width > 1:
        acc = gaussian_filter(acc, (width - 1) / 2.0) * width
    return np.clip(acc, 0, 1)


def _over(img: np.ndarray, cov: np.ndarray, color) -> np.ndarray:
    return img * (1 - cov[..., None]) + np.asarray(color, float) * cov[..., None]


def _polyline_segments(poly: np.ndarray) -> np.ndarray:
    return np.stack([poly[:-1], poly[1:]], axis=1)


def _text(img: np.ndarray, x: int, y: int, s: str, size: int = 16, color=(0, 0, 0)) -> None:
    """Draw text in place (OpenImageIO's bundled font); silently skipped if unavailable."""
    try:
        import OpenImageIO as oiio

        h, w = img.shape[:2]
        buf = oiio.ImageBuf(oiio.ImageSpec(w, h, 1, oiio.FLOAT))
        oiio.ImageBufAlgo.render_text(buf, x, y, s, size, "", (1.0,))
        a = np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(h, w)
        img[:] = _over(img, np.clip(a, 0, 1), color)
    except Exception:  # noqa: BLE001  (labels are decoration)
        pass


def shade(height: np.ndarray, texel_size: float, light=(-0.5, 0.6, 0.62)) -> np.ndarray:
    """Lambert preview ``(H, W)`` in [0, 1] of a height field (scene units per texel).

    Uses ``textures.shade_preview`` when the module exists; otherwise the same
    convention: ``n = normalize(-dh/ds, -dh/dt, 1)``, ``dt = -dy``.
    """
    try:
        from usdskin_wrinkles.core import shading as textures

        return textures.shade_preview(height, texel_size).astype(np.float64) / 255.0
    except (ImportError, AttributeError, TypeError):
        pass
    gy, gx = np.gradient(height.astype(np.float64), texel_size)
    n = np.stack([-gx, gy, np.ones_like(gx)], -1)  # dh/dt = -dh/dy
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    lt = np.asarray(light, float)
    lt /= np.linalg.norm(lt)
    return np.clip(0.15 + 0.85 * (n @ lt), 0, 1)


# -------------------------------------------------------------------------- figures

def figure7(path: Path) -> Path:
    """Micro triangulation (2 levels) with four macro lines as constrained edges."""
    size = 256
    scale = 2  # drawn at 512 x 512
    lines = [
        M.fit_curve(np.array([[8, 70], [90, 40], [170, 80], [248, 52.0]]), "interpolate", 3,
                    spacing=16.0),
        M.fit_curve(np.array([[8, 150], [100, 118], [180, 160], [248, 130.0]]), "interpolate",
                    3, spacing=16.0),
        M.fit_curve(np.array([[60, 248], [90, 170], [150, 120], [200, 8.0]]), "approximate",
                    3, spacing=16.0),
        M.sample_polyline(np.array([[20, 230], [240, 200.0]]), 16.0),
    ]
    params = micro.MicroParams(levels=2, cell_size=28.0, level_ratio=0.5, min_angle=22.0,
                               seed=5)
    tris = micro.furrow_triangulations((size, size), params, constraints=lines)
    shape = (size * scale, size * scale)
    img = np.ones(shape + (3,)) * BG
    for tri, col, wd in ((tris[1], (0.72, 0.74, 0.8), 1.0), (tris[0], (0.25, 0.3, 0.45), 1.6)):
        e = tri.edges()
        img = _over(img, _coverage(shape, tri.points[e] * scale, wd), col)
    for line in lines:
        img = _over(img, _coverage(shape, _polyline_segments(line) * scale, 3.0),
                    (0.85, 0.1, 0.1))
    _write_png(path, img, quantize=24)
    return path


def _profile_plot(name: str, w: int, h: int, height: float = 1.0,
                  depth: float = 0.45) -> np.ndarray:
    img = np.ones((h, w, 3)) * BG
    v = np.linspace(-1.25, 1.25, 600)
    prof = height * M.bulge_profile(name, v) - depth * M.furrow_profile(v)
    lo, hi = -depth - 0.1, height + 0.15
    x = (v + 1.25) / 2.5 * (w - 16) + 8
    y = (hi - prof) / (hi - lo) * (h - 12) + 6
    y0 = (hi - 0.0) / (hi - lo) * (h - 12) + 6
    axis = np.array([[[8, y0], [w - 8, y0]]])
    img = _over(img, _coverage((h, w), axis, 1.0), (0.6, 0.6, 0.6))
    for vb in (-1.0, -0.5, 0.0, 0.5, 1.0):
        xb = (vb + 1.25) / 2.5 * (w - 16) + 8
        img = _over(img, _coverage((h, w), np.array([[[xb, 6], [xb, h - 6]]]), 1.0) * 0.35,
                    (0.4, 0.4, 0.7))
    img = _over(img, _coverage((h, w), _polyline_segments(np.c_[x, y]), 2.2), (0.1, 0.2, 0.6))
    return img


def figure9(path: Path) -> Path:
    """Five bulge shapes: profile across the band and a shaded wavy band."""
    row_h, w = 100, 512
    shapes = [p for p in M.PROFILES if p not in M.CREASE_PROFILES]  # the paper's five
    img = np.ones((row_h * len(shapes), w, 3)) * BG
    band_shape = (row_h, 256)
    wave = M.sample_polyline(np.c_[np.linspace(6, 250, 200),
                                   50 + 10 * np.sin(np.linspace(0, 2 * np.pi, 200))])
    for k, name in enumerate(shapes):
        r0 = k * row_h
        img[r0:r0 + row_h, :256] = _profile_plot(name, 256, row_h)
        hgt = M.macro_height(band_shape, [M.MacroCurve(wave, 30.0, depth=0.45, heights=1.0,
                                                       profile=name)])
        sh = shade(hgt, texel_size=0.25)
        img[r0:r0 + row_h, 256:] = sh[..., None]
        _text(img, 10, r0 + 20, name, 16, (0.05, 0.05, 0.05))
        img[r0, :] = 0.8
    _write_png(path, img)
    return path


def figure10(path: Path) -> Path:
    """Macro + micro shaded, 2 x 2 panels: cosine, gaussian, parabolic, box bulges."""
    size = 256
    img = np.zeros((2 * size, 2 * size))
    params = micro.MicroParams(levels=2, cell_size=22.0, ridge_height=0.35, exponent=0.6,
                               alpha=0.5, min_angle=22.0, seed=2)
    ys = (70.0, 130.0, 190.0)
    lines = []
    for j, y0 in enumerate(ys):
        x = np.linspace(4, 252, 9)
        y = y0 + 8 * np.sin(x / 40.0 + j)
        lines.append(M.add_deviation(M.fit_curve(np.c_[x, y], "interpolate", 3, spacing=1.0),
                                     2.0, seed=j))
    constraints = [M.sample_polyline(line, 8.0) for line in lines]
    micro_h = micro.micro_height((size, size), params, constraints=constraints)
    for k, name in enumerate(("cosine", "gaussian", "parabolic", "box")):
        macro_h = M.macro_height((size, size), [
            M.MacroCurve(line, 24.0, depth=1.2, heights=1.6, profile=name) for line in lines])
        sh = shade(micro_h + macro_h, texel_size=0.6)
        r, c = divmod(k, 2)
        img[r * size:(r + 1) * size, c * size:(c + 1) * size] = sh
    rgb = np.repeat(img[..., None], 3, axis=2) * np.array([0.98, 0.84, 0.76])
    for k, name in enumerate(("cosine", "gaussian", "parabolic", "box")):
        r, c = divmod(k, 2)
        _text(rgb, c * size + 8, r * size + 20, name, 16, (0.05, 0.05, 0.05))
    rgb[size - 1:size + 1, :] = 1.0
    rgb[:, size - 1:size + 1] = 1.0
    _write_png(path, rgb, quantize=64)
    return path


def build(out_dir: str | Path | None = None) -> list[Path]:
    """Write the three figures into ``out_dir`` (default ``docs/images``)."""
    out = Path(out_dir) if out_dir is not None else REPO / "docs" / "images"
    return [figure7(out / "fig7_constrained_triangulation.png"),
            figure9(out / "fig9_bulge_shapes.png"),
            figure10(out / "fig10_macro_micro.png")]


if __name__ == "__main__":  # pragma: no cover
    for p in build(sys.argv[1] if len(sys.argv) > 1 else None):
        print(p, p.stat().st_size, "bytes")
