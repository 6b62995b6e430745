"""UsdValidation validators for the skin-wrinkle schemas, and :func:`validate_stage`.

Importing this module registers four Python prim validators with USD's
``UsdValidation.ValidationRegistry`` (keyword ``skinWrinkles``), so any tool that
builds a ``ValidationContext`` from ``GetOrLoadAllValidators()`` after the import
runs them next to USD's own. They are also declared by a second plugin of their
own, ``usdskin_wrinkles/plugins/skinWrinklesValidators/plugInfo.json`` (a
``"python"`` plugin named ``usdskin_wrinkles.usd.validation``, see
:func:`validator_plugin_entry`), kept apart from the codeless schema plugin:
importing :mod:`usdskin_wrinkles.usd` registers it, and a host that puts that
folder on ``PXR_PLUGINPATH_NAME`` (with our package importable) gets the
validators from ``GetOrLoadAllValidators()`` without importing us. A host with
only the schema plugin never tries to import this module.

Every numeric property is checked against the ``limits`` metadata of the schema (the
one table, written in ``schema/schema.usda`` and read by :mod:`usdskin_wrinkles.usd.params`),
with the one message ``<value> is outside <limit>`` that ``apply``, ``process``,
``micro`` and ``simulate`` give too; a float authored where the schema says int is
refused, not truncated.

``usdskin_wrinkles.usd.validation:SkinWrinklesAPIChecker``
    schema type ``SkinWrinklesSkinWrinklesAPI``: the limits of the micro parameters of
    paper 3.1.1 (eqs. 1-3), the resolution and the plane-stress constants of 3.2.1,
    allowed tokens, the texture-space primvar and the rest pose size.
``usdskin_wrinkles.usd.validation:WrinkleCurveChecker``
    every ``SkinWrinkleCurveAPI:<name>`` instance (paper 3.1.2): an instance name that
    ``apply`` accepts (not a property base name such as ``bandSize``), at least two
    control points, not both ``points`` and ``uvPoints``, and the limits (bandSize > 0
    of eq. 4, degree 1..5, non-negative heights, gain, threshold, deviation and seed).
``usdskin_wrinkles.usd.validation:MuscleChecker``
    every ``SkinMuscleAPI:<name>``: a valid instance name, a path of at least two
    points, and the limits (radius > 0, contraction in [0, 1] at the default and at
    every time sample...).
``usdskin_wrinkles.usd.validation:AppliedSchemaChecker``
    our schemas only on Mesh prims; curves or muscles without SkinWrinklesAPI are
    ignored by the processor (warning).

UsdValidation matches a validator's ``schemaTypes`` against applied schema names
exactly, which never matches a multiple-apply instance (``SkinWrinkleCurveAPI:brow``),
so the curve and muscle checkers are registered for ``UsdGeomMesh`` and return at
once for meshes without instances, and the applied-schema checker runs on every prim.

Every error's site is the offending property (or the prim), and its message
starts with the property name, so one line names prim, property and problem.
"""

from __future__ import annotations

import glob
import logging
import math
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from pxr import Gf, Sdf, Sdr, Usd, UsdGeom

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.limits import limit_error_name
from usdskin_wrinkles.usd.compat import CAN_REGISTER_VALIDATORS, UsdValidation, version_text
from usdskin_wrinkles.usd.params import instance_name_problem, limit_problem, token_problem
from usdskin_wrinkles.usd.schema import (
    SkinMuscleAPI,
    SkinWrinkleCurveAPI,
    SkinWrinklesAPI,
    applied_instance_names,
)

__all__ = [
    "Issue",
    "VALIDATOR_NAMES",
    "KEYWORD",
    "register_validators",
    "our_validators",
    "validate_stage",
    "validate_prim",
    "validate_file",
    "validator_plugin_entry",
    "PLUGIN_NAME",
]

log = logging.getLogger("usdskin_wrinkles.usd.validation")

KEYWORD = "skinWrinkles"
# The plugin name of a Python validator plugin is the module USD imports.
PLUGIN_NAME = __name__ if __name__ != "__main__" else "usdskin_wrinkles.usd.validation"
_PREFIX = PLUGIN_NAME
API_CHECKER = f"{_PREFIX}:SkinWrinklesAPIChecker"
CURVE_CHECKER = f"{_PREFIX}:WrinkleCurveChecker"
MUSCLE_CHECKER = f"{_PREFIX}:MuscleChecker"
APPLIED_CHECKER = f"{_PREFIX}:AppliedSchemaChecker"
VALIDATOR_NAMES = (API_CHECKER, CURVE_CHECKER, MUSCLE_CHECKER, APPLIED_CHECKER)

_ERROR = "error"
_WARN = "warning"
_SEVERITY = {} if UsdValidation is None else {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
}
_OUR_SCHEMAS = ("SkinWrinklesAPI", "SkinWrinkleCurveAPI", "SkinMuscleAPI")


