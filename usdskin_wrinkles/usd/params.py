"""One table of parameters: the applied skin-wrinkle APIs of a mesh as frozen dataclasses.

Names, fallbacks, allowed tokens and valid ranges all come from the schema registry
(``plugins/skinWrinkles/generatedSchema.usda``, generated from ``schema/schema.usda``,
whose ``limits`` metadata is the one place where ranges are written; see
:mod:`usdskin_wrinkles.core.limits` for the encoding of open bounds). Nothing here
repeats a name, a default or a range.

:func:`read_mesh_params` reads ``SkinWrinklesAPI`` and every ``SkinWrinkleCurveAPI`` and
``SkinMuscleAPI`` instance of a prim, checks every value against the schema, and
returns a :class:`MeshParams` holding plain values and numpy arrays, so that nothing
below ``usd/`` needs the prim. A bad value raises :class:`WrinkleError` with the line
that ``validate``, ``apply``, ``process``, ``micro`` and ``simulate`` all print::

    /Face.skinWrinkles:micro:levelRatio: 1 is outside (0, 1)

Refused as well: a float authored where the schema says int (never truncated), a token
outside ``allowedTokens``, and an instance name that ``apply`` refuses (a property
base name such as ``bandSize``, or an invalid identifier).

Example::

    >>> import usdskin_wrinkles.usd
    >>> from pxr import Usd, UsdGeom
    >>> from usdskin_wrinkles.usd.params import read_mesh_params
    >>> stage = Usd.Stage.CreateInMemory()
    >>> prim = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
    >>> prim.ApplyAPI("SkinWrinklesAPI")
    True
    >>> p = read_mesh_params(prim)
    >>> p.micro.levels, p.poisson_ratio == prim.GetAttribute("skinWrinkles:poissonRatio").Get()
    (2, True)
    >>> str(p.limits()["micro:levelRatio"])
    '(0, 1)'
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from pxr import Usd, UsdGeom

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.limits import Limit
from usdskin_wrinkles.usd.schema import (
    PropertyInfo,
    SkinMuscleAPI,
    SkinWrinkleCurveAPI,
    SkinWrinklesAPI,
    applied_instance_names,
)

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "MicroSchemaParams",
    "CurveParams",
    "MuscleParams",
    "MeshParams",
    "read_mesh_params",
    "read_curve_params",
    "read_muscle_params",
    "schema_limits",
    "limit_problem",
    "token_problem",
    "check_value",
    "instance_name_problem",
    "override_problem",
    "read_value",
    "PhysicalDefault",
    "PHYSICAL_DEFAULTS",
    "stage_meters_per_unit",
    "resolve_defaults",
    "resolved_defaults",
    "half_wavelength",
    "onset_strain",
    "skin_layer",
]

_CLASSES = {c._schema_name: c for c in (SkinWrinklesAPI, SkinWrinkleCurveAPI, SkinMuscleAPI)}


# --------------------------------------------------------------------------- #
# the limit table and the one check                                             #
# --------------------------------------------------------------------------- #


def schema_limits(schema_name: str) -> dict[str, Limit]:
    """``{property base name: Limit}`` of one schema, from the registry's prim
    definition (``"micro:levelRatio"`` -> ``Limit(0, 1, open, open, "float")``)."""
    cls = _CLASSES[schema_name]
    return {i.base: i.limit for i in cls.GetSchemaPropertyInfos() if i.limit is not None}


def limit_problem(value: Any, limit: Limit, when: str = "") -> str | None:
    """``None`` when ``value`` satisfies ``limit``, else the one-line reason
    (``"1 is outside (0, 1)"``); ``when`` (``" at time 3"``) follows the value."""
    return limit.problem(value, when)


def token_problem(value: Any, tokens: tuple[str, ...]) -> str | None:
    """``None`` for an allowed token, else ``"'x' is not one of a, b"``."""
    if not tokens or str(value) in tokens:
        return None
    return f"{str(value)!r} is not one of {', '.join(tokens)}"


def check_value(prim: str, attr: str, value: Any, info: PropertyInfo, when: str = "") -> None:
    """Raise :class:`WrinkleError` (``<prim>.<attr>: <problem>``) when ``value`` breaks
    the schema's limit or allowed tokens of ``info``."""
    why = None
    if info.limit is not None:
        why = info.limit.problem(value, when)
    elif info.allowed_tokens and value is not None:
        why = token_problem(value, info.allowed_tokens)
    if why:
        raise WrinkleError(why, prim=prim, attr=attr)


