"""The bone attachment ``simulate`` needs: ``apply --muscle`` derives one (or
``--attachment`` names it), and ``validate`` reports every attachment ``simulate``
would refuse (issue 23, item 8)."""

from __future__ import annotations

import numpy as np
import pytest

import usdskin_wrinkles.usd  # noqa: F401  (registers the schema plugin first)
from usdskin_wrinkles.cli import main
from usdskin_wrinkles.usd.attachment import ATTACHMENT, LOOSE

NX, NY, W, H = 11, 7, 4.0, 3.0
PRIM = "/Root/Skin"


def _grid_stage(path, attachment=None, interpolation="vertex"):
    """A flat NX x NY quad grid with UVs and SkinWrinklesAPI, no muscle."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("upAxis", "Y")
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(4)
    UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Root"))
    xx, yy = np.meshgrid(np.linspace(0, W, NX), np.linspace(0, H, NY))
    pts = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(NY - 1), np.arange(NX - 1), indexing="ij")
    v0 = (i * NX + j).ravel()
    quads = np.stack([v0, v0 + 1, v0 + NX + 1, v0 + NX], 1)
    mesh = UsdGeom.Mesh.Define(stage, PRIM)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateSubdivisionSchemeAttr("none")
    pv = UsdGeom.PrimvarsAPI(mesh)
    uv = np.stack([xx.ravel() / W, yy.ravel() / H], 1)
    pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    if attachment is not None:
        pv.CreatePrimvar("skinWrinkles:attachment", Sdf.ValueTypeNames.FloatArray,
                         interpolation).Set(Vt.FloatArray([float(a) for a in attachment]))
    from usdskin_wrinkles.usd.schema import SkinWrinklesAPI

    SkinWrinklesAPI.Apply(mesh.GetPrim()).CreateResolutionAttr(32)
    stage.GetRootLayer().Save()
    return path, pts


MUSCLE = ["--muscle", "frontalis", "--path", f"{W / 2},{H - 0.3},0;{W / 2},0.3,0",
          "--set", "muscle:frontalis:radius=0.8", "--set", "muscle:frontalis:contraction@0=0",
          "--set", "muscle:frontalis:contraction@4=1"]


def _attachment(path):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))  # keep the stage alive while its prim is used
    pv = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(PRIM)).GetPrimvar("skinWrinkles:attachment")
    return pv.GetInterpolation(), np.asarray(pv.Get(), float)


def test_apply_muscle_derives_the_border_attachment_and_simulate_runs(tmp_path, capsys):
    src, pts = _grid_stage(tmp_path / "in.usda")
    shot = tmp_path / "shot.usda"
    assert main(["apply", str(src), PRIM, *MUSCLE, "-o", str(shot)]) == 0
    assert ATTACHMENT in capsys.readouterr().out
    interp, att = _attachment(shot)
    # the border of a grid is its outer ring of vertices: rows 0 and NY-1, columns 0, NX-1
    row, col = np.divmod(np.arange(NX * NY), NX)
    ring = (row == 0) | (row == NY - 1) | (col == 0) | (col == NX - 1)
    assert interp == "vertex" and att.shape == (NX * NY,)
    assert np.all(att[ring] == 1.0) and np.allclose(att[~ring], LOOSE)
    # validate is clean, and simulate accepts the setup: the contracted frame moves the
    # loose inside more than the held border
    assert main(["validate", str(shot), "--ours-only"]) == 0
    out = tmp_path / "sim.usdc"
    assert main(["-q", "simulate", str(shot), "-o", str(out), "--frames", "0:4:4"]) == 0
    from pxr import Usd

    sim = Usd.Stage.Open(str(out))
    moved = np.asarray(sim.GetPrimAtPath(PRIM).GetAttribute("points").Get(4), float)
    disp = np.linalg.norm(moved - pts, axis=1)
    assert disp[~ring].max() > 10 * disp[ring].max() > 0


def test_apply_attachment_weight_is_constant(tmp_path):
    src, _ = _grid_stage(tmp_path / "in.usda")
    shot = tmp_path / "shot.usda"
    assert main(["-q", "apply", str(src), PRIM, *MUSCLE, "--attachment", "0.25",
                 "-o", str(shot)]) == 0
    interp, att = _attachment(shot)
    assert interp == "constant" and att.tolist() == [0.25]


def test_apply_keeps_an_existing_attachment(tmp_path):
    weights = np.linspace(0.1, 1.0, NX * NY)
    src, _ = _grid_stage(tmp_path / "in.usda", attachment=weights)
    shot = tmp_path / "shot.usda"
    assert main(["-q", "apply", str(src), PRIM, *MUSCLE, "-o", str(shot)]) == 0
    assert np.allclose(_attachment(shot)[1], weights)


@pytest.mark.parametrize("spec", ["0", "1.5", "nan", "soft"])
def test_bad_attachment_is_one_line_and_writes_nothing(tmp_path, capsys, spec):
    src, _ = _grid_stage(tmp_path / "in.usda")
    before = src.read_bytes()
    shot = tmp_path / "shot.usda"
    assert main(["apply", str(src), PRIM, *MUSCLE, "--attachment", spec, "-o", str(shot)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and PRIM in err[0] and ATTACHMENT in err[0] and spec in err[0]
    assert not shot.exists() and src.read_bytes() == before


N = NX * NY
BAD = {  # attachment values, interpolation -> what validate must call an error
    "zeros": (np.zeros(N), "vertex", "error"),
    "count": (np.ones(N - 1), "vertex", "error"),
    "range": (np.full(N, 1.5), "vertex", "error"),
    "interpolation": (np.ones(4), "uniform", "error"),
    "missing": (None, "vertex", "warning"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_validate_reports_every_attachment_simulate_refuses(tmp_path, capsys, case):
    values, interp, severity = BAD[case]
    src, _ = _grid_stage(tmp_path / "in.usda", attachment=values, interpolation=interp)
    from pxr import Usd

    from usdskin_wrinkles.usd.schema import SkinMuscleAPI
    from usdskin_wrinkles.usd.validation import validate_stage

    stage = Usd.Stage.Open(str(src))  # a muscle authored without apply's default
    muscle = SkinMuscleAPI.Apply(stage.GetPrimAtPath(PRIM), "frontalis")
    muscle.CreatePathAttr([(W / 2, H - 0.3, 0), (W / 2, 0.3, 0)])
    muscle.CreateContractionAttr().Set(1.0, 4)
    stage.GetRootLayer().Save()
    issues = [i for i in validate_stage(stage, standard=False)
              if i.property == ATTACHMENT or i.message.startswith(ATTACHMENT + ":")]
    assert [(i.prim, i.severity) for i in issues] == [(PRIM, severity)], issues
    # simulate refuses the same mesh, naming the same attribute
    rc = main(["simulate", str(src), "-o", str(tmp_path / "sim.usdc"), "--frames", "0:4:4"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and PRIM in err[-1] and ATTACHMENT in err[-1], err
    assert not (tmp_path / "sim.usdc").exists()
