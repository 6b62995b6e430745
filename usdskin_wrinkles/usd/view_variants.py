"""Strain in usdview: the ``skinWrinklesView`` variant set (issue 14, item 6).

Every processed mesh gets a variant set ``skinWrinklesView`` (selection ``shaded``)
that an artist switches in usdview's variant menu (or ``render --view``):

- ``shaded``: the wrinkle material as authored (nothing changes);
- ``compression``: a colour ramp of the compression, blue (0) → red (``RAMP_MAX`` =
  50 % or more), read by a ``UsdPrimvarReader_float3`` from the time-sampled vertex
  primvar ``primvars:skinWrinkles:compressionColor`` (:func:`compression_color` of
  ``primvars:skinWrinkles:compression``, written with it every frame): no per-frame
  texture. Storm (0.25.08) draws a float primvar read by a ``float`` reader into a
  float input only (a float → color3 connection, a ``float3`` reader of a float
  primvar and a reader driving ``UsdTransform2d.rotation`` all render the fallback or
  nothing), so the ramp is evaluated per vertex, like the primvar itself;
- ``activation``: a static RGB image of the bands of the first three curves (R, G,
  B: the mask band weight, ``pipeline.masks``) whose ``UsdUVTexture`` ``scale`` is
  time-sampled with the curves' activations (by the output layer's one writer, with
  every frame's other samples: ``OutputLayer.write_frame``; its path is known before
  the frames, :func:`view_texture_path`), so each band lights up with its curve.

The views are bound with the ``preview`` material purpose inside the variant (a
variant opinion is weaker than the mesh's own ``material:binding``, but the preview
purpose binding is looked up first by Storm/usdview), so final renders keep the
shaded material. The view materials live in ``<parent>/SkinWrinklesViews``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["VIEW_SET", "VIEWS", "RAMP_MAX", "COLOR_PRIMVAR", "author_view_variants",
           "compression_color", "view_texture_path"]

VIEW_SET = "skinWrinklesView"
VIEWS = ("shaded", "compression", "activation")
#: the compression drawn fully red
RAMP_MAX = 0.5
COLOR_PRIMVAR = "skinWrinkles:compressionColor"


def compression_color(compression: np.ndarray) -> np.ndarray:
    """The ramp colour ``(V, 3)`` float32 of per-vertex compression ``(V,)``:
    ``(u, 0, 1 − u)`` with ``u = clip(c / RAMP_MAX, 0, 1)`` (blue → red)."""
    u = np.clip(np.asarray(compression, np.float32) / np.float32(RAMP_MAX), 0.0, 1.0)
    out = np.zeros((len(u), 3), np.float32)
    out[:, 0] = u
    out[:, 2] = 1.0 - u
    return out


def _scope(mesh_prim):
    from usdskin_wrinkles.usd.scopes import anchor_path

    return anchor_path(mesh_prim).AppendChild("SkinWrinklesViews")  # under a root mesh too


def view_texture_path(mesh_prim) -> str:
    """The path of the activation view's band texture shader of ``mesh_prim`` (the prim
    of its time-sampled ``inputs:scale``), known before the view is authored so that
    the frames write its samples with their others."""
    return str(_scope(mesh_prim).AppendChild(f"{mesh_prim.GetName()}_activation")
               .AppendChild("bands"))


def _texture(stage, path, file: str, st_source, st_output: str, wrap_s: str):
    from pxr import Sdf, UsdShade

    tn = Sdf.ValueTypeNames
    tex = UsdShade.Shader.Define(stage, path)
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", tn.Asset).Set(Sdf.AssetPath(file))
    tex.GetInput("file").GetAttr().SetColorSpace("raw")
    tex.CreateInput("sourceColorSpace", tn.Token).Set("raw")
    tex.CreateInput("wrapS", tn.Token).Set(wrap_s)
    tex.CreateInput("wrapT", tn.Token).Set("clamp")
    tex.CreateInput("st", tn.Float2).ConnectToSource(st_source.ConnectableAPI(), st_output)
    tex.CreateOutput("rgb", tn.Float3)
    return tex


def _material(stage, path):
    from pxr import Gf, Sdf, UsdShade

    mat = UsdShade.Material.Define(stage, path)
    surf = UsdShade.Shader.Define(stage, path.AppendChild("Surface"))
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.0))
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    return mat, surf


def author_view_variants(layer_stage, mesh_prim, uv_primvar: str,
                         region_file: str | None, curve_names: list[str],
                         animated: bool) -> str:
    """Author the ``skinWrinklesView`` variant set (module doc) on ``mesh_prim`` of
    ``layer_stage`` (the output layer's stage, edit target its root).

    Args:
        region_file: asset path (relative to the output layer) of the static
            band-region image (None: no bands in the ``activation`` view).
        curve_names: the mesh's curves (the first three colour the bands).
        animated: the band texture's ``inputs:scale`` follows the curves' activations
            (time samples the output layer writes per frame,
            ``OutputLayer.write_frame``); otherwise it is 1 for each of the
            first three curves.

    Returns:
        the band texture shader's path ("" without ``region_file``): the prim of the
        activation view's time samples.
    """
    from pxr import Gf, Sdf, UsdShade

    tn = Sdf.ValueTypeNames
    stage = layer_stage
    prim = stage.GetPrimAtPath(mesh_prim.GetPath())
    scope = _scope(prim)
    if not stage.GetPrimAtPath(scope):
        stage.DefinePrim(scope, "Scope")
    name = prim.GetName()
    cmat, csurf = _material(stage, scope.AppendChild(f"{name}_compression"))
    reader = UsdShade.Shader.Define(stage, cmat.GetPath().AppendChild("compression"))
    reader.CreateIdAttr("UsdPrimvarReader_float3")
    reader.CreateInput("varname", tn.String).Set(COLOR_PRIMVAR)
    reader.CreateInput("fallback", tn.Float3).Set(Gf.Vec3f(0.0, 0.0, 1.0))
    reader.CreateOutput("result", tn.Float3)
    csurf.GetInput("diffuseColor").ConnectToSource(reader.ConnectableAPI(), "result")
    cmat.GetPrim().SetCustomDataByKey("skinWrinkles:rampMax", float(RAMP_MAX))
    # activation: static band regions scaled by the time-sampled activations
    amat = None
    bands = ""
    if region_file is not None:
        amat, asurf = _material(stage, scope.AppendChild(f"{name}_activation"))
        st = UsdShade.Shader.Define(stage, amat.GetPath().AppendChild("st"))
        st.CreateIdAttr("UsdPrimvarReader_float2")
        st.CreateInput("varname", tn.String).Set(uv_primvar)
        st.CreateOutput("result", tn.Float2)
        tex = _texture(stage, amat.GetPath().AppendChild("bands"), region_file, st, "result",
                       "clamp")
        bands = str(tex.GetPath())
        scale = tex.CreateInput("scale", tn.Float4)
        if not animated:
            n = min(3, len(curve_names))
            scale.Set(Gf.Vec4f(*[1.0 if i < n else 0.0 for i in range(3)], 1.0))
        asurf.GetInput("diffuseColor").ConnectToSource(tex.ConnectableAPI(), "rgb")
        amat.GetPrim().SetCustomDataByKey("skinWrinkles:channels",
                                          ",".join(curve_names[:3]))
    vset = prim.GetVariantSets().AddVariantSet(VIEW_SET)
    for v in VIEWS:
        vset.AddVariant(v)
    for v, mat in (("compression", cmat), ("activation", amat)):
        vset.SetVariantSelection(v)
        with vset.GetVariantEditContext():
            UsdShade.MaterialBindingAPI.Apply(prim).Bind(
                mat if mat is not None else cmat, materialPurpose=UsdShade.Tokens.preview)
    vset.SetVariantSelection("shaded")
    return bands
