"""The processor end to end: static bake (issue #4) and dynamic bake (issue #5)."""

from __future__ import annotations

import hashlib
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import forehead
import numpy as np
import pytest
from fixtures_meshes import bind_squash_blend_shape, one_joint_blend_shape_rig
from fixtures_stages import PATCH_RES, patch_stage
from fixtures_stages import read_pixels as read
from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.core import shading as textures  # height -> normal
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline import _workers as workers
from usdskin_wrinkles.pipeline import bake, compose
from usdskin_wrinkles.pipeline import plan as plan_mod
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.validation import validate_stage

RES = PATCH_RES
#: the wrinkle material process derives from the patch's /World/Looks/Mat
WMAT = "/World/Looks/Mat_Patch_skinWrinkles"


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def no_errors(summary):
    assert summary.validation_errors == []


def independently_valid(out) -> None:
    """Our validators and USD's standard ones, run directly on the reopened output
    (``validate_stage`` already drops USD 26.11's ``<UDIM>`` InvalidFile false positive
    when every tile exists), report no error."""
    errors = [str(i) for i in validate_stage(Usd.Stage.Open(str(out))) if i.is_error]
    assert errors == []


# ---------------------------------------------------------------------------------
# static bake (issue #4, item 4)
# ---------------------------------------------------------------------------------


def test_static_bake_writes_one_height_and_normal_and_connects_material(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    before = digest(src)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, displacement="height")
    assert s.frames == [None]
    tex = sorted(p.name for p in (tmp_path / "out_textures" / "Patch").iterdir()
                 if not p.name.startswith("."))  # not the hidden claim (issue 11)
    assert tex == ["height.exr", "normal.exr"]
    no_errors(s)
    assert digest(src) == before
    independently_valid(tmp_path / "out.usda")

    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    root = Sdf.Layer.FindOrOpen(str(tmp_path / "out.usda"))
    assert "./in.usda" in list(root.subLayerPaths)
    assert stage.GetRootLayer().defaultPrim == "World"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    mesh = stage.GetPrimAtPath("/World/Patch")
    mat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
    assert mat.GetPath() == WMAT  # derived, not the input's
    surf = UsdShade.Shader(stage.GetPrimAtPath(f"{WMAT}/Surface"))
    # every other input kept
    assert surf.GetInput("roughness").Get() == pytest.approx(0.42)
    assert tuple(surf.GetInput("diffuseColor").Get()) == pytest.approx((0.7, 0.5, 0.4))
    src_n = surf.GetInput("normal").GetConnectedSources()[0][0]
    ntex = UsdShade.Shader(src_n.source.GetPrim())
    assert ntex.GetIdAttr().Get() == "UsdUVTexture"
    f = ntex.GetInput("file").GetAttr()
    assert f.GetTimeSamples() == []
    assert f.Get().path == "./out_textures/Patch/normal.exr"
    assert (tmp_path / f.Get().path).is_file()
    reader = ntex.GetInput("st").GetConnectedSources()[0][0].source
    varname = UsdShade.Shader(reader.GetPrim()).GetInput("varname")
    assert varname.GetTypeName() == Sdf.ValueTypeNames.String and varname.Get() == "st"
    disp = surf.GetInput("displacement").GetConnectedSources()[0][0].source
    assert UsdShade.Shader(disp.GetPrim()).GetInput("file").Get().path.endswith("height.exr")
    poly = np.asarray(mesh.GetAttribute("skinWrinkles:curve:line:polyline").Get())
    assert len(poly) > 10
    assert np.allclose(poly[0], [0.15, 0.5], atol=1e-5)
    assert np.allclose(poly[-1], [0.85, 0.5], atol=1e-5)
    assert mesh.GetAttribute("skinWrinkles:heightMap").Get().path.endswith("height.exr")
    assert mesh.GetRelationship("skinWrinkles:material").GetTargets() == [mat.GetPath()]
    guides = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/Patch_skinWrinkleGuides"))
    gp = np.asarray(guides.GetPointsAttr().Get())
    assert guides.GetPurposeAttr().Get() == "guide" and len(gp) == len(poly)
    assert np.allclose(gp[:, 1], 2.0, atol=1e-4) and np.allclose(gp[:, 2], 0.0)  # on the line


def test_static_heights_furrow_at_the_line_and_zero_outside_the_band(tmp_path):
    src = patch_stage(tmp_path / "in.usda", band=0.4)
    process_stage(src, tmp_path / "out.usda", resolution=RES)
    h = read(tmp_path / "out_textures" / "Patch" / "height.exr")[..., 0]
    # the line is at t = 0.5 → row 32 (rows 31/32 straddle it); 0.4 cm = 0.4/4*0.98 uv
    band_px = 0.4 / 4.0 / 0.98 * RES
    rows = np.arange(RES) + 0.5
    dist = np.abs(rows - RES * 0.5)
    cols = slice(int(0.3 * RES), int(0.7 * RES))
    line = h[(dist < 1.0), cols]
    assert line.max() < -0.01  # furrow of depth 0.02 at the line
    outside = h[dist > band_px + 1.5][:, cols]
    assert np.all(outside == 0.0)  # no micro levels: exactly zero outside the band
    crest = h[np.abs(dist - band_px / 2) < 1.0, cols]
    assert crest.max() == pytest.approx(0.05, rel=0.1)  # static bulgeHeight