def instance_name_problem(schema_name: str, name: str) -> str | None:
    """``None`` for an instance name ``apply`` accepts, else
    ``"SkinWrinkleCurveAPI: instance name 'bandSize' collides with ..."``."""
    why = _CLASSES[schema_name].WhyInvalidInstanceName(name)
    return f"{schema_name}: {why}" if why else None


def override_problem(schema_name: str, base: str, value: Any) -> str | None:
    """The :func:`limit_problem` of a command-line override of a schema property
    (``process --resolution`` overrides ``skinWrinkles:resolution``): the same limit and
    message, ``"4 is outside [8, 65536]"``."""
    return schema_limits(schema_name)[base].problem(value)


# --------------------------------------------------------------------------- #
# unit-aware defaults                                                           #
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class PhysicalDefault:
    """How an unauthored length resolves (docs/defaults.md).

    Either an absolute physical size ``metres`` (divided by the stage's
    ``metersPerUnit``) or ``ratio`` × the resolved value of the property ``of`` of the
    same schema instance. ``source`` says where the number comes from.
    """

    metres: float = 0.0
    of: str = ""
    ratio: float = 1.0
    source: str = ""

    def resolve(self, mpu: float, values: dict[str, Any]) -> float:
        if self.of:
            return float(self.ratio) * float(values[self.of])
        return float(self.metres) / float(mpu)

    def describe(self, mpu: float) -> str:
        if self.of:
            return f"{self.ratio:g} x {self.of}; {self.source}"
        return (f"{_physical(self.metres)} at metersPerUnit {mpu:g}; {self.source}")


def _physical(metres: float) -> str:
    if metres >= 1e-2:
        return f"{metres * 100:g} cm"
    if metres >= 1e-4:
        return f"{metres * 1000:g} mm"
    return f"{metres * 1e6:g} um"


_HALF_WAVELENGTH = ("half the buckling wavelength lambda = 2 pi t (r/3)^(1/3) of a "
                    "stiff layer on a soft substrate (Cerda & Mahadevan 2003), "
                    "t = skinThickness, r = stiffnessRatio")
_ONSET = ("onset strain 0.25 (3/r)^(2/3) of the buckling layer, r = stiffnessRatio "
          "(film on a soft substrate)")
_STIFFNESS = ("dermis against subcutaneous fat: tens of kPa against a few kPa "
              "(order of magnitude); sets lambda with skinThickness and the onset strain")
_NO_REST_FURROW = "0 on an expressive curve: no trace of the line at rest"
_CREASE = "crease on an expressive curve: one buckled wavelength, the valley deepest"
_FULL_DRIVE = ("a full expression: wrinkling strain 0.2 across the line (the ICT FaceKit "
               "targets' discovered lines: median 0.17-0.20, all 0.12-0.29 at full "
               "weight; docs/processor.md, 'How the reference is chosen')")

#: ``{(schema, base): PhysicalDefault}``: every length whose unauthored value is
#: resolved from a physical size. The schema's own fallbacks are these values at
#: ``metersPerUnit = 0.01`` (``tests/pipeline/test_defaults.py`` checks that they agree).
#: ``bulgeHeight`` of an *expressive* curve is special: ``gain × bandSize`` (see
#: :func:`resolve_defaults`).
PHYSICAL_DEFAULTS: dict[tuple[str, str], PhysicalDefault] = {
    ("SkinWrinklesAPI", "micro:cellSize"): PhysicalDefault(
        metres=5e-4, source="plateaus of the skin microrelief between primary lines "
        "(a few tenths of a millimetre)"),
    ("SkinWrinklesAPI", "micro:ridgeHeight"): PhysicalDefault(
        of="micro:cellSize", ratio=0.1, source="microrelief lines tens of micrometres "
        "deep: 50 um at the default cell"),
    ("SkinWrinklesAPI", "skinThickness"): PhysicalDefault(
        metres=5e-4, source="the stiff layer that buckles: epidermis and upper "
        "dermis, about half a millimetre on the face"),
    ("SkinWrinkleCurveAPI", "bandSize"): PhysicalDefault(
        of="skinThickness", source=_HALF_WAVELENGTH),
    ("SkinWrinkleCurveAPI", "depth"): PhysicalDefault(
        of="bandSize", ratio=0.04, source="a resting furrow a few tenths of a "
        "millimetre deep at the default band (static curves; 0 on expressive ones)"),
    ("SkinWrinkleCurveAPI", "bulgeHeight"): PhysicalDefault(
        of="bandSize", ratio=0.1, source="static bulge a tenth of the band"),
    ("SkinMuscleAPI", "radius"): PhysicalDefault(
        metres=1e-2, source="half-width of a facial muscle belly (frontalis, "
        "corrugator: 1-3 cm wide)"),
    ("SkinMuscleAPI", "falloff"): PhysicalDefault(
        metres=5e-3, source="half the muscle radius"),
}

