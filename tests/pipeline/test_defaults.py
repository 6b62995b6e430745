"""Unit-aware defaults (issue 13): unauthored lengths resolve from physical sizes
through metersPerUnit, inspect names the source, and one patch authored in m, cm and
mm bakes the same textures (heights relative to the band; equal normals)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.params import PHYSICAL_DEFAULTS, read_mesh_params
from usdskin_wrinkles.usd.report import format_reports, inspect_stage
from usdskin_wrinkles.usd.schema import SkinMuscleAPI, SkinWrinkleCurveAPI, SkinWrinklesAPI

CLASSES = {"SkinWrinklesAPI": SkinWrinklesAPI, "SkinWrinkleCurveAPI": SkinWrinkleCurveAPI,
           "SkinMuscleAPI": SkinMuscleAPI}


def bare(mpu: float, kind: str = "static"):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    prim = UsdGeom.Mesh.Define(stage, "/Face").GetPrim()
    SkinWrinklesAPI.Apply(prim)
    SkinWrinkleCurveAPI.Apply(prim, "brow").CreateTypeAttr(kind)
    SkinMuscleAPI.Apply(prim, "frontalis")
    return stage, prim


def test_schema_fallbacks_are_the_physical_defaults_at_one_centimetre():
    """schema.usda's fallbacks and the table in usd/params.py say the same thing."""
    _, prim = bare(0.01)
    p = read_mesh_params(prim)
    got = {("SkinWrinklesAPI", "micro:cellSize"): p.micro.cell_size,
           ("SkinWrinklesAPI", "micro:ridgeHeight"): p.micro.ridge_height,
           ("SkinWrinklesAPI", "skinThickness"): p.skin_thickness,
           ("SkinWrinkleCurveAPI", "bandSize"): p.curves[0].band_size,
           ("SkinWrinkleCurveAPI", "depth"): p.curves[0].depth,
           ("SkinWrinkleCurveAPI", "bulgeHeight"): p.curves[0].bulge_height,
           ("SkinMuscleAPI", "radius"): p.muscles[0].radius,
           ("SkinMuscleAPI", "falloff"): p.muscles[0].falloff}
    assert set(got) == set(PHYSICAL_DEFAULTS)
    for (schema, base), value in got.items():
        fallback = CLASSES[schema].FindPropertyInfo(base).fallback
        assert value == pytest.approx(fallback, rel=1e-6), (schema, base)


@pytest.mark.parametrize("mpu", [1.0, 0.01, 0.001])
def test_physical_sizes_in_any_unit(mpu):
    _, prim = bare(mpu)
    p = read_mesh_params(prim)
    c = p.curves[0]
    assert p.micro.cell_size * mpu == pytest.approx(0.5e-3)  # 0.5 mm
    # half the buckling wavelength 2 pi t (r/3)^(1/3) of a 0.5 mm layer, r = 10
    assert p.skin_thickness * mpu == pytest.approx(0.5e-3)
    assert c.band_size * mpu == pytest.approx(np.pi * 0.5e-3 * (10 / 3) ** (1 / 3))
    assert 2e-3 <= 2 * c.band_size * mpu <= 10e-3  # a facial spacing of a few mm
    assert c.threshold == pytest.approx(0.25 * (3 / 10) ** (2 / 3))  # onset strain
    assert c.depth == pytest.approx(0.04 * c.band_size)
    assert c.bulge_height == pytest.approx(0.1 * c.band_size)  # static curve
    assert p.micro.ridge_height == pytest.approx(0.1 * p.micro.cell_size)
    assert p.muscles[0].radius * mpu == pytest.approx(1e-2)


def test_authored_values_win_and_relative_defaults_follow_them():
    _, prim = bare(0.001, kind="expressive")
    prim.GetAttribute("skinWrinkles:curve:brow:bandSize").Set(5.0)  # 5 mm
    prim.GetAttribute("skinWrinkles:curve:brow:gain").Set(0.5)
    c = read_mesh_params(prim).curves[0]
    assert c.band_size == 5.0 and "bandSize" not in c.sources
    assert c.depth == 0.0  # expressive: no rest furrow unless authored (issue 21)
    assert c.bulge_height == pytest.approx(2.5)  # expressive cap: gain x bandSize
    assert c.bulge_shape == "crease"
    # a static curve's relative default follows the authored band
    prim.GetAttribute("skinWrinkles:curve:brow:type").Set("static")
    c = read_mesh_params(prim).curves[0]
    assert c.depth == pytest.approx(0.2) and c.bulge_shape == "cosine"
    # the authored depth of an expressive curve keeps its meaning
    prim.GetAttribute("skinWrinkles:curve:brow:type").Set("expressive")
    prim.GetAttribute("skinWrinkles:curve:brow:depth").Set(0.1)
    assert read_mesh_params(prim).curves[0].depth == pytest.approx(0.1)


