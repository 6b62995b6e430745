"""Texture image files (OpenImageIO, imported lazily when a file is written or read):
height maps, normal maps and previews, written atomically without a timestamp.

Encodings (docs/architecture.md, DESIGN §6): EXR heights are float32 scene units,
EXR normal maps half float in [-1, 1] or (``unsigned``, the processor's default)
``n·0.5 + 0.5``; PNG/TIFF heights are 16-bit ``h / A`` (or
``(h + A) / 2A`` when signed), PNG/TIFF normal maps hold ``n·0.5 + 0.5``. Every write
goes to a temporary file in the destination folder and is moved into place with
``os.replace`` (:mod:`usdskin_wrinkles.core.atomic`).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.atomic import atomic_path
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.signals import signals_deferred

__all__ = ["check_writable", "write_height", "write_normal", "write_preview", "write_mask",
           "read_image", "read_metadata"]

log = logging.getLogger("usdskin_wrinkles.core.imagefiles")

_FLOAT_EXT = {".exr", ".tx"}
_INT_EXT = {".png", ".tif", ".tiff"}


def check_writable(path: str | os.PathLike) -> None:
    """Raise :class:`WrinkleError` unless ``path`` has a known extension and its folder
    exists and is writable (checked before any work)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in _FLOAT_EXT | _INT_EXT:
        raise WrinkleError(f"unsupported texture format {ext or '(none)'!r}; use .exr, "
                           ".tx, .png or .tif", attr=str(p))
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise WrinkleError(f"folder {folder} does not exist", attr=str(p))
    if not os.access(folder, os.W_OK):
        raise WrinkleError(f"folder {folder} is not writable", attr=str(p))


#: ``colorspace`` values of :func:`_write`: "raw" data textures (height and normal maps)
#: or "srgb" previews (OpenImageIO's own default for 8-bit files).
COLOR_SPACES = ("raw", "srgb")


def _spec(px: np.ndarray, fmt: str, compression: str | None, colorspace: str):
    """The OpenImageIO spec of a texture: no timestamp, the compression and the
    colour-space metadata (``oiio:ColorSpace`` "Raw" for data: OpenEXR then stores
    ``colorInteropID "data"``, PNG drops its sRGB/gAMA/cHRM chunks; plus a
    ``ColorSpace raw`` text attribute that every format keeps)."""
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(px.shape[1], px.shape[0], px.shape[2], fmt)
    if px.shape[2] == 1:
        spec.channelnames = ("Y",)
    elif px.shape[2] == 4:
        spec.channelnames = ("R", "G", "B", "A")
        # the mask channels are independent data: never (un)premultiplied by "alpha"
        spec.alpha_channel = -1
        spec.attribute("oiio:UnassociatedAlpha", 1)
    spec.attribute("DateTime", "")  # no timestamp: equal pixels, equal bytes
    if compression:
        spec.attribute("compression", compression)
    if colorspace == "raw":
        spec.attribute("oiio:ColorSpace", "Raw")
        spec.attribute("ColorSpace", "raw")
    return spec


