"""The USD side of ``simulate`` (paper §3.2.1): a muscle-driven skin mesh read once
from its prim (:func:`read_skin_model`), and its simulated points written as time
samples (:class:`SimulatedPoints`).

Read through the schema classes (:mod:`usdskin_wrinkles.usd.schema`):

- rest pose: the DESIGN §5 order (``skinWrinkles:restPoints``, ``primvars:rest``,
  default ``points`` ...) via :class:`usdskin_wrinkles.usd.deform.Deformer`;
- topology: ``faceVertexCounts``/``faceVertexIndices``, fan-triangulated
  (:func:`usdskin_wrinkles.core.mesh.triangulate`);
- material: ``skinWrinkles:youngsModulus``/``poissonRatio``;
- muscles: ``skinWrinkles:muscle:<name>:path/radius/falloff/maxStrain`` and the
  time-sampled ``contraction``;
- attachment: ``primvars:skinWrinkles:attachment`` (vertex/varying, or constant).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.mechanics.biomech import Muscle

__all__ = ["SkinModel", "read_skin_model", "muscle_meshes", "SimulatedPoints", "ATTACHMENT"]

ATTACHMENT = "primvars:skinWrinkles:attachment"


@dataclass
class SkinModel:
    """Everything the simulator needs from one mesh prim.

    Attributes:
        path: the mesh's prim path.
        rest: ``(V, 3)`` float64 rest points (scene units, mesh local space).
        faces: ``(F, 3)`` int64 triangles (fan-triangulated polygons).
        attachment: ``(V,)`` float64 attachment weight of every point to the bone.
        muscles: the mesh's muscles (``SkinMuscleAPI`` instances).
        contraction_attrs: per muscle, its ``contraction`` ``Usd.Attribute``.
        youngs_modulus: Young's modulus E of the skin.
        poisson_ratio: Poisson's ratio ν of the skin.
        rest_authored: ``skinWrinkles:restPoints`` is authored in the input.
        sample_times: sorted time codes of every contraction sample.
    """

    path: str
    rest: np.ndarray
    faces: np.ndarray
    attachment: np.ndarray
    muscles: list[Muscle]
    contraction_attrs: list
    youngs_modulus: float
    poisson_ratio: float
    rest_authored: bool
    sample_times: list[float] = field(default_factory=list)

    def contractions(self, t: float) -> list[float]:
        """Per muscle, its contraction in [0, 1] at time code ``t`` (0 when unset)."""
        return [float(a.Get(t)) if a.Get(t) is not None else 0.0
                for a in self.contraction_attrs]


def _attachment(prim, n_points: int) -> np.ndarray:
    from pxr import UsdGeom

    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("skinWrinkles:attachment")
    path = str(prim.GetPath())
    if not pv or not pv.HasValue():
        raise WrinkleError("no attachment primvar: no vertex is attached to the bone, so the "
                           "skin's rigid motion is undetermined", prim=path, attr=ATTACHMENT)
    vals = pv.ComputeFlattened()
    arr = np.asarray(vals if vals is not None else [], dtype=np.float64).reshape(-1)
    interp = pv.GetInterpolation()
    if interp == UsdGeom.Tokens.constant and arr.size >= 1:
        arr = np.full(n_points, arr[0])
    elif interp not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        raise WrinkleError(f"interpolation {interp!r} is not supported (use vertex)",
                           prim=path, attr=ATTACHMENT)
    if arr.size != n_points:
        raise WrinkleError(f"has {arr.size} values for {n_points} points", prim=path,
                           attr=ATTACHMENT)
    return arr


def read_skin_model(prim) -> SkinModel:
    """Read rest pose, topology, material, muscles and attachment of a mesh prim.

    Parameters (material, muscles, and every other skin-wrinkle value of the prim)
    come from :func:`usdskin_wrinkles.usd.params.read_mesh_params`, so ``simulate``
    refuses exactly what ``validate`` and ``process`` refuse, with the same line.

    Raises:
        WrinkleError: a value outside the schema's limits (radius ≤ 0, contraction
            samples outside [0, 1], poissonRatio 0.5 ...), bad muscle paths, missing or
            bad attachment.
    """
    from usdskin_wrinkles.core.mesh import triangulate
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_topology
    from usdskin_wrinkles.usd.params import read_mesh_params
    from usdskin_wrinkles.usd.schema import SkinMuscleAPI

    path = str(prim.GetPath())
    params = read_mesh_params(prim)  # every value checked against the schema's limits
    counts, indices = read_topology(prim)
    deformer = Deformer(prim, use_skel=False)
    rest = deformer.rest_points()
    if len(counts) == 0 or counts.sum() != len(indices):
        raise WrinkleError("faceVertexCounts/faceVertexIndices are empty or inconsistent",
                           prim=path, attr="faceVertexIndices")
    if indices.min() < 0 or indices.max() >= len(rest):
        raise WrinkleError("face vertex index out of range of points", prim=path,
                           attr="faceVertexIndices")
    faces, _, _ = triangulate(counts, indices)
    attachment = _attachment(prim, len(rest))
    muscles, attrs, times = [], [], set()
    for mp in params.muscles:
        muscles.append(Muscle(name=mp.name, path=mp.path, radius=float(mp.radius),
                              falloff=float(mp.falloff), max_strain=float(mp.max_strain)))
        attrs.append(SkinMuscleAPI(prim, mp.name).GetContractionAttr())
        times.update(t for t, _ in mp.contraction_samples)
    rest_attr = prim.GetAttribute("skinWrinkles:restPoints")
    return SkinModel(
        path=path, rest=rest, faces=faces, attachment=attachment, muscles=muscles,
        contraction_attrs=attrs,
        youngs_modulus=float(params.youngs_modulus),
        poisson_ratio=float(params.poisson_ratio),
        rest_authored=bool(rest_attr and rest_attr.HasAuthoredValue()),
        sample_times=sorted(times),
    )


def muscle_meshes(stage, wanted: set[str] | None = None) -> list:
    """The Mesh prims of ``stage`` with at least one ``SkinMuscleAPI`` instance, in
    traversal order; with ``wanted``, only those whose path is in it."""
    from pxr import UsdGeom

    from usdskin_wrinkles.usd.schema import SkinMuscleAPI

    return [prim for prim in stage.Traverse()
            if prim.IsA(UsdGeom.Mesh) and SkinMuscleAPI.GetAll(prim)
            and (not wanted or str(prim.GetPath()) in wanted)]


class SimulatedPoints:
    """The simulated ``points`` and ``extent`` of one mesh, time-sampled in the data
    layer of an :class:`~usdskin_wrinkles.usd.output_layer.OutputLayer`; with them
    ``skinWrinkles:restPoints`` (the rest pose used) when the input did not author it,
    so ``process`` measures strain against the same rest pose.

    Args:
        out: the output layer.
        model: the mesh (:func:`read_skin_model`).
    """

    def __init__(self, out, model: SkinModel) -> None:
        from pxr import Sdf, Vt

        tn = Sdf.ValueTypeNames
        self._data = out.data
        self._points = out.attr_spec(out.data, model.path, "points", tn.Point3fArray)
        self._extent = out.attr_spec(out.data, model.path, "extent", tn.Float3Array)
        if not model.rest_authored:
            rp = out.attr_spec(out.data, model.path, "skinWrinkles:restPoints", tn.Point3fArray)
            rp.default = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(model.rest, np.float32))

    def write(self, t: float, points: np.ndarray) -> None:
        """The samples at time code ``t``: ``points`` ``(V, 3)`` float32 (scene units)
        and their extent (``(2, 3)`` min and max corners)."""
        from pxr import Sdf, Vt

        with Sdf.ChangeBlock():
            self._data.SetTimeSample(self._points.path, float(t),
                                     Vt.Vec3fArray.FromNumpy(points))
            ext = np.stack([points.min(0), points.max(0)])
            self._data.SetTimeSample(self._extent.path, float(t), Vt.Vec3fArray.FromNumpy(ext))