def test_band_and_onset_follow_the_authored_skin_layer():
    _, prim = bare(0.001, kind="expressive")
    prim.GetAttribute("skinWrinkles:skinThickness").Set(1.0)  # 1 mm: twice the default
    prim.GetAttribute("skinWrinkles:stiffnessRatio").Set(80.0)  # 8 x: λ doubles again
    c = read_mesh_params(prim).curves[0]
    assert c.band_size == pytest.approx(4 * np.pi * 0.5 * (10 / 3) ** (1 / 3))
    assert c.threshold == pytest.approx(0.25 * (3 / 80) ** (2 / 3))
    # an authored band and threshold keep their meaning
    prim.GetAttribute("skinWrinkles:curve:brow:bandSize").Set(3.0)
    prim.GetAttribute("skinWrinkles:curve:brow:threshold").Set(0.02)
    c = read_mesh_params(prim).curves[0]
    assert c.band_size == 3.0 and c.threshold == pytest.approx(0.02)


def test_scalar_laws_of_params_are_those_of_core():
    from usdskin_wrinkles.core.mechanics import buckling
    from usdskin_wrinkles.usd.params import half_wavelength, onset_strain

    for t, r in ((0.035, 30.0), (0.5, 2.0), (1e-4, 900.0)):
        assert half_wavelength(t, r) == pytest.approx(float(buckling.half_wavelength(t, r)))
        assert onset_strain(r) == pytest.approx(float(buckling.onset_strain(r)))


def test_inspect_shows_the_resolved_value_and_its_source():
    stage, _ = bare(0.001)
    text = format_reports(inspect_stage(stage))
    line = next(ln for ln in text.splitlines() if ln.split()[:1] == ["micro:cellSize"])
    assert line.split()[1] == "0.5"
    assert "default: 0.5 mm at metersPerUnit 0.001; plateaus of the skin microrelief" in line
    line = next(ln for ln in text.splitlines() if ln.split()[:1] == ["depth"])
    band = np.pi * 0.5 * (10 / 3) ** (1 / 3)  # mm
    assert float(line.split()[1]) == pytest.approx(0.04 * band, rel=1e-4)
    assert "0.04 x bandSize" in line
    line = next(ln for ln in text.splitlines() if ln.split()[:1] == ["skinThickness"])
    assert line.split()[1] == "0.5" and "0.5 mm at metersPerUnit 0.001" in line
    line = next(ln for ln in text.splitlines() if ln.split()[:1] == ["bandSize"])
    assert float(line.split()[1]) == pytest.approx(band, rel=1e-4)
    assert "buckling wavelength" in line and "Cerda & Mahadevan 2003" in line
    line = next(ln for ln in text.splitlines() if ln.split()[:1] == ["threshold"])
    assert "onset strain" in line
    line = next(ln for ln in text.splitlines() if ln.split()[:1] == ["stiffnessRatio"])
    assert line.split()[1] == "10" and "dermis against subcutaneous fat" in line


