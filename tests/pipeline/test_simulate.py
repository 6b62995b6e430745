"""``simulate``: USD in, time-sampled points out; ``process`` on the result gives wrinkles."""

from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest
from fixtures_stages import MUSCLE_GRID, muscle_patch_stage

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.simulate import simulate_stage

NX, NY, W, H = MUSCLE_GRID


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_simulate_writes_a_new_layer_with_time_sampled_points(tmp_path):
    from pxr import Sdf, Usd, UsdGeom

    src, rest = muscle_patch_stage(tmp_path / "in.usda")
    before = digest(src)
    out = tmp_path / "sub" / "sim.usdc"
    out.parent.mkdir()
    summary = simulate_stage(src, out)
    assert digest(src) == before  # input never written
    assert summary.frames == [0, 1, 2, 3, 4, 5, 6]
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert list(layer.subLayerPaths) == ["../in.usda"]
    for key in ("defaultPrim", "upAxis", "metersPerUnit", "timeCodesPerSecond",
                "framesPerSecond", "startTimeCode", "endTimeCode"):
        assert layer.pseudoRoot.HasInfo(key), key
    assert layer.defaultPrim == "Root" and layer.timeCodesPerSecond == 24
    # topology is untouched: only points, extent and the rest pose are authored
    spec = layer.GetPrimAtPath("/Root/Skin")
    assert set(spec.attributes.keys()) == {"points", "extent", "skinWrinkles:restPoints"}
    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Root/Skin"))
    attr = mesh.GetPointsAttr()
    assert attr.GetTimeSamples() == [0, 1, 2, 3, 4, 5, 6]
    p0 = np.asarray(attr.Get(0))
    p3 = np.asarray(attr.Get(3))
    assert np.allclose(p0, rest, atol=1e-6)  # zero contraction: at rest
    assert np.isfinite(p3).all() and np.abs(p3 - rest).max() > 0.05
    # the muscle pulls the lower skin up towards the attached top band
    bottom_mid = np.argmin(np.abs(rest[:, 0] - W / 2) + rest[:, 1])
    assert p3[bottom_mid, 1] > rest[bottom_mid, 1] + 0.05
    restp = np.asarray(stage.GetPrimAtPath("/Root/Skin")
                       .GetAttribute("skinWrinkles:restPoints").Get())
    assert np.allclose(restp, rest, atol=1e-6)
    ext = np.asarray(mesh.GetExtentAttr().Get(3))
    assert np.allclose(ext, [p3.min(0), p3.max(0)], atol=1e-5)
    from usdskin_wrinkles.usd.validation import validate_file

    assert [i for i in validate_file(out) if i.severity == "error"] == []


def test_usda_output_gets_a_crate_data_layer_and_frames_option(tmp_path):
    from pxr import Sdf, Usd

    src, _ = muscle_patch_stage(tmp_path / "in.usda", time_range=False)
    out = tmp_path / "sim.usda"
    summary = simulate_stage(src, out, frames="1:3")
    assert summary.frames == [1, 2, 3]
    root = Sdf.Layer.FindOrOpen(str(out))
    assert list(root.subLayerPaths) == ["./sim.data.usdc", "./in.usda"]
    assert (tmp_path / "sim.data.usdc").is_file()
    stage = Usd.Stage.Open(str(out))
    attr = stage.GetPrimAtPath("/Root/Skin").GetAttribute("points")
    assert attr.GetTimeSamples() == [1, 2, 3]
    # no time range in the input: the contraction samples' range is the default
    assert simulate_stage(src, tmp_path / "all.usdc").frames == [0, 1, 2, 3, 4, 5, 6]


