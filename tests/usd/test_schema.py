"""The Python schema classes against the schema source (schema/schema.usda) and
USD's own generic API (Usd.Prim.ApplyAPI / GetAttribute)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from usdskin_wrinkles.usd.schema import (
    SchemaError,
    SkinMuscleAPI,
    SkinWrinkleCurveAPI,
    SkinWrinklesAPI,
)

CLASSES = {
    "SkinWrinklesAPI": (SkinWrinklesAPI, "skinWrinkles:"),
    "SkinWrinkleCurveAPI": (SkinWrinkleCurveAPI, "skinWrinkles:curve:{}:"),
    "SkinMuscleAPI": (SkinMuscleAPI, "skinWrinkles:muscle:{}:"),
}


@pytest.fixture(scope="module")
def source(repo_root):
    """schema/schema.usda as plain Sdf specs: the independent source of truth."""
    return Sdf.Layer.OpenAsAnonymous(str(repo_root / "schema" / "schema.usda"))


def _source_props(source, schema):
    """[(name on a prim with instance 'x', spec)] for every property in schema.usda."""
    cls, prefix = CLASSES[schema]
    out = []
    for spec in source.GetPrimAtPath(f"/{schema}").properties:
        if schema == "SkinWrinklesAPI":
            full = spec.name
        else:
            full = prefix.format("x") + spec.name
        out.append((full, spec))
    return out


def _camel(base: str) -> str:
    return "".join(p[:1].upper() + p[1:] for p in base.split(":"))


@pytest.fixture()
def stage():
    st = Usd.Stage.CreateInMemory()
    UsdGeom.Mesh.Define(st, "/Face")
    UsdGeom.Xform.Define(st, "/Rig")
    return st


def test_schema_names_and_kinds_match_design():
    reg = Usd.SchemaRegistry()
    kinds = {
        "SkinWrinklesAPI": Usd.SchemaKind.SingleApplyAPI,
        "SkinWrinkleCurveAPI": Usd.SchemaKind.MultipleApplyAPI,
        "SkinMuscleAPI": Usd.SchemaKind.MultipleApplyAPI,
    }
    for name, kind in kinds.items():
        assert reg.FindAppliedAPIPrimDefinition(name) is not None, name
        assert reg.GetSchemaKind(Usd.SchemaRegistry.GetTypeFromSchemaTypeName(name)) == kind
    curve = reg.FindAppliedAPIPrimDefinition("SkinWrinkleCurveAPI")
    assert "skinWrinkles:curve:__INSTANCE_NAME__:bandSize" in curve.GetPropertyNames()
    muscle = reg.FindAppliedAPIPrimDefinition("SkinMuscleAPI")
    assert "skinWrinkles:muscle:__INSTANCE_NAME__:contraction" in muscle.GetPropertyNames()


@pytest.mark.parametrize("schema", list(CLASSES))
def test_fallbacks_via_usd_apply_api_equal_schema_source(stage, source, schema):
    prim = stage.GetPrimAtPath("/Face")
    if schema == "SkinWrinklesAPI":
        assert prim.ApplyAPI(schema)
    else:
        assert prim.ApplyAPI(schema, "x")
    props = _source_props(source, schema)
    assert props, "schema.usda defines properties"
    for full, spec in props:
        if isinstance(spec, Sdf.RelationshipSpec):
            assert prim.GetRelationship(full), full
            continue
        attr = prim.GetAttribute(full)
        assert attr, full
        assert attr.GetTypeName() == spec.typeName, full
        assert attr.GetVariability() == spec.variability, full
        assert not attr.HasAuthoredValue()
        if spec.default is None:
            assert attr.Get() is None, full
        elif isinstance(spec.default, float):
            assert attr.Get() == pytest.approx(spec.default), full
        else:
            assert attr.Get() == spec.default, full


@pytest.mark.parametrize("schema", list(CLASSES))
def test_every_source_property_has_get_and_create_accessors(stage, source, schema):
    cls, _ = CLASSES[schema]
    prim = stage.GetPrimAtPath("/Face")
    api = cls.Apply(prim) if schema == "SkinWrinklesAPI" else cls.Apply(prim, "x")
    for full, spec in _source_props(source, schema):
        base = spec.name.split("skinWrinkles:", 1)[-1]
        kind = "Rel" if isinstance(spec, Sdf.RelationshipSpec) else "Attr"
        getter = getattr(api, f"Get{_camel(base)}{kind}")
        creator = getattr(api, f"Create{_camel(base)}{kind}")
        assert getter().GetName() == full
        assert creator().GetName() == full
    with pytest.raises(AttributeError):
        api.GetNoSuchThingAttr()


def test_documented_fallbacks(stage):
    """Values fixed by DESIGN §4 / the issue, spelled out."""
    api = SkinWrinklesAPI.Apply(stage.GetPrimAtPath("/Face"))
    assert api.GetUvPrimvarAttr().Get() == "st"
    assert api.GetProjectionAttr().Get() == "uv"
    assert 1 <= api.GetMicroLevelsAttr().Get() <= 6
    assert 0.0 <= api.GetPoissonRatioAttr().Get() < 0.5
    assert api.GetPoissonRatioAttr().GetVariability() == Sdf.VariabilityUniform
    allowed = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("SkinWrinklesAPI") \
        .GetSchemaPropertySpec("skinWrinkles:projection").allowedTokens
    assert list(allowed) == ["uv", "planar", "cylindrical"]


def test_author_with_classes_read_with_usd(stage):
    prim = stage.GetPrimAtPath("/Face")
    api = SkinWrinklesAPI.Apply(prim)
    api.CreateMicroLevelsAttr(4)
    api.CreatePoissonRatioAttr().Set(0.3)
    brow = SkinWrinkleCurveAPI.Apply(prim, "browFurrow")
    brow.CreateUvPointsAttr([(0.1, 0.5), (0.9, 0.5)])
    brow.CreateBandSizeAttr(0.25)
    jaw = SkinMuscleAPI.Apply(prim, "jaw")
    jaw.CreateContractionAttr().Set(0.75, 12.0)
    assert prim.HasAPI("SkinWrinklesAPI")
    assert prim.HasAPI("SkinWrinkleCurveAPI", "browFurrow")
    assert prim.GetAttribute("skinWrinkles:micro:levels").Get() == 4
    assert prim.GetAttribute("skinWrinkles:poissonRatio").Get() == pytest.approx(0.3)
    assert prim.GetAttribute("skinWrinkles:curve:browFurrow:bandSize").Get() == 0.25
    uv = prim.GetAttribute("skinWrinkles:curve:browFurrow:uvPoints").Get()
    assert [tuple(p) for p in uv] == [pytest.approx((0.1, 0.5)), pytest.approx((0.9, 0.5))]
    assert prim.GetAttribute("skinWrinkles:muscle:jaw:contraction").Get(12.0) == 0.75
    # the uniform variability comes from the schema, not from the caller
    assert prim.GetAttribute("skinWrinkles:micro:levels").GetVariability() == \
        Sdf.VariabilityUniform


def test_author_with_usd_read_with_classes(stage):
    prim = stage.GetPrimAtPath("/Face")
    assert prim.ApplyAPI("SkinWrinklesAPI")
    assert prim.ApplyAPI("SkinWrinkleCurveAPI", "crow")
    prim.GetAttribute("skinWrinkles:micro:alpha").Set(0.125)
    prim.GetAttribute("skinWrinkles:curve:crow:type").Set("static")
    api = SkinWrinklesAPI.Get(stage, "/Face")
    assert api and api.GetMicroAlphaAttr().Get() == 0.125
    curves = SkinWrinkleCurveAPI.GetAll(prim)
    assert [c.GetName() for c in curves] == ["crow"]
    assert curves[0].GetTypeAttr().Get() == "static"
    # fallback of schema.usda (issue 21: half the buckling wavelength of the default
    # skin layer, pi t (r/3)^(1/3) with t = 0.05 cm, r = 10, at metersPerUnit 0.01)
    assert curves[0].GetBandSizeAttr().Get() == pytest.approx(np.pi * 0.05 * (10 / 3) ** (1 / 3),
                                                              rel=1e-5)
    assert SkinWrinkleCurveAPI.Get(stage, "/Face", "crow").GetTypeAttr().Get() == "static"


def test_applied_schemas_list_instances_in_order(stage):
    prim = stage.GetPrimAtPath("/Face")
    SkinWrinklesAPI.Apply(prim)
    SkinWrinkleCurveAPI.Apply(prim, "browFurrow")
    SkinWrinkleCurveAPI.Apply(prim, "nasolabial")
    SkinMuscleAPI.Apply(prim, "frontalis")
    applied = list(prim.GetAppliedSchemas())
    assert applied == ["SkinWrinklesAPI", "SkinWrinkleCurveAPI:browFurrow",
                       "SkinWrinkleCurveAPI:nasolabial", "SkinMuscleAPI:frontalis"]
    assert SkinWrinkleCurveAPI.InstanceNames(prim) == ["browFurrow", "nasolabial"]
    assert [m.GetName() for m in SkinWrinklesAPI(prim).GetMuscles()] == ["frontalis"]


def test_unapplied_schema_object_is_false(stage):
    prim = stage.GetPrimAtPath("/Face")
    assert not SkinWrinklesAPI(prim)
    assert not SkinWrinkleCurveAPI(prim, "brow")
    assert not SkinWrinklesAPI()
    SkinWrinkleCurveAPI.Apply(prim, "brow")
    assert SkinWrinkleCurveAPI(prim, "brow")
    assert not SkinWrinkleCurveAPI(prim, "other")


def test_xform_is_refused_with_a_reason(stage):
    rig = stage.GetPrimAtPath("/Rig")
    ok, why = SkinWrinklesAPI.CanApply(rig)
    assert not ok and "Mesh" in why
    with pytest.raises(SchemaError, match="Mesh"):
        SkinWrinklesAPI.Apply(rig)
    ok, why = SkinWrinkleCurveAPI.CanApply(rig, "brow")
    assert not ok and "Mesh" in why
    with pytest.raises(SchemaError, match="/Rig"):
        SkinMuscleAPI.Apply(rig, "jaw")
    assert not rig.HasAPI("SkinWrinklesAPI")
    assert list(rig.GetAppliedSchemas()) == []
    # USD's generic answer agrees
    assert not rig.CanApplyAPI("SkinWrinklesAPI")


@pytest.mark.parametrize("name,valid", [
    ("browFurrow", True), ("_a1", True),
    ("1brow", False), ("brow-furrow", False), ("", False), ("a:b", False),
    ("bandSize", False), ("points", False), ("uvPoints", False),
])
def test_curve_instance_names(name, valid):
    assert SkinWrinkleCurveAPI.IsValidInstanceName(name) is valid
    why = SkinWrinkleCurveAPI.WhyInvalidInstanceName(name)
    assert (why == "") is valid


def test_muscle_instance_name_collides_with_its_own_properties_only():
    assert not SkinMuscleAPI.IsValidInstanceName("radius")
    assert not SkinMuscleAPI.IsValidInstanceName("contraction")
    assert SkinMuscleAPI.IsValidInstanceName("bandSize")  # a curve property, not a muscle one


def test_invalid_instance_name_apply_raises(stage):
    prim = stage.GetPrimAtPath("/Face")
    with pytest.raises(SchemaError, match="collides"):
        SkinWrinkleCurveAPI.Apply(prim, "bandSize")
    with pytest.raises(SchemaError, match="identifier"):
        SkinWrinkleCurveAPI.Apply(prim, "9lives")
    assert list(prim.GetAppliedSchemas()) == []


def test_attribute_names_come_from_registry():
    names = SkinWrinklesAPI.GetSchemaAttributeNames()
    assert names == list(Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(
        "SkinWrinklesAPI").GetPropertyNames())
    curve_bases = {i.base for i in SkinWrinkleCurveAPI.GetSchemaPropertyInfos()}
    assert {"points", "uvPoints", "bandSize", "bulgeShape", "heights"} <= curve_bases
    info = SkinWrinkleCurveAPI.FindPropertyInfo("bulgeShape")
    assert info.allowed_tokens == ("cosine", "gaussian", "parabolic", "triangle", "box",
                                   "crease")
    assert info.name("brow") == "skinWrinkles:curve:brow:bulgeShape"
    assert SkinWrinklesAPI.FindPropertyInfo("material").is_relationship
