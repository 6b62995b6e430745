"""The processor's output layer (DESIGN §5).

OUTPUT is a new layer that sublayers INPUT (by a relative path) and copies its
stage metadata. Every opinion the processor authors lives in it:

- material: the input's materials are never modified (other prims may be bound to
  them). A mesh whose bound material has a UsdPreviewSurface gets a derived material
  of its own that specializes it (every other input kept), with ``inputs:normal``
  (and ``inputs:displacement``) connected to the wrinkle textures; otherwise a new
  PreviewSurface material is created and bound;
- time-sampled ``inputs:file`` on the two ``UsdUVTexture`` shaders and the
  ``skinWrinkles:heightMap`` / ``normalMap`` asset attributes, each with the rest
  frame's (the run's first frame's) texture as its default value too, as are the
  time-sampled primvars and shader inputs a material reads (importers that read
  only defaults, Blender's among them, still get a texture);
- ``skinWrinkles:curve:<name>:polyline`` (once) and time-sampled ``heights`` and
  ``strains``; the ``primvars:skinWrinkles:*`` strain primvars; guide
  BasisCurves of the wrinkle lines (``--guides layer``: in ``<stem>.guides.usdc``, a
  layer of their own that the root sublayers; ``--guides none``: none).

When OUTPUT ends in ``.usda`` the time samples go into ``<stem>.data.usdc``
beside it (sublayered by the small ``.usda`` root), because crate files are much
faster to write and open. Layers are written last and atomically (temporary file
in the destination folder + ``os.replace``); the data layer is replaced before
the root, so a root on disk never names missing data; both are exported (and fsynced)
before either is renamed, so a failed write leaves no orphan data layer.

Every time sample goes through one writer, :meth:`OutputLayer._put`, under typed
keys (:class:`SampleKind`, :class:`SampleKey`): :meth:`OutputLayer.prepare_samples`
creates the specs of a mesh's frame samples and :meth:`OutputLayer.write_frame` writes
what the strain pass measures at one frame, the curve activations and the activation
view's colours included (each a function of that frame alone). Samples are written with Sdf calls
inside ``Sdf.ChangeBlock`` after the specs exist (numpy → Vt via ``FromNumpy``).
"""

from __future__ import annotations

import enum
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.atomic import atomic_path
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.usd.scopes import anchor_path

log = logging.getLogger("usdskin_wrinkles.usd.output_layer")

__all__ = ["OutputLayer", "MeshOutput", "FrameValues", "SampleKind",
           "SampleKey", "relpath", "atomic_export", "export_together"]

_COPIED_METADATA = ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode",
                    "upAxis", "metersPerUnit")


def relpath(target: str | os.PathLike, start_dir: str | os.PathLike) -> str:
    """Relative asset path from ``start_dir`` to ``target`` with forward slashes (``./x``)."""
    rel = os.path.relpath(os.path.abspath(target), os.path.abspath(start_dir))
    rel = rel.replace(os.sep, "/")
    return rel if rel.startswith(".") else "./" + rel


def _export_to(layer, tmp: str, dest: Path) -> None:
    """``layer.Export(tmp)`` with every failure (disk full, file-size limit, USD error)
    as one :class:`WrinkleError` naming ``dest``."""
    from pxr import Tf

    try:
        ok = layer.Export(tmp)
    except Tf.ErrorException as exc:
        from usdskin_wrinkles.usd.stages import usd_error_text

        raise WrinkleError(f"USD could not write the layer: {usd_error_text(exc)}",
                           attr=str(dest)) from None
    if not ok:
        raise WrinkleError("USD could not write the layer", attr=str(dest))


def atomic_export(layer, path: Path) -> None:
    """Export an Sdf layer to ``path`` atomically (:func:`..atomic.atomic_path`: temp file
    in the folder, ordinary permissions, fsync, ``os.replace``)."""
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            _export_to(layer, tmp, path)
    except OSError as exc:
        raise WrinkleError(f"cannot write the layer: {exc.strerror or exc}",
                           attr=str(path)) from None


def export_together(pairs: list[tuple[object, Path]]) -> None:
    """Write several layers all or nothing: each is exported to a temporary file beside
    its destination (fsynced), and only when every export succeeded are they renamed
    into place, in the order given. A failure (disk full, file-size limit, an
    interrupt) removes every temporary file and leaves the destinations as they were.
    """
    import tempfile

    from usdskin_wrinkles.core.atomic import fsync_dir, fsync_file, new_file_mode

    temps: list[tuple[str, Path]] = []
    try:
        for layer, dest in pairs:
            dest = Path(dest)
            fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}.", suffix=dest.suffix,
                                       dir=dest.parent)
            os.close(fd)
            temps.append((tmp, dest))
            _export_to(layer, tmp, dest)
            os.chmod(tmp, new_file_mode())
            fsync_file(tmp)
        for tmp, dest in temps:
            os.replace(tmp, dest)
        for folder in {d.parent for _, d in temps}:
            fsync_dir(folder)
    except OSError as exc:
        where = temps[-1][1] if temps else Path(pairs[0][1])
        raise WrinkleError(f"cannot write the layer: {exc.strerror or exc}",
                           attr=str(where)) from None
    finally:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)