def _write(path: str | os.PathLike, pixels: np.ndarray, fmt: str,
           compression: str | None = None, colorspace: str = "raw",
           mipmap: bool = False) -> None:
    """Atomic OpenImageIO write of ``pixels`` ``(H, W[, C])`` in ``fmt`` ('half',
    'float', 'uint8', 'uint16').

    No ``DateTime`` is stamped (OpenImageIO's EXR writer adds the current time by
    default), so identical pixels give identical bytes: ``process --jobs N`` and farm
    merges rely on it. The file gets ``0o666 & ~umask`` (:mod:`.atomic`).
    ``colorspace``: "raw" (data) or "srgb" (previews: no tag, OIIO's default).
    ``mipmap``: a tiled, mipmapped OpenEXR written by ``ImageBufAlgo.make_texture``
    (as ``maketx`` does; ``.tx`` files are OpenEXR too).
    """
    import OpenImageIO as oiio

    if colorspace not in COLOR_SPACES:
        raise ValueError(f"colorspace must be one of {COLOR_SPACES}, got {colorspace!r}")
    p = Path(path)
    check_writable(p)
    px = np.ascontiguousarray(pixels)
    if px.ndim == 2:  # OIIO's binding wants (H, W, C)
        px = px.reshape(px.shape[0], px.shape[1], 1)
    nch = px.shape[2]
    spec = _spec(px, fmt, compression, colorspace)
    with atomic_path(p) as tmp:
        if mipmap:
            _make_texture(tmp, px, spec, p)
        else:
            out = oiio.ImageOutput.create(tmp)
            if out is None:
                raise WrinkleError(f"cannot write: {oiio.geterror()}", attr=str(p))
            # open, write and close as one step: an interruption between them makes the
            # codec print to stderr (libpng: "No IDATs written into file"); the temporary
            # file is removed by atomic_path either way
            with signals_deferred():
                try:
                    if not out.open(tmp, spec):
                        raise WrinkleError(f"cannot write: {out.geterror()}", attr=str(p))
                    if not out.write_image(px):
                        raise WrinkleError(f"cannot write: {out.geterror()}", attr=str(p))
                finally:
                    out.close()
    log.debug("wrote %s (%dx%d, %d channel(s), %s%s)", p, px.shape[1], px.shape[0], nch, fmt,
              ", mipmapped" if mipmap else "")


