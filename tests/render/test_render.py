"""Headless Storm (real Hydra) proofs: the render pipeline that issues #4 and #5
use to show wrinkles in an image (DESIGN §6).

Closed forms used: a Lambert surface lit by a distant light has radiance
proportional to albedo * max(0, N.L), so the ratio of two regions of one
material under one light is (N1.L)/(N2.L), whatever the light's intensity; a
pinhole camera maps a point at depth d and lateral offset x to
x * focal / d on the film.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest
from render_utils import (  # noqa: F401  (storm_fixture provides the storm fixture)
    coverage,
    load_image,
    luminance,
    normal_to_png,
    pixel_box,
    points_mask,
    polygon_mask,
    project,
    quad_stage,
    region_mean,
    require_storm,
    storm_fixture,
    write_texture,
)

from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.cli.render_cmd import parse_frames, parse_size
from usdskin_wrinkles.core.errors import UsageError, WrinkleError
from usdskin_wrinkles.render import frame_label, render_available, render_stage

pytestmark = pytest.mark.render

TILT = math.radians(30.0)
N = 48                                   # texture size (texels)


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


LIGHT_X = _unit((1.0, 0.0, 0.3))         # grazing, from +X (towards the light)
LIGHT_Y = _unit((0.0, 1.0, 0.3))         # grazing, from +Y
FLAT = np.array([0.0, 0.0, 1.0])
TILT_X = np.array([math.sin(TILT), 0.0, math.cos(TILT)])     # leans towards +s
TILT_Y = np.array([0.0, math.sin(TILT), math.cos(TILT)])     # leans towards +t


def lambert_ratio(n1, n2, light) -> float:
    return max(0.0, float(n1 @ light)) / max(0.0, float(n2 @ light))


def normal_image(layout: str) -> np.ndarray:
    """(N, N, 3) tangent-space normals in [-1, 1].

    ``"regions"``: the top half of the image (row 0 is t = 1, so t > 0.5) holds
    three column blocks: flat | tilted to +s | tilted to +t; the bottom half is
    flat. ``"flat"`` / ``"tilt_x"``: uniform."""
    img = np.broadcast_to(FLAT, (N, N, 3)).copy()
    if layout == "tilt_x":
        img[:] = TILT_X
    elif layout == "regions":
        third = N // 3
        img[: N // 2, third:2 * third] = TILT_X
        img[: N // 2, 2 * third:] = TILT_Y
    elif layout != "flat":
        raise ValueError(layout)
    return img


def texel_block(center, cols, rows, size=(2.0, 2.0)) -> np.ndarray:
    """World corners (2, 3) of the texel block ``cols`` x ``rows`` (half-open
    texel ranges; image row 0 at t = 1) of a unit-UV quad of ``size`` at ``center``."""
    s = np.asarray(cols, dtype=np.float64) / N
    t = 1.0 - np.asarray(rows, dtype=np.float64)[::-1] / N
    x = center[0] - size[0] / 2 + size[0] * s
    y = center[1] - size[1] / 2 + size[1] * t
    return np.array([[x[0], y[0], center[2]], [x[1], y[1], center[2]]])


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- pure


def test_parse_frames_and_size():
    assert parse_frames("1:4") == [1.0, 2.0, 3.0, 4.0]
    assert parse_frames("0:1:0.5") == [0.0, 0.5, 1.0]
    assert parse_frames("7") == [7.0]
    for bad in ("4:1", "1:3:0", "a:b", "1:2:3:4"):
        with pytest.raises(UsageError):
            parse_frames(bad)
    assert parse_size("320x200") == (320, 200)
    assert parse_size("64") == (64, 64)
    with pytest.raises(UsageError):
        parse_size("0x10")
    assert [frame_label(t) for t in (None, 3.0, 12.5)] == ["default", "0003", "0012.500"]


def test_missing_render_venv_is_one_clear_error(tmp_path, monkeypatch):
    stage = quad_stage(tmp_path / "q.usda")
    missing = tmp_path / "no-venv" / "bin" / "python"
    monkeypatch.setenv("USDSKIN_WRINKLES_RENDER_PYTHON", str(missing))
    ok, why = render_available()
    assert not ok and str(missing) in why and "render --setup" in why
    with pytest.raises(WrinkleError, match="render venv not found"):
        render_stage(stage, tmp_path / "out")


def test_render_python_order_argument_then_variable_then_user_cache(tmp_path, monkeypatch):
    from usdskin_wrinkles.render.storm import managed_venv, render_python

    monkeypatch.setenv("USDSKIN_WRINKLES_RENDER_PYTHON", "/from/env/python")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert render_python("/given/python") == Path("/given/python")
    assert render_python() == Path("/from/env/python")
    monkeypatch.delenv("USDSKIN_WRINKLES_RENDER_PYTHON")
    expected = tmp_path / "cache" / "usdskin-wrinkles" / "render-venv"
    assert managed_venv() == expected
    assert render_python() == expected / "bin" / "python"
    # XDG_CACHE_HOME unset (or relative, which the spec says to ignore): ~/.cache
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    for value in (None, "relative/cache"):
        if value is None:
            monkeypatch.delenv("XDG_CACHE_HOME")
        else:
            monkeypatch.setenv("XDG_CACHE_HOME", value)
        assert managed_venv() == tmp_path / "home" / ".cache" / "usdskin-wrinkles" / \
            "render-venv"
    # nothing there: the error names the managed venv and how to make it
    ok, why = render_available()
    assert not ok and "render venv not found" in why and "render --setup" in why


def test_render_cli_takes_render_python(tmp_path, capsys):
    """--render-python wins over the variable: a missing one is the one error line."""
    from usdskin_wrinkles.cli import main

    stage = quad_stage(tmp_path / "q.usda")
    missing = tmp_path / "nope" / "python"
    rc = main(["render", str(stage), "-o", str(tmp_path / "out"), "--render-python",
               str(missing)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and str(missing) in err[0]


def test_missing_venv_fails_under_ci_and_skips_elsewhere(tmp_path, monkeypatch):
    monkeypatch.setenv("USDSKIN_WRINKLES_RENDER_PYTHON", str(tmp_path / "none" / "python"))
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="required under CI"):
        require_storm()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="headless Storm unavailable"):
        require_storm()


def test_pixel_masks():
    """polygon_mask covers the pixel centres inside a polygon (a right triangle of
    legs 40 has 800 px² of area); points_mask dilates projected points."""
    tri = polygon_mask(np.array([(10.0, 10.0), (50.0, 10.0), (10.0, 50.0)]), (64, 64))
    assert abs(int(tri.sum()) - 800) <= 40
    assert tri[12, 12] and not tri[45, 45]
    cam = {"width": 64, "height": 64, "view": np.eye(4).tolist(),
           "projection": np.diag([1.0, 1.0, 1.0, 1.0]).tolist()}
    from usdskin_wrinkles.render import project_points

    px, _ = project_points(np.array([(0.0, 0.0, 0.0), (1.0, 1.0, 0.0)]), cam)
    np.testing.assert_allclose(px, [(32.0, 32.0), (64.0, 0.0)])


# --------------------------------------------------------------------------- Storm


@pytest.mark.slow
def test_quad_renders_where_the_camera_projects_it(storm, tmp_path):
    """A red UsdPreviewSurface quad: lit red pixels, exactly where the manifest's
    camera projects the quad; the input stage is not written."""
    stage = quad_stage(tmp_path / "quad.usda", quads=[{"diffuse": (0.8, 0.1, 0.1)}])
    before = sha(stage)
    (png,) = storm(stage, tmp_path / "out", width=96, height=64, light_dir="camera",
                   color_correction="disabled")
    assert sha(stage) == before
    img = load_image(png)
    assert img.shape == (64, 96, 4)
    covered = coverage(img)
    assert covered.any()
    rgb = img[covered][:, :3]
    assert rgb[:, 0].mean() > 0.2, "the quad is lit"
    assert rgb[:, 0].mean() > 4 * rgb[:, 1].mean(), "the material's red diffuse shows"
    corners = project(np.array([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]), png)
    rows, cols = np.nonzero(covered)
    np.testing.assert_allclose([cols.min(), cols.max() + 1, rows.min(), rows.max() + 1],
                               [corners[:, 0].min(), corners[:, 0].max(),
                                corners[:, 1].min(), corners[:, 1].max()], atol=1.0)
    g = np.linspace(-1.0, 1.0, 200)
    samples = np.stack([*np.meshgrid(g, g), np.zeros((200, 200))], axis=-1).reshape(-1, 3)
    footprint = points_mask(samples, png, covered.shape, radius_px=0.5)
    assert np.count_nonzero(footprint != covered) <= 0.02 * covered.sum()


@pytest.mark.slow
def test_user_camera_follows_the_pinhole_model(storm, tmp_path):
    """Through a stage camera at z = 10 (focal 50 mm, horizontal aperture 20 mm),
    the quad's edge at x = 1 lands at 1 * 50 / 10 = 5 mm on the film, half of the
    10 mm half-aperture: the 2-unit quad covers the middle half of the width,
    and as many pixels vertically (square pixels)."""
    from pxr import Gf, Usd, UsdGeom

    stage_path = quad_stage(tmp_path / "cam.usda")
    stage = Usd.Stage.Open(str(stage_path))
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(20.0)
    cam.CreateVerticalApertureAttr(20.0)          # the renderer refits it for 160x120
    cam.CreateClippingRangeAttr(Gf.Vec2f(1.0, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 10.0))
    stage.GetRootLayer().Save()
    with pytest.raises(WrinkleError, match="/World/Quad0 is a Mesh"):
        storm(stage_path, tmp_path / "bad", camera="/World/Quad0", width=32, height=32)
    (png,) = storm(stage_path, tmp_path / "out", camera="/World/Cam", width=160, height=120,
                   light_dir="camera")
    img = load_image(png)
    assert img.shape[:2] == (120, 160)
    rows, cols = np.nonzero(coverage(img))
    half_px = (1.0 * 50.0 / 10.0) / (20.0 / 2) * (160 / 2)    # 40 px either side
    np.testing.assert_allclose([cols.min(), cols.max() + 1], [80 - half_px, 80 + half_px],
                               atol=1.0)
    np.testing.assert_allclose([rows.min(), rows.max() + 1], [60 - half_px, 60 + half_px],
                               atol=1.0)


@pytest.mark.slow
def test_normal_maps_follow_the_design_convention(storm, tmp_path):
    """DESIGN §6: tangent space, +X = +s, +Y = +t, image row 0 at t = 1; EXR holds
    [-1, 1], 8-bit PNG uses scale 2 / bias -1 / raw. Under a grazing distant
    light each tilted block's brightness over the flat one follows Lambert."""
    normals = normal_image("regions")
    write_texture(tmp_path / "n.exr", normals)
    write_texture(tmp_path / "n.png", normal_to_png(normals))
    left, right = (-1.1, 0.0, 0.0), (1.1, 0.0, 0.0)
    stage = quad_stage(tmp_path / "normals.usda", quads=[
        {"name": "Exr", "center": left, "normal": "./n.exr"},
        {"name": "Png", "center": right, "normal": "./n.png", "png": True},
    ])
    third = N // 3
    blocks = {  # texel blocks (cols, rows), 2 texels away from every region border
        "flat": ((2, third - 2), (2, N // 2 - 2)),
        "tilt_x": ((third + 2, 2 * third - 2), (2, N // 2 - 2)),
        "tilt_y": ((2 * third + 2, N - 2), (2, N // 2 - 2)),
        "flat_bottom": ((2, N - 2), (N // 2 + 2, N - 2)),
    }
    normal_of = {"flat": FLAT, "tilt_x": TILT_X, "tilt_y": TILT_Y, "flat_bottom": FLAT}
    for light, tag in ((LIGHT_X, "lx"), (LIGHT_Y, "ly")):
        (png,) = storm(stage, tmp_path / tag, width=256, height=128, light_dir=light.tolist(),
                       color_correction="disabled")
        lum = luminance(load_image(png))
        for center, quad in ((left, "EXR"), (right, "PNG")):
            means = {k: region_mean(lum, pixel_box(texel_block(center, *b), png, lum.shape,
                                                   inset=1.5))
                     for k, b in blocks.items()}
            assert means["flat"] > 0.05, f"{quad}: flat region is lit"
            assert means["flat_bottom"] == pytest.approx(means["flat"], rel=0.03)
            for k in ("tilt_x", "tilt_y"):
                expect = lambert_ratio(normal_of[k], FLAT, light)
                got = means[k] / means["flat"]
                assert got == pytest.approx(expect, rel=0.05), (
                    f"{quad} {k} under light {light.round(2)}: brightness ratio {got:.3f}, "
                    f"Lambert {expect:.3f}")


@pytest.mark.slow
def test_time_sampled_texture_file_is_held(storm, tmp_path):
    """inputs:file time-sampled at 1 (flat) and 2 (tilted to +s): frame 2 is
    brighter by the Lambert ratio; frame 1.5 holds frame 1's texture."""
    write_texture(tmp_path / "flat.exr", normal_image("flat"))
    write_texture(tmp_path / "tilt.exr", normal_image("tilt_x"))
    stage = quad_stage(tmp_path / "timed.usda", start_end=(1, 2), quads=[
        {"normal": {1.0: "./flat.exr", 2.0: "./tilt.exr"}}])
    pngs = storm(stage, tmp_path / "out", times=[1, 1.5, 2], width=96, height=96,
                 light_dir=LIGHT_X.tolist(), color_correction="disabled")
    assert [p.name for p in pngs] == ["timed.0001.png", "timed.0001.500.png", "timed.0002.png"]
    f1, f15, f2 = (luminance(load_image(p)) for p in pngs)
    inside = pixel_box(np.array([(-0.9, -0.9, 0), (0.9, 0.9, 0)]), pngs[0], f1.shape)
    ratio = region_mean(f2, inside) / region_mean(f1, inside)
    assert ratio == pytest.approx(lambert_ratio(TILT_X, FLAT, LIGHT_X), rel=0.05)
    assert np.array_equal(f15, f1), "time 1.5 holds the sample at 1 (Storm is deterministic)"


@pytest.mark.slow
def test_udim_textures_render_per_tile(storm, tmp_path):
    """A quad whose st spans tiles 1001 and 1002 with ``n.<UDIM>.exr``: the left
    half shows tile 1001 (flat), the right half tile 1002 (tilted to +s)."""
    write_texture(tmp_path / "n.1001.exr", normal_image("flat"))
    write_texture(tmp_path / "n.1002.exr", normal_image("tilt_x"))
    stage = quad_stage(tmp_path / "udim.usda", quads=[
        {"size": (4.0, 2.0), "st": [(0, 0), (2, 0), (2, 1), (0, 1)],
         "normal": "./n.<UDIM>.exr"}])
    (png,) = storm(stage, tmp_path / "out", width=128, height=64, light_dir=LIGHT_X.tolist(),
                   color_correction="disabled")
    lum = luminance(load_image(png))
    tile_1001 = pixel_box(np.array([(-1.9, -0.9, 0), (-0.1, 0.9, 0)]), png, lum.shape)
    tile_1002 = pixel_box(np.array([(0.1, -0.9, 0), (1.9, 0.9, 0)]), png, lum.shape)
    ratio = region_mean(lum, tile_1002) / region_mean(lum, tile_1001)
    assert ratio == pytest.approx(lambert_ratio(TILT_X, FLAT, LIGHT_X), rel=0.05)


@pytest.mark.slow
def test_missing_textures_are_reported(storm, tmp_path):
    """Storm silently shades a missing texture with the fallback; the render
    warns, naming the shader input and the path (a UDIM set with no tile too)."""
    write_texture(tmp_path / "ok.1001.exr", normal_image("flat"))
    stage = quad_stage(tmp_path / "missing.usda", quads=[
        {"normal": "./gone.exr"}, {"normal": "./ok.<UDIM>.exr", "center": (3, 0, 0)},
        {"normal": "./gone.<UDIM>.exr", "center": (6, 0, 0)}])
    records: list[logging.LogRecord] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = records.append            # the CLI's logging setup may stop propagation
    logger = logging.getLogger("usdskin_wrinkles.render")
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)         # ... or leave the package at ERROR (-q)
    try:
        storm(stage, tmp_path / "out", width=32, height=16)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    warned = [r.getMessage() for r in records if "does not resolve" in r.getMessage()]
    assert len(warned) == 2
    assert "Quad0Mat/NormalTexture.inputs:file" in warned[0] and "gone.exr" in warned[0]
    assert "gone.<UDIM>.exr" in warned[1]


@pytest.mark.slow
def test_render_command_prints_image_paths(storm, tmp_path, capsys):
    stage = quad_stage(tmp_path / "cli.usda", start_end=(1, 3))
    out = tmp_path / "out"
    assert cli_main(["render", str(stage), "-o", str(out), "--frames", "1:3:2",
                     "--size", "48x32"]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / "cli.0001.png"), str(out / "cli.0003.png")]
    assert load_image(printed[0]).shape == (32, 48, 4)
    assert (out / "cli.render.json").is_file()
    assert cli_main(["render", str(stage), "-o", str(out), "--camera", "/Nope"]) == 1
    assert "camera /Nope does not exist" in capsys.readouterr().err


@pytest.mark.assets
@pytest.mark.slow
def test_framing_camera_keeps_a_skinned_character_in_view(storm, assets_dir, tmp_path):
    """CesiumMan (UsdSkel walk): the framing camera bounds the skinned points
    (BBoxCache's joint-based SkelRoot bound is 0.3 m short and cut the head
    off), so on every frame the figure stays clear of the image border."""
    stage = assets_dir / "CesiumMan_usdz" / "CesiumMan.usdz"
    pngs = storm(stage, tmp_path / "out", times=[0, 20], width=96, height=96,
                 purposes=("proxy",))
    for png in pngs:
        covered = coverage(load_image(png))
        assert covered.sum() > 500, f"{png.name}: the figure is drawn"
        border = np.concatenate([covered[0], covered[-1], covered[:, 0], covered[:, -1]])
        assert not border.any(), f"{png.name}: the figure touches the image border"


@pytest.mark.slow
def test_render_setup_makes_the_managed_venv_under_the_user_cache(tmp_path, monkeypatch,
                                                                    capsys):
    """``render --setup`` creates the venv at $XDG_CACHE_HOME/usdskin-wrinkles/render-venv
    (here without packages, so no network: the Storm probe then fails, with one line),
    and a later ``render`` looks there when nothing else is set."""
    from usdskin_wrinkles.cli import main
    from usdskin_wrinkles.render import storm

    monkeypatch.setattr(storm, "RENDER_REQUIREMENTS", ())
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv("USDSKIN_WRINKLES_RENDER_PYTHON", raising=False)
    storm._probe.cache_clear()
    rc = main(["render", "--setup", "--json"])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    python = tmp_path / "cache" / "usdskin-wrinkles" / "render-venv" / "bin" / "python"
    assert python.exists() and doc["python"] == str(python)
    assert rc == 1 and doc["ok"] is False and "headless Storm unavailable" in doc["storm"]
    # progress on stderr: one line per step, numbered (and a heartbeat while a step is
    # slow), then the one error line
    lines = [ln for ln in err.strip().splitlines() if "still working" not in ln]
    assert lines[0] == f"render venv 1/2: creating {python.parent.parent}"
    assert lines[1].startswith("render venv 2/2: checking headless Storm")
    assert len(lines) == 3 and lines[2].startswith("usdskin-wrinkles: error: ")
    assert storm.render_python() == python
    storm._probe.cache_clear()
