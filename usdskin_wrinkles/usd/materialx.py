"""A MaterialX network for the wrinkle textures (issue 14, item 2: ``--material``).

``--material materialx`` (or ``both``) authors, inside the mesh's Material, a
MaterialX shading network of standard-library node definitions (``ND_*`` ids, which
hdMtlx/Storm, Karma, RenderMan and Arnold read from USD), connected to the Material's
``outputs:mtlx:surface`` (and ``outputs:mtlx:displacement`` with
``--displacement height``)::

    skinWrinkles_mtlx_st       ND_geompropvalue_vector2   geomprop = uvPrimvar
    skinWrinkles_mtlx_normalTex ND_image_vector3          file (time-sampled, raw)
    skinWrinkles_mtlx_decodeScale  ND_multiply_vector3  the file's encoding → the
    skinWrinkles_mtlx_decodeOffset ND_add_vector3       tangent-space normal in [-1, 1],
                               +Y up (unsigned n/2+1/2 → n; DirectX green back)
    skinWrinkles_mtlx_surface  ND_UsdPreviewSurface_surfaceshader  (the PreviewSurface's
                               constant inputs copied; ``normal`` = the decoded normal)
    skinWrinkles_mtlx_heightTex ND_image_float            (displacement height only)
    skinWrinkles_mtlx_displacement ND_displacement_float

:func:`materialx_document` turns the authored network at one time into a MaterialX
document (a ``surfacematerial`` node and one node per shader), which
``document.validate()`` checks against the standard library; ``write_mtlx`` writes it
as a ``.mtlx`` file.

The surface's ``normal`` is, like UsdPreviewSurface's, a *tangent-space* normal in
[-1, 1]: the ``ND_UsdPreviewSurface_surfaceshader`` node graph maps it to [0, 1] and
through its own ``normalmap`` with the host's tangent frame (Storm: from the
texture-coordinate derivatives, as for UsdPreviewSurface). No ``ND_normalmap`` goes in
front of it: that hands a world-space normal to a tangent-space input, which tilts every
normal of a surface not facing world +Z (issue 23: the MaterialX render darkened or
streaked wherever the skin's tangent frame left the world axes).

``--material both``: the Material's universal ``outputs:surface`` stays on the
UsdPreviewSurface network and ``outputs:mtlx:surface`` gets this one, so a host whose
render contexts lack ``mtlx`` resolves the UsdPreviewSurface
(``UsdShadeMaterial.ComputeSurfaceSource()``).
"""

from __future__ import annotations

__all__ = ["MATERIALS", "author_materialx", "materialx_document", "write_mtlx", "is_nodedef",
           "require_materialx"]

MATERIALS = ("preview", "materialx", "both")
PREFIX = "skinWrinkles_mtlx_"

#: PreviewSurface inputs that ND_UsdPreviewSurface_surfaceshader has, with their
#: MaterialX types.
_SURFACE_INPUTS = {
    "diffuseColor": "color3", "emissiveColor": "color3", "useSpecularWorkflow": "integer",
    "specularColor": "color3", "metallic": "float", "roughness": "float",
    "clearcoat": "float", "clearcoatRoughness": "float", "opacity": "float",
    "opacityThreshold": "float", "ior": "float", "occlusion": "float",
}


_LIBRARY = None


def _library():
    """The MaterialX standard library (loaded once), or None without ``materialx``."""
    global _LIBRARY
    if _LIBRARY is None:
        try:
            import MaterialX as mx
        except ImportError:
            return None
        lib = mx.createDocument()
        mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
        _LIBRARY = lib
    return _LIBRARY


def is_nodedef(node_id: str) -> bool:
    """Whether the MaterialX standard library defines ``node_id`` (False without the
    ``materialx`` package)."""
    lib = _library()
    return lib is not None and lib.getNodeDef(node_id) is not None


def require_materialx() -> None:
    """Raise a one-line ``WrinkleError`` unless the ``materialx`` package is installed
    (``--material materialx|both`` validates its network with it)."""
    from usdskin_wrinkles.core.errors import WrinkleError

    if _library() is None:
        raise WrinkleError("--material materialx needs the MaterialX Python package "
                           "(pip install materialx)")