_EXPRESSIVE_CAP = ("gain x bandSize: the expressive cap, above every height the "
                   "response reaches (l0·(1 − c0)·gain), so it never saturates")


def half_wavelength(thickness: float, stiffness_ratio: float) -> float:
    """``λ/2 = π·t·(r/3)^⅓``: the scalar form of
    :func:`usdskin_wrinkles.core.mechanics.buckling.half_wavelength` (numpy-free, so
    that ``inspect`` and ``validate`` do not load the numeric stack)."""
    return math.pi * float(thickness) * (float(stiffness_ratio) / 3.0) ** (1.0 / 3.0)


def onset_strain(stiffness_ratio: float) -> float:
    """``ε_c = ¼·(3/r)^⅔``: the scalar form of
    :func:`usdskin_wrinkles.core.mechanics.buckling.onset_strain`."""
    return 0.25 * (3.0 / float(stiffness_ratio)) ** (2.0 / 3.0)


def skin_layer(prim: Usd.Prim, mpu: float) -> dict[str, float]:
    """The mesh's buckling layer: ``{"skinThickness": t (scene units, the unit-resolved
    default when unauthored), "stiffnessRatio": r}``, checked against the schema."""
    out = {}
    for base in ("skinThickness", "stiffnessRatio"):
        attr = prim.GetAttribute(SkinWrinklesAPI.FindPropertyInfo(base).name(""))
        if attr and attr.HasAuthoredValue():
            out[base] = float(read_value(prim, SkinWrinklesAPI, base))
        elif base == "skinThickness":
            out[base] = PHYSICAL_DEFAULTS[("SkinWrinklesAPI", base)].resolve(mpu, {})
        else:
            out[base] = float(SkinWrinklesAPI.FindPropertyInfo(base).fallback)
    return out


def stage_meters_per_unit(prim: Usd.Prim) -> float:
    """``metersPerUnit`` of the prim's stage (USD's fallback 0.01 when unauthored)."""
    stage = prim.GetStage()
    return float(UsdGeom.GetStageMetersPerUnit(stage)) if stage else 0.01