def test_material_created_when_none_is_bound(tmp_path):
    src = patch_stage(tmp_path / "in.usda", material=False)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    no_errors(s)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mat, _ = UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/World/Patch")).ComputeBoundMaterial()
    assert mat
    surf = mat.ComputeSurfaceSource()[0]
    assert surf.GetIdAttr().Get() == "UsdPreviewSurface"
    assert surf.GetInput("normal").HasConnectedSource()


def test_png_normal_maps_get_scale_and_bias(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, fmt="png")
    no_errors(s)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    ntex = UsdShade.Shader(stage.GetPrimAtPath(f"{WMAT}/skinWrinkles_normalTex"))
    assert tuple(ntex.GetInput("scale").Get()) == (2, 2, 2, 1)
    assert tuple(ntex.GetInput("bias").Get()) == (-1, -1, -1, 0)
    assert ntex.GetInput("sourceColorSpace").Get() == "raw"
    htex = UsdShade.Shader(stage.GetPrimAtPath(f"{WMAT}/skinWrinkles_heightTex"))
    sc, bi = htex.GetInput("scale").Get()[0], htex.GetInput("bias").Get()[0]
    hp = read(tmp_path / "out_textures" / "Patch" / "height.png")[..., 0] * sc + bi
    # the material's scale/bias decode the 16-bit PNG to the heights of an EXR bake
    process_stage(src, tmp_path / "exr.usda", resolution=RES, validate=False)
    he = read(tmp_path / "exr_textures" / "Patch" / "height.exr")[..., 0]
    assert np.allclose(hp, he, atol=sc / 65535.0)
    assert hp.min() < -0.01 and hp.max() > 0.04
    n = read(tmp_path / "out_textures" / "Patch" / "normal.png")
    assert n.shape == (RES, RES, 3)
    flat = n[2, 2] * 2 - 1  # far from the curve: (0, 0, 1)
    assert np.allclose(flat, [0, 0, 1], atol=2e-3)


def test_udim_two_tiles_two_textures(tmp_path):
    # UVs span s in [0.01, 1.97]: tiles 1001 and 1002; the curve crosses the border
    src = patch_stage(tmp_path / "in.usda", uv_span=2.0,
                      curve_uv=np.array([[0.3, 0.5], [1.0, 0.5], [1.7, 0.5]]))
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    no_errors(s)
    tex = sorted(p.name for p in (tmp_path / "out_textures" / "Patch").iterdir()
                 if not p.name.startswith("."))  # not the hidden claim (issue 11)
    assert tex == ["height.1001.exr", "height.1002.exr", "normal.1001.exr", "normal.1002.exr"]
    independently_valid(tmp_path / "out.usda")
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    f = stage.GetPrimAtPath(f"{WMAT}/skinWrinkles_heightTex").GetAttribute(
        "inputs:file").Get()
    assert f.path == "./out_textures/Patch/height.<UDIM>.exr"
    for tile in ("1001", "1002"):
        h = read(tmp_path / "out_textures" / "Patch" / f"height.{tile}.exr")[..., 0]
        assert h.min() < -0.01 and h.max() > 0.03  # the curve's furrow and bulge in both


# ---------------------------------------------------------------------------------
# dynamic bake (issue #5)
# ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def forehead_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("forehead")
    src = forehead.build(d, frames=8, resolution=RES)
    files = {p: digest(p) for p in d.iterdir()}
    s = process_stage(src, d / "out.usda", resolution=RES)
    return d, src, s, files


def test_every_frame_has_textures_and_input_untouched(forehead_run):
    d, src, s, files = forehead_run
    assert s.frames == [float(f) for f in range(9)]
    for t in range(9):
        for kind in ("height", "normal"):
            assert (d / "out_textures" / "Skin" / f"{kind}.{t:04d}.exr").is_file()
    for p, h in files.items():
        assert digest(p) == h
    no_errors(s)
    independently_valid(d / "out.usda")
    stage = Usd.Stage.Open(str(d / "out.usda"))
    tex = stage.GetPrimAtPath("/Forehead/Looks/SkinMat_Skin_skinWrinkles/skinWrinkles_normalTex")
    attr = tex.GetAttribute("inputs:file")
    assert attr.GetTimeSamples() == [float(t) for t in range(9)]
    for t in range(9):
        assert (d / attr.Get(t).path).is_file()
    assert stage.GetTimeCodesPerSecond() == 24
    assert stage.GetEndTimeCode() == 8
    # the big samples live in the crate layer beneath the small root
    assert (d / "out.data.usdc").is_file()
    assert "timeSamples" not in (d / "out.usda").read_text()


def test_heights_follow_compression_across_the_wrinkles(forehead_run):
    d, _, s, _ = forehead_run
    stage = Usd.Stage.Open(str(d / "out.usda"))
    mesh = stage.GetPrimAtPath("/Forehead/Skin")
    for name in ("browLineLow", "browLineHigh"):
        poly = np.asarray(mesh.GetAttribute(f"skinWrinkles:curve:{name}:polyline").Get())
        hs = mesh.GetAttribute(f"skinWrinkles:curve:{name}:heights")
        ss = mesh.GetAttribute(f"skinWrinkles:curve:{name}:strains")
        assert np.all(np.asarray(hs.Get(0)) == 0.0)  # relaxed
        assert np.all(np.asarray(hs.Get(8)) == 0.0)
        peak = np.asarray(hs.Get(4))
        assert peak.max() > 0.05
        # the deformation moves y only: each triangle's vertical stretch is the secant
        # (y'(y1) − y'(y0))/(y1 − y0) of its grid row (on the forehead z = −x²/40)
        xy = forehead.uv_to_rest_xy(poly)
        y = xy[:, 1]
        rows = np.linspace(0.0, forehead.HEIGHT, forehead.NY)
        k = np.clip(np.searchsorted(rows, y) - 1, 0, len(rows) - 2)
        y0, y1 = rows[k], rows[k + 1]

        def moved(v):
            return forehead.deform(np.stack([np.zeros_like(v), v, np.zeros_like(v)], 1),
                                   forehead.amount(4, 8))[:, 1]

        # issue 21: the wrinkling strain across the curve, from the strain tensor
        # interpolated over the surface. The motion is along y only, so every face's
        # Green–Lagrange tensor is c·ŷŷᵀ, c = ½(λy² − 1) of its row; a vertex takes the
        # area-weighted mean of its faces (the two rows around it, equal areas), a
        # sample the linear interpolation between its row's vertices. In the rest
        # tangent frame (t along the curve, a across) the tensor is rank one: principal
        # strains 0 and sqrt(1 + 2 c p²) − 1, p² = t_y² + a_y², so the drive is
        # −(ε2 + ν·0), its direction ŷ projected, and the wrinkling strain across the
        # curve drive·a_y²/p²
        lam_rows = (moved(rows[1:]) - moved(rows[:-1])) / np.diff(rows)
        c_rows = 0.5 * (lam_rows ** 2 - 1.0)
        c_vert = np.r_[c_rows[0], 0.5 * (c_rows[:-1] + c_rows[1:]), c_rows[-1]]
        f = (y - y0) / (y1 - y0)
        c_s = (1 - f) * c_vert[k] + f * c_vert[k + 1]
        tan = np.gradient(xy, axis=0)
        t3 = np.stack([tan[:, 0], tan[:, 1], tan[:, 0] * (-xy[:, 0] / 20.0)], 1)
        t3 /= np.linalg.norm(t3, axis=1, keepdims=True)
        nrm = np.stack([xy[:, 0] / 20.0, np.zeros(len(xy)), np.ones(len(xy))], 1)
        a = np.cross(nrm, t3)
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        p2 = t3[:, 1] ** 2 + a[:, 1] ** 2
        eps2 = np.sqrt(1.0 + 2.0 * c_s * p2) - 1.0
        wrinkling = np.clip(-eps2, 0.0, None) * a[:, 1] ** 2 / p2
        got = np.asarray(ss.Get(4))
        assert np.allclose(got, -wrinkling, atol=5e-4)
        # and the height is the l_b² = l² + d² bulge beyond the onset (unauthored
        # threshold: ¼(3/r)^⅔ of the default stiffness ratio r = 10), softened over
        # w = 0.02, gained and capped
        c0, w = 0.25 * (3 / 10) ** (2 / 3), 0.02
        e = np.clip(-got - c0, 0.0, None)
        es = np.where(e < w, e * e / (2 * w), e - w / 2)
        d_ = np.minimum(0.6 * 0.35 * np.sqrt(es * (2 * (1 - c0) - es)), 0.12)
        assert np.allclose(peak, d_, atol=1e-5)
        mid = [float(np.asarray(hs.Get(t)).max()) for t in range(9)]
        assert mid[0] < mid[2] < mid[4] and mid[4] > mid[6] > mid[8]


def test_primvars_and_guides(forehead_run):
    d, _, _, _ = forehead_run
    stage = Usd.Stage.Open(str(d / "out.usda"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Forehead/Skin"))
    pv = UsdGeom.PrimvarsAPI(mesh)
    n_faces = len(mesh.GetFaceVertexCountsAttr().Get())
    n_pts = len(mesh.GetPointsAttr().Get(0))
    strain = pv.GetPrimvar("skinWrinkles:strain")
    assert strain.GetInterpolation() == "uniform"
    e = np.asarray(strain.Get(4))
    assert e.shape == (n_faces, 2)
    assert np.all(e[:, 0] >= e[:, 1] - 1e-7)  # larger first
    assert e[:, 1].min() < -0.2 and np.abs(np.asarray(strain.Get(0))).max() < 1e-5
    direc = np.asarray(pv.GetPrimvar("skinWrinkles:strainDirection").Get(4))
    most = np.argmin(e[:, 1])
    assert abs(direc[most][1]) > 0.99  # vertical compression
    comp = pv.GetPrimvar("skinWrinkles:compression")
    assert comp.GetInterpolation() == "vertex"
    c = np.asarray(comp.Get(4))
    assert c.shape == (n_pts,) and c.min() >= 0 and c.max() > 0.2
    guides = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Forehead/Skin_skinWrinkleGuides"))
    assert guides.GetPurposeAttr().Get() == "guide"
    g0 = np.asarray(guides.GetPointsAttr().Get(0))
    g4 = np.asarray(guides.GetPointsAttr().Get(4))
    assert g0.shape == g4.shape and len(g0) == sum(guides.GetCurveVertexCountsAttr().Get())
    # the lines follow the deformed surface: they moved down with the compression
    assert g4[:, 1].mean() < g0[:, 1].mean() - 0.1


def test_frames_differ_only_inside_the_bands(forehead_run):
    d, _, _, _ = forehead_run
    tdir = d / "out_textures" / "Skin"
    h0, h4 = read(tdir / "height.0000.exr")[..., 0], read(tdir / "height.0004.exr")[..., 0]
    n0, n4 = read(tdir / "normal.0000.exr"), read(tdir / "normal.0004.exr")
    stage = Usd.Stage.Open(str(d / "out.usda"))
    mesh = stage.GetPrimAtPath("/Forehead/Skin")
    polys = [np.asarray(mesh.GetAttribute(f"skinWrinkles:curve:{n}:polyline").Get())
             for n in ("browLineLow", "browLineHigh")]
    from scipy.spatial import cKDTree

    pts = np.concatenate([np.stack([p[:, 0] * RES, (1 - p[:, 1]) * RES], 1) for p in polys])
    jj, ii = np.meshgrid(np.arange(RES) + 0.5, np.arange(RES) + 0.5)
    dist, _ = cKDTree(pts).query(np.stack([jj.ravel(), ii.ravel()], 1))
    dist = dist.reshape(RES, RES)
    band_px = 0.35 / forehead.WIDTH * 0.9 * RES
    changed = np.abs(h4 - h0) > 0
    assert changed.any()
    assert not changed[dist > band_px + 1.5].any()
    nchanged = np.abs(n4 - n0).max(axis=-1) > 0
    assert nchanged.any() and not nchanged[dist > band_px + 3.0].any()
    # issue 21: an expressive line is a crease (valley on the line, shoulders beside
    # it), so the bulge shows in the relief's range, not only in its maximum
    assert h4.max() - h4.min() > h0.max() - h0.min() + 0.05


def test_jobs_give_byte_identical_outputs(tmp_path):
    src = forehead.build(tmp_path / "in", frames=4, resolution=32)
    outs = []
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        out.mkdir()
        process_stage(src, out / "out.usda", resolution=32, jobs=jobs, validate=False)
        outs.append(out)
    files1 = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*")
                    if p.is_file() and not p.name.startswith("."))  # not the claims
    files2 = sorted(p.relative_to(outs[1]) for p in outs[1].rglob("*")
                    if p.is_file() and not p.name.startswith("."))
    # 2 layers, 2 textures per frame, and the static band image of the views variant set
    assert files1 == files2 and len(files1) == 2 + 2 * 5 + 1
    for rel in files1:
        assert digest(outs[0] / rel) == digest(outs[1] / rel), rel
    # textures (workers or not) and layers get a new file's ordinary permissions,
    # not the 0600 of the temporary files they are renamed from
    umask = os.umask(0o022)
    os.umask(umask)
    for out in outs:
        for rel in files1:
            assert os.stat(out / rel).st_mode & 0o777 == 0o666 & ~umask, rel


def test_farm_chunks_then_merge_equal_one_run(tmp_path):
    """Chunks (textures only) + a final --reuse-textures run == one run, with smoothing."""
    src = forehead.build(tmp_path / "in", frames=4, resolution=32)
    one = tmp_path / "one"
    one.mkdir()
    process_stage(src, one / "out.usda", resolution=32, validate=False, smooth=3)
    farm = tmp_path / "farm"
    farm.mkdir()
    tex = farm / "out_textures"
    process_stage(src, None, textures_dir=tex, frames="0:1", resolution=32, write_layer=False,
                  smooth=3)
    process_stage(src, None, textures_dir=tex, frames="2:4", resolution=32, write_layer=False,
                  smooth=3)
    assert not (farm / "out.usda").exists()
    stamp = {p: p.stat().st_mtime_ns for p in tex.rglob("*.exr")}
    assert len(stamp) == 10
    process_stage(src, farm / "out.usda", resolution=32, reuse_textures=True, validate=False,
                  smooth=3)
    assert {p: p.stat().st_mtime_ns for p in tex.rglob("*.exr")} == stamp  # reused
    for p in (one / "out_textures").rglob("*.exr"):
        assert digest(p) == digest(tex / p.relative_to(one / "out_textures"))
    assert digest(one / "out.usda") == digest(farm / "out.usda")


def _wait_for_textures(p: subprocess.Popen, tdir: Path, n: int = 2, timeout: float = 60
                       ) -> None:
    """Wait until the running ``process`` command ``p`` has written ``n`` height
    textures into ``tdir`` (or ended, or ``timeout`` seconds passed)."""
    deadline = time.time() + timeout
    while time.time() < deadline and p.poll() is None:
        if tdir.is_dir() and len(list(tdir.glob("height.*.exr"))) >= n:
            return
        time.sleep(0.02)


def test_interrupted_run_leaves_no_layer(tmp_path, monkeypatch):
    src = forehead.build(tmp_path / "in", frames=6, resolution=32)
    calls = {"n": 0}
    real = workers.bake_frame

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(workers, "bake_frame", flaky)
    with pytest.raises(KeyboardInterrupt):
        process_stage(src, tmp_path / "out.usda", resolution=32)
    assert not (tmp_path / "out.usda").exists()
    assert not (tmp_path / "out.data.usdc").exists()
    assert not list(tmp_path.glob(".out*"))  # no temporary layer left behind


@pytest.mark.subprocess
@pytest.mark.slow
def test_sigterm_mid_frames_never_leaves_a_dangling_layer(tmp_path):
    src = forehead.build(tmp_path / "in", frames=24, resolution=384)
    out = tmp_path / "out.usda"
    env = dict(os.environ)
    p = subprocess.Popen([sys.executable, "-m", "usdskin_wrinkles", "-q", "process", str(src),
                          "-o", str(out)], env=env,
                         stderr=subprocess.PIPE)
    tdir = tmp_path / "out_textures" / "Skin"
    _wait_for_textures(p, tdir)
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
    p.wait(60)
    if out.exists():  # it finished before the signal: then it must be complete
        stage = Usd.Stage.Open(str(out))
        attr = stage.GetPrimAtPath(
            "/Forehead/Looks/SkinMat_Skin_skinWrinkles/skinWrinkles_heightTex"
        ).GetAttribute("inputs:file")
        for t in attr.GetTimeSamples():
            assert (tmp_path / attr.Get(t).path).is_file()
    else:
        assert p.returncode != 0
        assert not (tmp_path / "out.data.usdc").exists()
        print("interrupted after", len(list(tdir.glob("height.*.exr"))), "frames")


# ---------------------------------------------------------------------------------
# bad input: one clear line naming the prim (and frame), non-zero exit, no NaN
# ---------------------------------------------------------------------------------


def _cli(args, capsys) -> tuple[int, str]:
    rc = cli_main([str(a) for a in args])
    err = capsys.readouterr().err.strip().splitlines()
    return rc, (err[-1] if err else "")


def test_output_equal_to_input(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda")
    before = digest(src)
    rc, line = _cli(["process", src, "-o", src], capsys)
    assert rc != 0 and "OUTPUT must differ from INPUT" in line
    assert digest(src) == before


def test_unparseable_input_gives_one_line_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\n(\n    defaultPrim = \"World\"\n)\ndef Mesh \"X\" {\n"
                   "    float3[] points = [(0, 0, 0\n")
    rc = cli_main(["process", str(bad), "-o", str(tmp_path / "out.usda")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1, err
    assert "bad.usda" in err[0]
    assert not (tmp_path / "out.usda").exists()
    assert not (tmp_path / "out_textures").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.usda"]


@pytest.mark.parametrize("args,needle", [
    (["--resolution", "0"], "--resolution: 0 is outside [8, 65536]"),
    (["--resolution", "4"], "--resolution: 4 is outside [8, 65536]"),
    (["--resolution", "65537"], "--resolution: 65537 is outside [8, 65536]"),
    (["--smooth", "-3"], "--smooth must be >= 0"),
])
def test_bad_resolution_and_smooth_are_rejected(tmp_path, capsys, args, needle):
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive")
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "out.usda"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "out.usda").exists()
    assert not (tmp_path / "out_textures").exists()


def test_process_stage_rejects_resolution_zero_and_negative_smooth(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    with pytest.raises(WrinkleError, match=r"--resolution: 0 is outside \[8, 65536\]"):
        process_stage(src, tmp_path / "out.usda", resolution=0)
    with pytest.raises(WrinkleError, match=r"--resolution: 2.5 is not an integer"):
        process_stage(src, tmp_path / "out.usda", resolution=2.5)  # never truncated
    with pytest.raises(WrinkleError, match="smooth must be >= 0"):
        process_stage(src, tmp_path / "out.usda", resolution=RES, smooth=-3)
    assert not (tmp_path / "out.usda").exists()


def test_unwritable_texture_dir(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda")
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    rc, line = _cli(["process", src, "-o", tmp_path / "out.usda", "--textures",
                     blocker / "tex"], capsys)
    assert rc != 0 and "not writable" in line and "file.txt" in line
    assert not (tmp_path / "out.usda").exists()


def test_frames_without_samples(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive")
    rc, line = _cli(["process", src, "-o", tmp_path / "out.usda", "--frames", "50:60",
                     "--resolution", RES], capsys)
    assert rc != 0 and "/World/Patch" in line and "no time samples" in line and "50" in line
    assert not (tmp_path / "out_textures").exists()


def test_failed_run_removes_only_the_folders_it_created(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive",
                      extra=_bad_points(lambda p: p[:-3]))
    # a new nested folder is removed entirely ...
    rc, _ = _cli(["process", src, "-o", tmp_path / "out.usda", "--textures",
                  tmp_path / "new" / "deeper" / "tex", "--resolution", RES], capsys)
    assert rc != 0 and not (tmp_path / "new").exists()
    # ... a folder that was already there stays, with what it held
    keep = tmp_path / "shared_tex"
    keep.mkdir()
    (keep / "other.txt").write_text("x")
    rc, _ = _cli(["process", src, "-o", tmp_path / "out.usda", "--textures", keep,
                  "--resolution", RES], capsys)
    assert rc != 0 and sorted(p.name for p in keep.iterdir()) == ["other.txt"]
    empty = tmp_path / "empty_tex"
    empty.mkdir()
    rc, _ = _cli(["process", src, "-o", tmp_path / "out.usda", "--textures", empty,
                  "--resolution", RES], capsys)
    assert rc != 0 and empty.is_dir() and list(empty.iterdir()) == []


def _bad_points(value_fn):
    def extra(stage, mesh):
        pts = np.asarray(mesh.GetPointsAttr().Get(), np.float64)
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(value_fn(pts).astype(np.float32)), 3)
    return extra


@pytest.mark.parametrize("fn,needle", [
    (lambda p: p[:-3], "point count changed"),
    (lambda p: np.where(np.arange(len(p))[:, None] == 7, np.nan, p), "NaN"),
    (lambda p: np.where(np.arange(len(p))[:, None] == 7, np.inf, p), "inf"),
    (lambda p: np.where(np.arange(len(p))[:, None] == 7, -np.inf, p), "inf"),
])
def test_bad_points_name_prim_and_frame(tmp_path, capsys, fn, needle):
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive",
                      extra=_bad_points(fn))
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "out.usda"), "--resolution",
                   str(RES)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if "error" in ln]
    assert len(errors) == 1, err  # one error line (the log may add info lines)
    line = errors[0]
    assert rc != 0 and "/World/Patch" in line and "frame 3" in line and needle in line
    assert not (tmp_path / "out.usda").exists()
    assert not (tmp_path / "out_textures").exists()  # the failed run leaves no folder


def _set_curve(**values):
    def extra(stage, mesh):
        for k, v in values.items():
            a = mesh.GetPrim().GetAttribute(f"skinWrinkles:curve:line:{k}")
            if k == "points":
                a = mesh.GetPrim().CreateAttribute("skinWrinkles:curve:line:points",
                                                   Sdf.ValueTypeNames.Point3fArray)
                mesh.GetPrim().GetAttribute("skinWrinkles:curve:line:uvPoints").Clear()
            a.Set(v)
    return extra


@pytest.mark.parametrize("values,needle", [
    ({"uvPoints": Vt.Vec2fArray([(0.5, 0.5)])}, "uvPoints: has 1 control point"),
    ({"bandSize": 0.0}, "bandSize: 0 is outside (0, inf)"),
    ({"bandSize": -1.0}, "bandSize: -1 is outside (0, inf)"),
    ({"uvPoints": Vt.Vec2fArray([(0.5, 0.5), (1.5, 0.5)])}, "outside every UV island"),
    ({"points": Vt.Vec3fArray([(1, 1, 0), (2, 1, 3.0)])}, "from the surface"),
])
def test_bad_curves_name_prim_and_curve(tmp_path, capsys, values, needle):
    src = patch_stage(tmp_path / "in.usda", extra=_set_curve(**values))
    rc, line = _cli(["process", src, "-o", tmp_path / "out.usda", "--resolution", RES], capsys)
    assert rc != 0, line
    assert "/World/Patch" in line and "skinWrinkles:curve:line" in line and needle in line


@pytest.mark.parametrize("values,prop", [
    ({"gain": float("nan")}, "gain"),
    ({"threshold": float("nan")}, "threshold"),
    ({"deviation": -0.1}, "deviation"),
])
def test_invalid_curve_values_are_rejected_before_any_work(tmp_path, capsys, values, prop):
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive",
                      extra=_set_curve(**values))
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "out.usda"), "--resolution",
                   str(RES)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1, err
    assert f"/World/Patch.skinWrinkles:curve:line:{prop}" in err[0]
    assert ("nan" in err[0].lower()) if prop != "deviation" else ("-0.1" in err[0])
    assert not (tmp_path / "out.usda").exists()


def test_no_uvs_with_projection_uv(tmp_path, capsys):
    def extra(stage, mesh):
        UsdGeom.PrimvarsAPI(mesh).RemovePrimvar("st")
    src = patch_stage(tmp_path / "in.usda", extra=extra)
    rc, line = _cli(["process", src, "-o", tmp_path / "out.usda"], capsys)
    assert rc != 0 and "/World/Patch" in line and "primvars:st" in line


def test_planar_projection_authors_uvs(tmp_path):
    def extra(stage, mesh):
        UsdGeom.PrimvarsAPI(mesh).RemovePrimvar("st")
        mesh.GetPrim().GetAttribute("skinWrinkles:projection").Set("planar")
    src = patch_stage(tmp_path / "in.usda", extra=extra)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    no_errors(s)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    st = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Patch")).GetPrimvar("st")
    assert st and st.GetInterpolation() == "faceVarying" and len(st.Get()) == 20 * 20 * 4
    # planar along z of the flat patch: s, t follow x, y with one uniform scale
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Patch"))
    pts = np.asarray(mesh.GetPointsAttr().Get())[np.asarray(mesh.GetFaceVertexIndicesAttr().Get())]
    uv = np.asarray(st.Get())
    assert np.allclose(uv, (pts[:, :2] - pts[:, :2].min(0)) / 4.0, atol=1e-6)
    src_stage = Usd.Stage.Open(str(src))
    src_st = UsdGeom.PrimvarsAPI(src_stage.GetPrimAtPath("/World/Patch")).GetPrimvar("st")
    assert not src_st  # authored in the output layer only