class SampleKind(enum.Enum):
    """What a time sample of a processed mesh is (its spec: :data:`_SAMPLE_SPECS`)."""

    HEIGHT_FILE = "height texture file"          #: the height UsdUVTexture's inputs:file
    NORMAL_FILE = "normal texture file"          #: the normal UsdUVTexture's inputs:file
    EXTRA_HEIGHT_FILE = "extra height file"      #: ``--material both``: MaterialX image
    EXTRA_NORMAL_FILE = "extra normal file"
    HEIGHT_MAP = "skinWrinkles:heightMap"
    NORMAL_MAP = "skinWrinkles:normalMap"
    CURVE_HEIGHTS = "curve heights"              #: per curve (part: its name)
    CURVE_STRAINS = "curve strains"
    CURVE_ACTIVATION = "curve activation"        #: [0, 1], per curve
    CURVE_ACTIVATION_RAW = "curve activation raw"  #: unclamped, per curve
    STRAIN = "strain primvar"
    STRAIN_DIRECTION = "strain direction primvar"
    COMPRESSION = "compression primvar"
    COMPRESSION_COLOR = "compression colour primvar"  #: the compression view's ramp
    GUIDES = "guide points"
    ACTIVATION_VIEW = "activation view scale"    #: the first three activations


@dataclass(frozen=True)
class SampleKey:
    """One time-sampled attribute of a mesh's outputs: its kind and, for per-curve and
    extra-texture kinds, the curve name or the texture's index."""

    kind: SampleKind
    part: str | int = ""


@dataclass(frozen=True)
class _SampleSpec:
    #: the prim: a :class:`MeshOutput` path field (``extra_<kind>``: its extra_tex list)
    prim: str
    #: the attribute; ``{part}`` is the key's part
    attr: str
    type_name: str
    interpolation: str | None = None


_SAMPLE_SPECS = {
    SampleKind.HEIGHT_FILE: _SampleSpec("height_tex", "inputs:file", "Asset"),
    SampleKind.NORMAL_FILE: _SampleSpec("normal_tex", "inputs:file", "Asset"),
    SampleKind.EXTRA_HEIGHT_FILE: _SampleSpec("extra_height", "inputs:file", "Asset"),
    SampleKind.EXTRA_NORMAL_FILE: _SampleSpec("extra_normal", "inputs:file", "Asset"),
    SampleKind.HEIGHT_MAP: _SampleSpec("mesh_path", "skinWrinkles:heightMap", "Asset"),
    SampleKind.NORMAL_MAP: _SampleSpec("mesh_path", "skinWrinkles:normalMap", "Asset"),
    SampleKind.CURVE_HEIGHTS: _SampleSpec("mesh_path", "skinWrinkles:curve:{part}:heights",
                                          "FloatArray"),
    SampleKind.CURVE_STRAINS: _SampleSpec("mesh_path", "skinWrinkles:curve:{part}:strains",
                                          "FloatArray"),
    SampleKind.CURVE_ACTIVATION: _SampleSpec("mesh_path",
                                             "skinWrinkles:curve:{part}:activation", "Float"),
    SampleKind.CURVE_ACTIVATION_RAW: _SampleSpec(
        "mesh_path", "skinWrinkles:curve:{part}:activationRaw", "Float"),
    SampleKind.STRAIN: _SampleSpec("mesh_path", "primvars:skinWrinkles:strain",
                                   "Float2Array", "uniform"),
    SampleKind.STRAIN_DIRECTION: _SampleSpec("mesh_path",
                                             "primvars:skinWrinkles:strainDirection",
                                             "Vector3fArray", "uniform"),
    SampleKind.COMPRESSION: _SampleSpec("mesh_path", "primvars:skinWrinkles:compression",
                                        "FloatArray", "vertex"),
    SampleKind.COMPRESSION_COLOR: _SampleSpec("mesh_path",
                                              "primvars:skinWrinkles:compressionColor",
                                              "Color3fArray", "vertex"),
    SampleKind.GUIDES: _SampleSpec("guides_path", "points", "Point3fArray"),
    SampleKind.ACTIVATION_VIEW: _SampleSpec("view_tex", "inputs:scale", "Float4"),
}