@dataclass(frozen=True, order=True)
class Issue:
    """One validation problem.

    ``severity`` is ``"error"``, ``"warning"`` or ``"info"``; ``prim`` the prim
    path (or a layer identifier for layer-level problems); ``property`` the
    property name or ``""``; ``name`` the error's identifier
    (``"<validator>.<ErrorName>"``).
    """

    prim: str
    property: str
    severity: str
    message: str
    name: str = ""

    @property
    def is_error(self) -> bool:
        return self.severity == "error"

    @property
    def error_name(self) -> str:
        """The error name without the validator (``"LevelsOutOfRange"``)."""
        return self.name.rsplit(".", 1)[-1]

    def where(self) -> str:
        return f"{self.prim}.{self.property}" if self.property else self.prim

    def __str__(self) -> str:
        return f"{self.severity}: {self.where()}: {self.message}"


# --------------------------------------------------------------------------- #
# checks                                                                        #
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class _Found:
    """One problem a check found on a prim: the error name (``"LevelsOutOfRange"``), the
    property name (or ``""``), the message (without the property) and the severity."""

    name: str
    prop: str
    message: str
    severity: str


class _Collector:
    """Collects the problems of one prim (:class:`_Found`); :func:`_as_usd_errors` makes
    ``UsdValidation.ValidationError`` objects of them, :func:`_as_issues` our Issues."""

    def __init__(self, prim: Usd.Prim) -> None:
        self.prim = prim
        self.errors: list[_Found] = []

    def add(self, name: str, prop: str | None, message: str, kind: str = _ERROR) -> None:
        self.errors.append(_Found(name, prop or "", message, kind))


def _as_usd_errors(prim: Usd.Prim, found: list[_Found]) -> list:
    """``UsdValidation.ValidationError`` objects, each sited on its property (or the prim),
    its message starting with the property name (stripped again by :func:`_to_issue`)."""
    kinds = {"error": UsdValidation.ValidationErrorType.Error,
             "warning": UsdValidation.ValidationErrorType.Warn}
    stage, path = prim.GetStage(), prim.GetPath()
    out = []
    for f in found:
        on_prop = bool(f.prop) and prim.HasProperty(f.prop)  # a missing one: on the prim
        site = UsdValidation.ValidationErrorSite(
            stage, path.AppendProperty(f.prop) if on_prop else path)
        text = f"{f.prop}: {f.message}" if f.prop else f.message
        out.append(UsdValidation.ValidationError(f.name, kinds[f.severity], [site], text))
    return out


def _as_issues(validator: str, prim: Usd.Prim, found: list[_Found]) -> list[Issue]:
    """Our own path (a USD without Python validator registration): the same prim,
    property, severity, message and name that :func:`_to_issue` gives on USD 26.5+."""
    path = str(prim.GetPath())
    out = []
    for f in found:
        prop, message = f.prop, f.message
        if prop and not prim.HasProperty(prop):  # UsdValidation sites it on the prim
            prop, message = "", f"{prop}: {message}"
        out.append(Issue(prim=path, property=prop, severity=f.severity, message=message,
                         name=f"{validator}.{f.name}"))
    return out


def _samples(attr: Usd.Attribute, time_range: UsdValidation.ValidationTimeRange | None
             ) -> Iterator[tuple[Usd.TimeCode, Any]]:
    """(time, value) pairs to check: the default (or fallback) value, and every time
    sample inside ``time_range``. An attribute without time samples has the same
    value at every time, so its default is checked whatever the range."""
    times = attr.GetTimeSamples()
    include_default = time_range is None or time_range.IncludesTimeCodeDefault() or not times
    interval = time_range.GetInterval() if time_range is not None else Gf.Interval.GetFullInterval()
    if include_default:
        value = attr.Get(Usd.TimeCode.Default())
        if value is not None:
            yield Usd.TimeCode.Default(), value
    for t in times:
        if interval.Contains(t):
            yield Usd.TimeCode(t), attr.Get(t)


def _when(t: Usd.TimeCode) -> str:
    return "" if t.IsDefault() else f" at time {t.GetValue():g}"


def _check_ranges(out: _Collector, api: Any, time_range: Any) -> None:
    """Every property of ``api``'s schema that has ``limits`` metadata, at the default
    time and every time sample in ``time_range``, with the one message of
    :meth:`usdskin_wrinkles.core.limits.Limit.problem` (``1 is outside (0, 1)``)."""
    for info in type(api).GetSchemaPropertyInfos():
        if info.limit is None:
            continue
        attr = out.prim.GetAttribute(api.GetPropertyName(info.base))
        if not attr:
            continue
        err = limit_error_name(info.base, info.limit)
        for t, value in _samples(attr, time_range):
            why = limit_problem(value, info.limit, _when(t))
            if why:
                out.add(err, attr.GetName(), why)