def test_degenerate_and_zero_area_faces_warn_and_write_no_nan(tmp_path, caplog):
    def extra(stage, mesh):
        uv = np.asarray(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").Get(), np.float64)
        uv[0] = uv[1]  # face 0 gets a degenerate UV triangle... and face 0's corner
        UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").Set(Vt.Vec2fArray.FromNumpy(
            uv.astype(np.float32)))
        pts = np.asarray(mesh.GetPointsAttr().Get(), np.float64)
        n = 21
        pts[n * 20 + 20] = pts[n * 20 + 19]  # last quad collapses to zero area at rest
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
        for t in range(3):
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(
                (pts * [1, 1 - 0.1 * t, 1]).astype(np.float32)), t)
    src = patch_stage(tmp_path / "in.usda", kind="expressive", extra=extra)
    caplog.set_level(logging.WARNING, logger="usdskin_wrinkles")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    assert "degenerate UV" in caplog.text and "zero-area rest faces" in caplog.text
    zero_area = [r for r in caplog.records if "zero-area rest face" in r.getMessage()]
    assert len(zero_area) == 1 and "/World/Patch" in zero_area[0].getMessage()  # once
    for p in s.textures:
        assert np.all(np.isfinite(read(p)))
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    e = np.asarray(UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Patch"))
                   .GetPrimvar("skinWrinkles:strain").Get(2))
    assert np.all(np.isfinite(e))


def test_micro_level_too_fine_warns_once(tmp_path, caplog):
    def extra(stage, mesh):
        mesh.GetPrim().GetAttribute("skinWrinkles:micro:cellSize").Set(0.5)  # 8 texels
        mesh.GetPrim().GetAttribute("skinWrinkles:micro:levels").Set(4)
    src = patch_stage(tmp_path / "in.usda", micro_levels=4, extra=extra)
    caplog.set_level(logging.WARNING, logger="usdskin_wrinkles.pipeline.process")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    msgs = [r.getMessage() for r in caplog.records if "finer than 2 texels" in r.getMessage()]
    assert len(msgs) == 1 and "/World/Patch" in msgs[0] and "level 3" in msgs[0]
    h = read(s.textures[0])[..., 0]
    assert h.max() > 0  # the resolvable levels were baked


def test_no_rest_pose(tmp_path, capsys):
    def extra(stage, mesh):
        mesh.GetPointsAttr().Clear()
    src = patch_stage(tmp_path / "in.usda", extra=extra)
    rc, line = _cli(["process", src, "-o", tmp_path / "out.usda"], capsys)
    assert rc != 0 and "/World/Patch" in line and "no rest pose" in line


def test_errors_are_wrinkle_errors(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    with pytest.raises(WrinkleError):
        process_stage(src, src)


def test_blend_shape_animation_drives_wrinkles(tmp_path):
    """A UsdSkel blend shape that squashes the sheet across the curve by s = 0.7 at full
    weight: heights follow l_b² = l² + d² beyond the default buckling threshold (the
    onset strain c0 = ¼(3/r)^⅔ of the default stiffness ratio r = 10, issue 21) with the
    default softening w = 0.02 (issue 13; docs/macro.md):
    d = l0·sqrt((1 − c0)² − (1 − c0 − e_s)²), e_s = e − w/2 for e = c − c0 ≥ w, where
    c = 0.3·weight is the drive (uniaxial compression across the curve, nothing along
    it: the full compression, docs/look.md)."""

    path = patch_stage(tmp_path / "bs.usda", kind="expressive", band=0.4)
    stage = Usd.Stage.Open(str(path))
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)
    stage.SetTimeCodesPerSecond(24)
    root = stage.GetPrimAtPath("/World")
    root.SetTypeName("SkelRoot")
    skel, _anim = one_joint_blend_shape_rig(stage, "/World/Skel", ["squash"],
                                            {0: 0.0, 1: 0.5, 2: 1.0})
    mesh = stage.GetPrimAtPath("/World/Patch")
    bind_squash_blend_shape(stage, mesh, skel, 0.7 - 1.0)
    mesh.GetAttribute("skinWrinkles:curve:line:bulgeHeight").Set(1.0)  # no cap
    stage.GetRootLayer().Save()
    s = process_stage(path, tmp_path / "out.usda", resolution=RES)
    no_errors(s)
    assert s.frames == [0.0, 1.0, 2.0]
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    hs = out.GetPrimAtPath("/World/Patch").GetAttribute("skinWrinkles:curve:line:heights")
    c0 = 0.25 * (3 / 10) ** (2 / 3)
    for t, w in ((0, 0.0), (1, 0.5), (2, 1.0)):
        c = 0.3 * w
        es = max(c - c0 - 0.01, 0.0)  # e − w/2, e = c − c0 ≥ w here (or 0 at rest)
        lb = 1 - c0
        assert np.allclose(np.asarray(hs.Get(t)), 0.4 * np.sqrt(lb**2 - (lb - es)**2),
                           atol=1e-5)


