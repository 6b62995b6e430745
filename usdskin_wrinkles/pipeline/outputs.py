"""The processor's outputs beyond the frame textures (issue 14).

- :func:`activations_step`: per-curve activations (``pipeline.masks``), authored as
  time samples with each frame (each frame's own); here, for the summary;
- :func:`mask_entries`: what ``--json`` tells an engine about the mask textures;
- :func:`views_step`: the ``skinWrinklesView`` variant set (``usd.view_variants``)
  and its static band image.

:mod:`.process` calls them; ``meshes`` are its ``MeshJob`` records (not imported
here: process imports this module).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["activations_step", "mask_entries", "views_step"]



def activations_step(meshes: list, heights, kept, masks: bool) -> dict:
    """Per curve, the activation of every kept frame: each frame's own
    (:meth:`.strain_pass.CurveHeights.activation`, the drive under the curve over its
    ``fullDrive``; the frames wrote them as time samples with their other samples).
    Sets each plan's ``masks``. Returns ``{(mesh, curve): (T,)}``."""
    out = {}
    for mi, m in enumerate(meshes):
        curves = m.plan.curves
        act = np.array([heights.activation(mi, fi)[0] for fi in kept]
                       ).reshape(len(kept), len(curves))
        m.plan.masks = masks
        for ci, c in enumerate(curves):
            out[(m.plan.path, c.name)] = act[:, ci].copy()
    return out


def views_step(meshes: list, layer, static: bool) -> list[Path]:
    """The ``skinWrinklesView`` variant set of every mesh (``usd.view_variants``) and
    its static image per mesh with curves, in ``<OUTPUT stem>_views/<mesh folder>/``
    beside the layer (the texture folders keep the frames' files only): the band
    regions of the first three curves (``bands[.<UDIM>].png``, RGB, named by
    :meth:`.compose.MeshPlan.texture`). The band texture's activation samples were
    written with each frame (``OutputLayer.write_frame``, at the path
    ``usd.view_variants.view_texture_path`` gave). Returns the files written."""
    from usdskin_wrinkles.core.imagefiles import write_mask
    from usdskin_wrinkles.pipeline.masks import tile_masks
    from usdskin_wrinkles.usd.output_layer import relpath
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
            for tp in plan.tiles:
                img = tile_masks(tp, np.ones(len(names)))[0][..., :3]
                p = plan.texture("bands", None, tp.tile, folder=vdir, ext="png")
                write_mask(p, img)
                files.append(p)
            region = relpath(plan.texture("bands", None, folder=vdir, ext="png"),
                             layer.out_dir)
        animated = not static and bool(names)
        bands = author_view_variants(layer.stage, m.prim, m.md.uv_primvar, region,
                                     names, animated)
        if animated and bands != m.out.view_tex:  # pragma: no cover - one path maker
            raise RuntimeError(f"activation view at {bands}, samples at {m.out.view_tex}")
        m.out.view_tex = bands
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