def resolve_defaults(schema_name: str, values: dict[str, Any], authored: frozenset[str],
                     mpu: float, skin: dict[str, float] | None = None) -> dict[str, str]:
    """In place: replace the unauthored lengths of ``values`` (one schema instance, as
    read by :func:`_read`) by their resolved physical defaults; returns ``{base:
    where it came from}`` for every resolved one.

    Absolute sizes first (``bandSize``, ``micro:cellSize``...), then the relative ones
    (``depth`` = 0.04 × the *resolved or authored* ``bandSize``...). An unauthored
    ``bulgeHeight`` of an expressive curve is ``gain × bandSize`` (the cap the
    response never reaches).

    A curve's defaults follow the mesh's skin layer ``skin`` (``{"skinThickness": t
    in scene units, "stiffnessRatio": r}``, :func:`skin_layer`; the schema fallbacks
    when None): ``bandSize`` = λ/2 (``core.mechanics.buckling``); ``threshold`` = the
    onset strain; and on an expressive curve ``depth`` = 0 (a clean rest pose) and
    ``bulgeShape`` = ``crease``.
    """
    if not mpu > 0:
        mpu = 0.01
    sources: dict[str, str] = {}
    table = [(b, d) for (sc, b), d in PHYSICAL_DEFAULTS.items() if sc == schema_name]
    curve = schema_name == "SkinWrinkleCurveAPI"
    expressive = curve and str(values.get("type")) == "expressive"
    if (schema_name == "SkinWrinklesAPI" and "stiffnessRatio" not in authored
            and "stiffnessRatio" in values):
        sources["stiffnessRatio"] = _STIFFNESS
    if curve:
        if skin is None:
            skin = {"skinThickness": PHYSICAL_DEFAULTS[("SkinWrinklesAPI", "skinThickness")
                                                       ].resolve(mpu, {}),
                    "stiffnessRatio": float(SkinWrinklesAPI.FindPropertyInfo(
                        "stiffnessRatio").fallback)}
        ratio = float(skin["stiffnessRatio"])
        if "threshold" not in authored and "threshold" in values:
            values["threshold"] = onset_strain(ratio)
            sources["threshold"] = _ONSET
        if "fullDrive" not in authored and "fullDrive" in values:
            sources["fullDrive"] = _FULL_DRIVE  # the schema fallback, a physical default
        if expressive and "bulgeShape" not in authored and "bulgeShape" in values:
            values["bulgeShape"] = "crease"
            sources["bulgeShape"] = _CREASE
    for absolute in (True, False):
        for base, d in table:
            if base in authored or base not in values:
                continue
            if curve and base == "bandSize":  # absolute: from the mesh's skin layer
                if absolute:
                    values[base] = half_wavelength(float(skin["skinThickness"]), ratio)
                    sources[base] = d.source
                continue
            if bool(d.of) == absolute:
                continue
            if expressive and base == "depth":
                values[base] = 0.0
                sources[base] = _NO_REST_FURROW
                continue
            if (schema_name == "SkinWrinkleCurveAPI" and base == "bulgeHeight"
                    and str(values.get("type")) == "expressive"):
                values[base] = float(values["gain"]) * float(values["bandSize"])
                sources[base] = _EXPRESSIVE_CAP
                continue
            values[base] = d.resolve(mpu, values)
            sources[base] = d.describe(mpu)
    return sources


def resolved_defaults(prim: Usd.Prim) -> dict[tuple[str, str], dict[str, tuple[Any, str]]]:
    """``{(schema, instance): {base: (resolved value, source)}}`` of every unit-resolved
    default of ``prim`` (what ``inspect`` shows; no numpy). Raises
    :class:`WrinkleError` for a value outside the schema's limits."""
    mpu = stage_meters_per_unit(prim)
    out: dict[tuple[str, str], dict[str, tuple[Any, str]]] = {}
    todo = [(SkinWrinklesAPI, "")] if prim.HasAPI("SkinWrinklesAPI") else []
    todo += [(SkinWrinkleCurveAPI, n) for n in _instances(prim, "SkinWrinkleCurveAPI")]
    todo += [(SkinMuscleAPI, n) for n in _instances(prim, "SkinMuscleAPI")]
    skin = skin_layer(prim, mpu)
    for cls, name in todo:
        v, authored, _ = _read(prim, cls, name)
        sources = resolve_defaults(cls._schema_name, v, authored, mpu,
                                   skin if cls is SkinWrinkleCurveAPI else None)
        out[(cls._schema_name, name)] = {b: (v[b], src) for b, src in sources.items()}
    return out


def _when(t: float | None) -> str:
    return "" if t is None else f" at time {t:g}"


def _samples(attr: Usd.Attribute) -> Iterator[tuple[float | None, Any]]:
    """The default value (None time) and every time sample of ``attr``."""
    value = attr.Get(Usd.TimeCode.Default())
    if value is not None:
        yield None, value
    for t in attr.GetTimeSamples():
        yield float(t), attr.Get(t)


_ARRAYS_READ = frozenset({"points", "uvPoints", "path"})