#: kinds whose time samples also get a default value, the rest frame's (the run's first
#: frame): the asset paths and the primvars and shader inputs a material reads; many
#: importers and engines (Blender's USD importer among them) read only the default
_DEFAULTED = frozenset({
    SampleKind.HEIGHT_FILE, SampleKind.NORMAL_FILE, SampleKind.EXTRA_HEIGHT_FILE,
    SampleKind.EXTRA_NORMAL_FILE, SampleKind.HEIGHT_MAP, SampleKind.NORMAL_MAP,
    SampleKind.COMPRESSION_COLOR, SampleKind.ACTIVATION_VIEW})


@dataclass(frozen=True)
class FrameValues:
    """Every opinion of one mesh at one frame (:meth:`OutputLayer.write_frame`).

    Attributes:
        height_file, normal_file: asset paths of the frame's textures (relative to the
            output layer; ``<UDIM>`` for tiled textures).
        curve_heights: per curve of the mesh, ``(M_c,)`` final bulge heights.
        curve_strains: per curve, ``(M_c,)`` across-wrinkle strains ``λ − 1``.
        strain: ``(P, 2)`` principal strains per polygon (uniform primvar).
        strain_direction: ``(P, 3)`` first principal direction (uniform primvar).
        compression: ``(V,)`` per-point compression (vertex primvar).
        guides: ``(N, 3)`` guide-curve points.
        activation: ``(C,)`` the frame's curve activations in [0, 1]
            (``skinWrinkles:curve:<name>:activation``; the activation view's scale).
        activation_raw: ``(C,)`` the unclamped ratios (``...:activationRaw``).
    """

    height_file: str
    normal_file: str
    curve_heights: tuple[np.ndarray, ...] = ()
    curve_strains: tuple[np.ndarray, ...] = ()
    strain: np.ndarray | None = None
    strain_direction: np.ndarray | None = None
    compression: np.ndarray | None = None
    guides: np.ndarray | None = None
    activation: np.ndarray | None = None
    activation_raw: np.ndarray | None = None


@dataclass
class MeshOutput:
    """Paths authored for one mesh."""

    mesh_path: str
    material_path: str = ""
    normal_tex: str = ""
    height_tex: str = ""
    reader: str = ""
    guides_path: str = ""
    curve_names: list[str] = field(default_factory=list)
    created_material: bool = False
    #: further texture shaders whose ``inputs:file`` follows the frames (``--material
    #: both``: the MaterialX images), by kind
    extra_tex: dict = field(default_factory=dict)
    #: the activation view's band texture shader (``usd.view_variants``), if any
    view_tex: str = ""

    def sample_prim(self, key: SampleKey) -> str:
        """The prim path that holds the time samples of ``key``."""
        role = _SAMPLE_SPECS[key.kind].prim
        if role.startswith("extra_"):
            return self.extra_tex[role[len("extra_"):]][int(key.part)]
        return getattr(self, role)