def _check_tokens(out: _Collector, api: Any) -> None:
    for info in type(api).GetSchemaPropertyInfos():
        if not info.allowed_tokens:
            continue
        attr = out.prim.GetAttribute(api.GetPropertyName(info.base))
        value = attr.Get() if attr else None
        why = token_problem(value, info.allowed_tokens) if value is not None else None
        if why:
            out.add("InvalidToken", attr.GetName(), why)


def _authored(attr: Usd.Attribute) -> bool:
    return bool(attr) and attr.HasAuthoredValue()


# --------------------------------------------------------------------------- #
# SkinWrinklesAPI                                                               #
# --------------------------------------------------------------------------- #

_UV_WARN_TYPES = {
    Sdf.ValueTypeNames.Float2Array: "float2[]",
    Sdf.ValueTypeNames.Double2Array: "double2[]",
    Sdf.ValueTypeNames.Half2Array: "half2[]",
    Sdf.ValueTypeNames.TexCoord2dArray: "texCoord2d[]",
    Sdf.ValueTypeNames.TexCoord2hArray: "texCoord2h[]",
}


def _check_uv_primvar(out: _Collector, api: SkinWrinklesAPI) -> None:
    """The texture-space primvar of projection 'uv' (paper 3.1.2)."""
    projection = str(api.GetProjectionAttr().Get() or "uv")
    if projection in ("planar", "cylindrical"):
        return
    uv_attr = api.GetUvPrimvarAttr()
    name = str(uv_attr.Get() or "")
    if not name or not Sdf.Path.IsValidNamespacedIdentifier(name):
        out.add("UvPrimvarMissing", uv_attr.GetName(),
                f"{name!r} is not a valid primvar name")
        return
    primvar = UsdGeom.PrimvarsAPI(out.prim).GetPrimvar(name)
    if not primvar or not primvar.HasValue():
        out.add("UvPrimvarMissing", uv_attr.GetName(),
                f"primvar 'primvars:{name}' does not exist on the mesh; author it or "
                "set skinWrinkles:projection to planar or cylindrical")
        return
    prop = primvar.GetAttr().GetName()
    type_name = primvar.GetTypeName()
    if type_name == Sdf.ValueTypeNames.TexCoord2fArray:
        pass
    elif type_name in _UV_WARN_TYPES:
        out.add("UvPrimvarRole", prop,
                f"is {_UV_WARN_TYPES[type_name]}, expected texCoord2f[] (read as texture "
                "coordinates anyway)", _WARN)
    else:
        out.add("UvPrimvarType", prop, f"is {type_name}, expected texCoord2f[]")
        return
    interpolation = primvar.GetInterpolation()
    if interpolation not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying,
                             UsdGeom.Tokens.faceVarying):
        out.add("UvPrimvarInterpolation", prop,
                f"has {interpolation} interpolation, expected vertex or faceVarying")
        return
    mesh = UsdGeom.Mesh(out.prim)
    if interpolation == UsdGeom.Tokens.faceVarying:
        counts = mesh.GetFaceVertexCountsAttr().Get()
        expected = int(sum(counts)) if counts is not None else None
    else:
        points = mesh.GetPointsAttr().Get()
        expected = len(points) if points is not None else None
    values = primvar.Get()
    n_values = len(values) if values is not None else 0
    indices = primvar.GetIndices() if primvar.IsIndexed() else None
    if indices is not None and len(indices):
        lo, hi = min(indices), max(indices)
        if lo < 0 or hi >= n_values:
            out.add("UvPrimvarIndices", prop,
                    f"indices reach {hi if hi >= n_values else lo}, outside 0..{n_values - 1}")
        n_elements = len(indices)
    else:
        n_elements = n_values
    if expected is not None and n_elements != expected:
        out.add("UvPrimvarSize", prop,
                f"has {n_elements} {interpolation} elements, the mesh needs {expected}")


def _check_rest_points(out: _Collector, api: SkinWrinklesAPI) -> None:
    attr = api.GetRestPointsAttr()
    if not _authored(attr):
        return
    rest = attr.Get()
    points = UsdGeom.Mesh(out.prim).GetPointsAttr().Get()
    if rest is not None and points is not None and len(rest) != len(points):
        out.add("RestPointsSize", attr.GetName(),
                f"has {len(rest)} points, the mesh has {len(points)}")


def _api_task(prim: Usd.Prim, time_range: Any) -> list:
    out = _Collector(prim)
    api = SkinWrinklesAPI(prim)
    if not prim.IsA(UsdGeom.Mesh):
        return []  # reported by the applied-schema checker
    _check_ranges(out, api, time_range)
    _check_tokens(out, api)
    _check_uv_primvar(out, api)
    _check_rest_points(out, api)
    return out.errors


# --------------------------------------------------------------------------- #
# SkinWrinkleCurveAPI / SkinMuscleAPI                                           #
# --------------------------------------------------------------------------- #


