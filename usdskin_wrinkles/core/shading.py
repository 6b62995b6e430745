"""Height → tangent-space normal and bump-shaded previews (pure numpy).

Conventions (docs/architecture.md, DESIGN §6): images are ``[row, col]`` with row 0 at
``t = 1``; normal maps are tangent space with +X = +s and +Y = +t (OpenGL, green up):
``n = normalize(-∂h/∂s, -∂h/∂t, 1)`` with ``∂/∂t = -∂/∂y`` and slopes in scene units
(height units per world unit, from the per-texel world size). The processor's EXR normal maps
are half float ``n·0.5 + 0.5`` in [0, 1] by default (``--normal-encoding signed``: [-1, 1],
``core.texformat``); PNG normal maps hold ``n·0.5 + 0.5`` (written by
:mod:`usdskin_wrinkles.core.imagefiles`; padding in :mod:`usdskin_wrinkles.core.raster`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["height_gradient", "height_to_normal", "shade_preview"]


def _texel_size(texel_size, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(size_s, size_t)`` each a float32 scalar array or ``(H, W)`` array."""
    ts = np.asarray(texel_size, dtype=np.float32)
    if ts.ndim == 0:
        ss = tt = ts
    elif ts.shape == (2,):
        ss, tt = ts[0], ts[1]
    elif ts.shape == (*shape, 2):
        ss, tt = ts[..., 0], ts[..., 1]
    else:
        raise ValueError(f"texel_size must be a scalar, (2,) or {(*shape, 2)}, got shape "
                         f"{ts.shape}")
    if not (np.all(np.isfinite(ss)) and np.all(np.isfinite(tt))
            and np.all(ss > 0) and np.all(tt > 0)):
        raise ValueError("texel_size must be finite and > 0 everywhere")
    return ss, tt


def height_gradient(height: np.ndarray, wrap: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Central differences ``(∂h/∂x, ∂h/∂y)`` per texel, ``(H, W)`` float32 each, in
    height units per texel (x = column, y = row, down). One-sided at the border unless
    ``wrap`` (periodic texture)."""
    h = np.asarray(height, dtype=np.float32)
    if h.ndim != 2:
        raise ValueError(f"height must be (H, W), got shape {h.shape}")
    gx = np.empty_like(h)
    gy = np.empty_like(h)
    if h.shape[1] > 1:
        np.subtract(h[:, 2:], h[:, :-2], out=gx[:, 1:-1])
        gx[:, 1:-1] *= np.float32(0.5)
        if wrap:
            gx[:, 0] = (h[:, 1] - h[:, -1]) * np.float32(0.5)
            gx[:, -1] = (h[:, 0] - h[:, -2]) * np.float32(0.5)
        else:
            gx[:, 0] = h[:, 1] - h[:, 0]
            gx[:, -1] = h[:, -1] - h[:, -2]
    else:
        gx[:] = 0
    if h.shape[0] > 1:
        np.subtract(h[2:], h[:-2], out=gy[1:-1])
        gy[1:-1] *= np.float32(0.5)
        if wrap:
            gy[0] = (h[1] - h[-1]) * np.float32(0.5)
            gy[-1] = (h[0] - h[-2]) * np.float32(0.5)
        else:
            gy[0] = h[1] - h[0]
            gy[-1] = h[-1] - h[-2]
    else:
        gy[:] = 0
    return gx, gy


def height_to_normal(height: np.ndarray, texel_size=1.0, wrap: bool = False) -> np.ndarray:
    """Tangent-space normal map ``(H, W, 3)`` float32 of ``height`` ``(H, W)``.

    ``texel_size``: scene units per texel, a scalar, ``(size_s, size_t)`` or a per-texel
    ``(H, W, 2)`` array. ``n = normalize(-∂h/∂s, -∂h/∂t, 1)`` with ``∂h/∂t = -∂h/∂y``
    (row 0 is t = 1), so a height rising toward +s tilts the normal toward -X and one
    rising toward +t (up the image) tilts it toward -Y.
    """
    h = np.asarray(height, dtype=np.float32)
    gx, gy = height_gradient(h, wrap)
    ss, tt = _texel_size(texel_size, h.shape)
    out = np.empty((*h.shape, 3), dtype=np.float32)
    # -dh/ds = -gx/ss ; -dh/dt = +gy/tt
    nx = np.divide(gx, ss, out=gx)
    np.negative(nx, out=nx)
    ny = np.divide(gy, tt, out=gy)
    inv = nx * nx
    inv += ny * ny
    inv += np.float32(1.0)
    np.sqrt(inv, out=inv)
    np.divide(np.float32(1.0), inv, out=inv)
    np.multiply(nx, inv, out=out[..., 0])
    np.multiply(ny, inv, out=out[..., 1])
    out[..., 2] = inv
    return out


def shade_preview(height: np.ndarray, texel_size=1.0, light=(-1.0, 1.0, 1.0),
                  ambient: float = 0.15, wrap: bool = False) -> np.ndarray:
    """Lambert-lit bump preview ``(H, W)`` uint8 of ``height`` (paper Figs. 4-6).

    ``light``: direction toward the light in tangent space (+X = +s, +Y = +t, +Z out of
    the surface); the default lights from the upper left. ``ambient`` in [0, 1).
    """
    n = height_to_normal(height, texel_size, wrap)
    ld = np.asarray(light, dtype=np.float32)
    if ld.shape != (3,) or not np.all(np.isfinite(ld)) or np.linalg.norm(ld) == 0:
        raise ValueError(f"light must be a non-zero 3-vector, got {light!r}")
    ld = ld / np.linalg.norm(ld)
    lam = n @ ld
    np.maximum(lam, 0.0, out=lam)
    shade = np.float32(ambient) + np.float32(1.0 - ambient) * lam
    return np.clip(shade * 255.0 + 0.5, 0, 255).astype(np.uint8)
