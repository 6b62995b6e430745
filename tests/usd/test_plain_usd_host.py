"""The schema plugin is safe in any host: a separate interpreter with only usd-core on its
path and ``PXR_PLUGINPATH_NAME`` set to :func:`usdskin_wrinkles.plugin_path` gets the
three schemas, and every stock validator still loads and runs (issue 12, item 2).

The host is a fresh venv holding nothing but usd-core: ``$USDSKIN_WRINKLES_USDCORE_PYTHON``
when set (``.ci/run`` makes one with ``pip install usd-core``), else a venv made here
with ``--without-pip`` whose site-packages links only usd-core's own files (``pxr``,
``usd_core.libs``, its dist-info) from the installed usd-core, so no network is needed.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from usd_markers import needs_usd_validation

import usdskin_wrinkles

pytestmark = pytest.mark.subprocess

SCHEMAS = ("SkinWrinklesAPI", "SkinWrinkleCurveAPI", "SkinMuscleAPI")

_PROBE = """
import json, sys
out = {"path": sys.path}
for mod in ("usdskin_wrinkles", "numpy", "scipy", "OpenImageIO"):
    try:
        __import__(mod)
        out[mod] = True
    except ImportError:
        out[mod] = False
from pxr import Usd, UsdGeom
try:
    from pxr import UsdValidation
except ImportError:  # usd-core 24.8
    UsdValidation = None
out["version"] = list(Usd.GetVersion()[1:])
reg = Usd.SchemaRegistry()
out["found"] = {n: reg.FindAppliedAPIPrimDefinition(n) is not None for n in SCHEMAS}
stage = Usd.Stage.CreateInMemory()
prim = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
if out["found"]["SkinWrinkleCurveAPI"]:
    out["applied"] = bool(prim.ApplyAPI("SkinWrinkleCurveAPI", "brow"))
    out["band"] = prim.GetAttribute("skinWrinkles:curve:brow:bandSize").Get()
if UsdValidation is not None:
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    out["validators"] = sorted(v.GetMetadata().name for v in validators)
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    out["errors"] = sorted({e.GetName() for e in errors if not e.HasNoError()})
print(json.dumps(out))
""".replace("SCHEMAS", repr(SCHEMAS))


def _usd_core_files() -> list[Path]:
    """usd-core's top-level entries in its site-packages (package, bundled libs, metadata)."""
    dist = importlib.metadata.distribution("usd-core")
    site = Path(dist.locate_file(""))
    tops = {Path(str(f)).parts[0] for f in dist.files or ()}
    return sorted(site / t for t in tops if (site / t).exists())


@pytest.fixture(scope="session")
def usd_core_only_python(tmp_path_factory) -> str:
    given = os.environ.get("USDSKIN_WRINKLES_USDCORE_PYTHON")
    if given:
        return given
    venv = tmp_path_factory.mktemp("usdcore") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   capture_output=True, timeout=120)
    (site,) = venv.glob("lib/python*/site-packages")
    for entry in _usd_core_files():
        (site / entry.name).symlink_to(entry)
    return str(venv / "bin" / "python")


def _host(python: str, plugin_path: str | None, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PXR_PLUGINPATH_NAME", "PYTHONPATH", "PYTHONHOME")}
    if plugin_path:
        env["PXR_PLUGINPATH_NAME"] = plugin_path
    return subprocess.run([python, "-s", "-c", _PROBE], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=180)


def test_schema_plugin_alone_in_a_plain_usd_core_host(usd_core_only_python, tmp_path):
    proc = _host(usd_core_only_python, usdskin_wrinkles.plugin_path(), tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "failed" not in proc.stderr, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    # the host really is plain: nothing of ours, nor our numeric stack, is importable
    assert out["usdskin_wrinkles"] is False and out["numpy"] is False, out["path"]
    assert out["scipy"] is False and out["OpenImageIO"] is False
    assert out["found"] == {name: True for name in SCHEMAS}
    # the bandSize fallback: 3 mm at metersPerUnit 0.01 (issue 13)
    # the fallback: half the buckling wavelength of the default skin layer at 1 cm
    # (issue 21: pi t (r/3)^(1/3), t = 0.05 cm, r = 10)
    band = math.pi * 0.05 * (10 / 3) ** (1 / 3)
    assert out["applied"] is True and abs(out["band"] - band) < 1e-6
    if "validators" not in out:  # 24.8: no UsdValidation at all, nothing more to break
        assert out["version"] < [24, 11], out["version"]
        return
    # stock validators load and run: the in-memory stage has no defaultPrim, upAxis
    # or metersPerUnit, which USD's own StageMetadataChecker reports
    assert len(out["validators"]) >= 10
    assert not [n for n in out["validators"] if "skinWrinkles" in n or "usdskin" in n]
    assert {"MissingDefaultPrim", "MissingUpAxisMetadata"} <= set(out["errors"])


@needs_usd_validation
def test_control_a_python_entry_beside_the_schema_breaks_such_a_host(usd_core_only_python,
                                                                     tmp_path):
    """Why the plugins are two: the old single plugInfo.json (schema + Python validator
    entry) makes GetOrLoadAllValidators() fail in the same host."""
    from usdskin_wrinkles.usd.validation import validator_plugin_entry

    folder = tmp_path / "combined"
    folder.mkdir()
    schema_dir = Path(usdskin_wrinkles.plugin_path())
    (folder / "generatedSchema.usda").write_bytes(
        (schema_dir / "generatedSchema.usda").read_bytes())
    text = (schema_dir / "plugInfo.json").read_text()
    body = json.loads("\n".join(ln for ln in text.splitlines() if not ln.startswith("#")))
    body["Plugins"].append(validator_plugin_entry())
    (folder / "plugInfo.json").write_text(json.dumps(body))
    proc = _host(usd_core_only_python, str(folder), tmp_path)
    assert proc.returncode != 0
    assert "Load of usdskin_wrinkles.usd.validation" in proc.stderr


def test_without_the_plugin_the_plain_host_knows_no_schemas(usd_core_only_python, tmp_path):
    proc = _host(usd_core_only_python, None, tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["found"] == {name: False for name in SCHEMAS}
    assert "applied" not in out
