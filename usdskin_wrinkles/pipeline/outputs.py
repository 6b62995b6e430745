"""The processor's output options and the outputs beyond the frame textures (issue 14).

- :class:`OutputOptions`: texture encoding (``core.texformat``), ``--displacement``,
  ``--material``, ``--masks`` (made and checked by
  :meth:`.options.ProcessOptions.output_options`);
- :func:`activations_step`: per-curve activations (``pipeline.masks``), authored as
  time samples and stored in the plans for the mask textures;
- :func:`mask_entries`: what ``--json`` tells an engine about the mask textures;
- :func:`views_step`: the ``skinWrinklesView`` variant set (``usd.view_variants``)
  and its static band image.

:mod:`.process` calls them; ``meshes`` are its ``MeshJob`` records (not imported
here: process imports this module).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdskin_wrinkles.pipeline.options import DEFAULT_DISPLACEMENT

__all__ = ["OutputOptions", "activations_step", "mask_entries", "views_step"]



@dataclass(frozen=True)
class OutputOptions:
    """What the outputs look like (issue 14): texture encoding, displacement, masks.

    Attributes:
        texfmt: ``core.texformat.TextureFormat`` (format, mipmaps, normal convention).
        displacement: ``"none"`` or ``"height"`` (material displacement + bound).
        masks: per-frame RGBA engine masks (:mod:`.masks`).
        material: ``"preview"``, ``"materialx"`` or ``"both"`` (``usd.materialx``).
    """

    texfmt: object
    displacement: str = DEFAULT_DISPLACEMENT
    masks: bool = False
    material: str = "preview"
    # -- issue 23 (hostsout): the guide curves' place --------------------------------
    #: ``"output"`` (in the output layer), ``"layer"`` (a layer of their own that the
    #: output sublayers) or ``"none"`` (omitted)
    guides: str = "output"


#: issue 23: ``--guides`` values (``OutputOptions.guides``)
GUIDES = ("output", "layer", "none")


def activations_step(meshes: list, heights, kept, layer, times: list, static: bool,
                 masks: bool) -> dict:
    """Per curve, the activation of every kept frame (:mod:`.masks`): authored as
    ``skinWrinkles:curve:<name>:activation`` time samples (not for a static bake,
    through the output layer's one writer) and its peak stored in the plan for the
    mask textures. Returns ``{(mesh, curve): (T,)}``."""
    from usdskin_wrinkles.pipeline.masks import activations, peaks
    from usdskin_wrinkles.usd.output_layer import SampleKind

    out = {}
    for mi, m in enumerate(meshes):
        curves = m.plan.curves
        per_frame = np.array([[float(np.max(h)) if np.size(h) else 0.0
                               for h in heights.frame(mi, fi)] for fi in kept]
                             ).reshape(len(kept), len(curves))
        peak = peaks(per_frame)
        act = np.array([activations(row, peak) for row in per_frame]).reshape(per_frame.shape)
        m.plan.masks = masks
        m.plan.activation_peak = tuple(float(p) for p in peak)
        for ci, c in enumerate(curves):
            out[(m.plan.path, c.name)] = act[:, ci].copy()
        if layer is not None and not static and curves:
            layer.write_run_samples(m.out, times, SampleKind.CURVE_ACTIVATION, act)
    return out


def views_step(meshes: list, layer, times: list, static: bool,
           activations: dict) -> list[Path]:
    """The ``skinWrinklesView`` variant set of every mesh (``usd.view_variants``) and
    its static image per mesh with curves, in ``<OUTPUT stem>_views/<mesh folder>/``
    beside the layer (the texture folders keep the frames' files only): the band
    regions of the first three curves (``bands[.<UDIM>].png``, RGB, named by
    :meth:`.compose.MeshPlan.texture`). The band texture's activation samples go
    through the output layer's one writer. Returns the files written."""
    from usdskin_wrinkles.core.imagefiles import write_mask
    from usdskin_wrinkles.pipeline.masks import tile_masks
    from usdskin_wrinkles.usd.output_layer import SampleKind, relpath
    from usdskin_wrinkles.usd.view_variants import author_view_variants

    files = []
    root = layer.output_path.with_name(layer.output_path.stem + "_views")
    for m in meshes:
        plan = m.plan
        vdir = root / m.tex_dir.name
        region = None
        names = [c.name for c in plan.curves]
        if names:
            vdir.mkdir(parents=True, exist_ok=True)
            ones = [np.ones(1)] * len(names)
            for tp in plan.tiles:
                img = tile_masks(tp, ones, [1.0] * len(names))[0][..., :3]
                p = plan.texture("bands", None, tp.tile, folder=vdir, ext="png")
                write_mask(p, img)
                files.append(p)
            region = relpath(plan.texture("bands", None, folder=vdir, ext="png"),
                             layer.out_dir)
        animated = not static and bool(names)
        m.out.view_tex = author_view_variants(layer.stage, m.prim, m.md.uv_primvar, region,
                                              names, animated)
        if animated and m.out.view_tex:
            act = np.stack([activations[(plan.path, n)] for n in names], 1)
            layer.write_run_samples(m.out, times, SampleKind.ACTIVATION_VIEW, act)
    return files


def mask_entries(meshes: list) -> list[dict]:
    """What an engine needs to read the mask textures (``ProcessSummary.masks``): per
    mesh and group of four curves, the file pattern (:meth:`.compose.MeshPlan.texture`
    with :data:`.compose.FRAME_PATTERN`) and its channels."""
    from usdskin_wrinkles.pipeline.compose import FRAME_PATTERN, mask_kind

    out = []
    for m in meshes:
        names = [c.name for c in m.plan.curves]
        for g in range((len(names) + 3) // 4):
            chans = names[4 * g:4 * g + 4]
            out.append({"mesh": m.plan.path,
                        "files": str(m.plan.texture(mask_kind(g), FRAME_PATTERN)),
                        "channels": chans + [None] * (4 - len(chans)),
                        "encoding": "band weight x activation, [0, 1], raw"})
    return out
