"""The CLI as a farm wrapper drives it (issue 12, item 4-6): --json documents (checked
against the schemas of cli/output.py), frame lists, global flags after the subcommand,
negative point values, piped progress, multi-curve apply, resolver identifiers."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures_stages import muscle_patch_stage, patch_stage
from jsonschema_lite import check, errors
from pxr import Usd

from usdskin_wrinkles.cli import main, normalize_argv
from usdskin_wrinkles.cli.output import BASE_SCHEMA, SCHEMAS
from usdskin_wrinkles.core.errors import UsageError
from usdskin_wrinkles.pipeline.frames import parse_frame_list
from usdskin_wrinkles.pipeline.progress import Progress

REPO = Path(__file__).resolve().parents[2]


def _json_run(capsys, *argv) -> tuple[int, dict, str]:
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    doc = json.loads(out)  # exactly one document: json.loads refuses trailing data
    command = doc["command"]
    check(doc, BASE_SCHEMA)
    if doc["ok"]:
        check(doc, SCHEMAS[command])
    assert doc["exit_code"] == rc and doc["ok"] == (rc == 0)
    return rc, doc, err


# --------------------------------------------------------------------------- frame lists

@pytest.mark.parametrize("spec, frames", [
    ("1001-1005", [1001, 1002, 1003, 1004, 1005]),
    ("1-10x3", [1, 4, 7, 10]),
    ("1-100x25", [1, 26, 51, 76]),
    ("1,5,9", [1, 5, 9]),
    ("1-3,20", [1, 2, 3, 20]),
    ("9,1,5,5", [1, 5, 9]),
    (" 3 - 4 ".replace(" ", ""), [3, 4]),
    ("-2-1", [-2, -1, 0, 1]),
    ("-5--3", [-5, -4, -3]),
    ("7", [7]),
    ("2:4", [2, 3, 4]),
    ("0:1:0.5", [0.0, 0.5, 1.0]),
    ("12.5", [12.5]),
])
def test_frame_list_forms(spec, frames):
    assert parse_frame_list(spec) == [float(f) for f in frames]


def test_default_frames_are_none():
    assert parse_frame_list(None) is None and parse_frame_list("all") is None


BAD_FRAMES = ["10-1", "1-10x0", "1-10x-2", "1,,2", "a-b", "1-", "1:2:3:4", "4:1", "1:3:0",
              "1-10y2", "1.5-3", "x"]


@pytest.mark.parametrize("spec", BAD_FRAMES)
def test_bad_frame_lists_raise_usage_errors(spec):
    with pytest.raises(UsageError, match="--frames"):
        parse_frame_list(spec)


@pytest.mark.parametrize("spec", BAD_FRAMES)
@pytest.mark.parametrize("command", ["process", "simulate"])
def test_bad_frame_lists_are_one_line_before_any_work(tmp_path, capsys, spec, command):
    src = tmp_path / "in.usda"
    src.write_text("#usda 1.0\n")
    rc = main([command, str(src), "-o", str(tmp_path / "out.usda"), f"--frames={spec}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--frames" in err[0] and repr(spec) in err[0]
    assert not (tmp_path / "out.usda").exists()


def test_process_bakes_a_farm_frame_list(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda", kind="expressive", animate=True)
    rc, doc, _ = _json_run(capsys, "process", src, "-o", tmp_path / "out.usda",
                           "--frames", "0,2-4x2", "--json", "--jobs", "1")
    assert rc == 0 and doc["frames"] == [0.0, 2.0, 4.0]
    names = sorted(Path(t).name for t in doc["textures"])
    assert names == sorted(f"{k}.{f:04d}.exr" for k in ("height", "normal") for f in (0, 2, 4))
    layer = Usd.Stage.Open(doc["output"])
    attr = layer.GetPrimAtPath("/World/Patch").GetAttribute("skinWrinkles:heightMap")
    assert attr.GetTimeSamples() == [0.0, 2.0, 4.0]


# --------------------------------------------------------------------------- JSON docs

def test_schema_checker_can_fail():
    assert errors({"ok": "yes"}, BASE_SCHEMA)
    assert errors({"command": "x", "version": "1", "ok": True, "exit_code": 0}, SCHEMAS["inspect"])
    assert not errors({"command": "x", "version": "1", "ok": True, "exit_code": 0},
                      BASE_SCHEMA)


def test_process_json_document(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda", kind="expressive", animate=True)
    rc, doc, err = _json_run(capsys, "process", src, "-o", tmp_path / "out.usda", "--json")
    assert rc == 0
    assert doc["frames"] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert doc["meshes"] == ["/World/Patch"]
    assert all(Path(t).is_file() for t in doc["textures"]) and len(doc["textures"]) == 10
    assert sorted(Path(p).name for p in doc["layers"]) == ["out.data.usdc", "out.usda"]
    (curve,) = doc["curves"]
    assert curve["mesh"] == "/World/Patch" and curve["curve"] == "line"
    assert len(curve["heights"]) == 5 and curve["max_height"] == max(curve["heights"])
    # the patch is compressed more every frame: heights grow from a relaxed frame 0
    assert curve["heights"][0] == 0.0 and curve["heights"][-1] > 0
    assert set(doc["timings"]) >= {"plan", "strain", "bake", "layer"}
    assert doc["validation"] == {"ran": True, "errors": [], "input_errors": []}
    # logs went to stderr, with level prefixes (stderr is not a terminal here)
    assert "INFO: wrote" in err


def test_inspect_validate_apply_json(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda")
    rc, doc, _ = _json_run(capsys, "inspect", src, "--json")
    (mesh,) = doc["meshes"]
    assert rc == 0 and mesh["path"] == "/World/Patch" and mesh["has_api"] is True
    band = next(p for p in mesh["curves"][0]["properties"] if p["base"] == "bandSize")
    assert band["value"] == pytest.approx(0.4) and band["authored"] is True
    levels = next(p for p in mesh["properties"] if p["base"] == "micro:levels")
    assert levels["value"] == 1

    rc, doc, _ = _json_run(capsys, "validate", src, "--json")
    assert rc == 0 and doc["errors"] == 0

    out = tmp_path / "edit.usda"
    rc, doc, _ = _json_run(capsys, "apply", src, "/World/Patch", "--set", "micro:levels=9",
                           "-o", out, "--json")
    assert rc == 1 and "micro:levels" in doc["error"] and not out.exists()
    rc, doc, _ = _json_run(capsys, "apply", src, "/World/Patch", "--set", "micro:levels=3",
                           "-o", out, "--json")
    assert rc == 0 and doc["authored"] == ["skinWrinkles:micro:levels"]
    assert Path(doc["layer"]) == out


def test_validate_json_lists_the_errors(tmp_path, capsys):
    def bad(stage, mesh):
        mesh.GetPrim().GetAttribute("skinWrinkles:micro:levels").Set(9)

    src = patch_stage(tmp_path / "in.usda", extra=bad)
    rc, doc, _ = _json_run(capsys, "validate", src, "--json", "--ours-only")
    assert rc == 1 and doc["ok"] is False and doc["errors"] >= 1
    issue = next(i for i in doc["issues"] if i["property"] == "skinWrinkles:micro:levels")
    assert issue["severity"] == "error" and issue["prim"] == "/World/Patch"


def test_simulate_json_document(tmp_path, capsys):
    src = muscle_patch_stage(tmp_path / "arm.usda", frames=3)[0]
    rc, doc, _ = _json_run(capsys, "simulate", src, "-o", tmp_path / "sim.usdc", "--json")
    assert rc == 0, doc.get("error")
    assert doc["frames"] == [0.0, 1.0, 2.0, 3.0]
    (mesh,) = doc["meshes"]
    assert len(doc["iterations"][mesh]) == 4 and len(doc["residuals"][mesh]) == 4
    assert [Path(p).name for p in doc["written"]] == ["sim.usdc"]


def test_micro_plugin_path_and_render_json(tmp_path, capsys):
    rc, doc, _ = _json_run(capsys, "micro", "-o", tmp_path / "m.exr", "--size", "32",
                           "--json")
    assert rc == 0 and doc["size"] == [32, 32] and (tmp_path / "m.exr").is_file()
    rc, doc, _ = _json_run(capsys, "plugin-path", "--json")
    import usdskin_wrinkles

    assert doc["schema_plugin"] == usdskin_wrinkles.plugin_path()
    rc, doc, _ = _json_run(capsys, "render", tmp_path / "none.usda", "-o", tmp_path / "r",
                           "--render-python", tmp_path / "no" / "python", "--json")
    assert rc == 1 and doc["command"] == "render" and doc["error"]


def test_usage_errors_still_give_one_document(capsys):
    rc = main(["process", "in.usda", "--json", "--no-such-flag"])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert rc == 2 and doc["ok"] is False and "--no-such-flag" in doc["error"]
    check(doc, BASE_SCHEMA)


# --------------------------------------------------------------------------- global flags

def test_global_flags_after_the_subcommand(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda")
    for argv in (["-q", "validate", str(src)], ["validate", str(src), "-q"]):
        assert main(argv) == 0
        out, err = capsys.readouterr()
        assert out == "" and err == ""  # quiet: no "clean" summary line
    assert main(["validate", str(src)]) == 0
    assert "clean" in capsys.readouterr().err
    for argv in (["--json", "inspect", str(src)], ["inspect", str(src), "--json"]):
        assert main(argv) == 0
        assert json.loads(capsys.readouterr().out)["command"] == "inspect"
    assert main(["inspect", str(src), "-q", "-v"]) == 2
    assert "-q or -v" in capsys.readouterr().err


def test_verbose_after_the_subcommand_turns_on_debug(tmp_path, capsys):
    import logging

    src = patch_stage(tmp_path / "in.usda")
    main(["validate", str(src), "-v"])
    assert logging.getLogger("usdskin_wrinkles").level == logging.DEBUG
    main(["validate", str(src)])
    assert logging.getLogger("usdskin_wrinkles").level == logging.INFO


def test_jobs_defaults_to_the_usable_cores():
    from usdskin_wrinkles.pipeline.options import default_jobs

    assert default_jobs() == len(os.sched_getaffinity(0))


# --------------------------------------------------------------------------- points

def test_negative_values_after_value_options_are_values():
    assert normalize_argv(["apply", "s", "/F", "--points", "-3,7,1;-1,0,2"]) == \
        ["apply", "s", "/F", "--points=-3,7,1;-1,0,2"]
    assert normalize_argv(["--set", "-x"]) == ["--set", "-x"]  # not a number: left alone
    assert normalize_argv(["--", "--points", "-3"]) == ["--", "--points", "-3"]


def _face(tmp_path) -> Path:
    src = patch_stage(tmp_path / "in.usda")
    return src


def test_apply_negative_points_as_typed(tmp_path, capsys):
    src = _face(tmp_path)
    out = tmp_path / "o.usda"
    rc = main(["apply", str(src), "/World/Patch", "--curve", "neg", "--points",
               "-3,7,1;-1,0.5,-2", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/World/Patch")
    pts = prim.GetAttribute("skinWrinkles:curve:neg:points").Get()
    assert [tuple(p) for p in pts] == [(-3, 7, 1), (-1, 0.5, -2)]


# --------------------------------------------------------------------------- multi-curve

def _curves(out: Path) -> dict:
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/World/Patch")
    names = [a.split(":", 1)[1] for a in prim.GetAppliedSchemas()
             if a.startswith("SkinWrinkleCurveAPI:")]
    return {n: ([tuple(round(c, 4) for c in p) for p in
                 prim.GetAttribute(f"skinWrinkles:curve:{n}:uvPoints").Get() or []],
                prim.GetAttribute(f"skinWrinkles:curve:{n}:bandSize").Get()) for n in names}


def test_apply_several_curve_groups_in_one_call(tmp_path, capsys):
    src = _face(tmp_path)
    out = tmp_path / "o.usda"
    rc = main(["apply", str(src), "/World/Patch",
               "--curve", "a", "--uv-points", "0.1,0.2;0.3,0.2", "--set", "bandSize=0.3",
               "--curve", "b", "--uv-points", "0.1,0.6;0.3,0.6", "--set", "bandSize=0.2",
               "--curve", "c", "--uv-points", "0.5,0.5;0.6,0.7", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    curves = _curves(out)
    assert curves["a"] == ([(0.1, 0.2), (0.3, 0.2)], pytest.approx(0.3))
    assert curves["b"] == ([(0.1, 0.6), (0.3, 0.6)], pytest.approx(0.2))
    assert curves["c"][0] == [(0.5, 0.5), (0.6, 0.7)]
    assert curves["line"][1] == pytest.approx(0.4)  # the input's curve is untouched


def test_apply_one_bad_curve_writes_nothing(tmp_path, capsys):
    src = _face(tmp_path)
    out = tmp_path / "o.usda"
    rc = main(["apply", str(src), "/World/Patch", "--curve", "a", "--uv-points",
               "0.1,0.2;0.3,0.2", "--curve", "b", "--uv-points", "0.1,0.6",
               "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "b" in err[0] and not out.exists()


def test_apply_curves_from_json_and_csv(tmp_path, capsys):
    src = _face(tmp_path)
    spec = tmp_path / "curves.json"
    spec.write_text(json.dumps({"curves": [
        {"name": "j1", "uv_points": [[0.1, 0.1], [0.2, 0.1]], "set": {"bandSize": 0.25}},
        {"name": "j2", "uv_points": "0.1,0.9;0.2,0.9"}]}))
    out = tmp_path / "o.usda"
    assert main(["apply", str(src), "/World/Patch", "--curves-file", str(spec), "-o",
                 str(out)]) == 0, capsys.readouterr().err
    curves = _curves(out)
    assert curves["j1"] == ([(0.1, 0.1), (0.2, 0.1)], pytest.approx(0.25))
    assert curves["j2"][0] == [(0.1, 0.9), (0.2, 0.9)]
    table = tmp_path / "curves.csv"
    table.write_text("curve,u,v\nk1,0.1,0.3\nk2,0.5,0.5\nk1,0.2,0.3\nk2,0.6,0.5\n")
    out2 = tmp_path / "o2.usda"
    assert main(["apply", str(src), "/World/Patch", "--curves-file", str(table), "-o",
                 str(out2)]) == 0, capsys.readouterr().err
    curves = _curves(out2)
    assert curves["k1"][0] == [(0.1, 0.3), (0.2, 0.3)]
    assert curves["k2"][0] == [(0.5, 0.5), (0.6, 0.5)]
    table.write_text("name,u,v\nk1,0.1,0.3\n")
    assert main(["apply", str(src), "/World/Patch", "--curves-file", str(table)]) == 2
    assert "header" in capsys.readouterr().err


# --------------------------------------------------------------------------- progress

class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_piped_progress_is_throttled_level_prefixed_lines(capsys):
    from usdskin_wrinkles.cli import configure_logging

    stream = io.StringIO()
    configure_logging(stream=stream)
    clock = _Clock()
    bar = Progress(100, False, "bake", stream=stream, clock=clock)
    for _ in range(100):
        clock.t += 0.01  # 100 fast frames in one second: only every 10 %
        bar.step()
    lines = stream.getvalue().splitlines()
    assert lines == [f"INFO: bake {n}/100 frames ({n}%)" for n in range(10, 101, 10)]
    stream.seek(0)
    stream.truncate()
    bar = Progress(1000, False, "bake", stream=stream, clock=clock)
    for _ in range(5):
        clock.t += 2.0  # slow frames: one line each (at most about once a second)
        bar.step()
    assert len(stream.getvalue().splitlines()) == 5


def test_terminal_progress_is_one_redrawn_bar():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    bar = Progress(4, False, "strain", stream=stream)
    for _ in range(4):
        bar.step()
    text = stream.getvalue()
    assert text.count("\r") == 4 and text.endswith("] 4/4\n") and "[" + "#" * 24 + "]" in text
    quiet = Tty()
    bar = Progress(4, True, "strain", stream=quiet)
    bar.step()
    assert quiet.getvalue() == ""


@pytest.mark.subprocess
@pytest.mark.slow
def test_a_piped_process_run_logs_progress_lines(tmp_path):
    src = patch_stage(tmp_path / "in.usda", kind="expressive", animate=True)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "usdskin_wrinkles", "process", str(src), "-o",
                           str(tmp_path / "o.usda"), "--jobs", "1"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert "INFO: bake 5/5 frames (100%)" in lines and "INFO: strain 5/5 frames (100%)" in lines
    assert all(ln.split(":", 1)[0] in ("INFO", "WARNING", "ERROR", "DEBUG") for ln in lines)
    assert proc.stdout == ""


# --------------------------------------------------------------------------- resolver

@pytest.mark.subprocess
@pytest.mark.slow
def test_input_found_through_the_resolver_search_path(tmp_path):
    assets = tmp_path / "assets"
    assets.mkdir()
    patch_stage(assets / "face.usda")
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    env = dict(os.environ, PYTHONPATH=str(REPO), PXR_AR_DEFAULT_SEARCH_PATH=str(assets))
    run = [sys.executable, "-m", "usdskin_wrinkles"]
    proc = subprocess.run([*run, "inspect", "face.usda", "--json"], env=env, cwd=elsewhere,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["meshes"][0]["path"] == "/World/Patch"
    proc = subprocess.run([*run, "process", "face.usda", "-o", "out.usda"], env=env,
                          cwd=elsewhere, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (elsewhere / "out.usda").is_file()
    # without the search path the same identifier is one error line
    env.pop("PXR_AR_DEFAULT_SEARCH_PATH")
    proc = subprocess.run([*run, "validate", "face.usda"], env=env, cwd=elsewhere,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and len(proc.stderr.strip().splitlines()) == 1
    assert "face.usda" in proc.stderr and "does not exist" in proc.stderr


@pytest.mark.parametrize("command", ["apply", "process", "simulate"])
def test_uri_outputs_are_refused_with_one_line(tmp_path, capsys, command):
    src = _face(tmp_path)
    argv = [command, str(src)] + (["/World/Patch"] if command == "apply" else [])
    rc = main(argv + ["-o", "omniverse://server/out.usda"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "local files" in err[0]


# --------------------------------------------------------------------------- fast start

_IMPORTS = """
import contextlib, io, json, sys
from usdskin_wrinkles.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        rc = main(sys.argv[1:])
    except SystemExit as exc:
        rc = exc.code