def _read(prim: Usd.Prim, cls: type, instance: str = ""
          ) -> tuple[dict[str, Any], frozenset[str], dict[str, list[tuple[float, Any]]]]:
    """Every attribute of schema ``cls`` (instance ``instance``) on ``prim``, checked.

    Returns ``(values, authored, samples)``: ``{base: value at the default time, else
    the schema fallback}``, the base names with an authored value, and ``{base: [(time,
    value)]}`` of the time-sampled ones.
    """
    path = str(prim.GetPath())
    values: dict[str, Any] = {}
    authored = set()
    samples: dict[str, list[tuple[float, Any]]] = {}
    for info in cls.GetSchemaPropertyInfos():
        if info.is_relationship:
            continue
        name = info.name(instance)
        attr = prim.GetAttribute(name)
        value = None
        if attr and attr.HasAuthoredValue():
            authored.add(info.base)
        if attr and info.type_name.isArray:
            # arrays carry no limits; outputs (heights, polyline...) and restPoints are
            # not parameters: only the control points and the fibre path are read
            if info.base in _ARRAYS_READ:
                value = attr.Get()
        elif attr:
            for t, v in _samples(attr):
                if v is None:
                    continue
                check_value(path, name, v, info, _when(t))
                if t is None:
                    value = v
                else:
                    samples.setdefault(info.base, []).append((t, v))
        if value is None:
            value = info.fallback
        values[info.base] = value
    return values, frozenset(authored), samples


def read_value(prim: Usd.Prim, cls: type, base: str, instance: str = "") -> Any:
    """One checked schema value of ``prim`` at the default time, else the schema's
    fallback (``read_value(prim, SkinWrinklesAPI, "projection")`` -> ``"uv"``)."""
    info = cls.FindPropertyInfo(base)
    name = info.name(instance)
    attr = prim.GetAttribute(name)
    value = attr.Get() if attr else None
    if value is None:
        return info.fallback
    check_value(str(prim.GetPath()), name, value, info)
    return value


def _no_points(dim: int) -> np.ndarray:
    import numpy as np

    return np.zeros((0, dim))


def _points(value: Any, dim: int) -> np.ndarray | None:
    if value is None or len(value) == 0:
        return None
    import numpy as np  # lazy: inspect and validate must not import the numeric stack

    return np.asarray(value, np.float64).reshape(-1, dim)


# --------------------------------------------------------------------------- #
# the dataclasses                                                               #
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class MicroSchemaParams:
    """``skinWrinkles:micro:*`` (paper §3.1.1, eqs. 1-3) as authored: ``cell_size`` in
    scene units (the core :class:`~usdskin_wrinkles.core.micro.height.MicroParams` wants
    texels: see :meth:`core_params`), angles in degrees."""

    levels: int
    cell_size: float
    level_ratio: float
    ridge_height: float
    exponent: float
    alpha: float
    min_angle: float
    anisotropy: float
    orientation: float
    seed: int
    shape: str
    #: dynamic micro structure (``micro:dynamic``, ``micro:stretchBlur``,
    #: ``micro:compressionSharpen``; ``core.micro.dynamic``)
    dynamic: bool = False
    stretch_blur: float = 0.5
    compression_sharpen: float = 2.0

    def core_params(self, cell_texels: float, levels: int, seed_offset: int = 0):  # noqa: ANN201
        """The core ``MicroParams`` for one tile: the cell size converted to texels, the
        usable number of levels, and the seed offset by ``seed_offset`` (UDIM tile)."""
        from usdskin_wrinkles.core.micro.params import MicroParams

        return MicroParams(levels=int(levels), cell_size=float(cell_texels),
                           level_ratio=self.level_ratio, ridge_height=self.ridge_height,
                           exponent=self.exponent, alpha=self.alpha,
                           min_angle=self.min_angle, anisotropy=self.anisotropy,
                           orientation=self.orientation, seed=int(self.seed) + int(seed_offset),
                           shape=str(self.shape))


class _InstanceParams:
    """``attr``/``limits`` of the parameters of one multiple-apply instance
    (``_schema``: its schema class; ``name``: the instance name)."""

    _schema: ClassVar[type]

    def attr(self, base: str) -> str:
        """Full property name of ``base`` (``"bandSize"`` ->
        ``"skinWrinkles:curve:<name>:bandSize"``)."""
        return self._schema.FindPropertyInfo(base).name(self.name)

    @classmethod
    def limits(cls) -> dict[str, Limit]:
        return schema_limits(cls._schema.__name__)


