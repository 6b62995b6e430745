"""One table of parameters (issue 10 item 2; issue 11 bad input).

The valid ranges are the ``limits`` metadata of ``schema/schema.usda``. These tests walk
every schema property that has limits, straight from the schema registry's prim
definitions (not through ``usd/params``), and prove that ``validate``, ``apply``,
``process``, ``micro`` and ``simulate``, driven through the real CLI, accept a value just
inside each finite bound and refuse a value just outside it with the same one line
``<prim>.<attr>: <value> is outside <limit>``. The expected lines are written out here
from the raw metadata, not by the code under test.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fixtures_meshes import define_grid_mesh
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401  (registers the schema plugin)
from usdskin_wrinkles.cli import main as cli_main

REPO = Path(__file__).resolve().parents[2]
PRIM = "/World/Patch"
CURVE, MUSCLE = "line", "jaw"
SCHEMAS = ("SkinWrinklesAPI", "SkinWrinkleCurveAPI", "SkinMuscleAPI")
INSTANCE = {"SkinWrinklesAPI": None, "SkinWrinkleCurveAPI": CURVE, "SkinMuscleAPI": MUSCLE}
D = 1.0 / 64  # "just" inside/outside a float bound: exact in float32, short in decimal


# --------------------------------------------------------------------------- #
# the stage every command runs on                                               #
# --------------------------------------------------------------------------- #


def build(path: Path, values: dict | None = None, n: int = 9) -> Path:
    """A flat 2x2 patch with UVs, SkinWrinklesAPI (resolution 16, one micro level), a
    curve ``line`` (uvPoints), a muscle ``jaw`` and a bone attachment; ``values``
    ``{property name: value}`` are authored last (created with the schema's type)."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(1)
    UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/World"))
    mesh, pts, xx, yy = define_grid_mesh(stage, PRIM, n, 2.0)
    pv = UsdGeom.PrimvarsAPI(mesh)
    uv = np.stack([xx.reshape(-1), yy.reshape(-1)], 1) / 2.0 * 0.98 + 0.01
    pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    att = np.where(pts[:, 1] >= 1.7, 1.0, 1e-3).astype(np.float32)
    pv.CreatePrimvar("skinWrinkles:attachment", Sdf.ValueTypeNames.FloatArray,
                     "vertex").Set(Vt.FloatArray.FromNumpy(att))
    prim = mesh.GetPrim()
    prim.ApplyAPI("SkinWrinklesAPI")
    prim.ApplyAPI("SkinWrinkleCurveAPI", CURVE)
    prim.ApplyAPI("SkinMuscleAPI", MUSCLE)
    authored = {
        "skinWrinkles:resolution": 16,
        "skinWrinkles:micro:levels": 1,
        f"skinWrinkles:curve:{CURVE}:uvPoints": Vt.Vec2fArray([(0.2, 0.5), (0.5, 0.5),
                                                               (0.8, 0.5)]),
        f"skinWrinkles:curve:{CURVE}:bandSize": 0.2,
        f"skinWrinkles:muscle:{MUSCLE}:path": Vt.Vec3fArray([(1.0, 1.9, 0.0), (1.0, 0.2, 0.0)]),
        f"skinWrinkles:muscle:{MUSCLE}:contraction": 0.5,
    }
    authored.update(values or {})
    for name, value in authored.items():
        prim.GetAttribute(name).Set(value)
    stage.GetRootLayer().Save()
    return path


def run(capsys, *args) -> tuple[int, list[str], list[str]]:
    capsys.readouterr()
    rc = cli_main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out.strip().splitlines(), err.strip().splitlines()


# --------------------------------------------------------------------------- #
# the cases, straight from the registry's prim definitions                      #
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class Case:
    schema: str
    name: str  # property name on PRIM
    type_name: str  # "int" / "float"
    value: float
    interval: str  # the limit as the message must print it
    side: int = 0  # 0: at the lower bound, 1: at the upper bound

    @property
    def is_int(self) -> bool:
        return self.type_name == "int"

    @property
    def text(self) -> str:
        """The value as the message must print it (``-1``, ``0``, ``60.015625``)."""
        if self.is_int:
            return str(int(self.value))
        # the shortest text that reads back as the same float32 (a USD float)
        return np.format_float_positional(np.float32(self.value), unique=True, trim="-")

    @property
    def set_name(self) -> str:
        """The name ``apply --set`` takes (without the ``skinWrinkles:`` prefix)."""
        return self.name.split(":", 1)[1]

    @property
    def micro_option(self) -> str | None:
        """The ``micro`` option of a ``micro:*`` property (``--level-ratio``)."""
        if not self.name.startswith("skinWrinkles:micro:"):
            return None
        base = self.name.rsplit(":", 1)[1]
        if base in PROCESS_ONLY_MICRO:
            return None
        return "--" + re.sub(r"([A-Z])", lambda m: "-" + m.group(1).lower(), base)


#: micro:* properties that only the processor reads (the dynamic micro structure
#: filters the micro height per frame; the ``micro`` command bakes a static texture)
PROCESS_ONLY_MICRO = {"stretchBlur", "compressionSharpen"}


def _limited() -> list[tuple[str, str, str, dict]]:
    """``(schema, property name on PRIM, scalar type, hard limits)`` of every property
    with limits metadata in the registry."""
    out = []
    for schema in SCHEMAS:
        definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(schema)
        for template in definition.GetPropertyNames():
            limits = definition.GetPropertyMetadata(template, "limits")
            if not limits:
                continue
            name = template.replace("__INSTANCE_NAME__", INSTANCE[schema] or "")
            scalar = str(definition.GetAttributeDefinition(template).GetTypeName().scalarType)
            out.append((schema, name, scalar, dict(limits["hard"])))
    return out


def _interval(hard: dict, is_int: bool) -> str:
    def num(key: str, default: float) -> str:
        v = float(hard.get(key, default))
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return str(int(v)) if is_int or v == int(v) else repr(v)

    lo_open = bool(hard.get("minimumExclusive")) or math.isinf(float(hard.get("minimum",
                                                                             -math.inf)))
    hi_open = bool(hard.get("maximumExclusive")) or math.isinf(float(hard.get("maximum",
                                                                             math.inf)))
    return (f"{'(' if lo_open else '['}{num('minimum', -math.inf)}, "
            f"{num('maximum', math.inf)}{')' if hi_open else ']'}")


def _cases() -> tuple[list[Case], list[Case]]:
    """``(outside, inside)``: for every finite bound, the value just outside and just
    inside it (integers: ±1 around a closed bound; floats: the bound itself when
    closed, ±1/64 otherwise)."""
    outside, inside = [], []
    for schema, name, scalar, hard in _limited():
        is_int = scalar == "int"
        d = 1 if is_int else D
        interval = _interval(hard, is_int)
        for side, (key, sign) in enumerate((("minimum", -1), ("maximum", +1))):
            if key not in hard or math.isinf(float(hard[key])):
                continue
            bound = float(hard[key])
            if hard.get(key + "Exclusive"):
                out_v, in_v = bound, bound - sign * d
            else:
                out_v, in_v = bound + sign * d, bound
            outside.append(Case(schema, name, scalar, out_v, interval, side))
            inside.append(Case(schema, name, scalar, in_v, interval, side))
    return outside, inside


OUTSIDE, INSIDE = _cases()


def _id(c: Case) -> str:
    return f"{c.name.split(':', 1)[1]}={c.text}"


def test_every_numeric_property_has_limits():
    """Every scalar int/float parameter of the three schemas carries limits (the walk
    below would silently skip one that doesn't)."""
    limited = {name for _, name, _, _ in _limited()}
    for schema in SCHEMAS:
        definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(schema)
        for template in definition.GetPropertyNames():
            attr = definition.GetAttributeDefinition(template)
            if not attr or attr.GetTypeName().isArray:
                continue
            if str(attr.GetTypeName().scalarType) in ("int", "float", "double"):
                name = template.replace("__INSTANCE_NAME__", INSTANCE[schema] or "")
                assert name in limited, name
    # + micro:stretchBlur, micro:compressionSharpen (#16), curve softening (issue 13)
    # + skinThickness, stiffnessRatio (issue 21), curve fullDrive (issue 22)
    assert len(limited) == 31
    assert {c.name for c in OUTSIDE} == limited - {"skinWrinkles:micro:orientation"}


def _value_text(c: Case) -> str:
    return str(int(c.value)) if c.is_int else repr(float(c.value))


def _typed(c: Case):
    return int(c.value) if c.is_int else float(c.value)


@pytest.mark.parametrize("case", OUTSIDE, ids=[_id(c) for c in OUTSIDE])
def test_every_command_refuses_a_value_just_outside_with_the_same_line(tmp_path, capsys, case):
    line = f"{PRIM}.{case.name}: {case.text} is outside {case.interval}"
    src = build(tmp_path / "in.usda", {case.name: _typed(case)})
    before = src.read_bytes()

    rc, out, _ = run(capsys, "validate", "--ours-only", src)
    assert rc == 1 and out == [f"error: {line}"]

    clean = build(tmp_path / "clean.usda")
    rc, _, err = run(capsys, "apply", clean, PRIM, "--set",
                     f"{case.set_name}={_value_text(case)}", "-o", tmp_path / "applied.usda")
    assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"]
    assert not (tmp_path / "applied.usda").exists()

    rc, _, err = run(capsys, "process", src, "-o", tmp_path / "out.usda")
    assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"]
    assert not (tmp_path / "out.usda").exists()

    rc, _, err = run(capsys, "simulate", src, "-o", tmp_path / "sim.usdc", "--frames", "0:1")
    assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"]
    assert not (tmp_path / "sim.usdc").exists()

    if case.micro_option:
        # micro has no prim: the same line without "<prim>."; one level, so that the
        # value under test is the only thing that can be wrong
        levels = [] if case.micro_option == "--levels" else ["--levels", "1"]
        rc, _, err = run(capsys, "micro", "-o", tmp_path / "m.exr", "--size", "32", *levels,
                         f"{case.micro_option}={_value_text(case)}")
        assert rc == 2 and err == [f"usdskin-wrinkles: error: {line.split('.', 1)[1]}"]
        assert not (tmp_path / "m.exr").exists()
    assert src.read_bytes() == before


def _inside(side: int) -> dict[str, Case]:
    """The just-inside values at every lower (``side`` 0) or upper (1) bound."""
    return {c.name: c for c in INSIDE if c.side == side}


@pytest.mark.parametrize("side", [0, 1], ids=["lower", "upper"])
def test_every_command_accepts_values_just_inside(tmp_path, capsys, side):
    """All the just-inside values of one side at once: if every command accepts the
    combination, each value passes its limit check."""
    picked = _inside(side)
    values = {name: _typed(c) for name, c in picked.items()}
    src = build(tmp_path / "in.usda", values)

    rc, out, _ = run(capsys, "validate", "--ours-only", src)
    assert rc == 0 and not [ln for ln in out if ln.startswith("error")], out

    clean = build(tmp_path / "clean.usda")
    sets = [a for c in picked.values() for a in ("--set", f"{c.set_name}={_value_text(c)}")]
    rc, _, err = run(capsys, "-q", "apply", clean, PRIM, *sets, "-o", tmp_path / "a.usda")
    assert rc == 0, err

    # process bakes resolution² texels per tile: 65536 (the upper bound) is accepted by
    # validate/apply/simulate above and below; process checks it at 16 here
    proc_src = src
    if values.get("skinWrinkles:resolution", 16) > 4096:
        proc_src = build(tmp_path / "in16.usda", {**values, "skinWrinkles:resolution": 16})
    rc, _, err = run(capsys, "-q", "process", proc_src, "-o", tmp_path / "out.usda")
    assert rc == 0, err
    assert (tmp_path / "out.usda").exists()

    rc, _, err = run(capsys, "-q", "simulate", src, "-o", tmp_path / "sim.usdc",
                     "--frames", "0:1")
    assert rc == 0, err

    micro = [c for c in picked.values() if c.micro_option]
    args = [f"{c.micro_option}={_value_text(c)}" for c in micro]
    if side == 0:
        # micro's own rule (the finest level needs >= 2 texels; not a schema limit) wants
        # a cell of at least 2 texels: the schema's lower bound of cellSize is (0, ...)
        args = [a for a in args if not a.startswith("--cell-size")] + ["--cell-size=2"]
    rc, _, err = run(capsys, "-q", "micro", "-o", tmp_path / "m.exr", "--size", "32", *args)
    assert rc == 0, err
    assert (tmp_path / "m.exr").exists()


def test_non_finite_values_are_refused_everywhere(tmp_path, capsys):
    """micro:orientation has no finite bound: its limit (-inf, inf) still refuses inf."""
    name = "skinWrinkles:micro:orientation"
    line = f"{PRIM}.{name}: inf is outside (-inf, inf)"
    src = build(tmp_path / "in.usda", {name: math.inf})
    rc, out, _ = run(capsys, "validate", "--ours-only", src)
    assert rc == 1 and out == [f"error: {line}"]
    for args in (["process", src, "-o", tmp_path / "o.usda"],
                 ["simulate", src, "-o", tmp_path / "s.usdc", "--frames", "0:1"]):
        rc, _, err = run(capsys, *args)
        assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"]
    rc, _, err = run(capsys, "micro", "-o", tmp_path / "m.exr", "--size", "32",
                     "--orientation=inf")
    assert rc == 2 and err == [f"usdskin-wrinkles: error: {name}: inf is outside (-inf, inf)"]
    # apply parses values before authoring and never authors a non-finite number
    rc, _, err = run(capsys, "apply", build(tmp_path / "c.usda"), PRIM, "--set",
                     "micro:orientation=inf", "-o", tmp_path / "a.usda")
    assert rc == 1 and len(err) == 1 and f"{PRIM}.{name}: " in err[0] and "finite" in err[0]


# --------------------------------------------------------------------------- #
# issue 11: a float where the schema says int; instance names apply refuses     #
# --------------------------------------------------------------------------- #


def _retyped(path: Path, name: str, type_name: Sdf.ValueTypeName, value) -> Path:
    """``build`` with ``name`` re-authored under another type (as a hand-edited file
    can: ``uniform float skinWrinkles:micro:levels = 2.5``)."""
    build(path)
    layer = Sdf.Layer.FindOrOpen(str(path))
    spec = layer.GetPrimAtPath(PRIM)
    old = spec.properties.get(name)
    if old is not None:
        spec.RemoveProperty(old)
    attr = Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityUniform)
    attr.default = value
    layer.Save()
    return path