def _shader(stage, mat_path, name: str, node_id: str):
    from pxr import UsdShade

    sh = UsdShade.Shader.Define(stage, mat_path.AppendChild(PREFIX + name))
    sh.CreateIdAttr(node_id)
    return sh


def author_materialx(stage, material, preview_surface, uv_primvar: str, texfmt,
                     displacement: str, height_range: float = 1.0) -> dict[str, str]:
    """Author the network (module doc) in ``material``; returns ``{"normal": path,
    "height": path, "st": path}``: the image shaders whose ``inputs:file`` the frames
    set, and the texture-coordinate reader.

    ``preview_surface``: the Material's UsdPreviewSurface (its constant inputs are
    copied) or None. ``texfmt``: ``core.texformat.TextureFormat``. ``height_range``
    A: integer height files store ``(h + A) / 2A`` (decoded by a multiply and an add
    before the displacement node).
    """
    from pxr import Gf, Sdf

    tn = Sdf.ValueTypeNames
    mp = material.GetPath()
    st = _shader(stage, mp, "st", "ND_geompropvalue_vector2")
    st.CreateInput("geomprop", tn.String).Set(uv_primvar)
    st.CreateOutput("out", tn.Float2)

    def image(name: str, node_id: str, out_type):
        tex = _shader(stage, mp, name, node_id)
        tex.CreateInput("file", tn.Asset).GetAttr().SetColorSpace("raw")
        tex.CreateInput("texcoord", tn.Float2).ConnectToSource(st.ConnectableAPI(), "out")
        tex.CreateInput("uaddressmode", tn.String).Set("clamp")
        tex.CreateInput("vaddressmode", tn.String).Set("clamp")
        tex.CreateOutput("out", out_type)
        return tex

    ntex = image("normalTex", "ND_image_vector3", tn.Float3)
    g = texfmt.green_sign
    # ND_UsdPreviewSurface_surfaceshader's ``normal`` is, like UsdPreviewSurface's, a
    # tangent-space normal in [-1, 1] (+Y up): the nodedef itself maps it to [0, 1]
    # and through ND_normalmap with Storm's texcoord-derived tangent frame. Decode the
    # file to that here, and no further: a normalmap node in front of it would hand a
    # world-space normal to a tangent-space input (normal mapping applied twice).
    if texfmt.unsigned_normals:  # f = n/2 + 1/2 (green negated for DirectX)
        scale, offset = (2.0, 2.0 * g, 2.0), (-1.0, -g, -1.0)
    else:                        # f = n
        scale, offset = (1.0, g, 1.0), (0.0, 0.0, 0.0)
    mul = _shader(stage, mp, "decodeScale", "ND_multiply_vector3")
    mul.CreateInput("in1", tn.Float3).ConnectToSource(ntex.ConnectableAPI(), "out")
    mul.CreateInput("in2", tn.Float3).Set(Gf.Vec3f(*scale))
    mul.CreateOutput("out", tn.Float3)
    add = _shader(stage, mp, "decodeOffset", "ND_add_vector3")
    add.CreateInput("in1", tn.Float3).ConnectToSource(mul.ConnectableAPI(), "out")
    add.CreateInput("in2", tn.Float3).Set(Gf.Vec3f(*offset))
    add.CreateOutput("out", tn.Float3)
    surf = _shader(stage, mp, "surface", "ND_UsdPreviewSurface_surfaceshader")
    if preview_surface is not None:
        for name in _SURFACE_INPUTS:
            inp = preview_surface.GetInput(name)
            if inp and not inp.HasConnectedSource() and inp.Get() is not None:
                surf.CreateInput(name, inp.GetTypeName()).Set(inp.Get())
    surf.CreateInput("normal", tn.Float3).ConnectToSource(add.ConnectableAPI(), "out")
    surf.CreateOutput("out", tn.Token)
    material.CreateSurfaceOutput("mtlx").ConnectToSource(surf.ConnectableAPI(), "out")
    htex = image("heightTex", "ND_image_float", tn.Float)
    out = {"normal": str(ntex.GetPath()), "height": str(htex.GetPath()),
           "st": str(st.GetPath())}
    if displacement == "height":
        h_src = htex
        if texfmt.integer:  # (h + A) / 2A → h
            a = float(height_range)
            hm = _shader(stage, mp, "heightScale", "ND_multiply_float")
            hm.CreateInput("in1", tn.Float).ConnectToSource(htex.ConnectableAPI(), "out")
            hm.CreateInput("in2", tn.Float).Set(2.0 * a)
            hm.CreateOutput("out", tn.Float)
            h_src = _shader(stage, mp, "heightOffset", "ND_add_float")
            h_src.CreateInput("in1", tn.Float).ConnectToSource(hm.ConnectableAPI(), "out")
            h_src.CreateInput("in2", tn.Float).Set(-a)
            h_src.CreateOutput("out", tn.Float)
        disp = _shader(stage, mp, "displacement", "ND_displacement_float")
        disp.CreateInput("displacement", tn.Float).ConnectToSource(h_src.ConnectableAPI(),
                                                                   "out")
        disp.CreateInput("scale", tn.Float).Set(1.0)
        disp.CreateOutput("out", tn.Token)
        material.CreateDisplacementOutput("mtlx").ConnectToSource(disp.ConnectableAPI(), "out")
    return out