def _check_curve(out: _Collector, curve: SkinWrinkleCurveAPI, time_range: Any) -> None:
    _check_ranges(out, curve, time_range)
    _check_tokens(out, curve)
    points = curve.GetPointsAttr()
    uv_points = curve.GetUvPointsAttr()
    has_points, has_uv = _authored(points), _authored(uv_points)
    if has_points and has_uv:
        out.add("PointsAndUvPoints", uv_points.GetName(),
                f"both {points.GetName()} and uvPoints are authored; author only one")
        return
    if not has_points and not has_uv:
        out.add("TooFewPoints", uv_points.GetName(),
                "no control points: author uvPoints (texture space) or points "
                "(rest surface), at least 2")
        return
    attr = points if has_points else uv_points
    for t, value in _samples(attr, time_range):
        if value is None or len(value) < 2:
            n = 0 if value is None else len(value)
            out.add("TooFewPoints", attr.GetName(),
                    f"has {n} control point{'s' if n != 1 else ''}{_when(t)}, needs at least 2")
        elif not all(math.isfinite(c) for p in value for c in p):
            out.add("NonFinitePoints", attr.GetName(), f"has non-finite coordinates{_when(t)}")


def _check_muscle(out: _Collector, muscle: SkinMuscleAPI, time_range: Any) -> None:
    _check_ranges(out, muscle, time_range)
    path = muscle.GetPathAttr()
    values = list(_samples(path, time_range)) if path else []
    if not values:
        out.add("PathTooShort", path.GetName(), "has no points, needs at least 2")
    for t, value in values:
        if value is None or len(value) < 2:
            n = 0 if value is None else len(value)
            out.add("PathTooShort", path.GetName(),
                    f"has {n} point{'s' if n != 1 else ''}{_when(t)}, needs at least 2")


def _instances_task(schema_name: str, cls: type, check: Callable[..., None]
                    ) -> Callable[[Usd.Prim, Any], list]:
    """A validator task that checks every ``schema_name`` instance of a mesh with
    ``check(out, cls(prim, name), time_range)``, after its instance name."""
    def task(prim: Usd.Prim, time_range: Any) -> list:
        names = applied_instance_names(prim, schema_name)
        if not names or not prim.IsA(UsdGeom.Mesh):
            return []
        out = _Collector(prim)
        for name in names:
            why = instance_name_problem(schema_name, name)
            if why:
                out.add("InvalidInstanceName", None, why)
                continue
            check(out, cls(prim, name), time_range)
        return out.errors

    return task


_curve_task = _instances_task("SkinWrinkleCurveAPI", SkinWrinkleCurveAPI, _check_curve)
_muscles_task = _instances_task("SkinMuscleAPI", SkinMuscleAPI, _check_muscle)


def _muscle_task(prim: Usd.Prim, time_range: Any) -> list[_Found]:
    """Every muscle instance, then the mesh's bone attachment, which ``simulate`` needs
    (:func:`usdskin_wrinkles.usd.attachment.attachment_problems`)."""
    found = _muscles_task(prim, time_range)
    if applied_instance_names(prim, "SkinMuscleAPI") and prim.IsA(UsdGeom.Mesh):
        from usdskin_wrinkles.usd.attachment import ATTACHMENT, attachment_problems

        found += [_Found(name, ATTACHMENT, message, severity)
                  for severity, name, message in attachment_problems(prim)]
    return found


def _applied_task(prim: Usd.Prim, time_range: Any) -> list:
    ours = [a for a in prim.GetAppliedSchemas() if a.partition(":")[0] in _OUR_SCHEMAS]
    if not ours:
        return []
    out = _Collector(prim)
    if not prim.IsA(UsdGeom.Mesh):
        out.add("NotAMesh", None,
                f"{', '.join(ours)} applied to a {prim.GetTypeName() or 'typeless prim'}; "
                "the skin-wrinkle schemas apply only to Mesh")
    elif "SkinWrinklesAPI" not in ours:
        out.add("MissingSkinWrinklesAPI", None,
                f"{', '.join(ours)} without SkinWrinklesAPI: the processor ignores this mesh",
                _WARN)
    return out.errors


# --------------------------------------------------------------------------- #
# registration                                                                  #
# --------------------------------------------------------------------------- #


def _safe(name: str, task: Callable[[Usd.Prim, Any], list[_Found]], prim: Usd.Prim,
          time_range: Any) -> list[_Found]:
    """Turn a crash inside a validator into one error instead of a lost traceback."""
    try:
        return task(prim, time_range)
    except Exception as exc:  # noqa: BLE001
        log.debug("validator %s failed on %s", name, prim.GetPath(), exc_info=True)
        return [_Found("ValidatorFailed", "", f"{name} failed: {type(exc).__name__}: {exc}",
                       _ERROR)]