@pytest.mark.parametrize("name,type_name,value,text", [
    ("skinWrinkles:micro:levels", Sdf.ValueTypeNames.Float, 2.5, "2.5"),
    ("skinWrinkles:micro:seed", Sdf.ValueTypeNames.Double, 3.0, "3.0"),
    (f"skinWrinkles:curve:{CURVE}:degree", Sdf.ValueTypeNames.Double, 2.5, "2.5"),
])
def test_a_float_where_the_schema_says_int_is_refused_not_truncated(tmp_path, capsys, name,
                                                                      type_name, value, text):
    src = _retyped(tmp_path / "in.usda", name, type_name, value)
    # USD composes the value with its authored type: the truncation would be ours
    stage = Usd.Stage.Open(str(src))
    got = stage.GetPrimAtPath(PRIM).GetAttribute(name).Get()
    assert isinstance(got, float) and got == value
    line = (f"{PRIM}.{name}: {text} is not an integer (the schema type is int; refusing to "
            "truncate it)")
    rc, out, _ = run(capsys, "validate", "--ours-only", src)
    assert rc == 1 and out == [f"error: {line}"]
    for args in (["process", src, "-o", tmp_path / "o.usda"],
                 ["simulate", src, "-o", tmp_path / "s.usdc", "--frames", "0:1"]):
        rc, _, err = run(capsys, *args)
        assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"], args[0]
    # the Python readers refuse it too
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.usd.params import read_mesh_params

    with pytest.raises(WrinkleError) as exc:
        read_mesh_params(stage.GetPrimAtPath(PRIM))
    assert str(exc.value) == line