@dataclass(frozen=True, eq=False)
class CurveParams(_InstanceParams):
    """One ``SkinWrinkleCurveAPI:<name>`` instance (paper §3.1.2).

    ``points``: ``(N, 3)`` rest-surface control points (mesh space) or None;
    ``uv_points``: ``(N, 2)`` texture-space control points or None; lengths in scene
    units. ``authored``: base names with an authored value.
    """

    prim: str
    name: str
    points: np.ndarray | None
    uv_points: np.ndarray | None
    fit: str
    degree: int
    kind: str  # the schema's ``type``: static | expressive
    band_size: float
    depth: float
    bulge_height: float
    gain: float
    threshold: float
    bulge_shape: str
    deviation: float
    seed: int
    authored: frozenset[str] = field(default_factory=frozenset)
    softening: float = 0.0
    #: ``{base: where the value came from}`` for lengths resolved from physical
    #: defaults (:data:`PHYSICAL_DEFAULTS`); absent: authored or the schema fallback
    sources: dict[str, str] = field(default_factory=dict)
    #: resolved file of ``wrinkleMap`` ("" when unset)
    wrinkle_map: str = ""
    #: ``fullDrive``: the reference drive of activation 1 (strain, > 0;
    #: ``core.mechanics.activation``)
    full_drive: float = 0.2  # the schema fallback (core.mechanics.activation.DEFAULT_FULL_DRIVE)

    _schema: ClassVar[type] = SkinWrinkleCurveAPI


@dataclass(frozen=True, eq=False)
class MuscleParams(_InstanceParams):
    """One ``SkinMuscleAPI:<name>`` instance (paper §3.2.1).

    ``path``: ``(N, 3)`` fibre path (mesh space; empty when not authored);
    ``contraction``: the default value; ``contraction_samples``: ``(time, value)`` of
    every time sample (all checked against the schema's [0, 1]).
    """

    prim: str
    name: str
    path: np.ndarray
    radius: float
    falloff: float
    max_strain: float
    contraction: float
    contraction_samples: tuple[tuple[float, float], ...] = ()
    authored: frozenset[str] = field(default_factory=frozenset)
    sources: dict[str, str] = field(default_factory=dict)

    _schema: ClassVar[type] = SkinMuscleAPI


@dataclass(frozen=True, eq=False)
class MeshParams:
    """``SkinWrinklesAPI`` of one mesh, with its curves and muscles.

    Values are those at the default time, else the schema fallbacks (also on a mesh
    without the API, e.g. a muscle-only mesh for ``simulate``). ``authored``: the
    base names with an authored value. ``youngs_modulus`` in pascals.
    """

    path: str
    uv_primvar: str
    resolution: int
    projection: str
    projection_axis: str
    micro: MicroSchemaParams
    youngs_modulus: float
    poisson_ratio: float
    curves: tuple[CurveParams, ...] = ()
    muscles: tuple[MuscleParams, ...] = ()
    authored: frozenset[str] = field(default_factory=frozenset)
    face_subset: str = ""
    meters_per_unit: float = 0.01
    sources: dict[str, str] = field(default_factory=dict)
    #: the buckling layer (``skinThickness`` in scene units, ``stiffnessRatio``):
    #: wavelength and onset of the wrinkles (``core.mechanics.buckling``)
    skin_thickness: float = 0.05
    stiffness_ratio: float = 10.0

    @staticmethod
    def limits() -> dict[str, Limit]:
        return schema_limits("SkinWrinklesAPI")


# --------------------------------------------------------------------------- #
# readers                                                                       #
# --------------------------------------------------------------------------- #


def _instances(prim: Usd.Prim, schema_name: str) -> list[str]:
    names = applied_instance_names(prim, schema_name)
    for name in names:
        why = instance_name_problem(schema_name, name)
        if why:
            raise WrinkleError(why, prim=str(prim.GetPath()))
    return names


