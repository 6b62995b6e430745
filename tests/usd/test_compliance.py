"""OpenUSD's compliance checker (issue 23, item 6): ``UsdUtils.ComplianceChecker``, with
and without the ARKit rules, passes on the output with ``--guides none`` and on its
usdz packages (``UsdUtils.CreateNewUsdzPackage`` and the ARKit variant); with the
guides in the output the ARKit rules refuse their BasisCurves.

usd-core 26 dropped the Python checker: it runs in the Python of a host whose pxr still
has it (bpy's bundled OpenUSD in the render environment,
``USDSKIN_WRINKLES_RENDER_PYTHON``), else in this one when its pxr has it."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures_stages import PATCH_RES as RES
from fixtures_stages import patch_stage
from pxr import Sdf, UsdUtils

from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.pipeline.process import process_stage

_CHECK = r'''
import glob, json, os, sys
try:
    from pxr.UsdUtils.complianceChecker import ComplianceChecker
except ImportError:
    import bpy  # its bundled OpenUSD keeps the Python checker
    base = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(bpy.__file__))))
    sys.path[:0] = glob.glob(os.path.join(base, "python", "lib", "python3*", "site-packages"))
    from pxr.UsdUtils.complianceChecker import ComplianceChecker
out = {}
for path in sys.argv[1:]:
    for arkit in (False, True):
        c = ComplianceChecker(arkit=arkit, skipARKitRootLayerCheck=False,
                              rootPackageOnly=False, skipVariants=False, verbose=False)
        c.CheckCompliance(path)
        out[f"{os.path.basename(path)} arkit={arkit}"] = c.GetErrors() + c.GetFailedChecks()
print(json.dumps(out))
'''


def _checker_python() -> str:
    if importlib.util.find_spec("pxr.UsdUtils.complianceChecker") is not None:
        return sys.executable
    py = os.environ.get("USDSKIN_WRINKLES_RENDER_PYTHON")
    if py and Path(py).exists():
        probe = subprocess.run([py, "-c", "import bpy"], capture_output=True, timeout=300)
        if probe.returncode == 0:
            return py
    pytest.skip("no UsdUtils.ComplianceChecker: this usd-core lacks it and no bpy "
                "(USDSKIN_WRINKLES_RENDER_PYTHON) provides an OpenUSD that has it")


def _check(py: str, *paths: Path) -> dict:
    r = subprocess.run([py, "-c", _CHECK, *map(str, paths)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("fmt", ["exr", "png"])
def test_compliance_checker_passes_with_guides_none_and_on_usdz(tmp_path, fmt):
    py = _checker_python()
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive")
    out = tmp_path / "out.usda"
    assert process_stage(src, out, resolution=RES, fmt=fmt,
                         guides="none").validation_errors == []
    pkg, arkit_pkg = tmp_path / "out.usdz", tmp_path / "out_arkit.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(out)), str(pkg))
    assert UsdUtils.CreateNewARKitUsdzPackage(Sdf.AssetPath(str(out)), str(arkit_pkg))
    result = _check(py, out, pkg, arkit_pkg)
    assert len(result) == 6 and all(v == [] for v in result.values()), result


def test_guides_in_the_output_fail_the_arkit_rules_and_layer_keeps_them_apart(tmp_path):
    py = _checker_python()
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive")
    out, sep = tmp_path / "out.usda", tmp_path / "sep.usda"
    process_stage(src, out, resolution=RES)
    assert process_stage(src, sep, resolution=RES, guides="layer").validation_errors == []
    result = _check(py, out)
    assert result["out.usda arkit=False"] == []
    assert any("BasisCurves" in e and "ARKitPrimTypeChecker" in e
               for e in result["out.usda arkit=True"])
    # --guides layer: the curves (and their time samples) in a layer of their own
    root = Sdf.Layer.FindOrOpen(str(sep))
    assert list(root.subLayerPaths)[:2] == ["./sep.data.usdc", "./sep.guides.usdc"]
    guides = Sdf.Layer.FindOrOpen(str(tmp_path / "sep.guides.usdc"))
    gpath = Sdf.Path("/World/Patch_skinWrinkleGuides")
    assert guides.GetPrimAtPath(gpath).typeName == "BasisCurves"
    assert guides.ListTimeSamplesForPath(gpath.AppendProperty("points")) == [0, 1, 2, 3, 4]
    for other in (root, Sdf.Layer.FindOrOpen(str(tmp_path / "sep.data.usdc"))):
        assert other.GetPrimAtPath(gpath) is None


@pytest.mark.parametrize(("args", "words"), [
    (["--guides", "sidecar"], ("--guides", "sidecar")),
    (["--guides", "layer", "--clips", "2"], ("--guides layer", "--clips")),
    (["--normal-encoding", "snorm"], ("--normal-encoding", "snorm"))])
def test_bad_guides_or_encoding_is_one_line(tmp_path, capsys, args, words):
    src = patch_stage(tmp_path / "in.usda", animate=True)
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "out.usda"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and all(w in err[0] for w in words), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]  # nothing written