class OutputLayer:
    """Build the output layer(s) of a run in memory and save them atomically.

    Args:
        input_path: the input stage's root layer file.
        output_path: OUTPUT (``.usda``, ``.usdc`` or ``.usd``).
        input_stage: the composed input stage (read only).
        tool: the subcommand named in the root layer's comment
            (``"Written by usdskin-wrinkles <tool>; sublayers the input."``).
        comment: the whole comment instead (overrides ``tool``).
        guides: ``"output"`` (the guide curves in the output's layers) or ``"layer"``
            (in ``<stem>.guides.usdc`` beside OUTPUT, sublayered by the root after the
            data layer; issue 23); ``"none"`` is the caller's (it defines none).
    """

    def __init__(self, input_path: str | os.PathLike, output_path: str | os.PathLike,
                 input_stage, tool: str = "process", comment: str | None = None,
                 guides: str = "output") -> None:
        from pxr import Sdf, Usd

        self.input_path = Path(input_path).resolve()
        self.output_path = Path(output_path).resolve()
        self.out_dir = self.output_path.parent
        if self.output_path == self.input_path:
            raise WrinkleError("OUTPUT must differ from INPUT (the input is never written)",
                               attr=str(output_path))
        self.split = self.output_path.suffix == ".usda"
        self.data_path = (self.output_path.with_name(self.output_path.stem + ".data.usdc")
                          if self.split else None)
        src = input_stage.GetRootLayer()
        self.root = Sdf.Layer.CreateAnonymous(".usda")
        self.data = Sdf.Layer.CreateAnonymous(".usdc") if self.split else self.root
        if src.HasDefaultPrim():
            self.root.defaultPrim = src.defaultPrim
        sroot, droot = src.pseudoRoot, self.root.pseudoRoot
        for key in _COPIED_METADATA:
            if sroot.HasInfo(key):
                droot.SetInfo(key, sroot.GetInfo(key))
        # a sublayer without timeCodesPerSecond is retimed (DESIGN §6)
        self.root.timeCodesPerSecond = input_stage.GetTimeCodesPerSecond()
        if not sroot.HasInfo("framesPerSecond"):
            self.root.framesPerSecond = input_stage.GetFramesPerSecond()
        if self.split:
            self.data.timeCodesPerSecond = self.root.timeCodesPerSecond
            self.data.framesPerSecond = self.root.framesPerSecond
            # marks the data layer as this tool's (never overwritten without --force)
            self.data.comment = (f"Written by usdskin-wrinkles {tool}: the time samples of "
                                 f"{self.output_path.name}.")
        self.root.comment = (comment if comment is not None
                             else f"Written by usdskin-wrinkles {tool}; sublayers the input.")
        #: the guide curves' own layer (``guides="layer"``) and its file, else None
        self.guides_layer = self.guides_file = None
        if guides == "layer":
            self.guides_file = self.output_path.with_name(self.output_path.stem
                                                          + ".guides.usdc")
            self.guides_layer = Sdf.Layer.CreateAnonymous(".usdc")
            self.guides_layer.timeCodesPerSecond = self.root.timeCodesPerSecond
            self.guides_layer.framesPerSecond = self.root.framesPerSecond
            self.guides_layer.comment = (f"Written by usdskin-wrinkles {tool}: the guide "
                                         f"curves of {self.output_path.name}.")
        # While authoring, sublayer by absolute paths; rewritten relative on save.
        subs = (([self.data.identifier] if self.split else [])
                + ([self.guides_layer.identifier] if self.guides_layer else [])
                + [str(self.input_path)])
        self.root.subLayerPaths = subs
        self.stage = Usd.Stage.Open(self.root)
        self.stage.SetEditTarget(Usd.EditTarget(self.root))
        #: ``(mesh path, SampleKey)`` → the attribute path of its samples
        self._sample_specs: dict[tuple[str, SampleKey], str] = {}
        #: attribute path → the time of its default value (the earliest sample written)
        self._default_times: dict[str, float] = {}

    # -- helpers -------------------------------------------------------------------
    def _prim_spec(self, layer, path):
        from pxr import Sdf

        return Sdf.CreatePrimInLayer(layer, Sdf.Path(str(path)))

    def attr_spec(self, layer, prim_path: str, name: str, type_name, variability=None,
                  custom: bool = False):
        """Create (or fetch) an attribute spec in ``layer`` and return it."""
        from pxr import Sdf

        prim = self._prim_spec(layer, prim_path)
        full = Sdf.Path(str(prim_path)).AppendProperty(name)
        spec = layer.GetAttributeAtPath(full)
        if spec is None:
            spec = Sdf.AttributeSpec(prim, name, type_name,
                                     variability or Sdf.VariabilityVarying, custom)
        return spec

    # -- material --------------------------------------------------------------------
    def setup_material(self, mesh_prim, uv_primvar: str, fmt, taken: set[str],
                       height_range: float = 1.0, displacement: str = "none",
                       material: str = "preview") -> MeshOutput:
        """Derive (or create) the wrinkle PreviewSurface material of a mesh; see module doc.

        ``fmt``: a ``core.texformat.TextureFormat`` or its name. ``height_range`` A:
        16-bit PNG heights store ``(h + A) / 2A``, undone by the height texture's scale
        and bias; A is also the largest displaced height (the displacement bound).
        ``displacement``: ``"height"`` connects the height texture to the surface's
        ``inputs:displacement`` and the Material's ``outputs:displacement`` and authors
        the bound (:func:`.displacement.author_bound`); ``"none"`` leaves both alone
        (the normal map alone shows the wrinkles). ``material``: ``"preview"`` (the
        UsdPreviewSurface network), ``"materialx"`` (a MaterialX network instead,
        :mod:`.materialx`) or ``"both"``.
        """
        from pxr import Sdf, UsdShade

        from usdskin_wrinkles.core.texformat import TextureFormat

        tf = TextureFormat.of(fmt)
        if displacement not in ("none", "height"):
            raise WrinkleError(f"--displacement must be none or height, got {displacement!r}")

        out = MeshOutput(mesh_path=str(mesh_prim.GetPath()))
        stage = self.stage
        prim = stage.GetPrimAtPath(mesh_prim.GetPath())
        mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        surface = None
        if mat:
            shader = mat.ComputeSurfaceSource()[0]
            if (shader and shader.GetIdAttr().Get() == "UsdPreviewSurface"
                    and shader.GetPath().HasPrefix(mat.GetPath())):
                surface = shader
        if surface is not None:
            # never modify the input's material (other prims may be bound to it): a
            # derived material of this mesh specializes it (keeps every input and
            # follows later edits of it) and gets the wrinkle network
            mat, surface = self._derive_material(prim, mat, surface, taken)
        else:
            scope = anchor_path(prim).AppendChild("SkinWrinklesMaterials")
            if not stage.GetPrimAtPath(scope):
                stage.DefinePrim(scope, "Scope")
            mat = UsdShade.Material.Define(stage, scope.AppendChild(prim.GetName()))
            surface = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
            surface.CreateIdAttr("UsdPreviewSurface")
            surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.8, 0.62, 0.52))
            surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
            mat.CreateSurfaceOutput().ConnectToSource(
                surface.ConnectableAPI(), "surface")
            UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)
            out.created_material = True
        taken.add(str(mat.GetPath()))
        mpath = mat.GetPath()
        if material not in ("preview", "materialx", "both"):
            raise WrinkleError("--material must be preview, materialx or both, got "
                               f"{material!r}")
        if material != "materialx":
            ntex, htex, reader = self._preview_network(mpath, surface, uv_primvar, tf,
                                                       height_range, displacement)
            out.normal_tex, out.height_tex = str(ntex.GetPath()), str(htex.GetPath())
            out.reader = str(reader.GetPath())
        if material != "preview":
            from usdskin_wrinkles.usd.materialx import author_materialx

            mx = author_materialx(stage, mat, surface, uv_primvar, tf, displacement,
                                  float(height_range))
            if material == "materialx":
                out.normal_tex, out.height_tex = mx["normal"], mx["height"]
                out.reader = mx["st"]
            else:
                out.extra_tex = {"normal": [mx["normal"]], "height": [mx["height"]]}
        if displacement == "height":
            from usdskin_wrinkles.usd.displacement import author_bound

            author_bound(prim, float(height_range))
        prim.CreateRelationship("skinWrinkles:material", custom=False).SetTargets([mpath])
        out.material_path = str(mpath)
        return out

    def _derive_material(self, prim, base, surface, taken: set[str]):
        """The wrinkle material of ``prim`` derived from its bound material ``base``
        (whose UsdPreviewSurface ``surface`` lies inside it): a new Material beside
        ``base``, ``<base>_<mesh>_skinWrinkles`` (``<base>_<mesh path>_skinWrinkles``
        when another mesh of the same name took that), that specializes ``base``
        (``UsdShadeMaterial.SetBaseMaterial``: every shader and input of ``base``
        composes into it, and later edits of ``base`` show through), bound to
        ``prim`` alone for every purpose that resolved to ``base``. Each processed
        mesh has its own texture folder (its own texture set), so no two share one.
        Returns ``(derived material, its surface shader)``."""
        from pxr import UsdShade

        stage = self.stage
        bpath = base.GetPath()
        parent = bpath.GetParentPath()
        if bpath.GetPrefixes()[0] != prim.GetPath().GetPrefixes()[0]:
            # the base lies under another root prim: keep the derived material where a
            # reference through the mesh's root keeps it (issue 23)
            parent = anchor_path(prim).AppendChild("SkinWrinklesMaterials")
            if not stage.GetPrimAtPath(parent):
                stage.DefinePrim(parent, "Scope")
        new_path = parent.AppendChild(f"{bpath.name}_{prim.GetName()}_skinWrinkles")
        if str(new_path) in taken:
            joined = "_".join(str(prim.GetPath()).strip("/").split("/"))
            new_path = parent.AppendChild(f"{bpath.name}_{joined}_skinWrinkles")
        derived = UsdShade.Material.Define(stage, new_path)
        derived.SetBaseMaterial(base)
        binding = UsdShade.MaterialBindingAPI.Apply(prim)
        binding.Bind(derived)
        for purpose in (UsdShade.Tokens.preview, UsdShade.Tokens.full):
            bound, _ = binding.ComputeBoundMaterial(purpose)
            if bound and bound.GetPath() == bpath:
                binding.Bind(derived, materialPurpose=purpose)
        return derived, UsdShade.Shader.Get(stage,
                                            surface.GetPath().ReplacePrefix(bpath, new_path))

    def _preview_network(self, mpath, surface, uv_primvar: str, tf, height_range: float,
                         displacement: str):
        """The UsdPreviewSurface wrinkle network in material ``mpath``: a primvar reader,
        the normal and height ``UsdUVTexture`` shaders (raw, clamped, scale/bias for
        integer files and DirectX), connected to ``surface``'s normal (and
        displacement, with the Material's ``outputs:displacement``). Returns
        ``(normal texture, height texture, reader)``."""
        from pxr import Sdf, UsdShade

        mat = UsdShade.Material(self.stage.GetPrimAtPath(mpath))
        reader = UsdShade.Shader.Define(self.stage, mpath.AppendChild("skinWrinkles_stReader"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set(uv_primvar)
        reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        texs = {}
        for kind in ("normal", "height"):
            tex = UsdShade.Shader.Define(self.stage,
                                         mpath.AppendChild(f"skinWrinkles_{kind}Tex"))
            tex.CreateIdAttr("UsdUVTexture")
            tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
                reader.ConnectableAPI(), "result")
            # data, not colour: the asset's colour space (USD 23.11+ attribute metadata)
            tex.CreateInput("file", Sdf.ValueTypeNames.Asset).GetAttr().SetColorSpace("raw")
            tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
            tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
            tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
            texs[kind] = tex
        ntex = texs["normal"]
        g = tf.green_sign  # DirectX files store -Y: a negative green scale undoes it
        if tf.unsigned_normals:  # n·0.5 + 0.5 (PNG, and EXR unless signed): scale 2, bias -1
            ntex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((2.0, 2.0 * g, 2.0, 1.0))
            ntex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((-1.0, -g, -1.0, 0.0))
        elif g < 0:
            ntex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((1.0, -1.0, 1.0, 1.0))
        ntex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        if tf.integer:
            a = float(height_range)
            htex = texs["height"]
            htex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((2 * a, 2 * a, 2 * a, 1.0))
            htex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((-a, -a, -a, 0.0))
        texs["height"].CreateOutput("r", Sdf.ValueTypeNames.Float)
        surface.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
            ntex.ConnectableAPI(), "rgb")
        if displacement == "height":
            surface.CreateInput("displacement", Sdf.ValueTypeNames.Float).ConnectToSource(
                texs["height"].ConnectableAPI(), "r")
            surface.CreateOutput("displacement", Sdf.ValueTypeNames.Token)
            mat.CreateDisplacementOutput().ConnectToSource(surface.ConnectableAPI(),
                                                           "displacement")
        return ntex, texs["height"], reader

    # -- static opinions ---------------------------------------------------------------
    def set_projected_uv(self, mesh_path: str, name: str, uv_face_varying: np.ndarray) -> None:
        """Author projected UVs ``(N, 2)`` (one per face-vertex) as the faceVarying
        primvar ``primvars:<name>`` (faceVarying keeps a cylindrical seam split)."""
        from pxr import Sdf, UsdGeom, Vt

        prim = self.stage.GetPrimAtPath(mesh_path)
        pv = UsdGeom.PrimvarsAPI(prim).CreatePrimvar(name, Sdf.ValueTypeNames.TexCoord2fArray,
                                                    UsdGeom.Tokens.faceVarying)
        pv.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(uv_face_varying, np.float32)))

    def set_polyline(self, mesh_path: str, curve: str, uv_polyline: np.ndarray) -> None:
        """Author ``skinWrinkles:curve:<curve>:polyline`` (texture space, once)."""
        from pxr import Sdf, Vt

        prim = self.stage.GetPrimAtPath(mesh_path)
        a = prim.CreateAttribute(f"skinWrinkles:curve:{curve}:polyline",
                                 Sdf.ValueTypeNames.TexCoord2fArray, custom=False)
        a.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(uv_polyline, np.float32)))

    def _guides_target(self):
        """An edit context on the guides' layer (the root when they have none)."""
        from pxr import Usd

        return Usd.EditContext(self.stage, self.guides_layer or self.root)

    def define_guides(self, mesh_prim, names: list[str], counts: list[int]) -> str:
        """Define guide BasisCurves (linear, purpose guide) beside the mesh; returns path."""
        from pxr import Sdf

        # a gprim may not nest under a gprim (usdGeom EncapsulationChecker): a root
        # mesh's guides stay a root prim beside it (a reference through the mesh drops
        # them; --guides none leaves them out)
        parent = mesh_prim.GetParent()
        base = Sdf.Path.absoluteRootPath if parent.IsPseudoRoot() else parent.GetPath()
        path = base.AppendChild(f"{mesh_prim.GetName()}_skinWrinkleGuides")
        with self._guides_target():
            return self._define_guides(path, names, counts)

    def _define_guides(self, path, names: list[str], counts: list[int]) -> str:
        from pxr import UsdGeom, Vt

        curves = UsdGeom.BasisCurves.Define(self.stage, path)
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreatePurposeAttr(UsdGeom.Tokens.guide)
        curves.CreateCurveVertexCountsAttr([int(c) for c in counts])
        curves.CreateWidthsAttr([0.0])
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        curves.CreateDisplayColorAttr([(1.0, 0.2, 0.1)])
        curves.GetPrim().SetCustomDataByKey("skinWrinkles:curves", Vt.StringArray(list(names)))
        return str(path)

    def set_guide_points(self, mo: MeshOutput, points: np.ndarray) -> None:
        """Default (non-animated) points ``(N, 3)`` of the guide curves."""
        from pxr import UsdGeom, Vt

        curves = UsdGeom.BasisCurves(self.stage.GetPrimAtPath(mo.guides_path))
        with self._guides_target():
            curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(
                np.ascontiguousarray(points, np.float32)))

    def set_static_assets(self, mo: MeshOutput, height: str, normal: str) -> None:
        """Non-animated bake: one default ``inputs:file`` per texture and asset attr."""
        from pxr import Sdf

        prim = self.stage.GetPrimAtPath(mo.mesh_path)
        self.stage.GetPrimAtPath(mo.height_tex).GetAttribute("inputs:file").Set(
            Sdf.AssetPath(height))
        self.stage.GetPrimAtPath(mo.normal_tex).GetAttribute("inputs:file").Set(
            Sdf.AssetPath(normal))
        for kind, paths in mo.extra_tex.items():
            for path in paths:
                self.stage.GetPrimAtPath(path).GetAttribute("inputs:file").Set(
                    Sdf.AssetPath(height if kind == "height" else normal))
        prim.CreateAttribute("skinWrinkles:heightMap", Sdf.ValueTypeNames.Asset,
                             custom=False).Set(Sdf.AssetPath(height))
        prim.CreateAttribute("skinWrinkles:normalMap", Sdf.ValueTypeNames.Asset,
                             custom=False).Set(Sdf.AssetPath(normal))

    # -- time samples: the one writer ---------------------------------------------------
    def _register(self, mo: MeshOutput, key: SampleKey) -> str:
        """Create (once) the data-layer spec of ``key``'s samples; returns its path."""
        from pxr import Sdf

        full = (mo.mesh_path, key)
        if full not in self._sample_specs:
            spec_of = _SAMPLE_SPECS[key.kind]
            ppath, name = mo.sample_prim(key), spec_of.attr.format(part=key.part)
            spec = self.attr_spec(self._sample_layer(key), ppath, name,
                                  getattr(Sdf.ValueTypeNames, spec_of.type_name))
            if spec_of.interpolation is not None:
                spec.SetInfo("interpolation", spec_of.interpolation)
            self._sample_specs[full] = f"{ppath}.{name}"
        return self._sample_specs[full]

    def _sample_layer(self, key: SampleKey):
        """The layer that holds ``key``'s samples: the guides' own layer for the guide
        points (``guides="layer"``), else the data layer."""
        if key.kind is SampleKind.GUIDES and self.guides_layer is not None:
            return self.guides_layer
        return self.data

    def _put(self, mo: MeshOutput, frames) -> None:
        """The one writer of time samples: ``frames`` ``[(time, {SampleKey: value})]``
        into the specs registered for ``mo`` (keys never registered are skipped), with
        Sdf calls inside one ``Sdf.ChangeBlock``. Keys of :data:`_DEFAULTED` kinds also
        get the earliest time's value as the spec's default (in the same layer, so the
        time samples still win wherever a time is asked for)."""
        from pxr import Sdf

        with Sdf.ChangeBlock():
            for time, samples in frames:
                for key, val in samples.items():
                    attr_path = self._sample_specs.get((mo.mesh_path, key))
                    if attr_path is None:
                        continue
                    path, layer = Sdf.Path(attr_path), self._sample_layer(key)
                    layer.SetTimeSample(path, float(time), val)
                    if key.kind in _DEFAULTED and float(time) < self._default_times.get(
                            attr_path, float("inf")):
                        self._default_times[attr_path] = float(time)
                        layer.GetAttributeAtPath(path).default = val

    def prepare_samples(self, mo: MeshOutput, with_primvars: bool, with_guides: bool) -> None:
        """Create every spec of the samples :meth:`write_frame` writes for a mesh."""
        keys = [SampleKey(SampleKind.HEIGHT_FILE), SampleKey(SampleKind.NORMAL_FILE),
                SampleKey(SampleKind.HEIGHT_MAP), SampleKey(SampleKind.NORMAL_MAP)]
        for kind, paths in mo.extra_tex.items():
            extra = (SampleKind.EXTRA_HEIGHT_FILE if kind == "height"
                     else SampleKind.EXTRA_NORMAL_FILE)
            keys += [SampleKey(extra, i) for i in range(len(paths))]
        for c in mo.curve_names:
            keys += [SampleKey(SampleKind.CURVE_HEIGHTS, c),
                     SampleKey(SampleKind.CURVE_STRAINS, c),
                     SampleKey(SampleKind.CURVE_ACTIVATION, c),
                     SampleKey(SampleKind.CURVE_ACTIVATION_RAW, c)]
        if mo.view_tex and mo.curve_names:
            keys.append(SampleKey(SampleKind.ACTIVATION_VIEW))
        if with_guides and mo.guides_path:
            keys.append(SampleKey(SampleKind.GUIDES))
        if with_primvars:
            keys += [SampleKey(k) for k in (SampleKind.STRAIN, SampleKind.STRAIN_DIRECTION,
                                            SampleKind.COMPRESSION,
                                            SampleKind.COMPRESSION_COLOR)]
        for key in keys:
            self._register(mo, key)

    def write_frame(self, mo: MeshOutput, time: float | None, values: FrameValues) -> None:
        """Write one mesh's strain-pass opinions at one frame.

        ``time`` None (a static bake): default values of the texture files, the asset
        attributes and the guide points (no time samples; curve heights and strains
        are not authored). Otherwise time samples through :meth:`_put` into the specs
        :meth:`prepare_samples` created (keys it did not create are skipped).
        """
        if time is None:
            self.set_static_assets(mo, values.height_file, values.normal_file)
            if values.guides is not None and mo.guides_path:
                self.set_guide_points(mo, values.guides)
            return
        from pxr import Sdf, Vt

        def floats(a: np.ndarray) -> Vt.FloatArray:
            return Vt.FloatArray.FromNumpy(np.ascontiguousarray(a, np.float32))

        def vec3(a: np.ndarray) -> Vt.Vec3fArray:
            return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(a, np.float32))

        K = SampleKind
        v = values
        height, normal = Sdf.AssetPath(v.height_file), Sdf.AssetPath(v.normal_file)
        samples = {SampleKey(K.HEIGHT_FILE): height, SampleKey(K.NORMAL_FILE): normal,
                   SampleKey(K.HEIGHT_MAP): height, SampleKey(K.NORMAL_MAP): normal}
        for kind, paths in mo.extra_tex.items():
            extra, val = ((K.EXTRA_HEIGHT_FILE, height) if kind == "height"
                          else (K.EXTRA_NORMAL_FILE, normal))
            for i in range(len(paths)):
                samples[SampleKey(extra, i)] = val
        for kind, per_curve in ((K.CURVE_HEIGHTS, v.curve_heights),
                                (K.CURVE_STRAINS, v.curve_strains)):
            if per_curve:
                for name, a in zip(mo.curve_names, per_curve, strict=True):
                    samples[SampleKey(kind, name)] = floats(a)
        if v.strain is not None:
            samples[SampleKey(K.STRAIN)] = Vt.Vec2fArray.FromNumpy(
                np.ascontiguousarray(v.strain, np.float32))
        if v.strain_direction is not None:
            samples[SampleKey(K.STRAIN_DIRECTION)] = vec3(v.strain_direction)
        if v.compression is not None:
            from usdskin_wrinkles.usd.view_variants import compression_color

            samples[SampleKey(K.COMPRESSION)] = floats(v.compression)
            samples[SampleKey(K.COMPRESSION_COLOR)] = Vt.Vec3fArray.FromNumpy(
                compression_color(v.compression))
        if v.guides is not None:
            samples[SampleKey(K.GUIDES)] = vec3(v.guides)
        if v.activation is not None:
            from pxr import Gf

            act = np.asarray(v.activation, np.float64).reshape(len(mo.curve_names))
            raw = np.asarray(v.activation_raw if v.activation_raw is not None
                             else v.activation, np.float64).reshape(act.shape)
            for ci, name in enumerate(mo.curve_names):
                samples[SampleKey(K.CURVE_ACTIVATION, name)] = float(act[ci])
                samples[SampleKey(K.CURVE_ACTIVATION_RAW, name)] = float(raw[ci])
            n = min(3, len(act))  # the activation view: R, G, B of the first three
            samples[SampleKey(K.ACTIVATION_VIEW)] = Gf.Vec4f(
                *[float(act[i]) if i < n else 0.0 for i in range(3)], 1.0)
        self._put(mo, [(time, samples)])

    # -- save ----------------------------------------------------------------------------
    def save(self, verdict=None) -> list[Path]:
        """Write the layer(s) atomically; data layer first, root last. Returns paths.
        ``verdict(pairs)`` (``(layer, destination)``, root last) runs before anything
        is written: it raises to refuse the commit (issue 24)."""
        from pxr import Sdf

        pairs = []
        subs = [relpath(self.input_path, self.out_dir)]
        if self.guides_layer is not None:
            subs = ["./" + self.guides_file.name] + subs
            pairs.append((self.guides_layer, self.guides_file))
        if self.split:
            subs = ["./" + self.data_path.name] + subs
            pairs.append((self.data, self.data_path))
        final = Sdf.Layer.CreateAnonymous(".usda")
        final.TransferContent(self.root)
        final.subLayerPaths = subs
        pairs.append((final, self.output_path))
        if verdict is not None:
            verdict(pairs)
        # both exported before either is renamed: a failure (disk full, file-size
        # limit, interrupt) leaves no orphan data layer and the old output intact
        export_together(pairs)
        return [d for _, d in pairs]
