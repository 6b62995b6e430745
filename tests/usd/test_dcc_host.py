"""``apply``, ``inspect``, ``validate`` and ``process`` inside a DCC's own USD: the pxr
that the ``bpy`` wheel (Blender 5.0) bundles, 25.08, which has UsdValidation but cannot
register Python validators (issue 23, item 4).

The host is the render venv (``$USDSKIN_WRINKLES_RENDER_PYTHON``, DESIGN §6): bpy,
numpy and scipy, no usd-core. Our package is put on ``sys.path`` after bpy's
``site-packages`` (its pxr, OpenImageIO and MaterialX), as a Blender add-on would be.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import usdskin_wrinkles

REPO = Path(usdskin_wrinkles.__file__).resolve().parent.parent

# Runs in the host: bpy's pxr first on sys.path, then this repo; the CLI's argv after it.
_HOST = """
import glob, importlib.util, json, os, sys
spec = importlib.util.find_spec("bpy")
sites = sorted(glob.glob(os.path.join(spec.submodule_search_locations[0], "*", "python",
                                      "lib", "python3*", "site-packages")))
sys.path[:0] = [sites[-1], os.environ["USDSKIN_WRINKLES_REPO"]]
if sys.argv[1] == "--probe":
    import pxr
    from pxr import Usd
    mods = {}
    for name in ("numpy", "scipy", "OpenImageIO"):
        try:
            mods[name] = os.path.dirname(importlib.import_module(name).__file__)
        except ImportError:
            mods[name] = None
    print(json.dumps({"pxr": os.path.dirname(pxr.__file__), "bpy": sites[-1],
                      "version": list(Usd.GetVersion()[1:]), "modules": mods,
                      "usd_core": importlib.util.find_spec("pxr").origin}))
    sys.exit(0)
from usdskin_wrinkles.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _host_python() -> str:
    python = os.environ.get("USDSKIN_WRINKLES_RENDER_PYTHON", "")
    if not python or not os.path.isfile(python):
        if os.environ.get("CI"):
            pytest.fail("USDSKIN_WRINKLES_RENDER_PYTHON names no render venv under CI")
        pytest.skip("no render venv with bpy ($USDSKIN_WRINKLES_RENDER_PYTHON; make render-env)")
    return python


def _run(python: str, cwd: Path, *argv: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "PXR_PLUGINPATH_NAME")}
    env["USDSKIN_WRINKLES_REPO"] = str(REPO)
    return subprocess.run([python, "-s", "-c", _HOST, *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    python = _host_python()
    folder = tmp_path_factory.mktemp("dcc")
    probe = _run(python, folder, "--probe")
    assert probe.returncode == 0, probe.stderr
    info = json.loads(probe.stdout.strip().splitlines()[-1])
    # it is bpy's own pxr, not a usd-core: inside the bpy folder
    assert info["pxr"].startswith(info["bpy"]), info
    subprocess.run([sys.executable, str(REPO / ".ci" / "smoke_stage.py"), "patch.usda"],
                   cwd=folder, check=True, capture_output=True, timeout=120)
    return python, folder, info


def _json(proc: subprocess.CompletedProcess) -> dict:
    doc = json.loads(proc.stdout)
    assert doc["ok"] is True, (doc.get("error"), proc.stderr)
    return doc


def _said_once(stderr: str) -> None:
    lines = [ln for ln in stderr.splitlines() if "won't list them" in ln]
    assert len(lines) == 1, stderr


def test_apply_inspect_validate_in_bpys_pxr(host):
    python, folder, info = host
    proc = _run(python, folder, "apply", "patch.usda", "/World/Patch", "--set",
                "resolution=32", "--set", "micro:levels=1", "--curve", "brow", "--uv-points",
                "0.15,0.5;0.5,0.5;0.85,0.5", "--set", "type=expressive", "-o", "shot.usda",
                "--json")
    applied = _json(proc)
    assert applied["applied"] == ["SkinWrinkleCurveAPI:brow"] or \
        "SkinWrinkleCurveAPI:brow" in applied["applied"]
    inspected = _json(_run(python, folder, "inspect", "shot.usda", "--json"))
    (mesh,) = inspected["meshes"]
    assert mesh["path"] == "/World/Patch" and [c["name"] for c in mesh["curves"]] == ["brow"]
    checked = _run(python, folder, "validate", "shot.usda", "--json")
    report = _json(checked)
    assert report["errors"] == 0
    skipped = [i for i in report["issues"] if i["name"].endswith("UvOverlapSkipped")]
    if info["modules"]["scipy"] is None:  # the geometric check says what it lacks
        assert [i["prim"] for i in skipped] == ["/World/Patch"]
        assert "scipy is not installed" in skipped[0]["message"]
    else:
        assert skipped == []
    if info["version"] < [26, 5]:  # 25.08: our validators through our own path
        _said_once(checked.stderr)


def test_bad_value_refused_in_one_line_in_bpys_pxr(host):
    python, folder, _ = host
    before = (folder / "patch.usda").read_bytes()
    proc = _run(python, folder, "apply", "patch.usda", "/World/Patch", "--set",
                "micro:levels=9", "-o", "bad.usda")
    assert proc.returncode == 1
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("usdskin-wrinkles: ")]
    assert errors == ["usdskin-wrinkles: error: /World/Patch.skinWrinkles:micro:levels: "
                      "9 is outside [1, 6]"], proc.stderr
    assert not (folder / "bad.usda").exists() and (folder / "patch.usda").read_bytes() == before


def test_process_in_bpys_pxr(host):
    python, folder, info = host
    missing = [m for m, where in info["modules"].items() if where is None]
    if missing:  # a render venv made before scipy joined it (Makefile render-env)
        pytest.skip(f"the host Python lacks {', '.join(missing)}, which process needs")
    # OpenImageIO comes from bpy itself: no second OIIO in the host
    assert info["modules"]["OpenImageIO"].startswith(info["bpy"])
    if not (folder / "shot.usda").exists():
        test_apply_inspect_validate_in_bpys_pxr(host)
    proc = _run(python, folder, "process", "shot.usda", "-o", "out.usda", "--frames", "0-4x2",
                "--jobs", "1", "--json")
    doc = _json(proc)
    assert doc["frames"] == [0.0, 2.0, 4.0] and len(doc["textures"]) == 6
    assert all(Path(t).is_file() for t in doc["textures"])
    assert doc["validation"]["errors"] == []
    # the patch is squeezed across the brow curve more on every frame: the bulge grows
    (curve,) = doc["curves"]
    heights = curve["heights"]
    assert heights[0] == 0 and heights[0] <= heights[1] <= heights[2] and heights[2] > 0
    # the output opens in this process's USD too, with the time-sampled normal map
    from pxr import Usd

    import usdskin_wrinkles.usd  # noqa: F401

    stage = Usd.Stage.Open(str(folder / "out.usda"))
    attr = stage.GetPrimAtPath("/World/Patch").GetAttribute("skinWrinkles:normalMap")
    assert attr.GetTimeSamples() == [0.0, 2.0, 4.0]