@pytest.mark.parametrize("schema,instance", [
    ("SkinWrinkleCurveAPI", "bandSize"),
    ("SkinWrinkleCurveAPI", "uvPoints"),
    ("SkinMuscleAPI", "radius"),
])
def test_an_instance_name_apply_refuses_is_refused_everywhere(tmp_path, capsys, schema,
                                                               instance):
    """``apply --curve bandSize`` is refused (a property base name: DESIGN §6); a stage
    that applies ``SkinWrinkleCurveAPI:bandSize`` by hand is refused by validate,
    process and simulate with the same line."""
    src = build(tmp_path / "in.usda")
    stage = Usd.Stage.Open(str(src))
    prim = stage.GetPrimAtPath(PRIM)
    prim.ApplyAPI(schema, instance)
    if schema == "SkinWrinkleCurveAPI":
        prim.GetAttribute(f"skinWrinkles:curve:{instance}:uvPoints").Set(
            Vt.Vec2fArray([(0.2, 0.3), (0.8, 0.3)]))
    else:
        prim.GetAttribute(f"skinWrinkles:muscle:{instance}:path").Set(
            Vt.Vec3fArray([(0.5, 1.9, 0.0), (0.5, 0.2, 0.0)]))
    stage.GetRootLayer().Save()
    line = (f"{PRIM}: {schema}: instance name {instance!r} collides with the property name "
            f"{instance!r}")
    flag = "--curve" if schema == "SkinWrinkleCurveAPI" else "--muscle"
    rc, _, err = run(capsys, "apply", build(tmp_path / "clean.usda"), PRIM, flag, instance,
                     "-o", tmp_path / "a.usda")
    assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"]
    rc, out, _ = run(capsys, "validate", "--ours-only", src)
    assert rc == 1 and f"error: {line}" in out
    for args in (["process", src, "-o", tmp_path / "o.usda"],
                 ["simulate", src, "-o", tmp_path / "s.usdc", "--frames", "0:1"]):
        rc, _, err = run(capsys, *args)
        assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"], args[0]
        assert not Path(args[2]).exists()