def test_process_on_the_simulated_stage_gives_wrinkles_transverse_to_the_muscle(tmp_path):
    """Horizontal curves (across the vertical fibres) bulge; the vertical one barely."""
    from usdskin_wrinkles.pipeline.process import process_stage

    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=4)
    sim = tmp_path / "sim.usdc"
    simulate_stage(src, sim)
    result = tmp_path / "wrinkles.usda"
    summary = process_stage(sim, result, resolution=64, fmt="png", validate=False)
    h = {curve: np.asarray(v) for (_, curve), v in summary.curve_heights.items()}
    for name in ("low", "high"):
        assert h[name][0] == pytest.approx(0.0, abs=1e-6)  # relaxed
        assert h[name][2] > 0.02  # full contraction
    from pxr import Usd

    out_stage = Usd.Stage.Open(str(result))
    prim = out_stage.GetPrimAtPath("/Root/Skin")

    def across(name, t):
        return np.asarray(prim.GetAttribute(f"skinWrinkles:curve:{name}:strains").Get(t))

    for name in ("low", "high", "along"):
        assert np.allclose(across(name, 0), 0.0, atol=1e-5)
    transverse = min(across("low", 2).mean(), across("high", 2).mean())
    assert transverse < -0.1
    # the curve along the fibres is compressed across far less
    assert across("along", 2).mean() > 0.5 * transverse


