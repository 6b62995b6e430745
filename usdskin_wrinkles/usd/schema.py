"""Python schema classes for the codeless skin-wrinkle API schemas.

Codeless schemas have no generated Python, so these thin classes give the
generated-schema feel (``SkinWrinklesAPI.Apply(prim)``, ``GetBandSizeAttr()``
...). Attribute names are read from the schema registry's prim definitions
(``plugins/skinWrinkles/generatedSchema.usda``), never from a second list.

Example::

    >>> import usdskin_wrinkles.usd
    >>> from pxr import Usd, UsdGeom
    >>> from usdskin_wrinkles.usd.schema import SkinWrinklesAPI, SkinWrinkleCurveAPI
    >>> stage = Usd.Stage.CreateInMemory()
    >>> mesh = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
    >>> api = SkinWrinklesAPI.Apply(mesh)
    >>> api.GetMicroLevelsAttr().Get()
    2
    >>> brow = SkinWrinkleCurveAPI.Apply(mesh, "browFurrow")
    >>> brow.GetBandSizeAttr().GetName()
    'skinWrinkles:curve:browFurrow:bandSize'
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from typing import Any

from pxr import Sdf, Tf, Usd

from usdskin_wrinkles.core.limits import Limit

__all__ = [
    "SkinWrinklesAPI",
    "SkinWrinkleCurveAPI",
    "SkinMuscleAPI",
    "SchemaError",
    "PropertyInfo",
    "NAMESPACE",
    "applied_instance_names",
]

NAMESPACE = "skinWrinkles"
_INSTANCE = "__INSTANCE_NAME__"


class SchemaError(ValueError):
    """Raised when a schema cannot be applied or an instance name is invalid."""


def _camel(base: str) -> str:
    """'micro:cellSize' -> 'MicroCellSize'; 'primvars:x:y' -> 'PrimvarsXY'."""
    parts = re.split(r"[:_]", base)
    return "".join(p[:1].upper() + p[1:] for p in parts if p)


@cache
def _definition(schema_name: str) -> Usd.PrimDefinition:
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(schema_name)
    if definition is None:
        raise RuntimeError(
            f"schema {schema_name} is not registered: import usdskin_wrinkles.usd before "
            "anything touches the USD schema registry, or set PXR_PLUGINPATH_NAME"
        )
    return definition


@dataclass(frozen=True)
class PropertyInfo:
    """One property of an API schema, as the schema registry defines it.

    ``base`` is the name without namespace and instance (``"micro:levels"``,
    ``"bandSize"``); ``template`` the registry name (``"skinWrinkles:micro:levels"``,
    ``"skinWrinkles:curve:__INSTANCE_NAME__:bandSize"``); ``limit`` the valid range
    from the ``hard`` entry of the property's ``limits`` metadata (None without one).
    """

    schema: str
    base: str
    template: str
    is_relationship: bool
    type_name: Sdf.ValueTypeName | None
    variability: Sdf.Variability
    fallback: Any
    allowed_tokens: tuple[str, ...]
    doc: str
    limit: Limit | None = None  # the schema's hard ``limits`` metadata (numeric properties)

    @property
    def is_uniform(self) -> bool:
        return self.variability == Sdf.VariabilityUniform

    def name(self, instance: str = "") -> str:
        """The property name on a prim (instance name substituted)."""
        return self.template.replace(_INSTANCE, instance) if instance else self.template


def applied_instance_names(prim: Usd.Prim, schema_name: str) -> list[str]:
    """Instance names of the multiple-apply schema ``schema_name`` applied to ``prim``,
    in authored order (``SkinWrinkleCurveAPI:brow`` → ``"brow"``)."""
    out = []
    for applied in prim.GetAppliedSchemas():
        schema, _, instance = applied.partition(":")
        if schema == schema_name and instance:
            out.append(instance)
    return out


class _SchemaBase:
    """Common behaviour of the three API classes."""

    _schema_name: str = ""
    _prefix: str = ""  # property name prefix for base names ("" or "skinWrinkles:")

    @classmethod
    def _definition(cls) -> Usd.PrimDefinition:
        return _definition(cls._schema_name)

    @classmethod
    def GetSchemaAttributeNames(cls, includeInherited: bool = True,  # noqa: N802, N803
                                instanceName: str = "") -> list[str]:  # noqa: N803
        """Property names as the registry defines them.

        Multiple-apply names keep ``__INSTANCE_NAME__`` unless ``instanceName`` is
        given (as in generated multiple-apply schema classes). ``includeInherited``
        is accepted for signature compatibility: our schemas inherit no properties.
        """
        names = list(cls._definition().GetPropertyNames())
        if instanceName:
            names = [n.replace(_INSTANCE, instanceName) for n in names]
        return names

    @classmethod
    def GetSchemaPropertyInfos(cls) -> list[PropertyInfo]:  # noqa: N802
        """Every property of the schema with type, variability, fallback and doc."""
        return list(_property_infos(cls))

    @classmethod
    def FindPropertyInfo(cls, base: str) -> PropertyInfo | None:  # noqa: N802
        """The property whose base name (``"micro:levels"``, ``"bandSize"``) is ``base``."""
        for info in _property_infos(cls):
            if info.base == base:
                return info
        return None

    @classmethod
    def _base_names(cls) -> dict[str, str]:
        """Map accessor stem ('BandSize') -> template property name."""
        out: dict[str, str] = {}
        for full in cls.GetSchemaAttributeNames():
            out[_camel(cls._base_of(full))] = full
        return out

    @classmethod
    def _base_of(cls, template: str) -> str:
        raise NotImplementedError

    def __getattr__(self, name: str) -> Any:
        m = re.fullmatch(r"(Get|Create)(\w+?)(Attr|Rel)", name)
        if not m:
            raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")
        verb, stem, kind = m.groups()
        template = type(self)._base_names().get(stem)
        if template is None:
            raise AttributeError(f"{type(self).__name__} has no property for {name!r}")
        prop_def = type(self)._definition().GetSchemaPropertySpec(template)
        is_rel = isinstance(prop_def, Sdf.RelationshipSpec)
        if (kind == "Rel") != is_rel:
            raise AttributeError(f"{type(self).__name__} has no property for {name!r}")
        full = self._resolve(template)
        prim = self.GetPrim()
        if verb == "Get":
            if is_rel:
                return lambda: prim.GetRelationship(full)
            return lambda: prim.GetAttribute(full)
        if is_rel:
            return lambda: prim.CreateRelationship(full, custom=False)

        def create(defaultValue: Any = None, writeSparsely: bool = False) -> Usd.Attribute:  # noqa: N803
            attr = prim.CreateAttribute(
                full,
                prop_def.typeName,
                custom=False,
                variability=prop_def.variability,
            )
            if defaultValue is not None:
                attr.Set(defaultValue)
            return attr

        return create

    def _resolve(self, template: str) -> str:
        return template

    def GetPrim(self) -> Usd.Prim:  # noqa: N802
        """The prim this schema object wraps (possibly invalid)."""
        return self._prim

    def GetPath(self) -> Sdf.Path:  # noqa: N802
        """Path of the wrapped prim."""
        return self._prim.GetPath()

    def GetPropertyName(self, base: str) -> str:  # noqa: N802
        """Full property name on this prim for a base name, e.g. ``"bandSize"`` ->
        ``"skinWrinkles:curve:browFurrow:bandSize"``."""
        info = type(self).FindPropertyInfo(base)
        if info is None:
            raise AttributeError(f"{self._schema_name} has no property {base!r}")
        return self._resolve(info.template)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._prim!r})"

    def __bool__(self) -> bool:
        return bool(self._prim) and self._is_applied()

    def _is_applied(self) -> bool:
        raise NotImplementedError


def _hard_limit(schema: str, definition: Any, template: str, scalar_type: str) -> Limit | None:
    """The ``hard`` entry of a property's ``limits`` metadata as a :class:`Limit`.

    USD before 25.11 has no ``limits`` metadata field (the registry hands back an
    ``Sdf.UnregisteredValue``) and no ``Usd.LimitsKeys``: there the table that
    ``genschema`` wrote from the same schema (:data:`core.schema_limits.LIMITS`, which a
    test keeps equal to the registry's on a current USD) gives the limit."""
    keys = getattr(Usd, "LimitsKeys", None)
    limits = definition.GetPropertyMetadata(template, "limits")
    if keys is not None and hasattr(limits, "get"):
        hard = limits.get(str(keys.Hard))
        return None if hard is None else Limit.from_dict(dict(hard), scalar_type)
    from usdskin_wrinkles.core.schema_limits import LIMITS

    return LIMITS.get(schema, {}).get(template)


@cache
def _property_infos(cls: type[_SchemaBase]) -> tuple[PropertyInfo, ...]:
    definition = cls._definition()
    out = []
    for template in definition.GetPropertyNames():
        spec = definition.GetSchemaPropertySpec(template)
        is_rel = isinstance(spec, Sdf.RelationshipSpec)
        tokens: tuple[str, ...] = ()
        if not is_rel and spec.allowedTokens:
            tokens = tuple(str(t) for t in spec.allowedTokens)
        limit = None if is_rel else _hard_limit(cls._schema_name, definition, template,
                                                str(spec.typeName.scalarType))
        out.append(
            PropertyInfo(
                schema=cls._schema_name,
                base=cls._base_of(template),
                template=template,
                is_relationship=is_rel,
                type_name=None if is_rel else spec.typeName,
                variability=spec.variability,
                fallback=None if is_rel else definition.GetAttributeFallbackValue(template),
                allowed_tokens=tokens,
                doc=str(spec.customData.get("userDocBrief", "") or spec.documentation or ""),
                limit=limit,
            )
        )
    return tuple(out)


class SkinWrinklesAPI(_SchemaBase):
    """Single-apply API that makes a Mesh a wrinkle-enabled skin surface."""

    _schema_name = "SkinWrinklesAPI"

    def __init__(self, prim: Usd.Prim | _SchemaBase | None = None) -> None:
        if isinstance(prim, _SchemaBase):
            prim = prim.GetPrim()
        self._prim = prim if prim is not None else Usd.Prim()

    @classmethod
    def _base_of(cls, template: str) -> str:
        return template[len(NAMESPACE) + 1 :] if template.startswith(NAMESPACE + ":") else template

    def _is_applied(self) -> bool:
        return self._prim.HasAPI(self._schema_name)

    @classmethod
    def CanApply(cls, prim: Usd.Prim) -> tuple[bool, str]:  # noqa: N802
        """``(ok, whyNot)`` like ``UsdPrim.CanApplyAPI``."""
        result = prim.CanApplyAPI(cls._schema_name)
        return bool(result), getattr(result, "whyNot", "") or ("" if result else "cannot apply")

    @classmethod
    def Apply(cls, prim: Usd.Prim) -> SkinWrinklesAPI:  # noqa: N802
        """Apply the schema at the current edit target and return it.

        Raises :class:`SchemaError` with USD's reason when the prim is not a Mesh.
        """
        ok, why = cls.CanApply(prim)
        if not ok:
            raise SchemaError(f"{prim.GetPath()}: cannot apply {cls._schema_name}: {why}")
        prim.ApplyAPI(cls._schema_name)
        return cls(prim)

    @classmethod
    def Get(cls, stage: Usd.Stage, path: Any) -> SkinWrinklesAPI:  # noqa: N802
        """The schema object for the prim at ``path`` (false if not applied)."""
        return cls(stage.GetPrimAtPath(str(path)))

    def GetCurves(self) -> list[SkinWrinkleCurveAPI]:  # noqa: N802
        """Every SkinWrinkleCurveAPI instance applied to this prim."""
        return SkinWrinkleCurveAPI.GetAll(self._prim)

    def GetMuscles(self) -> list[SkinMuscleAPI]:  # noqa: N802
        """Every SkinMuscleAPI instance applied to this prim."""
        return SkinMuscleAPI.GetAll(self._prim)


class _MultipleApply(_SchemaBase):
    _namespace_prefix = ""

    def __init__(self, prim: Usd.Prim | None = None, name: str = "") -> None:
        self._prim = prim if prim is not None else Usd.Prim()
        self._name = name

    def GetName(self) -> str:  # noqa: N802
        """The instance name (``"browFurrow"``)."""
        return self._name

    @classmethod
    def _base_of(cls, template: str) -> str:
        prefix = f"{cls._namespace_prefix}:{_INSTANCE}:"
        return template[len(prefix) :]

    def _resolve(self, template: str) -> str:
        return template.replace(_INSTANCE, self._name)

    def _is_applied(self) -> bool:
        return bool(self._name) and self._prim.HasAPI(self._schema_name, self._name)

    @classmethod
    def IsValidInstanceName(cls, name: str) -> bool:  # noqa: N802
        """A valid identifier that is not one of the schema's property base names."""
        return cls.WhyInvalidInstanceName(name) == ""

    @classmethod
    def WhyInvalidInstanceName(cls, name: str) -> str:  # noqa: N802
        """``""`` for a valid instance name, else a one-line reason."""
        if not name or not Tf.IsValidIdentifier(name):
            return f"instance name {name!r} is not a valid identifier"
        bases = {cls._base_of(t).split(":")[0] for t in cls.GetSchemaAttributeNames()}
        if name in bases:
            return f"instance name {name!r} collides with the property name {name!r}"
        return ""

    @classmethod
    def CanApply(cls, prim: Usd.Prim, name: str) -> tuple[bool, str]:  # noqa: N802
        """``(ok, whyNot)``: the instance name is valid and the prim is a Mesh."""
        why = cls.WhyInvalidInstanceName(name)
        if why:
            return False, why
        result = prim.CanApplyAPI(cls._schema_name, name)
        return bool(result), getattr(result, "whyNot", "") or ("" if result else "cannot apply")

    @classmethod
    def Apply(cls, prim: Usd.Prim, name: str):  # noqa: N802, ANN206
        """Apply instance ``name`` at the current edit target and return it.

        Raises :class:`SchemaError` for an invalid name or a prim that is not a Mesh.
        """
        ok, why = cls.CanApply(prim, name)
        if not ok:
            raise SchemaError(f"{prim.GetPath()}: cannot apply {cls._schema_name}:{name}: {why}")
        prim.ApplyAPI(cls._schema_name, name)
        return cls(prim, name)

    @classmethod
    def Get(cls, stage: Usd.Stage, path: Any, name: str):  # noqa: N802, ANN206
        """The instance ``name`` on the prim at ``path`` (false if not applied)."""
        return cls(stage.GetPrimAtPath(str(path)), name)

    @classmethod
    def GetAll(cls, prim: Usd.Prim) -> list:  # noqa: N802
        """Every applied instance on ``prim``, in authored order."""
        return [cls(prim, name) for name in applied_instance_names(prim, cls._schema_name)]

    @classmethod
    def InstanceNames(cls, prim: Usd.Prim) -> list[str]:  # noqa: N802
        """Names of the applied instances, in authored order."""
        return [c.GetName() for c in cls.GetAll(prim)]


class SkinWrinkleCurveAPI(_MultipleApply):
    """Multiple-apply API: one macro wrinkle/flexure line (paper 3.1.2)."""

    _schema_name = "SkinWrinkleCurveAPI"
    _namespace_prefix = "skinWrinkles:curve"


class SkinMuscleAPI(_MultipleApply):
    """Multiple-apply API: one muscle for the biomechanical simulator (paper 3.2.1)."""

    _schema_name = "SkinMuscleAPI"
    _namespace_prefix = "skinWrinkles:muscle"
