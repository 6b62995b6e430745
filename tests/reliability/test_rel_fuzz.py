"""Issue 11, item 7: stage fuzzing through the CLI (in process, for speed).

Hypothesis builds random valid and invalid stages (mesh topology and points, UVs,
schema values, animation) and command lines (frame ranges, format, resolution,
smoothing) and runs ``usdskin-wrinkles process``. Properties of every run:

- it succeeds with a complete output (every texture the layer names exists and reads)
  or fails with exactly one line ``usdskin-wrinkles: error: ...`` and writes no layer;
- it never raises (no traceback);
- the input file is byte-identical afterwards;
- no temporary file is left.

The default profile runs a few dozen stages (seconds); ``SKIN_WRINKLES_FUZZ_PROFILE=long``
(with ``SKIN_WRINKLES_FUZZ_EXAMPLES=N``) runs the large profile recorded in
docs/reliability.md.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from checks import assert_output_complete, temp_files
from hypothesis import given
from hypothesis import strategies as st
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
odd_float = st.one_of(finite, st.sampled_from([0.0, -1.0, 1e-30, 1e30, math.nan, math.inf]))
# mostly valid values, sometimes anything (so that about half the runs get to bake)
good = st.one_of(*[st.floats(0.01, 0.5)] * 6, odd_float)


@st.composite
def stage_specs(draw):
    n = draw(st.integers(2, 6))
    spec = {
        "n": n,
        "jitter": draw(st.sampled_from([0.0, 0.0, 0.05, 0.5])),
        "scale": draw(st.sampled_from([1.0] * 8 + [1e-3, 1e4, 1e-20, 1e20])),
        "bad_point": draw(st.sampled_from([None] * 12 + ["nan", "inf", "collapse"])),
        "topology": draw(st.sampled_from(["quads"] * 8 + ["tris"] * 3 + [
            "bad_index", "bad_counts", "empty_points", "animated"])),
        "uv": draw(st.sampled_from(["grid"] * 8 + ["faceVarying"] * 2 + [
            "wild", "nan", "short", "none"])),
        "frames": draw(st.integers(0, 4)),
        "resolution": draw(st.sampled_from([16] * 8 + [8, 32, 7, 0, -3, 16.5])),
        "micro_levels": draw(st.sampled_from([1] * 8 + [2, 0, -1])),
        "curves": draw(st.lists(st.fixed_dictionaries({
            "name": st.sampled_from(["line", "brow", "a_b", "x1"]),
            "uv": st.lists(st.tuples(st.floats(-0.2, 1.2), st.floats(-0.2, 1.2)),
                           min_size=0, max_size=5),
            "type": st.sampled_from(["static"] * 4 + ["expressive"] * 2 + ["dynamic",
                                                                         "bogus"]),
            "band": good, "depth": good, "bulge": good,
        }), max_size=2, unique_by=lambda c: c["name"])),
    }
    spec["argv"] = draw(st.lists(st.sampled_from([
        ["--frames", "0:3"], ["--frames", "1:2:0.5"], ["--frames", "0:1"],
        ["--format", "png"], ["--resolution", "8"], ["--smooth", "3"], ["--no-validate"],
        ["--prim", "/World/Patch"], ["--jobs", "2"],
    ] * 3 + [["--frames", "3:1"], ["--frames", "0:2:0"], ["--frames", "abc"],
             ["--frames", "7:9"], ["--prim", "/World/Nope"]]),
        max_size=3, unique_by=lambda a: a[0]))
    return spec


@st.composite
def valid_specs(draw):
    """Stages and options that must bake: random grid size, point jitter, triangles or
    quads, vertex or faceVarying UVs, 0-4 animated frames, 1-2 valid curves."""
    n = draw(st.integers(2, 6))
    return {
        "n": n, "jitter": draw(st.sampled_from([0.0, 0.02, 0.1])), "scale": 1.0,
        "bad_point": None, "topology": draw(st.sampled_from(["quads", "tris"])),
        "uv": draw(st.sampled_from(["grid", "faceVarying"])),
        "frames": draw(st.integers(0, 4)), "resolution": draw(st.sampled_from([8, 16, 24])),
        "micro_levels": 1,
        "curves": draw(st.lists(st.fixed_dictionaries({
            "name": st.sampled_from(["line", "brow", "a_b", "x1"]),
            # distinct control points (coincident ones are refused, rightly)
            "uv": st.lists(st.tuples(st.floats(0.1, 0.9), st.floats(0.1, 0.9)),
                           min_size=2, max_size=4,
                           unique_by=lambda p: (round(p[0], 2), round(p[1], 2))),
            "type": st.sampled_from(["static", "expressive"]),
            "band": st.floats(0.05, 0.5), "depth": st.floats(0.001, 0.05),
            "bulge": st.floats(0.0, 0.1),
        }), min_size=1, max_size=2, unique_by=lambda c: c["name"])),
        "argv": draw(st.lists(st.sampled_from([
            ["--format", "png"], ["--smooth", "3"], ["--jobs", "2"], ["--resolution", "8"],
            ["--prim", "/World/Patch"]]), max_size=2, unique_by=lambda a: a[0])),
    }




def build(path: Path, s: dict) -> Path:
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    UsdGeom.Xform.Define(stage, "/World")
    mesh = UsdGeom.Mesh.Define(stage, "/World/Patch")
    n = s["n"]
    x = np.linspace(0, 4.0, n)
    xx, yy = np.meshgrid(x, x)
    rng = np.random.default_rng(n)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    pts = (pts + s["jitter"] * rng.standard_normal(pts.shape)) * s["scale"]
    if s["bad_point"] == "nan":
        pts[0, 0] = np.nan
    elif s["bad_point"] == "inf":
        pts[-1, 1] = np.inf
    elif s["bad_point"] == "collapse":
        pts[:] = pts[0]
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    v0 = (i * n + j).reshape(-1)
    quads = np.stack([v0, v0 + 1, v0 + n + 1, v0 + n], 1)
    counts, idx = [4] * len(quads), quads.reshape(-1)
    topo = s["topology"]
    if topo == "tris":
        tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        counts, idx = [3] * len(tris), tris.reshape(-1)
    elif topo == "bad_index":
        idx = idx.copy()
        idx[-1] = n * n + 5
    elif topo == "bad_counts":
        counts = counts[:-1] + [5]
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(
        pts.astype(np.float32) if topo != "empty_points" else np.zeros((0, 3), np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray(list(counts)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(k) for k in idx]))
    if topo == "animated":
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(list(counts)), 0)
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(list(counts[:-1])), 1)
    uv = np.stack([xx.reshape(-1) / 4.0 * 0.98 + 0.01, yy.reshape(-1) / 4.0 * 0.98 + 0.01], 1)
    interp = "vertex"
    if s["uv"] == "wild":
        uv = rng.uniform(-0.5, 1.5, uv.shape)
    elif s["uv"] == "nan":
        uv[1, 0] = np.nan
    elif s["uv"] == "short":
        uv = uv[:-1]
    elif s["uv"] == "faceVarying":
        uv, interp = uv[np.asarray(idx) % len(uv)], "faceVarying"
    if s["uv"] != "none":
        UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
            "st", Sdf.ValueTypeNames.TexCoord2fArray, interp).Set(
            Vt.Vec2fArray.FromNumpy(np.asarray(uv, np.float32)))
    for t in range(s["frames"]):
        k = 1.0 - 0.1 * t
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
            (pts * [1, k, 1]).astype(np.float32)), t)
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    res = s["resolution"]
    if isinstance(res, float):  # a float authored where the schema says int
        mesh.GetPrim().CreateAttribute("skinWrinkles:resolution",
                                       Sdf.ValueTypeNames.Float).Set(res)
    else:
        api.CreateResolutionAttr(res)
    api.CreateMicroLevelsAttr(s["micro_levels"])
    api.CreateMicroRidgeHeightAttr(0.0)
    for c in s["curves"]:
        curve = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), c["name"])
        curve.CreateUvPointsAttr(Vt.Vec2fArray([tuple(p) for p in c["uv"]]))
        curve.CreateTypeAttr(c["type"])
        curve.CreateBandSizeAttr(c["band"])
        curve.CreateDepthAttr(c["depth"])
        curve.CreateBulgeHeightAttr(c["bulge"])
    stage.GetRootLayer().Save()
    return path


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


#: every outcome seen, for the long run's figures (docs/reliability.md)
OUTCOMES: dict[str, int] = {}


def _run_spec(capsys, spec) -> int:
    with tempfile.TemporaryDirectory(prefix="fuzz-") as d:
        d = Path(d)
        src = build(d / "in.usda", spec)
        before = _sha(src)
        out = d / "out.usda"
        capsys.readouterr()
        rc = main(["-q", "process", str(src), "-o", str(out), *sum(spec["argv"], [])])
        err = capsys.readouterr().err.strip().splitlines()
        assert "Traceback" not in "\n".join(err)
        assert _sha(src) == before  # the input is byte-identical
        assert not temp_files(d), temp_files(d)
        if rc == 0:
            assert err == [], err
            assert_output_complete(out)
            OUTCOMES["ok"] = OUTCOMES.get("ok", 0) + 1
        else:
            assert rc in (1, 2), rc
            assert len(err) == 1 and err[0].startswith("usdskin-wrinkles: error: "), err
            assert not out.exists() and not (d / "out.data.usdc").exists()
            key = err[0].split(": ", 3)[-1][:60]
            OUTCOMES[key] = OUTCOMES.get(key, 0) + 1
        return rc


@pytest.mark.slow
@given(stage_specs())
def test_fuzzed_stages_succeed_cleanly_or_fail_with_one_line(capsys, spec):
    _run_spec(capsys, spec)


@pytest.mark.slow
@given(valid_specs())
def test_valid_fuzzed_stages_always_bake(capsys, spec):
    assert _run_spec(capsys, spec) == 0


def test_expressive_curve_that_covers_no_texel_bakes(capsys):
    """Found by the long fuzzing run: a one-quad mesh at 8 texels whose expressive band
    covers no texel raised a numpy ValueError traceback in the plan."""
    spec = {"n": 2, "jitter": 0.0, "scale": 1.0, "bad_point": None, "topology": "quads",
            "uv": "grid", "frames": 0, "resolution": 8, "micro_levels": 1,
            "curves": [{"name": "line", "uv": [(0.5, 0.5), (0.5, 0.75)],
                        "type": "expressive", "band": 0.25, "depth": 0.03125,
                        "bulge": 0.0}], "argv": []}
    assert _run_spec(capsys, spec) == 0


def teardown_module(module) -> None:  # noqa: ARG001
    """With SKIN_WRINKLES_FUZZ_REPORT=FILE, write the outcome counts (JSON) there."""
    import json
    import os

    report = os.environ.get("SKIN_WRINKLES_FUZZ_REPORT")
    if report:
        Path(report).write_text(json.dumps(dict(sorted(OUTCOMES.items(),
                                                       key=lambda kv: -kv[1])), indent=1))