# --------------------------------------------------------------------------- #
# the table itself                                                              #
# --------------------------------------------------------------------------- #


def _layer_limits(path: Path) -> dict[tuple[str, str], tuple[str, dict]]:
    layer = Sdf.Layer.OpenAsAnonymous(str(path))
    out = {}
    for prim in layer.rootPrims:
        for prop in prim.properties:
            if isinstance(prop, Sdf.AttributeSpec) and prop.HasInfo("limits"):
                out[(prim.name, prop.name)] = (str(prop.typeName),
                                               dict(prop.GetInfo("limits")["hard"]))
    return out


def test_generated_schema_carries_the_limits_of_schema_usda():
    """usdGenSchema copied every ``limits`` entry of schema/schema.usda into the plugin
    (multiple-apply names gain ``__INSTANCE_NAME__``), unchanged."""
    src = _layer_limits(REPO / "schema" / "schema.usda")
    gen = _layer_limits(REPO / "plugins" / "skinWrinkles" / "generatedSchema.usda")
    prefixes = {"SkinWrinklesAPI": "",
                "SkinWrinkleCurveAPI": "skinWrinkles:curve:__INSTANCE_NAME__:",
                "SkinMuscleAPI": "skinWrinkles:muscle:__INSTANCE_NAME__:"}
    expected = {(schema, prefixes[schema] + name): v for (schema, name), v in src.items()}
    assert len(src) == 31  # fullDrive (issue 22)
    assert gen == expected


