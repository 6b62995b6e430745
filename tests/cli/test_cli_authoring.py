"""``usdskin-wrinkles apply / inspect / validate``: the round trip, the output layer
contract, and every bad input (one error line, non-zero exit, nothing written)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pxr import Sdf, Usd, UsdGeom

from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.usd.authoring import apply, parse_tuples, parse_value, resolve_property
from usdskin_wrinkles.usd.schema import SkinMuscleAPI, SkinWrinkleCurveAPI, SkinWrinklesAPI

FACE_USDA = """#usda 1.0
(
    defaultPrim = "Face"
    endTimeCode = 48
    framesPerSecond = 30
    metersPerUnit = 0.01
    startTimeCode = 1
    timeCodesPerSecond = 30
    upAxis = "Y"
)

def Mesh "Face"
{
    float3[] extent = [(0, 0, 0), (2, 1, 0)]
    int[] faceVertexCounts = [4, 4]
    int[] faceVertexIndices = [0, 1, 2, 3, 1, 4, 5, 2]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (0.5, 0), (0.5, 1), (0, 1), (1, 0), (1, 1)] (
        interpolation = "vertex"
    )

    def Xform "Rig"
    {
    }
}
"""

BROW_UV = "0.2,0.8;0.5,0.85;0.8,0.8"


@pytest.fixture()
def scene(tmp_path):
    """A folder with face.usda; returns (folder, input path)."""
    folder = tmp_path / "scene"
    folder.mkdir()
    face = folder / "face.usda"
    face.write_text(FACE_USDA)
    return folder, face


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# --------------------------------------------------------------------------- #
# round trip                                                                    #
# --------------------------------------------------------------------------- #


def test_round_trip_apply_inspect_validate(scene, capsys):
    folder, face = scene
    before = face.read_bytes()
    out = folder / "shots" / "face_wrinkles.usda"
    out.parent.mkdir()
    rc, stdout, err = _run(
        capsys, "apply", face, "/Face", "--set", "micro:levels=3",
        "--set", "skinWrinkles:micro:alpha=0.25", "--curve", "brow", "--uv-points", BROW_UV,
        "--set", "bandSize=0.4", "--muscle", "frontalis", "--path", "0,0.5,0;2,0.5,0",
        "--set", "muscle:frontalis:contraction@10=0.8", "-o", out)
    assert rc == 0, err
    assert face.read_bytes() == before  # the input is never written
    assert "applied SkinWrinkleCurveAPI:brow" in stdout

    layer = Sdf.Layer.FindOrOpen(str(out))
    assert list(layer.subLayerPaths) == ["../face.usda"]
    assert layer.defaultPrim == "Face"
    assert layer.timeCodesPerSecond == 30 and layer.framesPerSecond == 30
    assert layer.startTimeCode == 1 and layer.endTimeCode == 48
    assert layer.pseudoRoot.GetInfo("upAxis") == "Y"
    assert layer.pseudoRoot.GetInfo("metersPerUnit") == 0.01
    # every opinion is in the new layer, none of the input's content is copied
    assert layer.GetPrimAtPath("/Face").specifier == Sdf.SpecifierOver
    assert not layer.GetPrimAtPath("/Face").attributes.get("points")

    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/Face")
    assert list(prim.GetAppliedSchemas()) == [
        "SkinWrinklesAPI", "SkinWrinkleCurveAPI:brow", "SkinMuscleAPI:frontalis"]
    api = SkinWrinklesAPI(prim)
    assert api.GetMicroLevelsAttr().Get() == 3
    assert api.GetMicroAlphaAttr().Get() == 0.25
    brow = SkinWrinkleCurveAPI(prim, "brow")
    assert brow.GetBandSizeAttr().Get() == pytest.approx(0.4)
    assert [tuple(p) for p in brow.GetUvPointsAttr().Get()] == [
        pytest.approx((0.2, 0.8)), pytest.approx((0.5, 0.85)), pytest.approx((0.8, 0.8))]
    muscle = SkinMuscleAPI(prim, "frontalis")
    assert muscle.GetContractionAttr().GetTimeSamples() == [10.0]
    assert muscle.GetContractionAttr().Get(10) == pytest.approx(0.8)
    assert len(muscle.GetPathAttr().Get()) == 2

    rc, stdout, _ = _run(capsys, "inspect", out)
    assert rc == 0
    lines = stdout.splitlines()
    assert lines[0] == "/Face (Mesh)"
    assert any(ln.split()[:2] == ["micro:levels", "3"] and "authored in face_wrinkles.usda"
               in ln for ln in lines)
    # issue 13: an unauthored length shows its unit-resolved physical default and source
    assert any(ln.split()[:2] == ["micro:cellSize", "0.05"]
               and "(default: 0.5 mm at metersPerUnit 0.01;" in ln for ln in lines)
    assert any(ln.split()[:2] == ["micro:exponent", "1"] and "(fallback)" in ln
               for ln in lines)  # a unitless property keeps the schema fallback
    assert "  SkinWrinkleCurveAPI:brow" in lines and "  SkinMuscleAPI:frontalis" in lines
    assert any("contraction" in ln and "1 time sample" in ln for ln in lines)

    rc, stdout, _ = _run(capsys, "validate", out)
    assert rc == 0
    assert stdout == ""


@pytest.mark.subprocess
@pytest.mark.slow
def test_console_script_round_trip(scene, tmp_path):
    folder, face = scene
    exe = Path(sys.executable).with_name("usdskin-wrinkles")
    if not exe.exists():
        pytest.skip("console script not installed (pip install -e .)")
    out = folder / "w.usda"
    apply_proc = subprocess.run(
        [str(exe), "apply", str(face), "/Face", "--curve", "brow", "--uv-points", BROW_UV,
         "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert apply_proc.returncode == 0, apply_proc.stderr
    validate_proc = subprocess.run([str(exe), "validate", str(out)], capture_output=True,
                                   text=True, timeout=120)
    assert validate_proc.returncode == 0, validate_proc.stdout + validate_proc.stderr
    bad = subprocess.run([str(exe), "apply", str(face), "/Face/Rig", "-o", str(folder / "x.usda")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0
    assert len(bad.stderr.strip().splitlines()) == 1
    assert not (folder / "x.usda").exists()


def test_apply_without_output_or_in_place_refuses_and_leaves_the_stage(scene, capsys):
    folder, face = scene
    before = face.read_bytes()
    rc, out, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=5")
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "-o OUT" in lines[0] and "--in-place" in lines[0], err
    assert str(face) in lines[0]
    assert face.read_bytes() == before
    assert sorted(p.name for p in folder.iterdir()) == ["face.usda"]
    # the Python function refuses the same way
    with pytest.raises(WrinkleError, match="--in-place"):
        apply(face, "/Face", sets=["micro:levels=5"])
    assert face.read_bytes() == before


def test_apply_refuses_output_and_in_place_together(scene, capsys):
    folder, face = scene
    before = face.read_bytes()
    rc, _, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=5", "--in-place",
                      "-o", folder / "o.usda")
    assert rc == 2 and "not allowed with" in err
    assert face.read_bytes() == before and not (folder / "o.usda").exists()


def test_in_place_apply(scene, capsys):
    folder, face = scene
    rc, _, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=5", "--in-place")
    assert rc == 0, err
    stage = Usd.Stage.Open(str(face))
    assert SkinWrinklesAPI(stage.GetPrimAtPath("/Face")).GetMicroLevelsAttr().Get() == 5
    assert sorted(p.name for p in folder.iterdir()) == ["face.usda"]  # no temp files left


def test_existing_output_that_sublayers_the_input_is_updated(scene, capsys):
    folder, face = scene
    out = folder / "w.usdc"
    assert _run(capsys, "apply", face, "/Face", "--set", "micro:levels=4", "-o", out)[0] == 0
    assert _run(capsys, "apply", face, "/Face", "--curve", "brow", "--uv-points", BROW_UV,
                "-o", out)[0] == 0
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/Face")
    assert SkinWrinklesAPI(prim).GetMicroLevelsAttr().Get() == 4
    assert SkinWrinkleCurveAPI(prim, "brow").GetUvPointsAttr().HasAuthoredValue()
    assert Sdf.Layer.FindOrOpen(str(out)).GetFileFormat().formatId == "usdc"


def test_switching_points_blocks_the_other_array(scene, capsys):
    folder, face = scene
    out = folder / "w.usda"
    assert _run(capsys, "apply", face, "/Face", "--curve", "brow", "--uv-points", BROW_UV,
                "-o", out)[0] == 0
    rc, stdout, err = _run(capsys, "apply", face, "/Face", "--curve", "brow", "--points",
                           "0,0,0;1,1,0;2,1,0", "-o", out)
    assert rc == 0, err
    assert "blocked /Face.skinWrinkles:curve:brow:uvPoints" in stdout
    stage = Usd.Stage.Open(str(out))
    curve = SkinWrinkleCurveAPI(stage.GetPrimAtPath("/Face"), "brow")
    assert not curve.GetUvPointsAttr().HasAuthoredValue()
    assert len(curve.GetPointsAttr().Get()) == 3


def test_named_instance_set_and_relationship(scene, capsys):
    folder, face = scene
    out = folder / "w.usda"
    rc, _, err = _run(capsys, "apply", face, "/Face",
                      "--set", "curve:crow:uvPoints=0.1,0.1;0.2,0.2",
                      "--set", "skinWrinkles:curve:crow:type=static",
                      "--set", "material=/Looks/Skin", "-o", out)
    assert rc == 0, err
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/Face")
    assert SkinWrinkleCurveAPI(prim, "crow").GetTypeAttr().Get() == "static"
    assert list(SkinWrinklesAPI(prim).GetMaterialRel().GetTargets()) == [Sdf.Path("/Looks/Skin")]


def test_python_apply_returns_what_it_did(scene):
    folder, face = scene
    result = apply(face, "/Face", sets=["micro:seed=7"], output=folder / "w.usda")
    assert result.layer == str(folder / "w.usda")
    assert result.applied == ["SkinWrinklesAPI"]
    assert result.authored == ["skinWrinkles:micro:seed"]
    assert not result.in_place


def test_output_file_gets_normal_permissions(scene, capsys):
    folder, face = scene
    out = folder / "w.usda"
    assert _run(capsys, "apply", face, "/Face", "-o", out)[0] == 0
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_apply_help_documents_the_names(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["apply", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "curve:brow:bandSize" in text and "NAME@TIME=VALUE" in text


# --------------------------------------------------------------------------- #
# bad input: one line, non-zero, nothing written                                #
# --------------------------------------------------------------------------- #


BAD = [
    ("missing_stage", lambda f: ["apply", f / "nope.usda", "/Face", "-o", f / "o.usda"],
     "does not exist"),
    ("not_a_mesh", lambda f: ["apply", f / "face.usda", "/Face/Rig", "-o", f / "o.usda"],
     "not a Mesh"),
    ("no_such_prim", lambda f: ["apply", f / "face.usda", "/Body", "-o", f / "o.usda"],
     "no such prim"),
    ("relative_prim_path", lambda f: ["apply", f / "face.usda", "Face", "-o", f / "o.usda"],
     "not an absolute prim path"),
    ("curve_name_not_identifier",
     lambda f: ["apply", f / "face.usda", "/Face", "--curve", "brow-furrow", "--uv-points",
                BROW_UV, "-o", f / "o.usda"], "not a valid identifier"),
    ("curve_name_collides",
     lambda f: ["apply", f / "face.usda", "/Face", "--curve", "bandSize", "--uv-points",
                BROW_UV, "-o", f / "o.usda"], "collides"),
    ("muscle_name_collides",
     lambda f: ["apply", f / "face.usda", "/Face", "--muscle", "radius", "--path",
                "0,0,0;1,0,0", "-o", f / "o.usda"], "collides"),
    ("named_instance_collides",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "curve:points:bandSize=1",
                "-o", f / "o.usda"], "collides"),
    ("unknown_property",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "micro:levelz=3", "-o",
                f / "o.usda"], "did you mean 'micro:levels'"),
    ("int_gets_float",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "micro:levels=2.5", "-o",
                f / "o.usda"], "not an integer"),
    ("float_gets_word",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "micro:alpha=high", "-o",
                f / "o.usda"], "not a number"),
    ("token_not_allowed",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "projection=spherical", "-o",
                f / "o.usda"], "not one of uv, planar, cylindrical"),
    ("array_wrong_arity",
     lambda f: ["apply", f / "face.usda", "/Face", "--curve", "brow", "--uv-points",
                "0.1;0.2,0.3", "-o", f / "o.usda"], "expected 2"),
    ("curve_prop_without_curve",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "bandSize=1", "-o", f / "o.usda"],
     "--curve NAME"),
    ("uniform_with_time",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "micro:levels@5=2", "-o",
                f / "o.usda"], "uniform"),
    ("invalid_result_levels",
     lambda f: ["apply", f / "face.usda", "/Face", "--set", "micro:levels=9", "-o",
                f / "o.usda"], "/Face.skinWrinkles:micro:levels: 9 is outside [1, 6]"),
    ("invalid_result_contraction",
     lambda f: ["apply", f / "face.usda", "/Face", "--muscle", "jaw", "--path", "0,0,0;1,0,0",
                "--set", "muscle:jaw:contraction@3=1.5", "-o", f / "o.usda"], "time 3"),
    ("new_curve_without_points",
     lambda f: ["apply", f / "face.usda", "/Face", "--curve", "brow", "-o", f / "o.usda"],
     "no control points"),
    ("output_is_input", lambda f: ["apply", f / "face.usda", "/Face", "-o", f / "face.usda"],
     "input stage itself"),
    ("output_is_input_relative",
     lambda f: ["apply", f / "face.usda", "/Face", "-o", f / "sub" / ".." / "face.usda"],
     "input stage itself"),
    ("output_folder_missing",
     lambda f: ["apply", f / "face.usda", "/Face", "-o", f / "nowhere" / "o.usda"],
     "does not exist"),
    ("output_not_a_layer",
     lambda f: ["apply", f / "face.usda", "/Face", "-o", f / "o.txt"], ".usda, .usdc or .usd"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_input(scene, capsys, case):
    _, argv, expected = case
    folder, _ = scene
    (folder / "sub").mkdir()
    before = _snapshot(folder)
    rc, stdout, err = _run(capsys, *argv(folder))
    assert rc != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("usdskin-wrinkles: error: ")
    assert expected in lines[0]
    assert _snapshot(folder) == before


def test_bad_input_in_place_leaves_the_file_and_memory_untouched(scene, capsys):
    folder, face = scene
    before = face.read_bytes()
    rc, _, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=3",
                      "--set", "micro:exponent=0", "--in-place")
    assert rc == 1 and "micro:exponent" in err
    assert face.read_bytes() == before
    # the failed edit does not linger in USD's layer registry either
    stage = Usd.Stage.Open(str(face))
    assert not stage.GetPrimAtPath("/Face").HasAPI("SkinWrinklesAPI")


def test_output_symlink_to_input_is_refused(scene, capsys):
    folder, face = scene
    link = folder / "alias.usda"
    link.symlink_to(face)
    before = _snapshot(folder)
    rc, _, err = _run(capsys, "apply", face, "/Face", "-o", link)
    assert rc == 1 and "input stage itself" in err
    assert _snapshot(folder) == before


def test_output_that_is_a_sublayer_of_the_input_is_refused(scene, capsys):
    folder, face = scene
    (folder / "base.usda").write_text('#usda 1.0\n')
    top = folder / "top.usda"
    top.write_text('#usda 1.0\n(\n    subLayers = [@./face.usda@, @./base.usda@]\n)\n')
    rc, _, err = _run(capsys, "apply", top, "/Face", "-o", folder / "base.usda")
    assert rc == 1 and "layer of the input stage" in err
    assert (folder / "base.usda").read_text() == "#usda 1.0\n"


def test_existing_unrelated_output_is_refused(scene, capsys):
    folder, face = scene
    other = folder / "other.usda"
    other.write_text('#usda 1.0\ndef Xform "X"\n{\n}\n')
    before = other.read_bytes()
    rc, _, err = _run(capsys, "apply", face, "/Face", "-o", other)
    assert rc == 1 and "does not sublayer" in err
    assert other.read_bytes() == before


def _refused_output(capsys, face, folder, out, words):
    before = _snapshot(folder)
    rc, _, err = _run(capsys, "apply", face, "/Face", "-o", out)
    assert rc == 1
    assert len(err.strip().splitlines()) == 1, err
    assert str(out.parent) in err
    assert any(w in err for w in words), err
    assert not out.exists()
    assert _snapshot(folder) == before  # the input is untouched


def test_read_only_output_location(scene, tmp_path, capsys):
    """Real permission bits (root ignores them: see the next test for root)."""
    folder, face = scene
    if os.geteuid() == 0:
        pytest.skip("root ignores permission bits; test_unwritable_output_location "
                    "covers root")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _refused_output(capsys, face, folder, ro / "o.usda", ("not writable", "cannot write"))
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("case", ["under_a_file", "pseudo_fs", "access_denied"])
def test_unwritable_output_location(scene, tmp_path, capsys, monkeypatch, case):
    """Output locations that refuse a new file whoever runs the test (root too)."""
    folder, face = scene
    if case == "under_a_file":  # ENOTDIR
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
        out, words = plain / "o.usda", ("not a folder",)
    elif case == "pseudo_fs":  # os.access says yes as root, the create still fails
        if not Path("/proc").is_dir():
            pytest.skip("no /proc on this system")
        out, words = Path("/proc") / "usdskin_wrinkles_o.usda", ("cannot write",)
    else:  # a read-only folder as the permission check sees it
        ro = tmp_path / "ro"
        ro.mkdir()
        real_access = os.access

        def access(path, mode, *a, **kw):
            if os.path.realpath(path) == str(ro.resolve()) and mode & os.W_OK:
                return False
            return real_access(path, mode, *a, **kw)

        monkeypatch.setattr(os, "access", access)
        out, words = ro / "o.usda", ("not writable",)
    _refused_output(capsys, face, folder, out, words)


def test_read_only_input_in_place(scene, capsys):
    folder, face = scene
    if os.geteuid() == 0:
        pytest.skip("root ignores file permissions; the next test covers root")
    face.chmod(0o444)
    rc, _, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=3",
                      "--in-place")
    assert rc == 1 and "read-only" in err


def test_read_only_input_in_place_any_user(scene, capsys, monkeypatch):
    """As root too: the permission check refuses, and so does a failing write."""
    import tempfile

    folder, face = scene
    before = face.read_bytes()
    real_access = os.access

    def access(path, mode, *a, **kw):
        if os.path.realpath(path) == str(face.resolve()) and mode & os.W_OK:
            return False
        return real_access(path, mode, *a, **kw)

    with monkeypatch.context() as m:
        m.setattr(os, "access", access)
        rc, _, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=3",
                          "--in-place")
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "read-only" in err
    assert face.read_bytes() == before

    def no_temp(*a, **kw):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", no_temp)
    rc, _, err = _run(capsys, "apply", face, "/Face", "--set", "micro:levels=3",
                      "--in-place")
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert "cannot write" in err and "Permission denied" in err
    assert face.read_bytes() == before


def test_unreadable_stage(scene, capsys):
    folder, _ = scene
    broken = folder / "broken.usda"
    broken.write_text("#usda 1.0\ndef Mesh \"Face\" {{{\n")
    rc, _, err = _run(capsys, "apply", broken, "/Face", "-o", folder / "o.usda")
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "cannot open" in err
    assert not (folder / "o.usda").exists()


# --------------------------------------------------------------------------- #
# validate / inspect commands                                                   #
# --------------------------------------------------------------------------- #


def test_validate_exit_status_and_lines(scene, capsys):
    folder, face = scene
    text = FACE_USDA.replace('def Mesh "Face"\n{',
                             'def Mesh "Face" (\n    prepend apiSchemas = ["SkinWrinklesAPI", '
                             '"SkinWrinkleCurveAPI:brow"]\n)\n{\n'
                             '    uniform int skinWrinkles:micro:levels = 0\n'
                             '    uniform float skinWrinkles:curve:brow:bandSize = -1\n'
                             '    texCoord2f[] skinWrinkles:curve:brow:uvPoints = '
                             '[(0.1, 0.1), (0.2, 0.2)]')
    bad = folder / "bad.usda"
    bad.write_text(text)
    rc, stdout, _ = _run(capsys, "validate", bad)
    assert rc == 1
    lines = stdout.splitlines()
    assert lines == [
        "error: /Face.skinWrinkles:curve:brow:bandSize: -1 is outside (0, inf)",
        "error: /Face.skinWrinkles:micro:levels: 0 is outside [1, 6]",
    ]


def test_validate_warnings_exit_zero(scene, capsys):
    folder, face = scene
    applied = 'def Mesh "Face" (\n    prepend apiSchemas = ["SkinWrinklesAPI"]\n)\n{'
    text = FACE_USDA.replace("texCoord2f[] primvars:st", "float2[] primvars:st").replace(
        'def Mesh "Face"\n{', applied)
    warn = folder / "warn.usda"
    warn.write_text(text)
    rc, stdout, _ = _run(capsys, "validate", warn)
    assert rc == 0
    assert stdout.startswith("warning: /Face.primvars:st: is float2[]")


def test_validate_and_inspect_missing_file(scene, capsys):
    folder, _ = scene
    for command in ("validate", "inspect"):
        rc, _, err = _run(capsys, command, folder / "nope.usda")
        assert rc == 1 and "does not exist" in err and len(err.strip().splitlines()) == 1


def test_inspect_without_wrinkles(scene, capsys):
    _, face = scene
    rc, stdout, _ = _run(capsys, "inspect", face)
    assert rc == 0 and stdout.strip() == "no wrinkle-enabled meshes"


# --------------------------------------------------------------------------- #
# parsing                                                                       #
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("text,type_name,expected", [
    ("3", "int", 3),
    ("-2", "int", -2),
    ("0.25", "float", 0.25),
    ("1e-3", "double", 0.001),
    ("true", "bool", True),
    ("off", "bool", False),
    ("hello world", "string", "hello world"),
    ("1,2,3", "point3f", (1.0, 2.0, 3.0)),
    ("0,0;1,0.5", "texCoord2f[]", [(0.0, 0.0), (1.0, 0.5)]),
    (" (0,0,0) ; (1,2,3) ", "point3f[]", [(0.0, 0.0, 0.0), (1.0, 2.0, 3.0)]),
    ("1,2;3", "float[]", [1.0, 2.0, 3.0]),
    ("", "float[]", []),
])
def test_parse_value(text, type_name, expected):
    assert parse_value(text, Sdf.ValueTypeNames.Find(type_name)) == expected


def test_parse_value_asset_and_tokens():
    assert parse_value("tex/h.<UDIM>.exr", Sdf.ValueTypeNames.Asset).path == "tex/h.<UDIM>.exr"
    assert parse_value("box", Sdf.ValueTypeNames.Token, ("cosine", "box")) == "box"
    with pytest.raises(ValueError, match="not one of"):
        parse_value("round", Sdf.ValueTypeNames.Token, ("cosine", "box"))


@pytest.mark.parametrize("text,type_name", [
    ("2.5", "int"), ("x", "float"), ("inf", "float"), ("maybe", "bool"),
    ("1,2", "point3f"), ("1,2,3;4,5", "point3f[]"), ("a,b", "texCoord2f[]"),
])
def test_parse_value_rejects(text, type_name):
    with pytest.raises(ValueError):
        parse_value(text, Sdf.ValueTypeNames.Find(type_name))


def test_parse_tuples_names_the_item():
    with pytest.raises(ValueError, match="item 2"):
        parse_tuples("0,0;1", 2)


def test_resolve_property_rules():
    cls, inst, info = resolve_property("skinWrinkles:micro:levels")
    assert (cls, inst, info.base) == (SkinWrinklesAPI, "", "micro:levels")
    cls, inst, info = resolve_property("bandSize", curve="brow")
    assert (cls, inst, info.base) == (SkinWrinkleCurveAPI, "brow", "bandSize")
    cls, inst, info = resolve_property("radius", curve="brow", muscle="jaw")
    assert (cls, inst, info.base) == (SkinMuscleAPI, "jaw", "radius")
    cls, inst, info = resolve_property("curve:crow:depth", curve="brow")
    assert (cls, inst, info.base) == (SkinWrinkleCurveAPI, "crow", "depth")
    with pytest.raises(ValueError, match="unknown property"):
        resolve_property("curve:crow:nope")
    with pytest.raises(ValueError, match="--muscle"):
        resolve_property("radius")


def test_apply_refuses_non_mesh_in_python(scene):
    folder, face = scene
    with pytest.raises(WrinkleError, match="/Face/Rig"):
        apply(face, "/Face/Rig", output=folder / "o.usda")
    assert not (folder / "o.usda").exists()


def test_author_outputs_compose_over_input_after_move(scene, tmp_path, capsys):
    """The sublayer path is relative: moving the folder keeps the composition."""
    folder, face = scene
    out = folder / "w.usda"
    assert _run(capsys, "apply", face, "/Face", "--set", "micro:levels=6", "-o", out)[0] == 0
    moved = tmp_path / "moved"
    shutil.copytree(folder, moved)
    stage = Usd.Stage.Open(str(moved / "w.usda"))
    prim = stage.GetPrimAtPath("/Face")
    assert prim.IsA(UsdGeom.Mesh)
    assert SkinWrinklesAPI(prim).GetMicroLevelsAttr().Get() == 6
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01


def test_docs_scripted_authoring_example_runs(scene, repo_root, monkeypatch, capsys):
    """The Python example of docs/cli.md, run as written next to face.usda."""
    folder, _ = scene
    text = (repo_root / "docs" / "cli.md").read_text(encoding="utf-8")
    section = text.split("## Scripted authoring", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(folder)
    exec(compile(code, "docs/cli.md", "exec"), {"__name__": "__docs__"})
    assert "'SkinWrinkleCurveAPI:brow'" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(folder / "face_wrinkles.usda"))
    prim = stage.GetPrimAtPath("/Face")
    assert SkinWrinklesAPI(prim).GetMicroLevelsAttr().Get() == 3
    assert SkinMuscleAPI(prim, "frontalis").GetContractionAttr().GetTimeSamples() == [1.0, 24.0]
    assert (folder / "face.usda").read_text() == FACE_USDA
    rc = main(["validate", str(folder / "face_wrinkles.usda")])
    assert rc == 0


def test_instance_proxy_is_refused(scene, capsys):
    folder, _ = scene
    (folder / "char.usda").write_text(
        '#usda 1.0\ndef Xform "Char"\n{\n    def "Head" (\n        references = '
        '@./face.usda@</Face>\n    )\n    {\n    }\n}\n')
    crowd = folder / "crowd.usda"
    crowd.write_text('#usda 1.0\ndef Xform "A" (\n    instanceable = true\n    references = '
                     '@./char.usda@</Char>\n)\n{\n}\n')
    stage = Usd.Stage.Open(str(crowd))
    assert stage.GetPrimAtPath("/A/Head").IsInstanceProxy()
    before = _snapshot(folder)
    rc, _, err = _run(capsys, "apply", crowd, "/A/Head", "-o", folder / "o.usda")
    assert rc == 1 and "instance" in err and len(err.strip().splitlines()) == 1
    assert _snapshot(folder) == before


@pytest.mark.subprocess
@pytest.mark.slow
def test_closed_stdout_pipe_exits_quietly(tmp_path):
    """`usdskin-wrinkles inspect STAGE | head -1` must not print a BrokenPipe traceback."""
    import subprocess
    import sys

    from pxr import Usd, UsdGeom

    import usdskin_wrinkles
    from usdskin_wrinkles.usd.schema import SkinWrinklesAPI

    assert usdskin_wrinkles
    path = tmp_path / "s.usda"
    stage = Usd.Stage.CreateNew(str(path))
    for i in range(200):
        mesh = UsdGeom.Mesh.Define(stage, f"/M{i}")
        mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
        mesh.CreateFaceVertexCountsAttr([3])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
        SkinWrinklesAPI.Apply(mesh.GetPrim()).CreateProjectionAttr("planar")
    stage.Save()
    proc = subprocess.run(
        f'"{sys.executable}" -m usdskin_wrinkles inspect "{path}" | head -1',
        shell=True, capture_output=True, text=True, timeout=120)
    assert proc.stdout.count("\n") == 1
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr
