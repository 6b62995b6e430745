"""Each skin-wrinkle validator fires on a stage built to break it, names the prim and
the property, and stays silent on a correct stage; they run through USD's own
UsdValidation machinery."""

from __future__ import annotations

import math

import pytest
from pxr import Sdf, Usd, UsdGeom, Vt
from usd_markers import needs_usd_validation, needs_validator_registration

from usdskin_wrinkles.usd.compat import UsdValidation
from usdskin_wrinkles.usd.schema import SkinMuscleAPI, SkinWrinkleCurveAPI, SkinWrinklesAPI
from usdskin_wrinkles.usd.validation import (
    VALIDATOR_NAMES,
    our_validators,
    validate_prim,
    validate_stage,
)

QUAD_POINTS = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)]
COUNTS = [4, 4]
INDICES = [0, 1, 2, 3, 1, 4, 5, 2]


def good_stage() -> Usd.Stage:
    """A complete, correct stage: one wrinkle-enabled mesh with a curve and a muscle."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    mesh = UsdGeom.Mesh.Define(stage, "/Face")
    stage.SetDefaultPrim(mesh.GetPrim())
    mesh.CreatePointsAttr(QUAD_POINTS)
    mesh.CreateFaceVertexCountsAttr(COUNTS)
    mesh.CreateFaceVertexIndicesAttr(INDICES)
    mesh.CreateExtentAttr([(0, 0, 0), (2, 1, 0)])
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  UsdGeom.Tokens.vertex)
    st.Set([(x / 2, y, ) for x, y, _ in QUAD_POINTS])
    prim = mesh.GetPrim()
    api = SkinWrinklesAPI.Apply(prim)
    api.CreateMicroLevelsAttr(3)
    brow = SkinWrinkleCurveAPI.Apply(prim, "brow")
    brow.CreateUvPointsAttr([(0.1, 0.5), (0.5, 0.6), (0.9, 0.5)])
    brow.CreateBandSizeAttr(0.3)
    jaw = SkinMuscleAPI.Apply(prim, "jaw")
    jaw.CreatePathAttr([(0, 0.5, 0), (2, 0.5, 0)])
    contraction = jaw.CreateContractionAttr()
    for t, c in ((1, 0.0), (5, 1.0), (9, 0.25)):
        contraction.Set(c, t)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(  # the bone attachment simulate needs
        "skinWrinkles:attachment", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.constant
    ).Set([0.5])
    return stage


def face(stage):
    return stage.GetPrimAtPath("/Face")


def _set(name, value, time=None):
    def mutate(stage):
        attr = face(stage).GetAttribute(name)
        assert attr, name
        if time is None:
            attr.Set(value)
        else:
            attr.Set(value, time)
    return mutate


def _curve_points_also(stage):
    SkinWrinkleCurveAPI(face(stage), "brow").CreatePointsAttr([(0, 0, 0), (1, 1, 0)])


def _curve_one_point(stage):
    SkinWrinkleCurveAPI(face(stage), "brow").GetUvPointsAttr().Set([(0.5, 0.5)])


def _curve_no_points(stage):
    SkinWrinkleCurveAPI.Apply(face(stage), "crow")


def _curve_one_3d_point(stage):
    c = SkinWrinkleCurveAPI.Apply(face(stage), "crow")
    c.CreatePointsAttr([(0, 0, 0)])


def _no_uv_primvar(stage):
    face(stage).RemoveProperty("primvars:st")


def _uv_named_missing(stage):
    SkinWrinklesAPI(face(stage)).CreateUvPrimvarAttr("uvMap")


def _uv_wrong_type(stage):
    face(stage).RemoveProperty("primvars:st")
    pv = UsdGeom.PrimvarsAPI(face(stage)).CreatePrimvar("st", Sdf.ValueTypeNames.Float3Array,
                                                         UsdGeom.Tokens.vertex)
    pv.Set([(0, 0, 0)] * len(QUAD_POINTS))


def _uv_constant(stage):
    UsdGeom.PrimvarsAPI(face(stage)).GetPrimvar("st").SetInterpolation(UsdGeom.Tokens.constant)


def _uv_wrong_size(stage):
    UsdGeom.PrimvarsAPI(face(stage)).GetPrimvar("st").Set([(0, 0), (1, 1)])


def _uv_bad_indices(stage):
    pv = UsdGeom.PrimvarsAPI(face(stage)).GetPrimvar("st")
    pv.Set([(0, 0), (1, 1)])
    pv.SetIndices(Vt.IntArray([0, 1, 2, 0, 1, 0]))


def _muscle_path_short(stage):
    SkinMuscleAPI(face(stage), "jaw").GetPathAttr().Set([(0, 0, 0)])


def _muscle_no_path(stage):
    SkinMuscleAPI.Apply(face(stage), "zygo")


def _rest_points_size(stage):
    SkinWrinklesAPI(face(stage)).CreateRestPointsAttr([(0, 0, 0)])


def _on_xform(stage):
    x = UsdGeom.Xform.Define(stage, "/Rig").GetPrim()
    x.ApplyAPI("SkinWrinklesAPI")  # bypasses CanApply, as a hand-edited file could


def _curve_without_main_api(stage):
    m = UsdGeom.Mesh.Define(stage, "/Face/Other")
    m.GetPrim().ApplyAPI("SkinWrinkleCurveAPI", "x")


# (id, mutation, error name, property, severity)
BREAKERS = [
    ("bandSize0", _set("skinWrinkles:curve:brow:bandSize", 0.0), "BandSizeNotPositive",
     "skinWrinkles:curve:brow:bandSize", "error"),
    ("bandSizeNeg", _set("skinWrinkles:curve:brow:bandSize", -0.2), "BandSizeNotPositive",
     "skinWrinkles:curve:brow:bandSize", "error"),
    ("levels0", _set("skinWrinkles:micro:levels", 0), "LevelsOutOfRange",
     "skinWrinkles:micro:levels", "error"),
    ("levels7", _set("skinWrinkles:micro:levels", 7), "LevelsOutOfRange",
     "skinWrinkles:micro:levels", "error"),
    ("exponent0", _set("skinWrinkles:micro:exponent", 0.0), "ExponentNotPositive",
     "skinWrinkles:micro:exponent", "error"),
    ("alphaNeg", _set("skinWrinkles:micro:alpha", -0.01), "AlphaOutOfRange",
     "skinWrinkles:micro:alpha", "error"),
    ("alphaBig", _set("skinWrinkles:micro:alpha", 1.01), "AlphaOutOfRange",
     "skinWrinkles:micro:alpha", "error"),
    ("alphaNaN", _set("skinWrinkles:micro:alpha", math.nan), "AlphaOutOfRange",
     "skinWrinkles:micro:alpha", "error"),
    ("poisson05", _set("skinWrinkles:poissonRatio", 0.5), "PoissonRatioOutOfRange",
     "skinWrinkles:poissonRatio", "error"),
    ("poissonNeg", _set("skinWrinkles:poissonRatio", -0.1), "PoissonRatioOutOfRange",
     "skinWrinkles:poissonRatio", "error"),
    ("levelRatio1", _set("skinWrinkles:micro:levelRatio", 1.0), "LevelRatioOutOfRange",
     "skinWrinkles:micro:levelRatio", "error"),
    ("levelRatio0", _set("skinWrinkles:micro:levelRatio", 0.0), "LevelRatioOutOfRange",
     "skinWrinkles:micro:levelRatio", "error"),
    ("cellSize0", _set("skinWrinkles:micro:cellSize", 0.0), "CellSizeNotPositive",
     "skinWrinkles:micro:cellSize", "error"),
    ("badToken", _set("skinWrinkles:projection", "spherical"), "InvalidToken",
     "skinWrinkles:projection", "error"),
    ("badCurveToken", _set("skinWrinkles:curve:brow:bulgeShape", "square"), "InvalidToken",
     "skinWrinkles:curve:brow:bulgeShape", "error"),
    ("degree0", _set("skinWrinkles:curve:brow:degree", 0), "DegreeOutOfRange",
     "skinWrinkles:curve:brow:degree", "error"),
    ("bothPoints", _curve_points_also, "PointsAndUvPoints",
     "skinWrinkles:curve:brow:uvPoints", "error"),
    ("onePoint", _curve_one_point, "TooFewPoints", "skinWrinkles:curve:brow:uvPoints", "error"),
    ("noPoints", _curve_no_points, "TooFewPoints", "skinWrinkles:curve:crow:uvPoints", "error"),
    ("one3dPoint", _curve_one_3d_point, "TooFewPoints", "skinWrinkles:curve:crow:points",
     "error"),
    ("noUv", _no_uv_primvar, "UvPrimvarMissing", "skinWrinkles:uvPrimvar", "error"),
    ("uvNamedMissing", _uv_named_missing, "UvPrimvarMissing", "skinWrinkles:uvPrimvar",
     "error"),
    ("uvFloat3", _uv_wrong_type, "UvPrimvarType", "primvars:st", "error"),
    ("uvConstant", _uv_constant, "UvPrimvarInterpolation", "primvars:st", "error"),
    ("uvSize", _uv_wrong_size, "UvPrimvarSize", "primvars:st", "error"),
    ("uvIndices", _uv_bad_indices, "UvPrimvarIndices", "primvars:st", "error"),
    ("radius0", _set("skinWrinkles:muscle:jaw:radius", 0.0), "RadiusNotPositive",
     "skinWrinkles:muscle:jaw:radius", "error"),
    ("pathShort", _muscle_path_short, "PathTooShort", "skinWrinkles:muscle:jaw:path", "error"),
    ("pathMissing", _muscle_no_path, "PathTooShort", "skinWrinkles:muscle:zygo:path", "error"),
    ("contractionSample", _set("skinWrinkles:muscle:jaw:contraction", 1.2, 7),
     "ContractionOutOfRange", "skinWrinkles:muscle:jaw:contraction", "error"),
    ("contractionDefault", _set("skinWrinkles:muscle:jaw:contraction", -0.1),
     "ContractionOutOfRange", "skinWrinkles:muscle:jaw:contraction", "error"),
    ("restPoints", _rest_points_size, "RestPointsSize", "skinWrinkles:restPoints", "error"),
    # seeds: micro and the processor refuse negative seeds, so validation does too
    ("microSeedNeg", _set("skinWrinkles:micro:seed", -1), "SeedNegative",
     "skinWrinkles:micro:seed", "error"),
    ("curveSeedNeg", _set("skinWrinkles:curve:brow:seed", -3), "SeedNegative",
     "skinWrinkles:curve:brow:seed", "error"),
    # process needs at least 8 texels per tile side
    ("resolution7", _set("skinWrinkles:resolution", 7), "ResolutionOutOfRange",
     "skinWrinkles:resolution", "error"),
    ("resolution0", _set("skinWrinkles:resolution", 0), "ResolutionOutOfRange",
     "skinWrinkles:resolution", "error"),
    ("gainNeg", _set("skinWrinkles:curve:brow:gain", -0.5), "GainNegative",
     "skinWrinkles:curve:brow:gain", "error"),
    ("gainInf", _set("skinWrinkles:curve:brow:gain", math.inf), "GainNegative",
     "skinWrinkles:curve:brow:gain", "error"),
    ("gainNaN", _set("skinWrinkles:curve:brow:gain", math.nan), "GainNegative",
     "skinWrinkles:curve:brow:gain", "error"),
    ("thresholdNeg", _set("skinWrinkles:curve:brow:threshold", -0.01), "ThresholdNegative",
     "skinWrinkles:curve:brow:threshold", "error"),
    ("thresholdNaN", _set("skinWrinkles:curve:brow:threshold", math.nan), "ThresholdNegative",
     "skinWrinkles:curve:brow:threshold", "error"),
    ("deviationNeg", _set("skinWrinkles:curve:brow:deviation", -0.1), "DeviationNegative",
     "skinWrinkles:curve:brow:deviation", "error"),
    ("deviationInf", _set("skinWrinkles:curve:brow:deviation", math.inf), "DeviationNegative",
     "skinWrinkles:curve:brow:deviation", "error"),
]


@pytest.mark.parametrize("name,value", [
    ("skinWrinkles:micro:seed", 0), ("skinWrinkles:micro:seed", 12345),
    ("skinWrinkles:curve:brow:seed", 0), ("skinWrinkles:resolution", 8),
    ("skinWrinkles:curve:brow:gain", 0.0), ("skinWrinkles:curve:brow:threshold", 0.0),
    ("skinWrinkles:curve:brow:deviation", 0.0), ("skinWrinkles:curve:brow:gain", 3.5),
])
def test_boundary_values_are_accepted(name, value):
    stage = good_stage()
    _set(name, value)(stage)
    assert validate_stage(stage, standard=False) == []


def test_validation_and_micro_agree_on_seeds():
    """Whatever micro refuses as a seed, validation refuses too (and vice versa)."""
    from usdskin_wrinkles.core.micro.params import MicroParams, check_micro_params

    for seed in (-1, 0, 7):
        try:
            check_micro_params(MicroParams(seed=seed), (64, 64))
            micro_ok = True
        except ValueError:
            micro_ok = False
        stage = good_stage()
        _set("skinWrinkles:micro:seed", seed)(stage)
        assert (validate_stage(stage, standard=False) == []) == micro_ok, seed


def test_apply_refuses_a_negative_seed(tmp_path):
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.usd.authoring import apply

    stage = good_stage()
    src = tmp_path / "face.usda"
    stage.GetRootLayer().Export(str(src))
    with pytest.raises(WrinkleError, match=r"skinWrinkles:micro:seed: -1 is outside \[0, inf\)"):
        apply(src, "/Face", ["micro:seed=-1"], output=tmp_path / "o.usda")
    assert not (tmp_path / "o.usda").exists()
    apply(src, "/Face", ["micro:seed=4"], output=tmp_path / "o.usda")
    assert (tmp_path / "o.usda").is_file()


def test_correct_stage_is_clean_with_usd_standard_validators_too():
    assert validate_stage(good_stage()) == []
    assert validate_stage(good_stage(), standard=False) == []


@pytest.mark.parametrize("case", BREAKERS, ids=[b[0] for b in BREAKERS])
def test_each_validator_fires(case):
    _, mutate, error, prop, severity = case
    stage = good_stage()
    mutate(stage)
    issues = validate_stage(stage, standard=False)
    assert [(i.error_name, i.property, i.severity) for i in issues] == [(error, prop, severity)]
    (issue,) = issues
    line = str(issue)
    assert "\n" not in line
    assert line.startswith(f"{severity}: /Face")
    assert prop in line


def test_time_sample_is_named_in_the_message():
    stage = good_stage()
    _set("skinWrinkles:muscle:jaw:contraction", 1.5, 7)(stage)
    (issue,) = validate_stage(stage, standard=False)
    assert "time 7" in issue.message and "1.5" in issue.message


def test_every_contraction_sample_is_checked():
    stage = good_stage()
    attr = face(stage).GetAttribute("skinWrinkles:muscle:jaw:contraction")
    attr.Set(2.0, 3)
    attr.Set(-1.0, 8)
    issues = validate_stage(stage, standard=False)
    assert sorted("time 3" in i.message or "time 8" in i.message for i in issues) == [True, True]
    assert len(issues) == 2


def test_schema_on_xform_is_an_error():
    stage = good_stage()
    _on_xform(stage)
    issues = validate_stage(stage, standard=False)
    assert [(i.prim, i.error_name, i.severity) for i in issues] == [("/Rig", "NotAMesh", "error")]


def test_curve_without_skin_wrinkles_api_is_a_warning():
    stage = good_stage()
    _curve_without_main_api(stage)
    issues = [i for i in validate_stage(stage, standard=False) if i.prim == "/Face/Other"]
    assert ("MissingSkinWrinklesAPI", "warning") in [(i.error_name, i.severity) for i in issues]


def test_planar_or_cylindrical_projection_needs_no_uv_primvar():
    for projection in ("planar", "cylindrical"):
        stage = good_stage()
        _no_uv_primvar(stage)
        SkinWrinklesAPI(face(stage)).CreateProjectionAttr(projection)
        assert validate_stage(stage, standard=False) == [], projection


def test_face_varying_indexed_texcoord_is_accepted():
    stage = good_stage()
    face(stage).RemoveProperty("primvars:st")
    pv = UsdGeom.PrimvarsAPI(face(stage)).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    pv.Set([(0, 0), (0.5, 0), (0.5, 1), (0, 1), (1, 0), (1, 1)])
    pv.SetIndices(Vt.IntArray([0, 1, 2, 3, 1, 4, 5, 2]))  # 8 face-vertices
    assert validate_stage(stage, standard=False) == []


def test_float2_primvar_is_a_warning_not_an_error():
    stage = good_stage()
    face(stage).RemoveProperty("primvars:st")
    pv = UsdGeom.PrimvarsAPI(face(stage)).CreatePrimvar("st", Sdf.ValueTypeNames.Float2Array,
                                                         UsdGeom.Tokens.vertex)
    pv.Set([(0, 0)] * len(QUAD_POINTS))
    issues = validate_stage(stage, standard=False)
    assert [(i.error_name, i.severity, i.property) for i in issues] == [
        ("UvPrimvarRole", "warning", "primvars:st")]


@needs_validator_registration
def test_validators_are_registered_with_usd():
    registry = UsdValidation.ValidationRegistry()
    names = {v.GetMetadata().name for v in registry.GetOrLoadAllValidators()}
    assert set(VALIDATOR_NAMES) <= names
    api_checker = registry.GetOrLoadValidatorByName(VALIDATOR_NAMES[0])
    assert list(api_checker.GetMetadata().GetSchemaTypes()) == ["SkinWrinklesSkinWrinklesAPI"]
    keyword = registry.GetValidatorMetadataForKeyword("skinWrinkles")
    assert {m.name for m in keyword} == set(VALIDATOR_NAMES)


@needs_validator_registration
def test_usd_tooling_path_reports_our_errors():
    """What a USD tool does: a ValidationContext over every registered validator."""
    stage = good_stage()
    _set("skinWrinkles:micro:levels", 9)(stage)
    context = UsdValidation.ValidationContext(
        UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    errors = context.Validate(stage)
    ours = [e for e in errors if e.GetName() == "LevelsOutOfRange"]
    assert len(ours) == 1
    (site,) = ours[0].GetSites()
    assert site.IsProperty()
    assert str(site.GetProperty().GetPath()) == "/Face.skinWrinkles:micro:levels"
    assert ours[0].GetType() == UsdValidation.ValidationErrorType.Error
    assert "[1, 6]" in ours[0].GetMessage()


@needs_usd_validation
def test_usd_standard_validators_run_too():
    stage = good_stage()
    stage.GetRootLayer().ClearDefaultPrim()
    names = [i.error_name for i in validate_stage(stage)]
    assert "MissingDefaultPrim" in names
    assert "MissingDefaultPrim" not in [i.error_name for i in validate_stage(stage, standard=False)]


def test_validate_prim_only_looks_at_that_prim():
    stage = good_stage()
    _on_xform(stage)
    assert validate_prim(face(stage)) == []
    assert [i.error_name for i in validate_prim(stage.GetPrimAtPath("/Rig"))] == ["NotAMesh"]


@needs_validator_registration
def test_our_validators_are_usd_validator_objects():
    validators = our_validators()
    assert [v.GetMetadata().name for v in validators] == list(VALIDATOR_NAMES)
    stage = good_stage()
    _set("skinWrinkles:curve:brow:bandSize", 0.0)(stage)
    errors = validators[1].Validate(face(stage))
    assert [e.GetName() for e in errors] == ["BandSizeNotPositive"]


def _normal_mapped_stage(folder, file_value):
    from pxr import UsdShade

    stage = Usd.Stage.CreateNew(str(folder / "looks.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    material = UsdShade.Material.Define(stage, "/World/Mat")
    surface = UsdShade.Shader.Define(stage, "/World/Mat/Surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, "/World/Mat/NormalTex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(file_value))
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
    rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surface.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(rgb)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    stage.Save()
    return stage


def test_udim_normal_map_with_tiles_on_disk_is_not_an_error(tmp_path):
    """USD's NormalMapTextureValidator does not expand <UDIM>: with a tile on disk the
    texture resolves for every renderer, so validate_stage drops that report."""
    (tmp_path / "tex").mkdir()
    (tmp_path / "tex" / "normal.1001.exr").write_bytes(b"")
    stage = _normal_mapped_stage(tmp_path, "./tex/normal.<UDIM>.exr")
    assert validate_stage(stage) == []


@needs_usd_validation
def test_udim_normal_map_without_tiles_is_still_an_error(tmp_path):
    (tmp_path / "tex").mkdir()
    stage = _normal_mapped_stage(tmp_path, "./tex/normal.<UDIM>.exr")
    names = [i.error_name for i in validate_stage(stage) if i.is_error]
    assert "InvalidFile" in names


@needs_usd_validation
def test_missing_plain_normal_map_is_still_an_error(tmp_path):
    stage = _normal_mapped_stage(tmp_path, "./tex/normal.1001.exr")
    assert "InvalidFile" in [i.error_name for i in validate_stage(stage)]


@needs_usd_validation
def test_time_range_limits_the_samples_checked():
    from pxr import Gf

    stage = good_stage()
    face(stage).GetAttribute("skinWrinkles:muscle:jaw:contraction").Set(3.0, 20)
    assert [i.error_name for i in validate_stage(stage, standard=False)] == [
        "ContractionOutOfRange"]
    early = UsdValidation.ValidationTimeRange(Gf.Interval(0, 10))
    # static properties (the path, the curve points) are still checked, and pass
    assert validate_stage(stage, standard=False, time_range=early) == []
    late = UsdValidation.ValidationTimeRange(Gf.Interval(15, 25))
    assert [i.error_name for i in validate_stage(stage, standard=False, time_range=late)] == [
        "ContractionOutOfRange"]


# -- a wrinkle material bound to an unprocessed prim (issue 21, item 6) ----------------


def _wrinkle_material_stage():
    """/Face (processed: its skinWrinkles:material is /Looks/Wrinkle, bound to it and
    to one of its GeomSubsets), /Eye and /Lash (unprocessed) and /Old (a material with
    the network process authors that no mesh names)."""
    from pxr import UsdShade

    stage = Usd.Stage.CreateInMemory()
    wrinkle = UsdShade.Material.Define(stage, "/Looks/Wrinkle")
    plain = UsdShade.Material.Define(stage, "/Looks/Plain")
    old = UsdShade.Material.Define(stage, "/Looks/Old")
    UsdShade.Shader.Define(stage, "/Looks/Old/skinWrinkles_normalTex")
    face = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
    face.CreateRelationship("skinWrinkles:material", custom=False).SetTargets(
        [wrinkle.GetPath()])
    UsdShade.MaterialBindingAPI.Apply(face).Bind(wrinkle)
    sub = UsdGeom.Subset.Define(stage, "/Face/lips").GetPrim()
    UsdShade.MaterialBindingAPI.Apply(sub).Bind(wrinkle)
    for path in ("/Eye", "/Lash"):
        UsdShade.MaterialBindingAPI.Apply(UsdGeom.Mesh.Define(stage, path).GetPrim()).Bind(
            plain)
    return stage, wrinkle, old


def test_material_check_is_quiet_when_only_processed_prims_use_wrinkle_materials():
    from usdskin_wrinkles.usd.validation import material_issues

    stage, _, _ = _wrinkle_material_stage()
    assert material_issues(stage) == []


@pytest.mark.parametrize("purpose", ["", "preview", "full"])
def test_material_check_warns_about_a_planted_wrinkle_binding(purpose):
    """A wrinkle material bound (for any purpose) to a prim that is not its mesh: one
    warning naming the prim, the binding, the material and its mesh; a material with
    the wrinkle network that no mesh names counts too."""
    from pxr import UsdShade

    from usdskin_wrinkles.usd.validation import material_issues, validate_stage

    stage, wrinkle, old = _wrinkle_material_stage()
    UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/Eye")).Bind(
        wrinkle, materialPurpose=purpose or UsdShade.Tokens.allPurpose)
    UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/Lash")).Bind(old)
    issues = material_issues(stage)
    assert [(i.prim, i.property, i.severity) for i in issues] == [
        ("/Eye", "material:binding", "warning"), ("/Lash", "material:binding", "warning")]
    eye, lash = issues
    assert "/Looks/Wrinkle" in eye.message and "/Face" in eye.message
    assert "/Looks/Old" in lash.message
    assert eye.error_name == "WrinkleMaterialOnUnprocessedPrim"
    assert [i for i in validate_stage(stage, standard=False, geometry=False)
            if i.error_name == "WrinkleMaterialOnUnprocessedPrim"] == issues