def _guarded(name: str, task: Callable[[Usd.Prim, Any], list[_Found]]
             ) -> Callable[[Usd.Prim, Any], list]:
    """The UsdValidation prim task of ``task``: ValidationError objects, never a raise."""

    def run(prim: Usd.Prim, time_range: Any) -> list:
        return _as_usd_errors(prim, _safe(name, task, prim, time_range))

    return run


_SPECS = (
    (API_CHECKER, ["SkinWrinklesSkinWrinklesAPI"], _api_task,
     "SkinWrinklesAPI parameter ranges (paper 3.1.1 eqs. 1-3, 3.2.1), allowed tokens, "
     "the texCoord2f uvPrimvar and the rest pose size."),
    (CURVE_CHECKER, ["UsdGeomMesh"], _curve_task,
     "Every SkinWrinkleCurveAPI instance (paper 3.1.2): >= 2 control points, not both "
     "points and uvPoints, bandSize > 0, degree 1..5, non-negative heights."),
    (MUSCLE_CHECKER, ["UsdGeomMesh"], _muscle_task,
     "Every SkinMuscleAPI instance: radius > 0, path >= 2 points, contraction in [0, 1] "
     "at every time sample."),
    (APPLIED_CHECKER, [], _applied_task,
     "Skin-wrinkle schemas only on Mesh prims; curves and muscles need SkinWrinklesAPI."),
)


def validator_plugin_entry() -> dict:
    """The ``plugInfo.json`` entry that makes USD discover these validators.

    The only entry of ``usdskin_wrinkles/plugins/skinWrinklesValidators/plugInfo.json``
    (never of the schema plugin's, which must stay free of Python); a test keeps the
    file equal to this.
    """
    validators: dict[str, dict] = {"keywords": [KEYWORD]}
    for name, schema_types, _task, doc in _SPECS:
        entry: dict = {"doc": doc}
        if schema_types:
            entry["schemaTypes"] = list(schema_types)
        if name == MUSCLE_CHECKER:
            entry["isTimeDependent"] = True
        validators[name.split(":", 1)[1]] = entry
    return {"Type": "python", "Name": PLUGIN_NAME, "Info": {"Validators": validators}}


_told: list[bool] = []


def _tell_once() -> None:
    """Say once per process that this USD's UsdValidation framework won't list ours."""
    if _told:
        return
    _told.append(True)
    if UsdValidation is None:
        log.warning("this OpenUSD (%s) has no UsdValidation: usdskin-wrinkles runs its own "
                    "validators, and no standard USD validator runs", version_text())
    else:
        log.warning("this OpenUSD (%s) cannot register Python validators "
                    "(UsdValidation.ValidationRegistry.RegisterPrimValidator is missing; "
                    "usd-core 26.5 has it): usdskin-wrinkles runs its validators itself, "
                    "and the host's UsdValidation framework won't list them",
                    version_text())


def register_validators() -> bool:
    """Register our validators with ``UsdValidation.ValidationRegistry`` (idempotent).

    Validators declared by a plugInfo.json are registered against that metadata;
    otherwise the same metadata is given explicitly. Returns False (and registers
    nothing) on a USD that cannot register Python validators
    (:data:`usdskin_wrinkles.usd.compat.CAN_REGISTER_VALIDATORS`): there
    :func:`validate_stage` and :func:`validate_prim` run them on their own.
    """
    if not CAN_REGISTER_VALIDATORS:
        return False
    registry = UsdValidation.ValidationRegistry()
    for name, schema_types, task, doc in _SPECS:
        if registry.HasValidator(name):
            continue
        declared = registry.GetValidatorMetadata(name)
        if declared is not None and declared.plugin is not None:
            registry.RegisterPluginPrimValidator(name, _guarded(name, task))
            continue
        metadata = UsdValidation.ValidatorMetadata(
            name=name,
            doc=doc,
            keywords=[KEYWORD],
            schemaTypes=schema_types,
            isTimeDependent=name == MUSCLE_CHECKER,
        )
        registry.RegisterPrimValidator(metadata, _guarded(name, task))
    return True


def our_validators() -> list:
    """The four skin-wrinkle validators (``UsdValidation.Validator`` objects).

    Raises:
        RuntimeError: this USD cannot register Python validators (before 26.5).
    """
    if not register_validators():
        raise RuntimeError(f"OpenUSD {version_text()} cannot register Python validators "
                           "(UsdValidation.ValidationRegistry.RegisterPrimValidator is "
                           "missing): use validate_stage / validate_prim")
    registry = UsdValidation.ValidationRegistry()
    return [registry.GetOrLoadValidatorByName(name) for name in VALIDATOR_NAMES]