def patch(path: Path, mpu: float) -> Path:
    """A 4 cm sheet in units of ``mpu`` (compressed across a curve over 3 frames), with
    only uvPoints and the curve type authored: every length is a default."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", mpu)
    stage.SetMetadata("upAxis", "Z")
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)
    n = 41
    k = 0.01 / mpu  # scene units per centimetre
    x = np.linspace(0, 4.0, n) * k
    xx, yy = np.meshgrid(x, x)
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    v0 = (i * n + j).reshape(-1)
    quads = np.stack([v0, v0 + 1, v0 + n + 1, v0 + n], 1)
    mesh = UsdGeom.Mesh.Define(stage, "/Patch")
    stage.SetDefaultPrim(mesh.GetPrim())
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.reshape(-1).astype(np.int32)))
    uv = np.stack([xx.reshape(-1) / (4 * k), yy.reshape(-1) / (4 * k)], 1) * 0.98 + 0.01
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    for t in range(3):
        y = yy.reshape(-1)
        mid = 2.0 * k
        s = 1.0 - 0.1 * t  # compress the middle strip across the curve
        yd = np.where(np.abs(y - mid) < 0.8 * k, mid + (y - mid) * s,
                      y - np.sign(y - mid) * 0.8 * k * (1 - s))
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
            np.stack([xx.reshape(-1), yd, np.zeros(len(yd))], 1).astype(np.float32)), t)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    api = SkinWrinklesAPI.Apply(mesh.GetPrim())
    api.CreateMicroLevelsAttr(1)
    curve = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "line")
    curve.CreateUvPointsAttr(Vt.Vec2fArray([(0.15, 0.5), (0.5, 0.5), (0.85, 0.5)]))
    curve.CreateTypeAttr("expressive")
    stage.GetRootLayer().Save()
    return path


@pytest.mark.slow
def test_m_cm_mm_give_the_same_textures(tmp_path):
    import OpenImageIO as oiio

    res = 256  # a 4 cm sheet: 0.16 mm per texel, the 0.5 mm micro cell is 3 texels
    out = {}
    for mpu in (1.0, 0.01, 0.001):
        d = tmp_path / f"mpu{mpu}"
        d.mkdir()
        s = process_stage(patch(d / "in.usda", mpu), d / "out.usda", resolution=res)
        assert s.validation_errors == []
        heights = s.curve_heights[("/Patch", "line")]
        band = 3e-3 / mpu
        tex = {p.name: np.asarray(oiio.ImageBuf(str(p)).get_pixels(oiio.FLOAT))
               for p in s.textures}
        out[mpu] = (heights / band, tex)
    rel_cm, tex_cm = out[0.01]
    assert rel_cm[0].max() == 0.0 and rel_cm[2].max() > 0.1  # the bulge follows strain
    for mpu in (1.0, 0.001):
        rel, tex = out[mpu]
        assert np.allclose(rel, rel_cm, rtol=1e-4, atol=1e-6)
        assert set(tex) == set(tex_cm)
        for name, img in tex.items():
            if name.startswith("height"):  # scene units: metres agree
                assert np.allclose(img * mpu, tex_cm[name] * 0.01, rtol=0,
                                   atol=1e-4 * 3e-3), name
            else:  # unitless normals agree (half-float EXR)
                assert np.abs(img - tex_cm[name]).max() < 2e-3, name


def test_process_smooth_radius(tmp_path):
    """--smooth-radius averages the strain over a disc of the rest surface: inside the
    uniformly compressed strip (|y − 2| < 0.8 cm) a 0.3 cm disc changes nothing; a 2 cm
    disc reaches the uncompressed skin and lowers the bulge."""
    from usdskin_wrinkles.core.errors import WrinkleError

    src = patch(tmp_path / "in.usda", 0.01)
    h = {}
    for r in (0.0, 0.3, 2.0):
        out = tmp_path / f"out{r}.usda"
        process_stage(src, out, resolution=64, smooth_radius=r)
        stage = Usd.Stage.Open(str(out))
        attr = stage.GetPrimAtPath("/Patch").GetAttribute("skinWrinkles:curve:line:heights")
        h[r] = np.asarray(attr.Get(2.0), np.float64)
    assert h[0.0].min() > 0
    inner = slice(len(h[0.0]) // 4, 3 * len(h[0.0]) // 4)  # away from the curve ends
    assert np.allclose(h[0.3][inner], h[0.0][inner], rtol=1e-4)
    assert np.all(h[2.0][inner] < 0.9 * h[0.0][inner])
    with pytest.raises(WrinkleError, match="--smooth-radius must be >= 0"):
        process_stage(src, tmp_path / "bad.usda", resolution=64, smooth_radius=-1.0)


def test_rest_frame_equals_the_static_base_exactly(tmp_path):
    """Issue 21: with the defaults, an expressive line leaves no trace at rest (no
    static furrow, zero drive): frame 0 (the rest pose) bakes exactly the textures of
    the same mesh without the curve, and the compressed frame does not."""
    import OpenImageIO as oiio

    def textures(d: Path, with_curve: bool) -> dict[str, np.ndarray]:
        d.mkdir()
        src = patch(d / "in.usda", 0.01)
        if not with_curve:
            stage = Usd.Stage.Open(str(src))
            stage.GetPrimAtPath("/Patch").RemoveAPI("SkinWrinkleCurveAPI", "line")
            stage.GetRootLayer().Save()
        s = process_stage(src, d / "out.usda", resolution=64)
        assert s.validation_errors == []
        return {p.name: np.asarray(oiio.ImageBuf(str(p)).get_pixels(oiio.FLOAT))
                for p in s.textures}

    with_curve = textures(tmp_path / "curve", True)
    base = textures(tmp_path / "base", False)
    rest = [n for n in with_curve if ".0000." in n or n.endswith(".0.exr")]
    assert rest, sorted(with_curve)
    for name in rest:
        assert np.array_equal(with_curve[name], base[name]), name
    peak = [n for n in with_curve if n.startswith("height") and ".0002." in n]
    assert peak and not np.array_equal(with_curve[peak[0]], base[peak[0]])
