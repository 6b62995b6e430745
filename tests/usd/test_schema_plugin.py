"""The codeless plugin: checked in == regenerated, visible to hosts through
PXR_PLUGINPATH_NAME alone, registered at import; the generated Markdown reference
is in sync."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from usd_markers import needs_usdgenschema, needs_validator_registration

import usdskin_wrinkles.usd
from usdskin_wrinkles.tools import genschema, schemadoc

SCHEMAS = ("SkinWrinklesAPI", "SkinWrinkleCurveAPI", "SkinMuscleAPI")

# Runs in a fresh interpreter: never imports usdskin_wrinkles.
_PROBE = """
import json, sys
from pxr import Usd, UsdGeom
reg = Usd.SchemaRegistry()
found = {n: reg.FindAppliedAPIPrimDefinition(n) is not None for n in SCHEMAS}
stage = Usd.Stage.CreateInMemory()
prim = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
ok = bool(prim.ApplyAPI("SkinWrinkleCurveAPI", "brow")) if found["SkinWrinkleCurveAPI"] else False
band = prim.GetAttribute("skinWrinkles:curve:brow:bandSize").Get() if ok else None
print(json.dumps({"found": found, "applied": list(prim.GetAppliedSchemas()), "band": band,
                  "imported": "usdskin_wrinkles" in sys.modules}))
