"""Pass 2 of the processor: one frame's textures of a mesh (paper eq. 4, DESIGN §6).

For every tile of a static plan (:mod:`.compose`, built by :mod:`.plan`): the
frame's height and normal (:func:`.compose.compose_height`, the expressive bands'
window of normals), padding by the plan's nearest-texel index, atomic writes
through :mod:`usdskin_wrinkles.core.shading` (no timestamp, so a frame's bytes depend
only on the plan and its heights). File names come from
:meth:`.compose.MeshPlan.texture`. Pure numpy + OpenImageIO: no USD, so texture
workers (:mod:`.workers`) never need pxr.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.imagefiles import write_height, write_mask, write_normal
from usdskin_wrinkles.core.texformat import TextureFormat
from usdskin_wrinkles.pipeline.compose import (
    MeshPlan,
    compose_dynamic,
    compose_height,
    mask_kind,
    window_normals,
)
from usdskin_wrinkles.pipeline.masks import tile_masks

__all__ = ["bake_frame", "write_texture"]


def write_texture(path: Path, img: np.ndarray, kind: str, fmt, png_range: float) -> None:
    """Atomic write of a height ``(H, W)`` or normal ``(H, W, 3)`` image.

    ``fmt``: a :class:`~usdskin_wrinkles.core.texformat.TextureFormat` or its name.
    EXR (zip): height float32, normal half ``n * 0.5 + 0.5`` (``normal_encoding``
    signed: [-1, 1]; ``mipmap``: tiled and mipmapped). PNG: height 16-bit
    ``(h + A) / 2A`` (A = ``png_range``), normal
    ``n * 0.5 + 0.5`` in 16 bits (``png8``: 8). DirectX flips the normal's green.
    No timestamp is written, so equal pixels give equal bytes (``--jobs`` and farm
    merges rely on it).
    """
    tf = TextureFormat.of(fmt)
    comp = None if tf.integer else "zip"
    if kind == "height":
        write_height(path, img, height_range=png_range, compression=comp, signed=True,
                     mipmap=tf.mipmap)
    else:
        write_normal(path, img, bits=tf.normal_bits, compression=comp, green=tf.green_sign,
                     mipmap=tf.mipmap, unsigned=tf.unsigned_normals)


def bake_frame(plan: MeshPlan, t: float | None, heights: list[np.ndarray],
               skip_existing: bool = False, uv_strain: np.ndarray | None = None,
               shared: bool = False) -> tuple[str, str]:
    """Compose and write one frame's textures of a mesh; returns the authored names.

    The normal image is patched in place inside the bands' window and restored
    after writing (no full-image copy per frame); with ``shared`` (a plan other
    threads bake from at the same time: a Dask worker with several threads) a copy is
    patched instead. Only recomputed values are checked
    for NaN/inf (the static base was checked when the plan was built).
    ``uv_strain``: the frame's ``(F, 3)`` texture-space strain tensors (strain pass),
    used by the tiles with dynamic micro structure (:func:`.compose.compose_dynamic`).
    ``heights``: per curve ``(M_c,)``; a :class:`.compose.FrameCurves` also carries the
    frame's activations, which the masks and the artist wrinkle maps need (a frame's
    bytes depend only on the plan and this frame).
    """
    ext = plan.texfmt
    frame = t if t is not None else 0.0
    from usdskin_wrinkles.pipeline.compose import frame_activation_of

    # the frame's own activations (masks, maps): nothing from any other frame
    act = frame_activation_of(heights, len(plan.curves))
    for tp in plan.tiles:
        hp = plan.texture("height", t, tp.tile)
        np_ = plan.texture("normal", t, tp.tile)
        if skip_existing and all(plan.texture(k, t, tp.tile).exists() for k in plan.kinds()):
            continue
        if (plan.masks and plan.curves) or tp.maps:
            if act is None:
                raise ValueError(f"{plan.path}: masks and wrinkle maps need the frame's "
                                 "activations (compose.FrameCurves)")
        if plan.masks and plan.curves:
            comp = None if plan.texfmt.integer else "zip"
            for g, m in enumerate(tile_masks(tp, act)):
                write_mask(plan.texture(mask_kind(g), t, tp.tile), m, compression=comp)
        if tp.dynamic is not None and uv_strain is not None:
            height, normal = compose_dynamic(tp, heights, uv_strain, act)
            if not (np.all(np.isfinite(height)) and np.all(np.isfinite(normal))):
                raise WrinkleError("non-finite texture values (refusing to write NaN)",
                                   prim=plan.path, frame=frame)
            write_texture(hp, height, "height", ext, plan.png_range)
            write_texture(np_, normal, "normal", ext, plan.png_range)
            continue
        height = compose_height(tp, heights, act)
        win = window_normals(tp, height)
        if (len(tp.union) and not np.all(np.isfinite(height.reshape(-1)[tp.union]))) or (
                win is not None and not np.all(np.isfinite(win))):
            raise WrinkleError("non-finite texture values (refusing to write NaN)",
                               prim=plan.path, frame=frame)
        write_texture(hp, height, "height", ext, plan.png_range)
        normal = tp.base_normal.copy() if shared else tp.base_normal
        if win is None:
            write_texture(np_, normal, "normal", ext, plan.png_range)
            continue
        y0, y1, x0, x1 = tp.window
        nf = normal.reshape(-1, 3)
        saved_win = normal[y0:y1, x0:x1].copy()
        saved_pad = nf[tp.win_pad_dst].copy()
        try:
            normal[y0:y1, x0:x1] = win
            if len(tp.win_pad_dst):
                nf[tp.win_pad_dst] = nf[tp.win_pad_src]
            write_texture(np_, normal, "normal", ext, plan.png_range)
        finally:
            normal[y0:y1, x0:x1] = saved_win
            nf[tp.win_pad_dst] = saved_pad
    return plan.texture("height", t).name, plan.texture("normal", t).name