def test_the_registry_attribute_limits_and_usd_api_agree():
    """``UsdAttribute.GetHardLimits()`` on an applied prim reads the same limits as
    the prim definition (fallback metadata), and USD accepts the dictionaries."""
    stage = Usd.Stage.CreateInMemory()
    prim = UsdGeom.Mesh.Define(stage, PRIM).GetPrim()
    prim.ApplyAPI("SkinWrinklesAPI")
    prim.ApplyAPI("SkinWrinkleCurveAPI", CURVE)
    prim.ApplyAPI("SkinMuscleAPI", MUSCLE)
    for _, name, _, hard in _limited():
        attr = prim.GetAttribute(name)
        limits = attr.GetHardLimits()
        assert limits.IsValid(), name
        assert attr.GetLimits()["hard"] == hard, name
        assert limits.Validate(hard), name
        if "minimum" in hard:
            assert limits.GetMinimum() == hard["minimum"]


def test_core_table_is_generated_from_the_schema():
    """core/schema_limits.json (micro's table, usable without pxr) equals the registry's
    limits, and ``genschema --check`` would catch it going stale."""
    from usdskin_wrinkles.core.limits import Limit
    from usdskin_wrinkles.core.schema_limits import LIMITS
    from usdskin_wrinkles.tools.genschema import CORE_LIMITS, limits_table, render_core_limits

    registry = {}
    for schema, name, scalar, hard in _limited():
        template = name.replace(f":{INSTANCE[schema]}:", ":__INSTANCE_NAME__:") \
            if INSTANCE[schema] else name
        registry[(schema, template)] = Limit(
            float(hard.get("minimum", -math.inf)), float(hard.get("maximum", math.inf)),
            bool(hard.get("minimumExclusive", False)), bool(hard.get("maximumExclusive", False)),
            scalar)
    core = {(s, n): lim for s, table in LIMITS.items() for n, lim in table.items()}
    assert core == registry
    generated = REPO / "plugins" / "skinWrinkles" / "generatedSchema.usda"
    assert CORE_LIMITS.read_text() == render_core_limits(limits_table(generated))


