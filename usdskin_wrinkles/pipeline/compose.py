"""The static plan of a mesh and one frame composed from it (paper eq. 4, DESIGN §6).

A :class:`MeshPlan` holds, per UDIM tile, a :class:`TilePlan`: the static base height
(micro structure − macro furrows), the base normal map, the per-texel world size,
the padding index and the tile's :class:`~usdskin_wrinkles.core.macro.bands.MacroBands`
(one band geometry per curve run, eq. 4). :mod:`.plan` builds plans, :mod:`.bake`
writes a frame's textures from them. Both import this module; neither imports the
other.

Per frame only the per-curve heights change: height = base + the tile's bulges (max
over the curves, :meth:`MacroBands.bulge_union`), recomputed only at band texels;
the normal map is recomputed only inside the expressive bands' window.

numpy only (no USD), so texture workers (:mod:`.workers`) unpickle plans without pxr.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.macro.bands import MacroBands
from usdskin_wrinkles.core.shading import height_to_normal
from usdskin_wrinkles.core.texformat import TextureFormat
from usdskin_wrinkles.pipeline.frames import texture_name

__all__ = ["TilePlan", "MeshPlan", "DynamicTile", "FrameCurves", "frame_activation_of",
           "finish_plan", "compose_height",
           "apply_maps", "window_normals", "compose_tile", "compose_dynamic",
           "curve_heights", "mask_kind", "FRAME_PATTERN"]

#: the frame label of a file pattern (``mask.<frame>.exr``: :meth:`MeshPlan.texture`)
FRAME_PATTERN = "<frame>"


@dataclass
class DynamicTile:
    """The static part of a tile's dynamic micro structure (``skinWrinkles:micro:dynamic``,
    :mod:`usdskin_wrinkles.core.micro.dynamic`).

    Attributes:
        basis: ``MicroBasis`` of the tile's static micro height (its blur images are
            built lazily, in the process that bakes, and never pickled).
        field: ``TexelStrainField``: per-face texture-space tensors → covered texels.
        params: ``DynamicMicroParams`` (gains, finest cell in texels).
        pad_src: ``(H*W,)`` nearest covered texel (the whole image is re-padded per
            frame); ``pad_dst``: the texels where it is another texel.
    """

    basis: object
    field: object
    params: object
    pad_src: np.ndarray
    pad_dst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __post_init__(self) -> None:
        self.pad_dst = np.flatnonzero(self.pad_src != np.arange(len(self.pad_src)))


@dataclass
class TilePlan:
    """Everything needed to compose one tile's textures for any frame.

    Attributes:
        tile: UDIM tile number.
        res: texels per side.
        base: ``(H*W,)`` float32 static height (micro − max furrow), unpadded.
        base_normal: ``(H, W, 3)`` float32 padded normal of the static height.
        texel_size: ``(H, W, 2)`` float32 scene units per texel (padded).
        pad_src: ``(H*W,)`` nearest covered texel (dilation padding).
        bands: the tile's band geometries (eq. 4), one per curve run.
        band_curves: ``(len(bands.geometries),)`` index of each geometry's curve in
            :attr:`MeshPlan.curves` (its per-frame heights).
        window: ``(y0, y1, x0, x1)`` of the expressive bands' texels + margin, or None.
        win_pad_dst, win_pad_src: padding texels fed from inside the window.
        base_padded: ``(H*W,)`` ``base`` padded (:func:`finish_plan`).
        upad_dst, upad_src: padding texels fed from band texels (:func:`finish_plan`).
    """

    tile: int
    res: int
    base: np.ndarray
    base_normal: np.ndarray
    texel_size: np.ndarray
    pad_src: np.ndarray
    bands: MacroBands
    band_curves: list[int]
    window: tuple[int, int, int, int] | None
    win_pad_dst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    win_pad_src: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    base_padded: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    upad_dst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    upad_src: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: artist wrinkle-map terms (:func:`.wrinkle_maps.attach`); empty without maps
    maps: list = field(default_factory=list)
    dynamic: DynamicTile | None = None

    @property
    def union(self) -> np.ndarray:
        """Sorted flat indices of every band texel of the tile."""
        return self.bands.union


@dataclass
class MeshPlan:
    """Static data of one mesh for the texture pass.

    ``fmt`` is the files' extension (``exr``, ``tx``, ``png``); ``texfmt`` the whole
    encoding (:class:`~usdskin_wrinkles.core.texformat.TextureFormat`); ``masks``:
    write the per-frame RGBA wrinkle masks (:mod:`.masks`). A plan holds nothing
    computed from any frame: a frame's activations travel with its heights
    (:class:`FrameCurves`), so a frame bakes the same bytes in any run.
    """

    path: str
    name: str
    tex_dir: str
    fmt: str
    tiles: list[TilePlan]
    curves: list
    png_range: float
    texfmt: TextureFormat = field(default_factory=TextureFormat)
    masks: bool = False

    def for_frames(self) -> MeshPlan:
        """What texture workers receive: a copy without the padding source index
        (``(H*W,)`` int64 per tile), which only the plan's construction needs. It
        pickles to numpy arrays and core classes only."""
        return replace(self, tiles=[replace(tp, pad_src=np.zeros(0, np.int64))
                                    for tp in self.tiles])

    @property
    def udim(self) -> bool:
        return len(self.tiles) > 1 or (len(self.tiles) == 1 and self.tiles[0].tile != 1001)

    def texture(self, kind: str, t: float | str | None, tile: int | None = None, *,
                folder: str | Path | None = None, ext: str | None = None) -> Path:
        """The texture file of a frame: ``TEX_DIR/height.0012.exr``; for a UDIM plan
        ``TEX_DIR/height.0012.<UDIM>.exr`` (the authored asset path) or, with ``tile``,
        that tile's file. The one place the mesh's file names are made (from
        :func:`.frames.texture_name`): the frame textures, the masks (``kind``
        :func:`mask_kind`), their pattern for an engine (``t`` :data:`FRAME_PATTERN`)
        and the view images (``folder`` the mesh's views folder, ``ext`` ``png``).

        Args:
            kind: ``height``, ``normal``, ``mask``, ``mask1``..., ``bands``.
            t: the frame's time code, None (static: no label) or a label string.
            tile: a UDIM tile number (its file instead of the ``<UDIM>`` pattern).
            folder: the file's folder (default: the plan's texture folder).
            ext: the extension (default: the plan's texture format).
        """
        name = texture_name(kind, t, ext or self.fmt, self.udim)
        if tile is not None:
            name = name.replace("<UDIM>", str(tile))
        return Path(self.tex_dir if folder is None else folder) / name

    def kinds(self) -> list[str]:
        """The texture kinds of a frame: height, normal and, with masks, one ``mask``,
        ``mask1``... per group of four curves."""
        out = ["height", "normal"]
        if self.masks and self.curves:
            out += [mask_kind(g) for g in range((len(self.curves) + 3) // 4)]
        return out

    def texture_files(self, t: float | None) -> list[Path]:
        """Every file of a frame: height then normal (then masks), each over the tiles."""
        return [self.texture(kind, t, tp.tile) for kind in self.kinds()
                for tp in self.tiles]


class FrameCurves(list):
    """One mesh at one frame, as the bake needs it: the list of per-curve ``(M_c,)``
    bulge heights (scene units; a plain list of them bakes as before) and
    ``activation`` ``(C,)`` in [0, 1], the frame's own curve activations
    (:func:`.strain_pass.frame_activation`) that scale the masks and the artist
    wrinkle maps. Pickles with both (texture workers, Dask)."""

    def __init__(self, heights, activation) -> None:
        super().__init__(heights)
        self.activation = np.asarray(activation, np.float64)

    def __reduce__(self):
        return (FrameCurves, (list(self), self.activation))


def frame_activation_of(heights, n_curves: int) -> np.ndarray | None:
    """The activation ``(C,)`` a frame's heights carry (:class:`FrameCurves`), or None
    (plain per-curve heights: no masks or maps can be baked from them)."""
    act = getattr(heights, "activation", None)
    if act is None:
        return None
    act = np.asarray(act, np.float64)
    if act.shape != (n_curves,):
        raise ValueError(f"activation of shape {act.shape} for {n_curves} curves")
    return act


def mask_kind(group: int) -> str:
    """File kind of the mask texture of curves ``4·group .. 4·group + 3``."""
    return "mask" if group == 0 else f"mask{group}"


def finish_plan(tp: TilePlan) -> None:
    """Precompute the per-frame gathers of a tile (padded base, padding from bands)."""
    n = tp.res * tp.res
    tp.base_padded = tp.base[tp.pad_src]
    if len(tp.union):
        in_union = np.zeros(n, bool)
        in_union[tp.union] = True
        dst = np.flatnonzero((tp.pad_src != np.arange(n)) & in_union[tp.pad_src])
        tp.upad_dst, tp.upad_src = dst, tp.pad_src[dst]


def curve_heights(tp: TilePlan, heights: list[np.ndarray]) -> list[np.ndarray]:
    """Per band geometry of the tile, its curve's heights (from per-curve ``heights``)."""
    return [heights[ci] for ci in tp.band_curves]


def compose_height(tp: TilePlan, heights: list[np.ndarray], act=None) -> np.ndarray:
    """Padded height ``(H, W)`` of one tile: base + max of the curves' bulges (eq. 4).

    ``heights``: per curve of the plan, ``(M_c,)`` bulge heights (scene units). Only
    the band texels (and the padding texels fed by them) are recomputed. Curves with
    an artist wrinkle map add the blended map instead of their bulge
    (:mod:`.wrinkle_maps`), weighted by ``act`` (per curve activation; None: 1).
    """
    res = tp.res
    height = tp.base_padded.copy()
    if tp.band_curves:
        union = tp.union
        height[union] = tp.base[union] + tp.bands.bulge_union(_band_heights(tp, heights))
        if tp.maps:
            apply_maps(tp, height, act)
        if len(tp.upad_dst):
            height[tp.upad_dst] = height[tp.upad_src]
    return height.reshape(res, res)


def _band_heights(tp: TilePlan, heights: list[np.ndarray]) -> list:
    """Per band geometry, the heights its bulge follows; 0 for the curves whose artist
    wrinkle map replaces their procedural bulge."""
    per_geom = curve_heights(tp, heights)
    if tp.maps:
        per_geom = list(per_geom)
        for gi, *_ in tp.maps:
            per_geom[gi] = np.zeros_like(np.asarray(per_geom[gi], np.float64))
    return per_geom


def apply_maps(tp: TilePlan, height: np.ndarray, act) -> None:
    """Add the blended artist-map heights (:mod:`.wrinkle_maps`: ``Σ a·w·m /
    max(1, Σ w)``) to the flat ``height`` ``(H*W,)`` in place; ``act``: per curve
    activation (None: 1)."""
    n = tp.res * tp.res
    num = np.zeros(n, np.float32)
    den = np.zeros(n, np.float32)
    for _, ci, index, weight, values in tp.maps:
        a = np.float32(1.0 if act is None else act[ci])
        np.add.at(num, index, a * weight * values)
        np.add.at(den, index, weight)
    touched = np.flatnonzero(den > 0)
    height[touched] += num[touched] / np.maximum(den[touched], np.float32(1.0))


def window_normals(tp: TilePlan, height: np.ndarray) -> np.ndarray | None:
    """Normals ``(y1-y0, x1-x0, 3)`` of the expressive bands' window for ``height``."""
    if tp.window is None:
        return None
    res = tp.res
    y0, y1, x0, x1 = tp.window
    m = 4  # margin so that the stencil at the window border sees real neighbours
    sy0, sy1, sx0, sx1 = max(y0 - m, 0), min(y1 + m, res), max(x0 - m, 0), min(x1 + m, res)
    sub = height_to_normal(height[sy0:sy1, sx0:sx1], tp.texel_size[sy0:sy1, sx0:sx1])
    return sub[y0 - sy0:y1 - sy0, x0 - sx0:x1 - sx0]


def compose_tile(tp: TilePlan, heights: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Height ``(H, W)`` and normal ``(H, W, 3)`` of one tile for per-curve heights.

    The normal is the precomputed base normal except inside the window of the
    expressive bands, where it is recomputed from the frame's height. Returns new
    arrays (:func:`.bake.bake_frame` uses an in-place variant).
    """
    height = compose_height(tp, heights)
    normal = tp.base_normal.copy()
    win = window_normals(tp, height)
    if win is not None:
        y0, y1, x0, x1 = tp.window
        normal[y0:y1, x0:x1] = win
        if len(tp.win_pad_dst):
            nf = normal.reshape(-1, 3)
            nf[tp.win_pad_dst] = nf[tp.win_pad_src]
    return height, normal


def compose_dynamic(tp: TilePlan, heights: list[np.ndarray], uv_strain: np.ndarray,
                    act=None) -> tuple[np.ndarray, np.ndarray]:
    """Padded height ``(H, W)`` and normal ``(H, W, 3)`` of a tile with dynamic micro
    structure: base + (filtered − static micro) + the curves' bulges (eq. 4), the
    curves with an artist wrinkle map adding the blended map instead (weighted by
    ``act``, as :func:`compose_height`).

    ``uv_strain``: ``(F, 3)`` per-face texture-space tensors ``D``
    (``core.micro.dynamic.face_strain_tensors``, from the strain pass). Texels whose
    principal stretches are within ``DEAD_ZONE`` of 1 keep the static height bit for
    bit; the normal map is recomputed over the whole tile.
    """
    from usdskin_wrinkles.core.micro.dynamic import strain_response

    dt = tp.dynamic
    res = tp.res
    h = tp.base.copy()
    idx, delta = strain_response(dt.field, dt.basis, uv_strain, dt.params)
    h[idx] += delta
    if tp.band_curves:
        union = tp.union
        h[union] += tp.bands.bulge_union(_band_heights(tp, heights))
        if tp.maps:
            apply_maps(tp, h, act)
    dst, src = dt.pad_dst, dt.pad_src[dt.pad_dst]
    h[dst] = h[src]
    height = h.reshape(res, res)
    normal = height_to_normal(height, tp.texel_size)
    nf = normal.reshape(-1, 3)
    nf[dst] = nf[src]
    return height, normal