def _make_texture(tmp: str, px: np.ndarray, spec, dest: Path) -> None:
    """Tiled (64²), mipmapped OpenEXR of ``px`` at ``tmp`` through
    ``ImageBufAlgo.make_texture`` (box filter, no timestamp, the spec's metadata)."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), px)
    config = oiio.ImageSpec(spec)
    config.tile_width = config.tile_height = 64
    config.attribute("maketx:fileformatname", "openexr")
    config.attribute("maketx:filtername", "box")
    config.attribute("maketx:updatemode", 0)
    config.attribute("DateTime", "")
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, tmp, config):
        raise WrinkleError(f"cannot write: {oiio.geterror()}", attr=str(dest))


def write_height(path: str | os.PathLike, height: np.ndarray,
                 height_range: float | None = None, compression: str | None = None,
                 signed: bool = False, mipmap: bool = False) -> None:
    """Write a height map ``(H, W)`` (scene units).

    EXR: float32, the heights themselves. PNG/TIFF: 16-bit, ``height / A`` clipped to
    [0, 1], or with ``signed`` (heights in [-A, A], e.g. furrows below a bulge)
    ``(height + A) / 2A``, where ``A = height_range`` (default: the largest ``|h|``).
    A material undoes it with ``scale = A`` (``2A`` when signed) and ``bias = 0``
    (``-A``). ``mipmap``: tiled, mipmapped EXR (:func:`_make_texture`). Tagged raw.
    """
    h = np.asarray(height, dtype=np.float32)
    if h.ndim != 2:
        raise ValueError(f"height must be (H, W), got shape {h.shape}")
    ext = Path(path).suffix.lower()
    if ext in _FLOAT_EXT:
        _write(path, h, "float", compression, mipmap=mipmap)
        return
    rng = float(height_range) if height_range else float(max(np.abs(h).max(), 1e-30))
    if not (rng > 0 and np.isfinite(rng)):
        raise ValueError(f"height_range must be finite and > 0, got {height_range!r}")
    if signed:
        q = (h + np.float32(rng)) * np.float32(65535.0 / (2.0 * rng))
    else:
        q = h * np.float32(65535.0 / rng)
    q += np.float32(0.5)
    np.clip(q, 0, 65535, out=q)
    _write(path, q.astype(np.uint16), "uint16", compression)


def write_normal(path: str | os.PathLike, normal: np.ndarray, bits: int = 8,
                 compression: str | None = None, green: float = 1.0,
                 mipmap: bool = False, unsigned: bool = False) -> None:
    """Write a normal map ``(H, W, 3)`` in [-1, 1]: half-float EXR holding the normal
    itself in [-1, 1] (``unsigned``: ``n·0.5 + 0.5`` in [0, 1], decoded by scale 2 and
    bias −1), or ``bits``-bit (8 or 16) PNG/TIFF holding ``n·0.5 + 0.5``. ``green`` −1
    stores the DirectX convention (the Y component negated). Tagged raw."""
    n = np.asarray(normal, dtype=np.float32)
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normal must be (H, W, 3), got shape {n.shape}")
    if green not in (1.0, -1.0):
        raise ValueError(f"green must be 1 or -1, got {green!r}")
    if green < 0:
        n = n * np.array([1.0, -1.0, 1.0], np.float32)
    ext = Path(path).suffix.lower()
    if ext in _FLOAT_EXT:
        if unsigned:
            n = n * np.float32(0.5)
            n += np.float32(0.5)
        _write(path, n, "half", compression, mipmap=mipmap)
        return
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, got {bits}")
    top = 255.0 if bits == 8 else 65535.0
    q = n * np.float32(0.5 * top)
    q += np.float32(0.5 * top + 0.5)
    np.clip(q, 0, top, out=q)
    _write(path, q.astype(np.uint8 if bits == 8 else np.uint16),
           "uint8" if bits == 8 else "uint16", compression)


def write_preview(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an 8-bit preview ``(H, W)`` or ``(H, W, 3)`` (uint8, or float in [0, 1])."""
    img = np.asarray(image)
    if img.ndim not in (2, 3):
        raise ValueError(f"image must be (H, W) or (H, W, C), got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(img.astype(np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    _write(path, img, "uint8", colorspace="srgb")


def write_mask(path: str | os.PathLike, mask: np.ndarray, compression: str | None = None,
               bits: int = 8) -> None:
    """Write an RGBA (or RGB) mask ``(H, W, 4|3)`` in [0, 1] (engine wrinkle masks):
    half EXR, or ``bits``-bit PNG (``round(m · top)``). Tagged raw; no channel is
    treated as alpha."""
    m = np.asarray(mask, dtype=np.float32)
    if m.ndim != 3 or m.shape[2] not in (3, 4):
        raise ValueError(f"mask must be (H, W, 4) or (H, W, 3), got shape {m.shape}")
    ext = Path(path).suffix.lower()
    if ext in _FLOAT_EXT:
        _write(path, m, "half", compression)
        return
    top = 255.0 if bits == 8 else 65535.0
    q = np.clip(m * np.float32(top) + np.float32(0.5), 0, top)
    _write(path, q.astype(np.uint8 if bits == 8 else np.uint16),
           "uint8" if bits == 8 else "uint16", compression)


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read a texture as float32 ``(H, W)`` or ``(H, W, C)`` (integer formats → [0, 1])."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise WrinkleError(f"cannot read: {buf.geterror()}", attr=str(path))
    px = buf.get_pixels(oiio.FLOAT)
    return px[..., 0] if px.shape[2] == 1 else px


def read_metadata(path: str | os.PathLike) -> dict:
    """What a texture file says about itself: ``{"colorspace", "ColorSpace", "mip_levels",
    "tile_width", "tile_height", "format", "channels"}`` (OpenImageIO)."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise WrinkleError(f"cannot read: {oiio.geterror()}", attr=str(path))
    try:
        spec = inp.spec()
        levels = 1
        while inp.seek_subimage(0, levels):
            levels += 1
        return {"colorspace": spec.get_string_attribute("oiio:ColorSpace"),
                "ColorSpace": spec.get_string_attribute("ColorSpace"),
                "interop": spec.get_string_attribute("colorInteropID"),
                "mip_levels": levels, "tile_width": spec.tile_width,
                "tile_height": spec.tile_height, "format": str(spec.format),
                "channels": spec.nchannels}
    finally:
        inp.close()