def _value_string(value) -> str:
    """A USD value as a MaterialX value string (``0.5, 0.5, 1``)."""
    if hasattr(value, "path"):  # Sdf.AssetPath
        return value.path
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | str):
        return str(value)
    return ", ".join(repr(float(x)) for x in value)


def materialx_document(stage, material_path: str, time=None):
    """A MaterialX ``Document`` of the network authored in ``material_path`` at
    ``time`` (the ``ND_*`` shaders, each a node of its node definition, plus a
    ``surfacematerial``), with the standard library imported so that
    ``doc.validate()`` checks node definitions, input names, types and connections.
    """
    import MaterialX as mx
    from pxr import Usd, UsdShade

    t = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    lib = _library()
    doc = mx.createDocument()
    doc.importLibrary(lib)
    mat = UsdShade.Material(stage.GetPrimAtPath(material_path))
    shaders = [UsdShade.Shader(p) for p in mat.GetPrim().GetChildren()
               if p.GetName().startswith(PREFIX)]
    nodes = {}
    for sh in shaders:
        node_id = sh.GetIdAttr().Get()
        nd = lib.getNodeDef(node_id)
        if nd is None:
            raise ValueError(f"{sh.GetPath()}: {node_id} is no MaterialX node definition")
        nodes[sh.GetPath().name] = (sh, doc.addNodeInstance(nd, sh.GetPath().name))
    for sh, node in nodes.values():
        nd = lib.getNodeDef(sh.GetIdAttr().Get())
        for inp in sh.GetInputs():
            ndi = nd.getActiveInput(inp.GetBaseName())
            if ndi is None:
                raise ValueError(f"{sh.GetPath()}: no input {inp.GetBaseName()!r} in "
                                 f"{nd.getName()}")
            mi = node.addInput(inp.GetBaseName(), ndi.getType())
            src = inp.GetConnectedSources()[0]
            if src:
                mi.setNodeName(src[0].source.GetPath().name)
            else:
                mi.setValueString(_value_string(inp.Get(t)))
    sm = doc.addNode("surfacematerial", "skinWrinkles_material", "material")
    for terminal, out in (("surfaceshader", mat.GetSurfaceOutput("mtlx")),
                          ("displacementshader", mat.GetDisplacementOutput("mtlx"))):
        src = out.GetConnectedSources()[0] if out else []
        if src:
            sm.addInput(terminal, terminal).setNodeName(src[0].source.GetPath().name)
    return doc


def write_mtlx(doc, path) -> None:
    """Write a MaterialX document as a ``.mtlx`` file (the library not included)."""
    import MaterialX as mx

    opts = mx.XmlWriteOptions()
    opts.writeXIncludeEnable = False
    opts.elementPredicate = lambda elem: not elem.hasSourceUri()
    mx.writeToXmlFile(doc, str(path), opts)