def test_cli_simulate(tmp_path, capsys):
    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=2)
    assert main(["-q", "simulate", str(src), "-o", str(tmp_path / "o.usdc")]) == 0
    assert (tmp_path / "o.usdc").is_file()
    assert main(["-q", "simulate", str(src), "-o", str(src)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "OUTPUT must differ from INPUT" in err[0]


def test_unparseable_input_is_one_clean_line(tmp_path, capsys):
    broken = tmp_path / "broken.usda"
    broken.write_text('#usda 1.0\ndef Mesh "Skin" {{{\n')
    code = main(["simulate", str(broken), "-o", str(tmp_path / "o.usdc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0
    assert len(err) == 1, err
    assert "cannot open stage" in err[0] and "broken.usda" in err[0]
    # USD's C++ origin ("Error in 'pxrInternal...' at line N in file ...") is stripped
    assert "pxrInternal" not in err[0] and ".cpp" not in err[0] and ".h " not in err[0]
    assert not (tmp_path / "o.usdc").exists()


def _unwritable_folders(tmp_path):
    """Folders whose files cannot be created, as root too: under a regular file
    (ENOTDIR), a missing folder, and /proc (a pseudo file system)."""
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    return {"under_a_file": plain / "o.usdc", "missing": tmp_path / "nope" / "o.usdc",
            "proc": Path("/proc") / "usdskin_wrinkles_o.usdc"}


@pytest.mark.parametrize("case", ["under_a_file", "missing", "proc", "read_only"])
def test_unwritable_output_fails_before_the_solve(tmp_path, capsys, monkeypatch, case):
    import usdskin_wrinkles.core.mechanics.biomech as biomech

    if case == "read_only":
        if os.geteuid() == 0:
            pytest.skip("root ignores permission bits (the other cases run as root)")
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        out = ro / "o.usdc"
    else:
        out = _unwritable_folders(tmp_path)[case]
        if case == "proc" and not Path("/proc").is_dir():
            pytest.skip("no /proc on this system")
    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=2)

    def no_solve(self, *a, **kw):
        raise AssertionError("solved although OUTPUT cannot be written")

    monkeypatch.setattr(biomech.SkinSimulator, "solve", no_solve)
    code = main(["simulate", str(src), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1, err
    assert str(out) in err[0] and "output folder" in err[0]
    assert any(w in err[0] for w in ("not writable", "does not exist", "not a folder"))
    assert not out.exists()
    with pytest.raises(WrinkleError, match="output folder"):
        simulate_stage(src, out)


def test_output_that_is_a_folder_fails_before_the_solve(tmp_path, capsys):
    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=2)
    folder = tmp_path / "o.usdc"
    folder.mkdir()
    with pytest.raises(WrinkleError, match="is a folder"):
        simulate_stage(src, folder)


def _cli_error(tmp_path, capsys, **kw):
    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=3, **kw)
    out = tmp_path / "o.usdc"
    code = main(["simulate", str(src), "-o", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert not out.exists()  # nothing written, so no NaN either
    errors = [ln for ln in lines if "error" in ln]
    assert len(errors) == 1
    return errors[0]


def test_bad_muscle_path(tmp_path, capsys):
    msg = _cli_error(tmp_path, capsys, path_points=[(1.0, 1.0, 0.0)])
    assert "/Root/Skin" in msg and "skinWrinkles:muscle:frontalis:path" in msg
    assert "2 points" in msg


def test_bad_radius(tmp_path, capsys):
    msg = _cli_error(tmp_path, capsys, radius=0.0)
    assert "/Root/Skin" in msg and "skinWrinkles:muscle:frontalis:radius" in msg


def test_bad_contraction(tmp_path, capsys):
    msg = _cli_error(tmp_path, capsys, contraction=[0.0, 0.5, 1.5, 0.0])
    assert "skinWrinkles:muscle:frontalis:contraction" in msg
    assert "1.5 at time 2 is outside [0, 1]" in msg


@pytest.mark.parametrize("att", [None, "zeros"])
def test_no_attached_vertex(tmp_path, capsys, att):
    value = None if att is None else np.zeros(NX * NY)
    msg = _cli_error(tmp_path, capsys, attachment=value)
    assert "/Root/Skin" in msg and "primvars:skinWrinkles:attachment" in msg
    assert "no attached vertex" in msg or "no vertex is attached" in msg


def test_solve_that_does_not_converge(tmp_path, monkeypatch):
    import usdskin_wrinkles.core.mechanics.biomech as biomech

    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=2)
    original = biomech.SkinSimulator.__init__

    def capped(self, *a, **kw):
        kw["max_iter"] = 1
        original(self, *a, **kw)

    monkeypatch.setattr(biomech.SkinSimulator, "__init__", capped)
    with pytest.raises(WrinkleError, match=r"frame 1.*did not converge|did not converge"):
        simulate_stage(src, tmp_path / "o.usdc")
    assert not (tmp_path / "o.usdc").exists()


def test_forehead_example_builds_and_wrinkles_are_horizontal(tmp_path, repo_root):
    spec = importlib.util.spec_from_file_location(
        "forehead_muscles", repo_root / "examples" / "forehead_muscles.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    src = mod.build_input(tmp_path, frames=4)
    out = tmp_path / "sim.usdc"
    simulate_stage(src, out)
    from pxr import Usd

    from usdskin_wrinkles.core.mechanics.strain import StrainAnalyzer

    stage = Usd.Stage.Open(str(out))
    pts = np.asarray(stage.GetPrimAtPath("/Forehead/Skin").GetAttribute("points").Get(2))
    rest, _, quads, _ = mod.grid()
    an = StrainAnalyzer(rest, mod.triangles(quads), x_axis=[1.0, 0.0, 0.0])
    res = an.analyze(pts)
    cen = rest[an.faces].mean(1)
    for y in mod.CURVE_Y:  # along each curve, over the muscles
        near = (np.abs(cen[:, 1] - y) < 0.3) & (np.abs(np.abs(cen[:, 0]) - mod.MUSCLE_X) < 0.6)
        across = np.sqrt(1 + 2 * res.tensor[near, 1]) - 1  # vertical stretch − 1
        along = np.sqrt(1 + 2 * res.tensor[near, 0]) - 1
        assert across.mean() < -0.1  # compressed across the horizontal curve
        # and far more than along it (the skin is compressed along it a little too,
        # about 5 %: a swapped orientation gives a ratio near 1/2, not > 1.5)
        assert abs(across.mean()) > 1.5 * abs(along.mean())
        assert np.median(np.abs(res.direction[near, 1])) > 0.9  # compression is vertical
    imgs = mod.write_previews(out, tmp_path / "prev", frames=(0, 2))
    assert all(p.is_file() for p in imgs)
