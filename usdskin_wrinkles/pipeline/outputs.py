"""The processor's output options and the outputs beyond the frame textures (issue 14).

- :class:`OutputOptions` / :func:`output_options`: texture encoding
  (``core.texformat``), ``--displacement``, ``--material``, ``--masks``, checked;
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

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["DEFAULT_DISPLACEMENT", "GUIDES", "OutputOptions", "output_options", "activations_step",
           "mask_entries", "views_step"]

#: ``--displacement`` default: Storm applies displacement per vertex of the coarse
#: mesh, which costs far more than the normal map and shows nothing the normal map
#: does not (docs/processor.md, "Displacement"; benchmarks/storm_preview.py).
DEFAULT_DISPLACEMENT = "none"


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


def output_options(fmt="exr", mipmap: bool = False, normal_convention: str = "opengl",
                   displacement: str = DEFAULT_DISPLACEMENT, masks: bool = False,
                   material: str = "preview", normal_encoding: str = "unsigned",
                   guides: str = "output") -> OutputOptions:
    """Check the output options (one-line errors) into an :class:`OutputOptions`.
    ``mipmap``: False, True (``.exr``) or ``"tx"`` (``.tx``). Issue 23:
    ``normal_encoding`` (``core.texformat``) and ``guides`` (:data:`GUIDES`)."""
    from usdskin_wrinkles.core.texformat import TextureFormat

    if displacement not in ("none", "height"):
        raise WrinkleError(f"--displacement must be none or height, got {displacement!r}")
    if guides not in GUIDES:
        raise WrinkleError(f"--guides must be {', '.join(GUIDES)}, got {guides!r}")
    try:
        tf = TextureFormat(kind=str(fmt), mipmap=bool(mipmap), tx=mipmap == "tx",
                           normal_convention=normal_convention,
                           normal_encoding=normal_encoding)
    except ValueError as exc:
        raise WrinkleError(str(exc)) from None
    if material not in ("preview", "materialx", "both"):
        raise WrinkleError(f"--material must be preview, materialx or both, got {material!r}")
    if material != "preview":
        from usdskin_wrinkles.usd.materialx import require_materialx

        require_materialx()
    return OutputOptions(texfmt=tf, displacement=displacement, masks=bool(masks),
                         material=material, guides=guides)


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
