"""What an output occupies, read before any work: whether a layer file on disk is this
tool's (its comment), the texture folders an existing output names, and the prims a
new output would define for a mesh.

Existing layers are opened anonymously and never composed with the input (the layer
registry never caches their old content).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

__all__ = ["layer_comment", "texture_dirs", "output_prims", "MAP_ATTRIBUTES"]

#: the asset attributes of a mesh that name its wrinkle textures
MAP_ATTRIBUTES = ("skinWrinkles:heightMap", "skinWrinkles:normalMap")


def layer_comment(path: str | os.PathLike) -> str | None:
    """The comment of the layer file ``path`` (``""`` when it has none), read from its
    metadata only; None when it cannot be opened as a layer."""
    from pxr import Sdf, Tf

    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path), metadataOnly=True)
    except Tf.ErrorException:
        return None
    return (layer.comment or "") if layer else None


def texture_dirs(layer_files: Iterable[Path | None], base: Path) -> set[Path]:
    """The folders of every texture that the :data:`MAP_ATTRIBUTES` of the layer files
    name (default values and time samples), asset paths taken relative to ``base``;
    files that are None, missing or unreadable are skipped."""
    from pxr import Sdf, Tf

    dirs: set[Path] = set()
    for f in layer_files:
        if f is None or not f.is_file():
            continue
        try:
            layer = Sdf.Layer.OpenAsAnonymous(str(f))
        except Tf.ErrorException:
            continue
        if layer is None:
            continue

        def visit(path, layer=layer):
            if not path.IsPropertyPath() or path.name not in MAP_ATTRIBUTES:
                return
            spec = layer.GetAttributeAtPath(path)
            values = [spec.default] if spec is not None else []
            values += [layer.QueryTimeSample(path, t)
                       for t in layer.ListTimeSamplesForPath(path)]
            for v in values:
                if isinstance(v, Sdf.AssetPath) and v.path:
                    dirs.add(Path(os.path.abspath(base / v.path)).parent)

        layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return dirs


def output_prims(prim) -> list[tuple[str, str]]:
    """``(path, type)`` of the prims the output layer may define for the mesh ``prim``
    (see :class:`usdskin_wrinkles.usd.output_layer.OutputLayer`): its guide curves, the
    material scope, its material and shaders, and the copy of its bound material."""
    from pxr import Sdf, UsdShade

    parent = prim.GetParent()
    base = parent.GetPath() if not parent.IsPseudoRoot() else Sdf.Path.absoluteRootPath
    name = prim.GetName()
    scope = base.AppendChild("SkinWrinklesMaterials")
    mat = scope.AppendChild(name)
    out = [(str(base.AppendChild(f"{name}_skinWrinkleGuides")), "BasisCurves"),
           (str(scope), "Scope"), (str(mat), "Material"),
           (str(mat.AppendChild("PreviewSurface")), "Shader")]
    mats = [mat]
    bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if bound:
        mats.append(bound.GetPath())
        copy = bound.GetPath().GetParentPath().AppendChild(
            f"{bound.GetPath().name}_{name}_skinWrinkles")
        out.append((str(copy), "Material"))
        mats.append(copy)
    for m in mats:
        for child in ("skinWrinkles_stReader", "skinWrinkles_normalTex",
                      "skinWrinkles_heightTex"):
            out.append((str(m.AppendChild(child)), "Shader"))
    return out
