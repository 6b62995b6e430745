"""Automatic wrinkle discovery (issues 13, 21) on a synthetic bent tube: one wrinkle
line, a ring (arc) around the tube at the bend, on its compressed (inner) side;
through USD, ``discover`` authors it as a uvPoints curve in a layer that sublayers
the input and ``process`` bakes it unchanged. Flat sheets (``test_discovery_sheets``)
check the tension-field criterion and the spacing in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.discovery import discover_lines
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

RADIUS = 1.0  # cm
SPACING = 1.0  # cm: the bend zone is about 1 cm long, one ring


def tube(nu: int = 48, nz: int = 81, length: float = 8.0):
    """Tube about z with the UV seam on the outer side (angle π, x = −r)."""
    u = np.linspace(-np.pi, np.pi, nu + 1)
    z = np.linspace(-length / 2, length / 2, nz)
    uu, zz = np.meshgrid(u, z)
    pts = np.stack([RADIUS * np.cos(uu), RADIUS * np.sin(uu), zz], -1).reshape(-1, 3)
    uv = np.stack([(uu + np.pi) / (2 * np.pi) * 0.98 + 0.01,
                   (zz + length / 2) / length * 0.98 + 0.01], -1).reshape(-1, 2)
    cols = nu + 1
    i, j = np.meshgrid(np.arange(nz - 1), np.arange(nu), indexing="ij")
    v0 = (i * cols + j).ravel()
    quads = np.stack([v0, v0 + 1, v0 + cols + 1, v0 + cols], 1)
    return pts, quads, uv


def bend(pts: np.ndarray, angle: float = np.radians(70), half: float = 0.5) -> np.ndarray:
    """Bend the axis through ``angle`` over |z| < half (towards +x: +x is the inner,
    compressed side); straight beyond."""
    k = angle / (2 * half)
    x, y, z = pts.T
    s = np.clip(z, -half, half)
    th = k * s
    r = 1.0 / k
    cx, cz = r - r * np.cos(th), r * np.sin(th)
    nx, nz = np.cos(th), -np.sin(th)
    e = z - s
    return np.stack([cx + x * nx + e * np.sin(th), y, cz + x * nz + e * np.cos(th)], 1)


def tris_of(quads):
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def welded(pts, quads):
    """Seam vertices welded (the tracer sees one surface)."""
    from usdskin_wrinkles.core.mesh import weld_by_position

    w = weld_by_position(pts)
    return w[tris_of(quads)]


def check_ring(points: np.ndarray, tangents: np.ndarray) -> None:
    ang = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    assert np.all(np.abs(points[:, 2]) < 0.25 * RADIUS)  # at the bend
    assert np.all(np.abs(np.hypot(points[:, 0], points[:, 1]) - RADIUS) < 0.02)
    assert np.all(np.abs(tangents[:, 2]) < np.sin(np.radians(15)))  # around the tube
    assert ang.min() < -45 and ang.max() > 45  # across the inner side (angle 0)
    assert np.all(np.abs(ang) < 120)  # not on the stretched outer side


def test_bent_tube_gives_one_ring_at_the_bend():
    pts, quads, _ = tube()
    lines = discover_lines(pts, welded(pts, quads), [bend(pts)], SPACING, min_drive=0.05)
    assert len(lines) == 1
    line = lines[0]
    check_ring(line.points, line.tangents())
    assert line.drive.min() > 0.05
    assert line.band == SPACING / 2  # a band is half a wavelength wide
    # a straight tube has nothing to discover
    assert discover_lines(pts, welded(pts, quads), [pts * 1.0], SPACING) == []


def test_bad_arguments():
    pts, quads, _ = tube(nu=8, nz=5)
    with pytest.raises(ValueError, match="min_drive"):
        discover_lines(pts, tris_of(quads), [pts], SPACING, min_drive=1.5)
    with pytest.raises(ValueError, match="max_curves"):
        discover_lines(pts, tris_of(quads), [pts], SPACING, max_curves=0)
    with pytest.raises(ValueError, match="spacing"):
        discover_lines(pts, tris_of(quads), [pts], 0.0)
    with pytest.raises(ValueError, match="poisson"):
        discover_lines(pts, tris_of(quads), [pts], SPACING, poisson=0.5)


def tube_stage(path) -> None:
    pts, quads, uv = tube()
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Z")
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)
    mesh = UsdGeom.Mesh.Define(stage, "/Tube")
    stage.SetDefaultPrim(mesh.GetPrim())
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    for t, a in ((0, 0.0), (1, 35.0), (2, 70.0)):
        p = pts if a == 0 else bend(pts, np.radians(a))
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)), t)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    SkinWrinklesAPI.Apply(mesh.GetPrim())
    stage.GetRootLayer().Save()


def test_discover_cli_authors_a_curve_that_process_bakes(tmp_path):
    src = tmp_path / "tube.usda"
    tube_stage(src)
    before = src.read_bytes()
    out = tmp_path / "tube_discovered.usda"
    assert main(["-q", "discover", str(src), "-o", str(out), "--min-drive", "0.05",
                 "--spacing", str(SPACING)]) == 0
    assert src.read_bytes() == before  # INPUT is never written
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert list(layer.subLayerPaths) == ["./tube.usda"]
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/Tube")
    curves = SkinWrinkleCurveAPI.GetAll(prim)
    assert [c.GetName() for c in curves] == ["discovered0"]
    c = curves[0]
    uvp = np.asarray(c.GetUvPointsAttr().Get(), np.float64)
    assert 4 <= len(uvp) <= 12
    assert c.GetTypeAttr().Get() == "expressive"
    assert c.GetBandSizeAttr().Get() == pytest.approx(SPACING / 2)
    assert c.GetDepthAttr().Get() == 0.0  # no static furrow unless asked
    full = prim.GetAttribute("skinWrinkles:curve:discovered0:fullDrive").Get()
    assert 0.05 < full < 1.0  # the drive under the curve at the full bend
    # the control points lie on the inner side of the bend, at its axial middle
    ang = (uvp[:, 0] - 0.01) / 0.98 * 2 * np.pi - np.pi
    z = (uvp[:, 1] - 0.01) / 0.98 * 8.0 - 4.0
    assert np.all(np.abs(z) < 0.25) and np.all(np.abs(ang) < np.radians(120))
    assert np.ptp(ang) > np.radians(90)
    s = process_stage(out, tmp_path / "tube_wrinkles.usda", resolution=128)
    h = s.curve_heights[("/Tube", "discovered0")]
    assert h[0].max() == 0.0 and h[2].max() > h[1].max() > 0.0
    # issue 22: fullDrive is the processor's statistic at the frame of the largest
    # drive (the full bend), so that frame has activation 1 (2 %: fitted at 128² here)
    baked = Usd.Stage.Open(str(tmp_path / "tube_wrinkles.usda"))
    raw = baked.GetPrimAtPath("/Tube").GetAttribute(
        "skinWrinkles:curve:discovered0:activationRaw")
    assert raw.Get(0.0) == 0.0 and max(raw.Get(t) for t in (1.0, 2.0)) == \
        pytest.approx(1.0, abs=0.02)


def test_discover_json(tmp_path, capsys):
    import json

    from jsonschema_lite import check

    from usdskin_wrinkles.cli.output import BASE_SCHEMA, SCHEMAS

    src = tmp_path / "tube.usda"
    tube_stage(src)
    rc = main(["--json", "-q", "discover", str(src), "-o", str(tmp_path / "d.usda"),
               "--spacing", str(SPACING)])
    doc = json.loads(capsys.readouterr().out)
    check(doc, BASE_SCHEMA)
    check(doc, SCHEMAS["discover"])
    assert rc == 0 and doc["ok"] and doc["command"] == "discover"
    assert [c["curve"] for c in doc["curves"]] == ["discovered0"]
    assert doc["curves"][0]["mesh"] == "/Tube" and doc["curves"][0]["pose"] == "frames"
    assert doc["curves"][0]["full_drive"] > 0.05
    assert doc["no_line"] == []
    assert all(d["count"] > 0 and d["reason"] for d in doc["dropped"])


def test_a_limit_reports_what_it_drops(tmp_path, capsys):
    import json

    src = tmp_path / "tube.usda"
    tube_stage(src)
    rc = main(["--json", "-q", "discover", str(src), "-o", str(tmp_path / "d.usda"),
               "--spacing", "0.3", "--max-curves", "1"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(doc["curves"]) >= 1
    limit = [d for d in doc["dropped"] if "limit of 1" in d["reason"]]
    assert len(limit) == 1 and limit[0]["count"] >= 1  # several rings at 3 mm, one kept


def test_compression_but_no_line_says_so(tmp_path, caplog):
    """Every line needs a drive of 0.99: none; one warning names the largest drive and
    where it is (on the inner side of the bend, x > 0, at z = 0)."""
    import logging
    import re

    from usdskin_wrinkles.pipeline.discover import discover_stage

    src = tmp_path / "tube.usda"
    tube_stage(src)
    with caplog.at_level(logging.WARNING, logger="usdskin_wrinkles.pipeline.discover"):
        s = discover_stage(src, tmp_path / "d.usda", min_drive=0.99, spacing=SPACING)
    assert s.lines["/Tube"] == []
    (mesh, pose, msg), = s.no_line
    assert mesh == "/Tube" and pose == "frames"
    m = re.search(r"largest drive ([0-9.e-]+) at \(([-0-9.e]+), ([-0-9.e]+), ([-0-9.e]+)\)",
                  msg)
    assert m, msg
    drive, x, _y, z = (float(g) for g in m.groups())
    assert 0.05 < drive < 0.99 and x > 0.5 and abs(z) < 0.5
    assert sum("no wrinkle line" in r.getMessage() for r in caplog.records) == 1


def test_static_depth_needs_a_value(tmp_path, capsys):
    src = tmp_path / "tube.usda"
    tube_stage(src)
    out = tmp_path / "d.usda"
    assert main(["discover", str(src), "-o", str(out), "--static-depth"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--static-depth" in err[0] and not out.exists()
    assert main(["discover", str(src), "-o", str(out), "--static-depth", "-1"]) != 0
    assert "--static-depth" in capsys.readouterr().err and not out.exists()
    assert main(["-q", "discover", str(src), "-o", str(out), "--spacing", str(SPACING),
                 "--static-depth", "0.01"]) == 0
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/Tube")
    assert [c.GetDepthAttr().Get() for c in SkinWrinkleCurveAPI.GetAll(prim)] == \
        [pytest.approx(0.01)]


def test_discover_cli_errors(tmp_path, capsys):
    src = tmp_path / "tube.usda"
    tube_stage(src)
    assert main(["discover", str(src), "-o", str(tmp_path / "o.usda"),
                 "--min-drive", "2"]) != 0
    assert "--min-drive: 2.0 is outside (0, 1)" in capsys.readouterr().err
    assert main(["discover", str(src), "-o", str(tmp_path / "o.usda"), "--prim", "/Nope"]) != 0
    assert "/Nope" in capsys.readouterr().err
    assert main(["discover", str(src), "-o", str(src)]) != 0


def test_a_line_across_a_uv_seam_is_one_line_and_two_curves(tmp_path):
    """With the UV seam on the compressed side (angle 0), the tracer (in 3D) still finds
    one line; it is authored as one curve per UV island piece."""
    from usdskin_wrinkles.pipeline.discover import discover_stage

    pts, quads, uv = tube()
    # rotate the tube by 180° about z: the seam (angle π) moves to the inner side
    rot = pts * [-1.0, -1.0, 1.0]
    stage = Usd.Stage.CreateNew(str(tmp_path / "seam.usda"))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(1)
    mesh = UsdGeom.Mesh.Define(stage, "/Tube")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(rot.astype(np.float32)))
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(rot.astype(np.float32)), 0)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(bend(rot).astype(np.float32)), 1)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    SkinWrinklesAPI.Apply(mesh.GetPrim())
    stage.GetRootLayer().Save()
    s = discover_stage(tmp_path / "seam.usda", tmp_path / "out.usda", spacing=SPACING)
    assert len(s.lines["/Tube"]) == 1
    check_ring(s.lines["/Tube"][0].points, s.lines["/Tube"][0].tangents())
    names = sorted(n for n, _, _ in s.curves["/Tube"])
    assert names == ["discovered0_0", "discovered0_1"]
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    prim = out.GetPrimAtPath("/Tube")
    s_ranges = [np.asarray(SkinWrinkleCurveAPI(prim, n).GetUvPointsAttr().Get())[:, 0]
                for n in names]
    # one piece at each end of the UV strip (the two sides of the seam)
    assert sorted(round(float(r.mean())) for r in s_ranges) == [0, 1]