def _to_issue(error: Any) -> Issue:
    severity = _SEVERITY.get(error.GetType(), "error")
    sites = error.GetSites()
    prim, prop = "", ""
    for site in sites:
        if site.IsProperty():
            prop = site.GetProperty().GetName()
            prim = str(site.GetProperty().GetPrimPath())
            break
        if site.IsPrim():
            prim = str(site.GetPrim().GetPath())
            break
        layer = site.GetLayer()
        if layer:
            prim = layer.identifier
            break
    message = error.GetMessage()
    validator = error.GetValidator()
    vname = validator.GetMetadata().name if validator else ""
    if vname in VALIDATOR_NAMES and prop and message.startswith(prop + ": "):
        message = message[len(prop) + 2:]
    return Issue(prim=prim or "/", property=prop, severity=severity, message=message,
                 name=f"{vname}.{error.GetName()}" if vname else str(error.GetName()))


_UDIM_TILE = "[1-9][0-9][0-9][0-9]"


def _udim_false_positive(error: Any) -> bool:
    """USD 26.11's NormalMapTextureValidator reports a ``<UDIM>`` file as unresolvable
    because it does not expand the tile token. Drop that error when every such file
    value of the texture has at least one tile on disk."""
    validator = error.GetValidator()
    if validator is None or error.GetName() != "InvalidFile" or \
            not validator.GetMetadata().name.endswith("NormalMapTextureValidator"):
        return False
    for site in error.GetSites():
        prim = site.GetPrim() if site.IsPrim() else None
        attr = prim.GetAttribute("inputs:file") if prim else None
        if not attr:
            continue
        values = [attr.Get()] + [attr.Get(t) for t in attr.GetTimeSamples()]
        values = [v for v in values if v is not None and v.path]
        if not values or not all("<UDIM>" in v.path for v in values):
            return False
        stack = attr.GetPropertyStack(Usd.TimeCode.Default())
        if not stack:
            return False
        layer = stack[0].layer
        for value in values:
            pattern = layer.ComputeAbsolutePath(value.path).replace("<UDIM>", _UDIM_TILE)
            if not glob.glob(pattern):
                return False
        return True
    return False


def _mtlx_false_positive(error: Any) -> bool:
    """usd-core has no usdMtlx, so its Sdr registry knows no MaterialX node and
    ShaderSdrCompliance reports every ``ND_*`` shader id as missing. Drop that error
    when Sdr has no ``mtlx`` source type and the MaterialX standard library (the
    ``materialx`` package, ``usd.materialx``) defines the id."""
    if error.GetName() != "MissingShaderIdInRegistry" or \
            "mtlx" in Sdr.Registry().GetAllShaderNodeSourceTypes():
        return False
    from usdskin_wrinkles.usd.materialx import is_nodedef

    for site in error.GetSites():
        if site.IsProperty():
            attr = site.GetProperty()
            value = attr.Get() if attr else None
            if value and str(value).startswith("ND_") and is_nodedef(str(value)):
                return True
    return False


def _run(validators: Iterable[Any], target: Any, time_range: Any = None) -> list[Issue]:
    context = UsdValidation.ValidationContext(list(validators))
    if isinstance(target, list):
        errors = context.Validate(target, time_range or UsdValidation.ValidationTimeRange())
    elif time_range is not None:
        errors = context.Validate(target, time_range)
    else:
        errors = context.Validate(target)
    issues = {_to_issue(e) for e in errors
              if not e.HasNoError() and not _udim_false_positive(e)
              and not _mtlx_false_positive(e)}
    return _sorted(issues)


def _applies(schema_types: list[str], prim: Usd.Prim) -> bool:
    """UsdValidation's rule for a prim validator with ``schemaTypes``: the prim's type
    is (derived from) one of them, or one of them is an applied API schema of it."""
    if not schema_types:
        return True
    applied = set(prim.GetAppliedSchemas())
    for type_name in schema_types:
        if type_name == "UsdGeomMesh":
            if prim.IsA(UsdGeom.Mesh):
                return True
        elif type_name == "SkinWrinklesSkinWrinklesAPI":
            if "SkinWrinklesAPI" in applied:
                return True
    return False


def _run_own(prims: Iterable[Usd.Prim], time_range: Any = None) -> list[Issue]:
    """Our four validators without UsdValidation (a USD before 26.5): each task runs on
    every prim its schema types select, with the messages and names of :func:`_run`."""
    _tell_once()
    issues: set[Issue] = set()
    for prim in prims:
        for name, schema_types, task, _doc in _SPECS:
            if _applies(schema_types, prim):
                issues.update(_as_issues(name, prim, _safe(name, task, prim, time_range)))
    return _sorted(issues)


def _sorted(issues: Iterable[Issue]) -> list[Issue]:
    order = {"error": 0, "warning": 1, "info": 2}
    return sorted(issues, key=lambda i: (i.prim, i.property, order.get(i.severity, 3), i.message))


GEOMETRY_CHECKER = f"{_PREFIX}:UvOverlapChecker"