def read_curve_params(prim: Usd.Prim) -> tuple[CurveParams, ...]:
    """Every ``SkinWrinkleCurveAPI`` instance of ``prim``, in authored order, checked.

    Raises :class:`WrinkleError` for an instance name that ``apply`` refuses, or a value
    outside the schema's limits or tokens.
    """
    out = []
    mpu = stage_meters_per_unit(prim)
    names = _instances(prim, "SkinWrinkleCurveAPI")
    skin = skin_layer(prim, mpu) if names else None
    for name in names:
        v, authored, _ = _read(prim, SkinWrinkleCurveAPI, name)
        sources = resolve_defaults("SkinWrinkleCurveAPI", v, authored, mpu, skin)
        out.append(CurveParams(
            prim=str(prim.GetPath()), name=name,
            points=_points(v["points"], 3), uv_points=_points(v["uvPoints"], 2),
            fit=str(v["fit"]), degree=v["degree"], kind=str(v["type"]),
            band_size=v["bandSize"], depth=v["depth"], bulge_height=v["bulgeHeight"],
            gain=v["gain"], threshold=v["threshold"], bulge_shape=str(v["bulgeShape"]),
            deviation=v["deviation"], seed=v["seed"], authored=authored,
            softening=v["softening"], sources=sources,
            wrinkle_map=_asset_file(prim, f"skinWrinkles:curve:{name}:wrinkleMap",
                                    v.get("wrinkleMap")),
            full_drive=float(v["fullDrive"])))
    return tuple(out)


def _asset_file(prim: Usd.Prim, attr: str, value: Any) -> str:
    """The resolved file of an asset value ("" when unset); one-line error when it
    names a file that does not resolve."""
    path = getattr(value, "path", "") if value is not None else ""
    if not path:
        return ""
    resolved = value.resolvedPath
    if not resolved or not os.path.isfile(resolved):
        raise WrinkleError(f"wrinkle map {path!r} does not resolve to a file",
                           prim=str(prim.GetPath()), attr=attr)
    return resolved


def read_muscle_params(prim: Usd.Prim) -> tuple[MuscleParams, ...]:
    """Every ``SkinMuscleAPI`` instance of ``prim``, in authored order, checked (the
    contraction at the default time and at every time sample)."""
    out = []
    mpu = stage_meters_per_unit(prim)
    for name in _instances(prim, "SkinMuscleAPI"):
        v, authored, samples = _read(prim, SkinMuscleAPI, name)
        sources = resolve_defaults("SkinMuscleAPI", v, authored, mpu)
        path = _points(v["path"], 3)
        out.append(MuscleParams(
            prim=str(prim.GetPath()), name=name,
            path=_no_points(3) if path is None else path,
            radius=v["radius"], falloff=v["falloff"], max_strain=v["maxStrain"],
            contraction=v["contraction"],
            contraction_samples=tuple((t, float(c)) for t, c in samples.get("contraction", [])),
            authored=authored, sources=sources))
    return tuple(out)


def read_mesh_params(prim: Usd.Prim) -> MeshParams:
    """``SkinWrinklesAPI``, curves and muscles of ``prim`` (see the module doc).

    Raises :class:`WrinkleError` with one line naming prim, attribute, value and limit.
    """
    v, authored, _ = _read(prim, SkinWrinklesAPI)
    mpu = stage_meters_per_unit(prim)
    sources = resolve_defaults("SkinWrinklesAPI", v, authored, mpu)
    micro = MicroSchemaParams(
        levels=v["micro:levels"], cell_size=v["micro:cellSize"],
        level_ratio=v["micro:levelRatio"], ridge_height=v["micro:ridgeHeight"],
        exponent=v["micro:exponent"], alpha=v["micro:alpha"], min_angle=v["micro:minAngle"],
        anisotropy=v["micro:anisotropy"], orientation=v["micro:orientation"],
        seed=v["micro:seed"], shape=str(v["micro:shape"]),
        dynamic=bool(v["micro:dynamic"]), stretch_blur=v["micro:stretchBlur"],
        compression_sharpen=v["micro:compressionSharpen"])
    return MeshParams(
        path=str(prim.GetPath()), uv_primvar=str(v["uvPrimvar"]), resolution=v["resolution"],
        projection=str(v["projection"]), projection_axis=str(v["projectionAxis"]),
        micro=micro, youngs_modulus=v["youngsModulus"], poisson_ratio=v["poissonRatio"],
        curves=read_curve_params(prim), muscles=read_muscle_params(prim), authored=authored,
        face_subset=str(v["faceSubset"] or ""), meters_per_unit=mpu, sources=sources,
        skin_thickness=float(v["skinThickness"]), stiffness_ratio=float(v["stiffnessRatio"]))