heavy = sorted({m.split(".")[0] for m in sys.modules} & {"numpy", "scipy", "OpenImageIO",
                                                          "trimesh"})
print(json.dumps({"rc": rc, "heavy": heavy}))
"""


def _imports(argv: list[str], cwd: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", _IMPORTS, *argv], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.subprocess
@pytest.mark.slow
def test_help_inspect_and_apply_do_not_import_the_numeric_stack(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    runs = {
        "help": ["--help"],
        "sub-help": ["process", "--help"],
        "inspect": ["inspect", str(src)],
        "apply": ["apply", str(src), "/World/Patch", "--curve", "b", "--uv-points",
                  "0.1,0.2;0.3,0.2", "-o", str(tmp_path / "o.usda")],
        # issue 13: the UV overlap check needs numpy; --no-geometry is the fast check
        "validate": ["validate", "--no-geometry", str(src)],
    }
    for name, argv in runs.items():
        result = _imports(argv, tmp_path)
        assert result["rc"] == 0, name
        assert result["heavy"] == [], f"{name} imported {result['heavy']}"
    # control: a command that needs numpy does import it (the probe can fail)
    assert "numpy" in _imports(["micro", "-o", str(tmp_path / "m.exr"), "--size", "16"],
                               tmp_path)["heavy"]


def test_package_path_identifiers(tmp_path, capsys):
    """``pkg.usdz[face.usdc]`` is an identifier Ar resolves, not a file: inspect and
    validate read it; process, which sublayers its input, refuses it with one line."""
    from pxr import Sdf

    src = patch_stage(tmp_path / "face.usda")
    Sdf.Layer.FindOrOpen(str(src)).Export(str(tmp_path / "face.usdc"))
    cwd = os.getcwd()
    os.chdir(tmp_path)  # the zip entry is named as given
    try:
        writer = Sdf.ZipFileWriter.CreateNew("pkg.usdz")
        writer.AddFile("face.usdc")
        writer.Save()
    finally:
        os.chdir(cwd)
    ident = f"{tmp_path / 'pkg.usdz'}[face.usdc]"
    rc, doc, _ = _json_run(capsys, "inspect", ident, "--json")
    assert rc == 0 and [m["path"] for m in doc["meshes"]] == ["/World/Patch"]
    rc, doc, _ = _json_run(capsys, "validate", ident, "--ours-only", "--json")
    assert rc == 0 and doc["errors"] == 0
    rc = main(["process", ident, "-o", str(tmp_path / "out.usda")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "not a local file" in err[0]
    assert not (tmp_path / "out.usda").exists()