def test_two_meshes_sharing_a_name_and_a_material(tmp_path):
    """Same-named meshes get separate texture folders; a material bound to both is left
    as it is, and each mesh gets its own derived material that specializes it (every
    input kept)."""
    def extra(stage, mesh):
        from pxr import Sdf as _Sdf

        UsdGeom.Xform.Define(stage, "/World/B")
        _Sdf.CopySpec(stage.GetRootLayer(), "/World/Patch", stage.GetRootLayer(),
                      "/World/B/Patch")
        stage.GetPrimAtPath("/World/B/Patch").GetAttribute("points").Set(
            Vt.Vec3fArray.FromNumpy((np.asarray(mesh.GetPointsAttr().Get()) + [5, 0, 0])
                                    .astype(np.float32)))
    src = patch_stage(tmp_path / "in.usda", extra=extra)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    no_errors(s)
    folders = sorted(p.name for p in (tmp_path / "out_textures").iterdir())
    assert folders == ["World_B_Patch", "World_Patch"]
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mats = {}
    for path in ("/World/Patch", "/World/B/Patch"):
        mat, _ = UsdShade.MaterialBindingAPI(stage.GetPrimAtPath(path)).ComputeBoundMaterial()
        mats[path] = mat
        surf = mat.ComputeSurfaceSource()[0]
        assert surf.GetInput("roughness").Get() == pytest.approx(0.42)
        ntex = surf.GetInput("normal").GetConnectedSources()[0][0].source.GetPrim()
        f = ntex.GetAttribute("inputs:file").Get().path
        assert (tmp_path / f).is_file()
        assert Path(f).parent.name == ("World_Patch" if path == "/World/Patch"
                                       else "World_B_Patch")
    paths = {str(m.GetPath()) for m in mats.values()}
    assert len(paths) == 2 and "/World/Looks/Mat" not in paths
    for m in mats.values():
        assert m.GetBaseMaterialPath() == "/World/Looks/Mat"


def test_windowed_normals_equal_a_full_recompute(tmp_path):
    """The per-frame bake recomputes normals only in the bands' window; the result
    equals recomputing the whole normal map from the frame's height (then padding)."""
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import read_mesh_params

    src = forehead.build(tmp_path, frames=4, resolution=RES)
    stage = Usd.Stage.Open(str(src))
    prim = stage.GetPrimAtPath("/Forehead/Skin")
    rest = Deformer(prim).rest_points()
    md = read_mesh(prim, rest_points=rest)
    plan, _ = plan_mod.build_plan(read_mesh_params(prim), md, rest, RES, "exr", tmp_path, set())
    tp = plan.tiles[0]
    assert tp.window is not None
    heights = [np.linspace(0.0, 0.1, len(c.uv)) for c in plan.curves]
    height, normal = compose.compose_tile(tp, heights)
    full = textures.height_to_normal(height, tp.texel_size).reshape(-1, 3)[tp.pad_src]
    assert np.allclose(normal, full.reshape(normal.shape), atol=1e-6)
    # and bake_frame writes exactly that (restoring its in-place patch afterwards)
    before = tp.base_normal.copy()
    bake.bake_frame(plan, 2.0, heights)
    assert np.array_equal(tp.base_normal, before)
    written = read(tmp_path / "normal.0002.exr") * 2 - 1  # n·0.5 + 0.5 (unsigned EXR)
    assert np.allclose(written, normal, atol=1e-3)  # half float


def _marked_pids(mark: str) -> list[int]:
    """Processes whose environment holds ``mark`` (Linux /proc)."""
    pids = []
    for env in Path("/proc").glob("[0-9]*/environ"):
        try:
            if mark.encode() in env.read_bytes():
                pids.append(int(env.parent.name))
        except OSError:
            continue
    return pids


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")
@pytest.mark.subprocess
@pytest.mark.slow
def test_sigterm_with_workers_stops_them_and_leaves_no_layer(tmp_path):
    """--jobs 2: SIGTERM mid-frames stops the workers (and their fork server) too."""
    src = forehead.build(tmp_path / "in", frames=24, resolution=384)
    out = tmp_path / "out.usda"
    mark = f"SKIN_WRINKLES_TEST_MARK={os.getpid()}_{time.time_ns()}"
    env = dict(os.environ, SKIN_WRINKLES_TEST_MARK=mark.split("=", 1)[1])
    p = subprocess.Popen([sys.executable, "-m", "usdskin_wrinkles", "-q", "process", str(src),
                          "-o", str(out), "--jobs", "2"], env=env, stderr=subprocess.PIPE)
    tdir = tmp_path / "out_textures" / "Skin"
    _wait_for_textures(p, tdir)
    interrupted = p.poll() is None
    if interrupted:
        assert len(_marked_pids(mark)) >= 2  # the CLI and its workers are seen
        p.send_signal(signal.SIGTERM)
    p.wait(60)
    if interrupted and not out.exists():
        assert p.returncode != 0
        assert not (tmp_path / "out.data.usdc").exists()
    deadline = time.time() + 20
    while time.time() < deadline and _marked_pids(mark):
        time.sleep(0.1)
    assert _marked_pids(mark) == []  # no worker or fork server left running