""".replace("SCHEMAS", repr(SCHEMAS))


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    return env


def _probe(env: dict, cwd: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@needs_usdgenschema
def test_checked_in_plugin_equals_fresh_regeneration(repo_root):
    proc = genschema.run_usdgenschema(check=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "unchanged" in proc.stdout and "generatedSchema.usda" in proc.stdout


@pytest.mark.slow
@needs_usdgenschema
def test_check_fails_on_a_stale_plugin_and_writes_nothing(repo_root, tmp_path):
    """The -v check can fail: change a fallback in a copy of the schema."""
    shutil.copytree(repo_root / "schema", tmp_path / "schema")
    shutil.copytree(repo_root / "usdskin_wrinkles" / "plugins", tmp_path / "plugins")
    schema = tmp_path / "schema" / "schema.usda"
    text = schema.read_text()
    assert "skinWrinkles:micro:levels = 2" in text
    schema.write_text(text.replace("skinWrinkles:micro:levels = 2",
                                   "skinWrinkles:micro:levels = 4"))
    generated = tmp_path / "plugins" / "skinWrinkles" / "generatedSchema.usda"
    before = generated.read_bytes()
    rc = genschema.main(["--check", "--schema", str(schema),
                         "--plugin", str(tmp_path / "plugins" / "skinWrinkles")])
    assert rc == 1
    assert generated.read_bytes() == before
    # regeneration then brings it up to date
    rc = genschema.main(["--schema", str(schema), "--plugin", str(generated.parent)])
    assert rc == 0
    assert "skinWrinkles:micro:levels = 4" in generated.read_text()
    assert genschema.run_usdgenschema(schema, generated.parent, check=True).returncode == 0


def _plug_info(folder: Path) -> dict:
    text = (folder / "plugInfo.json").read_text()
    return json.loads("\n".join(ln for ln in text.splitlines() if not ln.startswith("#")))


def test_pluginfo_is_a_relocatable_codeless_resource_plugin():
    body = _plug_info(Path(usdskin_wrinkles.plugin_path()))
    # one entry, no Python: a host without our package must be able to load it
    (plugin,) = body["Plugins"]
    assert plugin["Name"] == "skinWrinkles"
    assert plugin["Type"] == "resource"
    assert plugin["ResourcePath"] == "." and plugin["Root"] == "."
    assert "LibraryPath" not in plugin
    kinds = {t["schemaIdentifier"]: t["schemaKind"] for t in plugin["Info"]["Types"].values()}
    assert kinds == {"SkinWrinklesAPI": "singleApplyAPI",
                     "SkinWrinkleCurveAPI": "multipleApplyAPI",
                     "SkinMuscleAPI": "multipleApplyAPI"}
    for t in plugin["Info"]["Types"].values():
        assert t["apiSchemaCanOnlyApplyTo"] == ["Mesh"]


@pytest.mark.subprocess
def test_plugin_path_alone_makes_schemas_visible_without_our_package(tmp_path):
    env = _clean_env()
    env["PXR_PLUGINPATH_NAME"] = usdskin_wrinkles.plugin_path()
    result = _probe(env, tmp_path)
    assert result["imported"] is False
    assert result["found"] == {name: True for name in SCHEMAS}
    assert result["applied"] == ["SkinWrinkleCurveAPI:brow"]
    # issue 21: half the buckling wavelength of the default skin layer at 1 cm
    assert result["band"] == pytest.approx(math.pi * 0.05 * (10 / 3) ** (1 / 3), rel=1e-6)


@pytest.mark.subprocess
def test_without_plugin_path_the_schemas_are_unknown(tmp_path):
    """Control for the test above: the schemas do not come from anywhere else."""
    result = _probe(_clean_env(), tmp_path)
    assert result["found"] == {name: False for name in SCHEMAS}


@pytest.mark.subprocess
def test_import_registers_the_plugin(tmp_path):
    code = ("import usdskin_wrinkles.usd\nfrom pxr import Usd\n"
            "print(all(Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(n) is not None "
            f"for n in {SCHEMAS!r}))")
    proc = subprocess.run([sys.executable, "-c", code], env=_clean_env(), cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"


def test_plugin_path_is_package_data_and_the_repo_link_points_at_it(repo_root):
    """The plugins ship inside the package; the repo's top-level ``plugins`` is a link to
    ``usdskin_wrinkles/plugins`` (not a copy), so the two cannot drift."""
    package = repo_root / "usdskin_wrinkles" / "plugins"
    assert Path(usdskin_wrinkles.plugin_path()) == package / "skinWrinkles"
    assert Path(usdskin_wrinkles.validator_plugin_path()) == package / "skinWrinklesValidators"
    link = repo_root / "plugins"
    assert link.is_symlink(), "plugins/ must stay a link to usdskin_wrinkles/plugins"
    assert link.resolve() == package.resolve()
    assert genschema.PLUGIN == package / "skinWrinkles"


def test_pyproject_ships_both_plugins_as_package_data(repo_root):
    import tomllib

    config = tomllib.loads((repo_root / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["usdskin_wrinkles"]
    package = repo_root / "usdskin_wrinkles"
    shipped = {f.relative_to(package) for pat in patterns for f in package.glob(pat)}
    on_disk = {f.relative_to(package) for f in (package / "plugins").rglob("*") if f.is_file()}
    on_disk |= {Path("core/schema_limits.json")}  # the schema's limits for pxr-free code
    assert on_disk and shipped == on_disk
    # the forms setuptools >= 77 no longer warns about (.ci/run fails the build on them)
    assert isinstance(config["project"]["license"], str)
    assert any(r.replace(" ", "").startswith("setuptools>=77")
               for r in config["build-system"]["requires"])


def test_docs_schema_md_is_in_sync(repo_root):
    text = (repo_root / "docs" / "schema.md").read_text(encoding="utf-8")
    current = schemadoc.section(text)
    assert current is not None, "docs/schema.md lost its schema-reference markers"
    assert current == schemadoc.generate_reference(), (
        "docs/schema.md is stale: run python -m usdskin_wrinkles.tools.schemadoc")


def test_readme_schema_reference_is_in_sync(repo_root):
    text = (repo_root / "README.md").read_text(encoding="utf-8")
    current = schemadoc.section(text)
    assert current is not None, "README.md lost its schema-reference markers (issue #2)"
    assert current == schemadoc.generate_reference(), (
        "README.md schema reference is stale: run python -m usdskin_wrinkles.tools.schemadoc")


def test_reference_lists_every_property_with_type_fallback_and_tokens(repo_root):
    """Independent of the generator: every property name of schema.usda appears, with
    its doc text, and the enumerations with their tokens."""
    from pxr import Sdf

    ref = schemadoc.generate_reference()
    layer = Sdf.Layer.OpenAsAnonymous(str(repo_root / "schema" / "schema.usda"))
    for schema in SCHEMAS:
        assert f"### {schema}" in ref
        for spec in layer.GetPrimAtPath(f"/{schema}").properties:
            assert f":{spec.name.split('skinWrinkles:')[-1]}` |" in ref, spec.name
            first_words = " ".join(spec.documentation.split()[:5])
            assert first_words in ref, spec.name
    assert "| `uniform token` | `\"uv\"` |  | `uv`, `planar`, `cylindrical` |" in ref
    assert "`skinWrinkles:curve:<name>:bandSize` | `uniform float` | `0.234646` | `(0, inf)`" \
        in ref


def test_replace_section_keeps_the_rest(tmp_path):
    md = tmp_path / "x.md"
    md.write_text(f"intro\n{schemadoc.BEGIN}\nold\n{schemadoc.END}\noutro\n")
    assert schemadoc.update_file(md, "new\n", check=True) is True
    assert "old" in md.read_text()  # check mode writes nothing
    assert schemadoc.update_file(md, "new\n") is True
    assert md.read_text() == f"intro\n{schemadoc.BEGIN}\nnew\n{schemadoc.END}\noutro\n"
    assert schemadoc.update_file(md, "new\n") is False
    with pytest.raises(ValueError, match="markers"):
        schemadoc.replace_section("no markers", "x")


_VALIDATION_PROBE = """
import json, sys
from pxr import Usd, UsdGeom, UsdValidation
stage = Usd.Stage.CreateInMemory()
prim = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
prim.ApplyAPI("SkinWrinklesAPI")
prim.GetAttribute("skinWrinkles:micro:levels").Set(9)
validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
errors = UsdValidation.ValidationContext(validators).Validate(stage)
print(json.dumps({"names": sorted(e.GetName() for e in errors),
                  "host_imported": "usdskin_wrinkles" in sys.modules}))
"""


def test_validator_plugin_declares_exactly_our_validators():
    from usdskin_wrinkles.usd.validation import validator_plugin_entry

    body = _plug_info(Path(usdskin_wrinkles.validator_plugin_path()))
    assert body["Plugins"] == [validator_plugin_entry()], (
        "skinWrinklesValidators/plugInfo.json differs from validator_plugin_entry()")


@pytest.mark.subprocess
@needs_validator_registration
def test_usd_discovers_our_validators_through_plugin_metadata(tmp_path):
    """A host that never imports usdskin_wrinkles but has both plugin folders on
    PXR_PLUGINPATH_NAME: USD loads the Python validator plugin on
    GetOrLoadAllValidators()."""
    env = _clean_env()
    env["PXR_PLUGINPATH_NAME"] = os.pathsep.join(
        [usdskin_wrinkles.plugin_path(), usdskin_wrinkles.validator_plugin_path()])
    proc = subprocess.run([sys.executable, "-c", _VALIDATION_PROBE], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "LevelsOutOfRange" in result["names"]
    # USD imported our module to run it: that is the plugin mechanism at work
    assert result["host_imported"] is True