def geometry_issues(stage: Usd.Stage) -> list[Issue]:
    """The geometric checks of every SkinWrinklesAPI mesh (issue 13), which need the
    numeric stack and so are not UsdValidation plugin validators: overlapping UV charts
    (:func:`usdskin_wrinkles.usd.uv_checks.uv_overlaps`, restricted to
    ``skinWrinkles:faceSubset``) and a ``faceSubset`` that names no GeomSubset."""
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import read_value
    from usdskin_wrinkles.usd.uv_checks import subset_faces, uv_overlaps

    try:  # a DCC's Python may lack the numeric stack: say what was not checked
        import numpy  # noqa: F401
        import scipy.sparse  # noqa: F401
        missing = None
    except ImportError as exc:
        missing = exc.name or "numpy/scipy"
    out = []
    for prim in stage.Traverse():
        if not (prim.IsA(UsdGeom.Mesh) and prim.HasAPI("SkinWrinklesAPI")):
            continue
        path = str(prim.GetPath())
        if missing:
            out.append(Issue(path, "", "warning",
                             f"UV overlap not checked: {missing} is not installed in this "
                             "Python (pip install it, or validate --no-geometry)",
                             f"{GEOMETRY_CHECKER}.UvOverlapSkipped"))
            continue
        try:
            subset = str(read_value(prim, SkinWrinklesAPI, "faceSubset") or "")
            md = read_mesh(prim)
        except WrinkleError:
            continue  # a bad value or mesh: the schema validators report it
        try:
            subset_faces(prim, subset, md.n_faces)
        except WrinkleError as exc:
            out.append(Issue(path, "skinWrinkles:faceSubset", "error",
                             str(exc).split(": ", 1)[-1],
                             f"{GEOMETRY_CHECKER}.FaceSubset"))
            continue
        try:
            found = uv_overlaps(prim, md, subset)
        except ValueError as exc:  # e.g. too many texels to check
            out.append(Issue(path, f"primvars:{md.uv_primvar}", "warning",
                             f"UV overlap not checked: {exc}",
                             f"{GEOMETRY_CHECKER}.UvOverlapSkipped"))
            continue
        for msg in found:
            out.append(Issue(path, f"primvars:{md.uv_primvar}", "error", msg,
                             f"{GEOMETRY_CHECKER}.UvOverlap"))
    return out


# -- wrinkle materials on unprocessed prims (issue 21, item 6) ---------------------- #
MATERIAL_CHECKER = f"{_PREFIX}:WrinkleMaterialChecker"


def _wrinkle_material_owners(stage: Usd.Stage) -> dict[Sdf.Path, set[Sdf.Path]]:
    """Every wrinkle material → the processed meshes it belongs to: the targets of the
    meshes' ``skinWrinkles:material``, and any Material holding a ``skinWrinkles_*``
    shader (the network ``process`` authors) even when no mesh names it."""
    from pxr import UsdShade

    owners: dict[Sdf.Path, set[Sdf.Path]] = {}
    for prim in stage.Traverse():
        rel = prim.GetRelationship("skinWrinkles:material")
        if rel:
            for target in rel.GetTargets():
                owners.setdefault(target, set()).add(prim.GetPath())
        if prim.IsA(UsdShade.Material) and any(
                c.GetName().startswith("skinWrinkles_") for c in prim.GetChildren()):
            owners.setdefault(prim.GetPath(), set())
    return owners


def material_issues(stage: Usd.Stage) -> list[Issue]:
    """A warning per geometry prim (or GeomSubset) bound, for any material purpose, to a
    wrinkle material of a mesh it is not: it would show that mesh's wrinkles. A
    GeomSubset counts as its mesh."""
    from pxr import UsdShade

    owners = _wrinkle_material_owners(stage)
    if not owners:
        return []
    out = []
    purposes = (UsdShade.Tokens.allPurpose, UsdShade.Tokens.preview, UsdShade.Tokens.full)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Subset):
            owner = prim.GetParent().GetPath()
        elif prim.IsA(UsdGeom.Gprim):
            owner = prim.GetPath()
        else:
            continue
        api = UsdShade.MaterialBindingAPI(prim)
        flagged = set()
        for purpose in purposes:
            mat, _ = api.ComputeBoundMaterial(purpose)
            mpath = mat.GetPath() if mat else None
            if mpath in owners and owner not in owners[mpath] and mpath not in flagged:
                flagged.add(mpath)
                of = ", ".join(sorted(str(p) for p in owners[mpath])) or "a processed mesh"
                base = mat.GetBaseMaterialPath()
                hint = f" (bind its input material {base} instead)" if not base.isEmpty else ""
                out.append(Issue(str(prim.GetPath()), "material:binding", "warning",
                                 f"material:binding: bound to the wrinkle material {mpath} of "
                                 f"{of}, but this prim is not processed: it shows that "
                                 f"mesh's wrinkles{hint}",
                                 f"{MATERIAL_CHECKER}.WrinkleMaterialOnUnprocessedPrim"))
    return out


# -- what a reference through the defaultPrim would drop (issue 23, item 3) --------- #
REFERENCE_CHECKER = f"{_PREFIX}:ReferenceScopeChecker"


def reference_issues(stage: Usd.Stage) -> list[Issue]:
    """A warning per thing that referencing the stage through its defaultPrim would
    drop: a processed mesh (SkinWrinklesAPI) or the processor's guide curves outside
    the defaultPrim, and under it, a
    relationship target (``material:binding``, ``skinWrinkles:material``), an
    attribute connection or a base material (specializes) outside the defaultPrim
    (Pcp drops arcs and targets "outside the scope of the reference"). Nothing
    without a defaultPrim."""
    from pxr import UsdShade

    dp = stage.GetDefaultPrim()
    if not dp:
        return []
    root = dp.GetPath()
    out = []

    def outside(path: Sdf.Path) -> bool:
        return not path.HasPrefix(root)

    for prim in stage.Traverse():
        path = prim.GetPath()
        if outside(path):
            if prim.IsA(UsdGeom.Mesh) and "SkinWrinklesAPI" in prim.GetAppliedSchemas():
                what = "processed mesh"
            elif prim.IsA(UsdGeom.BasisCurves) and prim.GetCustomDataByKey(
                    "skinWrinkles:curves") is not None:
                what = "wrinkle guide curves (process --guides none leaves them out)"
            else:
                continue
            out.append(Issue(str(path), "", "warning",
                             f"{what} outside the defaultPrim {root}: a reference through "
                             f"the defaultPrim drops it",
                             f"{REFERENCE_CHECKER}.PrimOutsideDefaultPrim"))
            continue
        # relationship targets and attribute connections: the same check
        links = [(rel.GetName(), "target", t) for rel in prim.GetRelationships()
                 for t in rel.GetTargets()]
        links += [(attr.GetName(), "connection", c) for attr in prim.GetAttributes()
                  for c in attr.GetConnections()]
        for name, kind, target in links:
            if outside(target):
                out.append(Issue(str(path), name, "warning",
                                 f"{name}: {kind} {target} is outside the defaultPrim "
                                 f"{root}: a reference through the defaultPrim drops it",
                                 f"{REFERENCE_CHECKER}.TargetOutsideDefaultPrim"))
        if prim.IsA(UsdShade.Material):
            base = UsdShade.Material(prim).GetBaseMaterialPath()
            if not base.isEmpty and outside(base):
                out.append(Issue(str(path), "", "warning",
                                 f"base material {base} (specializes) is outside the "
                                 f"defaultPrim {root}: a reference through the defaultPrim "
                                 f"drops it", f"{REFERENCE_CHECKER}.ArcOutsideDefaultPrim"))
    return out


def validate_stage(stage: Usd.Stage, *, standard: bool = True,
                   time_range: UsdValidation.ValidationTimeRange | None = None,
                   geometry: bool = True) -> list[Issue]:
    """Run our validators, plus USD's standard ones when ``standard``, on ``stage``;
    with ``geometry`` also :func:`geometry_issues` (UV overlap; needs numpy); and
    :func:`material_issues` (a wrinkle material bound to an unprocessed prim) and
    :func:`reference_issues` (what a reference through the defaultPrim drops).

    Returns the problems sorted by prim path and property (an empty list when
    clean). ``time_range`` limits which time samples are checked (default: all).

    On a USD that cannot register Python validators (before 26.5) our validators run
    through :func:`_run_own`, with the same messages, next to UsdValidation's standard
    validators where the host has UsdValidation (25.x); a warning says so once.
    """
    if register_validators():
        if standard:
            validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
        else:
            validators = our_validators()
        issues = _run(validators, stage, time_range)
    else:
        issues = _run_own(stage.Traverse(), time_range)
        if standard and UsdValidation is not None:
            stock = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
            issues = _sorted(set(issues) | set(_run(stock, stage, time_range)))
    if geometry:
        issues = sorted(issues + geometry_issues(stage))
    shared = material_issues(stage)  # wrinkle materials on unprocessed prims
    if shared:
        issues = sorted(issues + shared)
    dropped = reference_issues(stage)  # issue 23: what a reference would drop
    if dropped:
        issues = sorted(issues + dropped)
    return issues


def validate_file(path: str | os.PathLike, *, standard: bool = True) -> list[Issue]:
    """Open the stage at ``path`` and :func:`validate_stage` it.

    Raises :class:`WrinkleError` when the file is missing or cannot be opened.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise WrinkleError(f"{path}: stage file does not exist")
    from usdskin_wrinkles.usd.stages import open_stage

    return validate_stage(open_stage(path), standard=standard)


def validate_prim(prim: Usd.Prim) -> list[Issue]:
    """Run only our validators on one prim (used by ``apply`` before writing)."""
    if not register_validators():
        return _run_own([prim])
    return _run(our_validators(), [prim])


register_validators()