def test_params_read_values_authored_flags_and_fallbacks(tmp_path):
    from usdskin_wrinkles.usd.params import read_mesh_params

    src = build(tmp_path / "in.usda", {"skinWrinkles:micro:alpha": 0.25})
    stage = Usd.Stage.Open(str(src))
    p = read_mesh_params(stage.GetPrimAtPath(PRIM))
    assert p.micro.alpha == 0.25 and "micro:alpha" in p.authored
    assert p.micro.levels == 1 and p.resolution == 16
    # not authored: the schema fallback (schema.usda says 0.45, read as float32)
    assert "poissonRatio" not in p.authored
    assert p.poisson_ratio == pytest.approx(0.45, abs=1e-7)
    (curve,) = p.curves
    assert curve.name == CURVE and curve.points is None
    assert curve.uv_points.shape == (3, 2) and curve.band_size == pytest.approx(0.2)
    (muscle,) = p.muscles
    assert muscle.path.shape == (2, 3) and muscle.contraction == 0.5
    assert str(p.limits()["poissonRatio"]) == "[0, 0.5)"
    # micro's core parameters: cell size in texels, the tile's seed offset
    core = p.micro.core_params(cell_texels=7.5, levels=1, seed_offset=3)
    assert core.cell_size == 7.5 and core.seed == p.micro.seed + 3 and core.alpha == 0.25


def test_time_samples_are_checked_with_their_time(tmp_path, capsys):
    src = build(tmp_path / "in.usda")
    stage = Usd.Stage.Open(str(src))
    attr = stage.GetPrimAtPath(PRIM).GetAttribute(f"skinWrinkles:muscle:{MUSCLE}:contraction")
    attr.Set(0.25, 0)
    attr.Set(1.5, 1)
    stage.GetRootLayer().Save()
    line = f"{PRIM}.skinWrinkles:muscle:{MUSCLE}:contraction: 1.5 at time 1 is outside [0, 1]"
    rc, out, _ = run(capsys, "validate", "--ours-only", src)
    assert rc == 1 and out == [f"error: {line}"]
    for args in (["process", src, "-o", tmp_path / "o.usda"],
                 ["simulate", src, "-o", tmp_path / "s.usdc", "--frames", "0:1"]):
        rc, _, err = run(capsys, *args)
        assert rc == 1 and err == [f"usdskin-wrinkles: error: {line}"], args[0]
