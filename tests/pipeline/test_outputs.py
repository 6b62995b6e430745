"""Portable outputs (issue 14): material displacement and bound, colour space,
texture formats (mipmaps, png8, DirectX), curve activations and engine masks."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from fixtures_stages import PATCH_RES as RES
from fixtures_stages import patch_stage
from fixtures_stages import read_pixels as read
from pxr import Sdf, Usd, UsdGeom, UsdShade

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.imagefiles import read_metadata
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

#: the wrinkle material derived from the input's /World/Looks/Mat
MAT = "/World/Looks/Mat_Patch_skinWrinkles"
BOUND_NAMES = ("primvars:karma:object:displacementbound",
               "primvars:ri:attributes:displacementbound:sphere",
               "primvars:arnold:disp_padding")


def png_chunks(path: Path) -> list[str]:
    b = path.read_bytes()[8:]
    out = []
    while b:
        n, = struct.unpack(">I", b[:4])
        out.append(b[4:8].decode())
        b = b[12 + n:]
    return out


# ---------------------------------------------------------------------------------
# item 1: portable material
# ---------------------------------------------------------------------------------


def test_displacement_height_connects_material_output_and_bound(tmp_path):
    src = patch_stage(tmp_path / "in.usda", micro_levels=1)  # ridge 0.003 by default
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, displacement="height")
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mat = UsdShade.Material(stage.GetPrimAtPath(MAT))
    surf = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/Surface"))
    src_out = mat.GetDisplacementOutput().GetConnectedSources()[0][0]
    assert src_out.source.GetPath() == surf.GetPath() and src_out.sourceName == "displacement"
    disp = surf.GetInput("displacement").GetConnectedSources()[0][0]
    htex = UsdShade.Shader(disp.source.GetPrim())
    assert disp.sourceName == "r" and htex.GetIdAttr().Get() == "UsdUVTexture"
    # renderers compute the displacement terminal the same way UsdShade does
    assert mat.ComputeDisplacementSource()[0].GetPath() == surf.GetPath()
    mesh = stage.GetPrimAtPath("/World/Patch")
    ridge = mesh.GetAttribute("skinWrinkles:micro:ridgeHeight").Get()
    curve = SkinWrinkleCurveAPI(mesh, "line")
    expected = ridge + curve.GetBulgeHeightAttr().Get() + curve.GetDepthAttr().Get()
    for name in BOUND_NAMES:
        pv = UsdGeom.Primvar(mesh.GetAttribute(name))
        assert pv.GetInterpolation() == UsdGeom.Tokens.constant
        assert pv.Get() == pytest.approx(expected, rel=1e-6)
    assert mesh.GetAttribute("primvars:arnold:disp_height").Get() == 1.0
    assert mesh.GetAttribute("primvars:arnold:disp_zero_value").Get() == 0.0
    # the largest height in the file is within the bound
    h = read(tmp_path / "out_textures" / "Patch" / "height.exr")
    assert np.abs(h).max() <= expected


def test_default_displacement_none_leaves_displacement_alone(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mat = UsdShade.Material(stage.GetPrimAtPath(MAT))
    surf = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/Surface"))
    assert not mat.GetDisplacementOutput().HasConnectedSource()
    inp = surf.GetInput("displacement")
    assert not inp or not inp.HasConnectedSource()
    assert surf.GetInput("normal").HasConnectedSource()
    mesh = stage.GetPrimAtPath("/World/Patch")
    assert not any(mesh.HasAttribute(n) for n in BOUND_NAMES)
    # the height maps are still written and named
    assert mesh.GetAttribute("skinWrinkles:heightMap").Get().path.endswith("height.exr")


def test_bad_displacement_option(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda")
    with pytest.raises(WrinkleError, match="--displacement"):
        process_stage(src, tmp_path / "out.usda", displacement="vector")
    assert cli_main(["process", str(src), "-o", str(tmp_path / "o.usda"),
                     "--format", "png", "--mipmap"]) == 2
    assert "--mipmap needs --format exr" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ["exr", "png", "png8"])
def test_colour_space_in_layer_and_files(tmp_path, fmt):
    src = patch_stage(tmp_path / "in.usda")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, fmt=fmt)
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    for kind in ("normal", "height"):
        tex = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_{kind}Tex"))
        f = tex.GetInput("file").GetAttr()
        assert f.HasColorSpace() and f.GetColorSpace() == "raw"
        assert tex.GetInput("sourceColorSpace").Get() == "raw"
    for p in s.textures:
        md = read_metadata(p)
        assert md["ColorSpace"] == "raw"
        if fmt == "exr":  # OpenEXR's colour interop id, read back by OpenImageIO
            assert md["colorspace"] == "data" and md["interop"] == "data"
        else:  # no sRGB, gAMA or cHRM chunk declares the data to be colour
            chunks = png_chunks(p)
            assert not {"sRGB", "gAMA", "cHRM", "iCCP"} & set(chunks)
            assert "tEXt" in chunks


# ---------------------------------------------------------------------------------
# item 3: texture formats
# ---------------------------------------------------------------------------------


@pytest.mark.parametrize("mip,ext", [(True, "exr"), ("tx", "tx")])
def test_mipmap_levels_read_back(tmp_path, mip, ext):
    src = patch_stage(tmp_path / "in.usda")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, mipmap=mip)
    assert s.validation_errors == []
    names = sorted(p.name for p in s.textures)
    assert names == [f"height.{ext}", f"normal.{ext}"]
    for p in s.textures:
        md = read_metadata(p)
        assert md["mip_levels"] == int(np.log2(RES)) + 1  # 64² ... 1²
        assert md["tile_width"] == 64 and md["tile_height"] == 64
        assert md["colorspace"] == "data"
        inp = oiio.ImageInput.open(str(p))
        assert inp.format_name() == "openexr"
        inp.close()
    # level 0 holds exactly the pixels of a scanline bake
    process_stage(src, tmp_path / "plain.usda", resolution=RES, validate=False)
    for kind in ("height", "normal"):
        a = read(tmp_path / "out_textures" / "Patch" / f"{kind}.{ext}")
        b = read(tmp_path / "plain_textures" / "Patch" / f"{kind}.exr")
        assert np.array_equal(a, b)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    tex = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_normalTex"))
    assert tex.GetInput("file").Get().path.endswith(f"normal.{ext}")


def test_png8_normal_maps_are_8_bit_and_decode_like_exr(tmp_path):
    src = patch_stage(tmp_path / "in.usda")
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, fmt="png8")
    assert s.validation_errors == []
    tdir = tmp_path / "out_textures" / "Patch"
    assert read_metadata(tdir / "normal.png")["format"] == "uint8"
    assert read_metadata(tdir / "height.png")["format"] == "uint16"
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    ntex = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_normalTex"))
    sc, bi = np.array(ntex.GetInput("scale").Get()), np.array(ntex.GetInput("bias").Get())
    n8 = read(tdir / "normal.png") * sc[:3] + bi[:3]
    process_stage(src, tmp_path / "exr.usda", resolution=RES, validate=False)
    ne = read(tmp_path / "exr_textures" / "Patch" / "normal.exr") * 2 - 1  # unsigned EXR
    assert np.abs(n8 - ne).max() <= 1.0 / 255 + 1e-3  # 8-bit rounding (half of 2/255)


@pytest.mark.parametrize("fmt", ["exr", "png8"])
def test_directx_flips_green(tmp_path, fmt):
    src = patch_stage(tmp_path / "in.usda")
    process_stage(src, tmp_path / "gl.usda", resolution=RES, fmt=fmt, validate=False)
    s = process_stage(src, tmp_path / "dx.usda", resolution=RES, fmt=fmt,
                      normal_convention="directx")
    assert s.validation_errors == []
    ext = "exr" if fmt == "exr" else "png"
    gl = read(tmp_path / "gl_textures" / "Patch" / f"normal.{ext}")
    dx = read(tmp_path / "dx_textures" / "Patch" / f"normal.{ext}")
    stage = Usd.Stage.Open(str(tmp_path / "dx.usda"))
    ntex = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_normalTex"))
    sc, bi = np.array(ntex.GetInput("scale").Get()), np.array(ntex.GetInput("bias").Get() or
                                                                  (0, 0, 0, 0))
    ggl, gdx = gl[..., 1] * 2 - 1, dx[..., 1] * 2 - 1  # both store n·0.5 + 0.5
    # 8 bits: 0 is stored as 128 in both files (n·127.5 + 128, floored), so the
    # decoded pair differs from exact negatives by at most 2/255; half floats in
    # [0.25, 1) round each stored value by at most 2⁻¹², i.e. 2⁻¹¹ once decoded
    tol = 2.0 ** -10 + 1e-6 if fmt == "exr" else 2.0 / 255 + 1e-6
    assert np.abs(ggl).max() > 0.1  # the bulge/furrow tilts the normals along t
    assert np.abs(gdx + ggl).max() <= tol  # the same bulge, opposite G
    assert np.array_equal(gl[..., [0, 2]], dx[..., [0, 2]])
    # the material's scale/bias decode the DirectX file to the OpenGL normal
    dec = dx * sc[:3] + bi[:3]
    assert np.abs(dec - (gl * 2 - 1)).max() <= tol


# ---------------------------------------------------------------------------------
# item 4: activations and engine masks
# ---------------------------------------------------------------------------------


def _two_curve_animated(path: Path) -> Path:
    def extra(stage, mesh):
        c = SkinWrinkleCurveAPI(mesh.GetPrim(), "line")
        c.GetBulgeHeightAttr().Set(1.0)  # no cap: the height follows the compression
        c.GetBandSizeAttr().Set(0.1)
        # no buckling threshold, no softening: the paper's d = l0·sqrt(1 - λ²) itself
        c.GetThresholdAttr().Set(0.0)
        c.GetSofteningAttr().Set(0.0)
        c.CreateFullDriveAttr(0.4)  # issue 22: activation 1 at a drive of 0.4
        c2 = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "upper")
        from pxr import Vt
        c2.CreateUvPointsAttr(Vt.Vec2fArray([(0.2, 0.8), (0.5, 0.8), (0.8, 0.8)]))
        c2.CreateTypeAttr("expressive")
        c2.CreateBandSizeAttr(0.2)
        c2.CreateDepthAttr(0.0)
        c2.CreateBulgeHeightAttr(0.05)  # capped from frame 1 on
        c2.CreateThresholdAttr(0.01)  # below frame 1's 10 % (the default onset is 11 %)
        c.GetDepthAttr().Set(0.0)

    return patch_stage(path, kind="expressive", animate=True, extra=extra)


@pytest.fixture(scope="module")
def masked_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("masks")
    src = _two_curve_animated(tmp / "in.usda")
    s = process_stage(src, tmp / "out.usda", resolution=RES, masks=True)
    return tmp, s


def test_activation_is_the_drive_over_full_drive_in_closed_form(masked_run):
    """Issue 22: a frame's activation is its own drive over ``fullDrive``. The patch
    is squeezed along y by ``s = 1 − 0.1 t`` with x unchanged: uniaxial compression
    ``(ε1, ε2) = (0, −0.1 t)`` whose drive across a horizontal line is ``0.1 t``
    (docs/look.md), so ``activationRaw = 0.1 t / fullDrive`` (``line``: authored 0.4;
    ``upper``: the default 0.2) and ``activation`` its clamp to [0, 1]: not the run's
    peak (``upper``'s height is capped from frame 1 on, its activation still grows)."""
    from usdskin_wrinkles.core.mechanics.activation import DEFAULT_FULL_DRIVE

    tmp, s = masked_run
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp / "out.usda"))
    mesh = stage.GetPrimAtPath("/World/Patch")
    frames = [0.0, 1.0, 2.0, 3.0, 4.0]
    assert s.frames == frames
    drive = 0.1 * np.array(frames)
    for name, full in (("line", 0.4), ("upper", DEFAULT_FULL_DRIVE)):
        attr = mesh.GetAttribute(f"skinWrinkles:curve:{name}:activation")
        raw_attr = mesh.GetAttribute(f"skinWrinkles:curve:{name}:activationRaw")
        assert attr.GetTimeSamples() == frames == raw_attr.GetTimeSamples()
        a = np.array([attr.Get(t) for t in frames])
        raw = np.array([raw_attr.Get(t) for t in frames])
        assert np.allclose(a, s.activations[("/World/Patch", name)], atol=1e-7)
        assert a[0] == 0.0 and raw[0] == 0.0
        assert np.allclose(raw, drive / full, rtol=0.01, atol=1e-6), name
        assert np.allclose(a, np.clip(drive / full, 0, 1), rtol=0.01, atol=1e-6), name
    # the capped curve's height is flat from frame 1 on; its activation is not
    up_h = s.curve_heights[("/World/Patch", "upper")]
    assert np.allclose(up_h[1:], up_h[1]) and s.activations[("/World/Patch", "upper")][1] < 0.6


def test_masks_pack_band_regions_times_activation(masked_run):
    tmp, s = masked_run
    tdir = tmp / "out_textures" / "Patch"
    assert len(s.masks) == 1
    entry = s.masks[0]
    assert entry["channels"] == ["line", "upper", None, None]
    assert entry["files"].endswith("mask.<frame>.exr")
    # texel centres in texture space (row 0 is t = 1)
    c = (np.arange(RES) + 0.5) / RES
    ss, tt = np.meshgrid(c, 1 - c)
    # band half-widths in UV: bandSize (cm) / 4 cm * 0.98 (the patch's UV scale)
    half = {"line": 0.1 / 4 * 0.98 * 1.0, "upper": 0.2 / 4 * 0.98}
    line_t = {"line": 0.5, "upper": 0.8}
    spans = {"line": (0.15, 0.85), "upper": (0.2, 0.8)}
    for fi, t in enumerate(s.frames):
        m = read(tdir / f"mask.{int(t):04d}.exr")
        assert m.shape == (RES, RES, 4)
        assert np.all(m[..., 2:] == 0)  # unused channels
        for k, name in enumerate(("line", "upper")):
            act = s.activations[("/World/Patch", name)][fi]
            ch = m[..., k]
            lo, hi = spans[name]
            inside = (np.abs(tt - line_t[name]) <= half[name] + 1.0 / RES) & \
                (ss >= lo - 1.0 / RES) & (ss <= hi + 1.0 / RES)
            assert not np.any(ch[~inside] > 0)  # only the curve's band
            assert ch.max() <= act + 1e-3
            if act == 0:
                assert not ch.any()
            else:
                # mid-curve, the weight is (1 + cos(π d / half)) / 2 of the distance d
                # of the texel centre from the line
                col = RES // 2
                d = np.abs(tt[:, col] - line_t[name]) / half[name]
                expected = act * np.where(d < 1, 0.5 * (1 + np.cos(np.pi * np.minimum(d, 1))),
                                          0.0)
                near = d < 0.8  # away from the band's rasterised edge
                assert near.sum() >= 2
                assert np.allclose(ch[near, col], expected[near], atol=0.03)


def test_masks_in_json(masked_run, tmp_path, capsys):
    tmp, _ = masked_run
    rc = cli_main(["process", str(tmp / "in.usda"), "-o", str(tmp_path / "o.usda"),
                   "--masks", "--resolution", str(RES), "--json", "--jobs", "1"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["ok"]
    assert doc["masks"][0]["channels"] == ["line", "upper", None, None]
    curves = {c["curve"]: c for c in doc["curves"]}
    assert curves["line"]["activation_attr"] == "skinWrinkles:curve:line:activation"
    assert curves["line"]["activation"][0] == 0.0
    assert max(curves["line"]["activation"]) == pytest.approx(1.0)
    assert doc["material"]["displacement"] == "none"


# ---------------------------------------------------------------------------------
# item 2: MaterialX
# ---------------------------------------------------------------------------------


@pytest.mark.parametrize("mode,fmt", [("both", "exr"), ("materialx", "png"),
                                      ("both", "png8")])
@pytest.mark.slow
def test_materialx_network_validates(tmp_path, mode, fmt):
    import MaterialX as mx

    from usdskin_wrinkles.usd.materialx import materialx_document, write_mtlx

    src = patch_stage(tmp_path / "in.usda", kind="expressive", animate=True)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, material=mode, fmt=fmt,
                      displacement="height", normal_convention="directx")
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    mat = UsdShade.Material(stage.GetPrimAtPath(MAT))
    surf = mat.GetSurfaceOutput("mtlx").GetConnectedSources()[0][0].source
    assert UsdShade.Shader(surf.GetPrim()).GetIdAttr().Get() == \
        "ND_UsdPreviewSurface_surfaceshader"
    disp = mat.GetDisplacementOutput("mtlx").GetConnectedSources()[0][0].source
    assert UsdShade.Shader(disp.GetPrim()).GetIdAttr().Get() == "ND_displacement_float"
    ids = {UsdShade.Shader(p).GetIdAttr().Get() for p in mat.GetPrim().GetChildren()
           if p.GetName().startswith("skinWrinkles_mtlx_")}
    assert {"ND_image_vector3", "ND_image_float", "ND_multiply_vector3", "ND_add_vector3",
            "ND_geompropvalue_vector2"} <= ids
    # the surface's normal is tangent space: no normal map node in front of it
    assert "ND_normalmap_float" not in ids
    ntex = stage.GetPrimAtPath(f"{MAT}/skinWrinkles_mtlx_normalTex").GetAttribute("inputs:file")
    assert ntex.GetColorSpace() == "raw"
    assert ntex.GetTimeSamples() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert ntex.Get(3).path.endswith(f"normal.0003.{'exr' if fmt == 'exr' else 'png'}")
    preview = stage.GetPrimAtPath(f"{MAT}/skinWrinkles_normalTex")
    assert bool(preview) == (mode == "both")
    for t in (0, 3):
        doc = materialx_document(stage, MAT, t)
        ok, why = doc.validate()
        assert ok, why
        path = tmp_path / f"net{t}.mtlx"
        write_mtlx(doc, path)
        back = mx.createDocument()
        mx.readFromXmlFile(back, str(path))
        img = back.getNode("skinWrinkles_mtlx_normalTex")
        assert img.getInputValue("file").endswith(f".{t:04d}.{'exr' if fmt == 'exr' else 'png'}")
        assert back.getNode("skinWrinkles_material").getType() == "material"


def test_materialx_document_rejects_a_wrong_input(tmp_path):
    from usdskin_wrinkles.usd.materialx import materialx_document

    src = patch_stage(tmp_path / "in.usda")
    process_stage(src, tmp_path / "out.usda", resolution=RES, material="materialx",
                  validate=False)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    from pxr import Sdf
    UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_mtlx_decodeOffset")).CreateInput(
        "bogus", Sdf.ValueTypeNames.Float).Set(1.0)
    with pytest.raises(ValueError, match="no input 'bogus'"):
        materialx_document(stage, MAT)
    # a type mismatch is caught by MaterialX's own validation
    stage.GetPrimAtPath(f"{MAT}/skinWrinkles_mtlx_decodeOffset").RemoveProperty("inputs:bogus")
    assert materialx_document(stage, MAT).validate()[0]
    UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_mtlx_decodeOffset")).GetInput(
        "in1").ConnectToSource(UsdShade.Shader(stage.GetPrimAtPath(
            f"{MAT}/skinWrinkles_mtlx_heightTex")).ConnectableAPI(), "out")
    ok, _ = materialx_document(stage, MAT).validate()
    assert not ok


# ---------------------------------------------------------------------------------
# item 6: strain in usdview (the variant set; the render is in test_outputs_render.py)
# ---------------------------------------------------------------------------------


def test_view_variant_set_binds_preview_purpose_materials(masked_run):
    tmp, s = masked_run
    stage = Usd.Stage.Open(str(tmp / "out.usda"))
    prim = stage.GetPrimAtPath("/World/Patch")
    vset = prim.GetVariantSets().GetVariantSet("skinWrinklesView")
    assert vset.GetVariantNames() == ["activation", "compression", "shaded"]
    assert vset.GetVariantSelection() == "shaded"

    def bound(purpose):
        mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(purpose)
        return str(mat.GetPath())

    assert bound(UsdShade.Tokens.preview) == MAT == bound(UsdShade.Tokens.allPurpose)
    vset.SetVariantSelection("compression")
    assert bound(UsdShade.Tokens.preview) == "/World/SkinWrinklesViews/Patch_compression"
    assert bound(UsdShade.Tokens.allPurpose) == MAT  # final renders keep the wrinkles
    mat = stage.GetPrimAtPath("/World/SkinWrinklesViews/Patch_compression")
    reader = UsdShade.Shader(mat.GetChild("compression"))
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float3"
    assert reader.GetInput("varname").Get() == "skinWrinkles:compressionColor"
    assert not [p for p in mat.GetChildren()
                if UsdShade.Shader(p).GetIdAttr().Get() == "UsdUVTexture"]  # no texture
    # the ramp colour follows the compression primvar, frame by frame: (u, 0, 1 - u)
    comp = prim.GetAttribute("primvars:skinWrinkles:compression")
    color = prim.GetAttribute("primvars:skinWrinkles:compressionColor")
    assert color.GetTimeSamples() == comp.GetTimeSamples() == s.frames
    for t in (0.0, 4.0):
        c = np.asarray(comp.Get(t))
        u = np.clip(c / 0.5, 0, 1)
        assert np.allclose(np.asarray(color.Get(t)), np.stack([u, 0 * u, 1 - u], 1),
                           atol=1e-6)
    vset.SetVariantSelection("activation")
    assert bound(UsdShade.Tokens.preview) == "/World/SkinWrinklesViews/Patch_activation"
    bands = UsdShade.Shader(stage.GetPrimAtPath(
        "/World/SkinWrinklesViews/Patch_activation/bands"))
    scale = bands.GetInput("scale").GetAttr()
    act = s.activations[("/World/Patch", "line")]
    act2 = s.activations[("/World/Patch", "upper")]
    for fi, t in enumerate(s.frames):
        v = scale.Get(t)
        assert v[0] == pytest.approx(act[fi]) and v[1] == pytest.approx(act2[fi]) and v[2] == 0
    # the static band image: R is the first curve's band, G the second's
    img = read(tmp / "out_views" / "Patch" / "bands.png")
    assert img.shape[2] == 3
    assert img[..., 0].max() > 0.5 and img[..., 1].max() > 0.5 and img[..., 2].max() == 0
    c = (np.arange(RES) + 0.5) / RES
    tt = np.broadcast_to((1 - c)[:, None], img.shape[:2])
    assert not img[..., 0][np.abs(tt - 0.5) > 0.1 / 4 * 0.98 + 1.0 / RES].any()
    assert not img[..., 1][np.abs(tt - 0.8) > 0.2 / 4 * 0.98 + 1.0 / RES].any()


# ---------------------------------------------------------------------------------
# item 5: artist wrinkle maps
# ---------------------------------------------------------------------------------


def _map_image(res: int) -> np.ndarray:
    """A sculpt-like height map (scene units): stripes across the curve."""
    c = (np.arange(res) + 0.5) / res
    ss = np.broadcast_to(c[None, :], (res, res))
    return (0.01 + 0.005 * np.sin(2 * np.pi * 6 * ss)).astype(np.float32)


def test_wrinkle_map_blends_inside_the_band_by_activation(tmp_path):
    from pxr import Sdf

    from usdskin_wrinkles.core.imagefiles import write_height

    write_height(tmp_path / "sculpt.exr", _map_image(RES))

    def extra(stage, mesh):
        c = SkinWrinkleCurveAPI(mesh.GetPrim(), "line")
        c.GetBulgeHeightAttr().Set(1.0)
        c.GetBandSizeAttr().Set(0.2)
        c.GetDepthAttr().Set(0.0)
        c.GetThresholdAttr().Set(0.01)  # frame 1 (10 %) bulges: the default onset is 11 %
        mesh.GetPrim().GetAttribute("skinWrinkles:curve:line:wrinkleMap").Set(
            Sdf.AssetPath("./sculpt.exr"))

    src = patch_stage(tmp_path / "in.usda", kind="expressive", animate=True, extra=extra)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES)
    assert s.validation_errors == []
    act = s.activations[("/World/Patch", "line")]
    assert act[0] == 0 and act[-1] == pytest.approx(1.0) and 0 < act[1] < 1
    m = _map_image(RES)
    c = (np.arange(RES) + 0.5) / RES
    tt = np.broadcast_to((1 - c)[:, None], (RES, RES))
    ss = np.broadcast_to(c[None, :], (RES, RES))
    half = 0.2 / 4 * 0.98  # bandSize in UV
    inside = (np.abs(tt - 0.5) < 0.7 * half) & (ss > 0.3) & (ss < 0.7)
    outside = np.abs(tt - 0.5) > half + 1.5 / RES
    assert inside.sum() >= 20
    for fi, t in enumerate(s.frames):
        h = read(tmp_path / "out_textures" / "Patch" / f"height.{int(t):04d}.exr")[..., 0]
        # no micro structure, no furrow: the height is the blended map alone
        assert np.allclose(h[inside], act[fi] * m[inside], atol=1e-6)
        assert np.all(h[outside] == 0)


@pytest.mark.slow
def test_wrinkle_maps_apply_on_tiles_with_dynamic_micro_structure(tmp_path):
    """``micro:dynamic`` adds the strain response of the micro structure to the height
    and nothing else, so (dynamic − static) is the same texel for texel whether the
    curve has a wrinkle map or not. (Before, a dynamic tile dropped the map and kept
    the curve's procedural bulge.)"""
    from pxr import Sdf

    from usdskin_wrinkles.core.imagefiles import write_height

    write_height(tmp_path / "sculpt.exr", _map_image(RES))
    heights = {}
    for dynamic in (False, True):
        for with_map in (False, True):
            def extra(stage, mesh, dynamic=dynamic, with_map=with_map):
                c = SkinWrinkleCurveAPI(mesh.GetPrim(), "line")
                c.GetBulgeHeightAttr().Set(1.0)
                c.GetBandSizeAttr().Set(0.2)
                prim = mesh.GetPrim()
                prim.GetAttribute("skinWrinkles:micro:dynamic").Set(dynamic)
                # cells of ~6 texels at RES 64 on the 4 cm patch (the default is finer)
                prim.GetAttribute("skinWrinkles:micro:cellSize").Set(0.4)
                if with_map:
                    prim.GetAttribute("skinWrinkles:curve:line:wrinkleMap").Set(
                        Sdf.AssetPath("../sculpt.exr"))

            run = tmp_path / f"dyn{int(dynamic)}map{int(with_map)}"
            run.mkdir()
            src = patch_stage(run / "in.usda", kind="expressive", animate=True,
                              micro_levels=1, extra=extra)
            s = process_stage(src, run / "out.usda", resolution=RES, validate=False)
            heights[dynamic, with_map] = [
                read(run / "out_textures" / "Patch" / f"height.{int(t):04d}.exr")[..., 0]
                for t in s.frames]
    c = (np.arange(RES) + 0.5) / RES
    inner = (c > 0.03) & (c < 0.97)
    interior = inner[:, None] & inner[None, :]  # inside the UV chart (no padding)
    moved = 0.0
    for fi in range(len(heights[False, False])):
        d_plain = heights[True, False][fi] - heights[False, False][fi]
        d_map = heights[True, True][fi] - heights[False, True][fi]
        moved = max(moved, float(np.abs(d_plain[interior]).max()))
        assert np.allclose(d_map[interior], d_plain[interior], atol=1e-6), fi
    assert moved > 1e-5  # the dynamic micro structure did respond to the strain
    # and the map is really there: with and without it the dynamic heights differ
    assert not np.allclose(heights[True, True][-1], heights[True, False][-1])


def test_wrinkle_map_validation_and_apply(tmp_path, capsys):
    from pxr import Sdf

    src = patch_stage(tmp_path / "in.usda")
    stage = Usd.Stage.Open(str(src))
    stage.GetPrimAtPath("/World/Patch").GetAttribute(
        "skinWrinkles:curve:line:wrinkleMap").Set(Sdf.AssetPath("./missing.exr"))
    stage.GetRootLayer().Save()
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "out.usda")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1
    assert "/World/Patch" in err[0] and "wrinkleMap" in err[0] and "missing.exr" in err[0]
    assert not (tmp_path / "out.usda").exists()
    # validate reports it too (USD's own unresolvable-dependency check)
    assert cli_main(["validate", str(src)]) == 1
    assert "missing.exr" in capsys.readouterr().out
    # apply --set authors it (an asset path, as written)
    src2 = patch_stage(tmp_path / "in2.usda")
    out = tmp_path / "applied.usda"
    rc = cli_main(["apply", str(src2), "/World/Patch", "--curve", "brow", "--uv-points",
                   "0.2,0.8;0.8,0.8", "--set", "wrinkleMap=./sculpt.exr", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    applied = Usd.Stage.Open(str(out))
    a = applied.GetPrimAtPath("/World/Patch").GetAttribute(
        "skinWrinkles:curve:brow:wrinkleMap")
    assert a.Get().path == "./sculpt.exr"


def test_overlapping_wrinkle_maps_blend_without_seams(tmp_path):
    from pxr import Sdf, Vt

    from usdskin_wrinkles.core.imagefiles import write_height

    write_height(tmp_path / "a.exr", np.full((RES, RES), 0.01, np.float32))
    write_height(tmp_path / "b.exr", np.full((RES, RES), 0.03, np.float32))

    def extra(stage, mesh):
        p = mesh.GetPrim()
        c = SkinWrinkleCurveAPI(p, "line")
        c.GetBandSizeAttr().Set(0.2)
        c.GetDepthAttr().Set(0.0)
        c2 = SkinWrinkleCurveAPI.Apply(p, "second")
        c2.CreateUvPointsAttr(Vt.Vec2fArray([(0.15, 0.54), (0.5, 0.54), (0.85, 0.54)]))
        c2.CreateTypeAttr("static")
        c2.CreateBandSizeAttr(0.2)
        c2.CreateDepthAttr(0.0)
        p.GetAttribute("skinWrinkles:curve:line:wrinkleMap").Set(Sdf.AssetPath("./a.exr"))
        p.GetAttribute("skinWrinkles:curve:second:wrinkleMap").Set(Sdf.AssetPath("./b.exr"))

    src = patch_stage(tmp_path / "in.usda", extra=extra)  # static curves: activation 1
    res = 2 * RES
    s = process_stage(src, tmp_path / "out.usda", resolution=res)
    assert s.validation_errors == []
    h = read(tmp_path / "out_textures" / "Patch" / "height.exr")[..., 0]
    col = h[:, res // 2]
    c = (np.arange(res) + 0.5) / res
    t = 1 - c
    half = 0.2 / 4 * 0.98
    only_a = (np.abs(t - 0.5) < 0.7 * half) & (np.abs(t - 0.54) > half + 1.0 / res)
    only_b = (np.abs(t - 0.54) < 0.7 * half) & (np.abs(t - 0.5) > half + 1.0 / res)
    assert only_a.any() and only_b.any()
    assert np.allclose(col[only_a], 0.01, atol=1e-6)
    assert np.allclose(col[only_b], 0.03, atol=1e-6)
    both = (np.abs(t - 0.5) < 0.7 * half) & (np.abs(t - 0.54) < 0.7 * half)
    assert both.any()
    assert np.allclose(col[both], 0.02, atol=1e-6)  # equal weights: the mean of the maps
    # no seam: between the two bands' cores the height steps by far less than the
    # 0.02 jump a switch from one map to the other would make
    core = (t > 0.5 - 0.7 * half) & (t < 0.54 + 0.7 * half)
    assert np.abs(np.diff(col[core])).max() < 0.008
    # and the static normal map carries the maps' edges (recomputed base normal)
    n = read(tmp_path / "out_textures" / "Patch" / "normal.exr")
    assert np.abs(n[..., 1][:, res // 2]).max() > 0.01


# ---------------------------------------------------------------------------------
# issue 21, item 6: never touch what is not processed
# ---------------------------------------------------------------------------------

INPUT_MAT = "/World/Looks/Mat"


def _eye(stage, mesh) -> None:
    """An unprocessed mesh (no SkinWrinklesAPI) beside the patch with the patch's own
    UVs (overlapping, like the eyes of a face rig) and the patch's material."""
    from fixtures_meshes import define_grid_mesh
    from pxr import Vt as _Vt

    eye, _, xx, yy = define_grid_mesh(stage, "/World/Eye", 21, 4.0, offset=(5.0, 0.0, 0.0))
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").Get()
    UsdGeom.PrimvarsAPI(eye).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(_Vt.Vec2fArray(st))
    UsdShade.MaterialBindingAPI.Apply(eye.GetPrim()).Bind(
        UsdShade.Material(stage.GetPrimAtPath(INPUT_MAT)))


@pytest.fixture(scope="module")
def shared_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("shared")
    src = patch_stage(d / "in.usda", animate=True, kind="expressive", extra=_eye)
    s = process_stage(src, d / "out.usda", resolution=RES)
    return d, src, s


def _network(mat) -> list:
    """Every prim of a material's network: its descendants and, recursively, the
    sources of every connection found among them."""
    from pxr import Usd as _Usd

    stage = mat.GetPrim().GetStage()
    seen, todo, out = set(), [mat.GetPrim()], []
    while todo:
        prim = todo.pop()
        if prim.GetPath() in seen:
            continue
        seen.add(prim.GetPath())
        out.append(prim)
        todo.extend(c for c in _Usd.PrimRange(prim) if c.GetPath() not in seen)
        for attr in prim.GetAttributes():
            for src in attr.GetConnections():
                todo.append(stage.GetPrimAtPath(src.GetPrimPath()))
    return out


def _asset_values(prim) -> list[str]:
    """Every asset path a prim's attributes hold, at the default and every sample."""
    out = []
    for attr in prim.GetAttributes():
        if attr.GetTypeName() != Sdf.ValueTypeNames.Asset:
            continue
        for t in [None, *attr.GetTimeSamples()]:
            v = attr.Get() if t is None else attr.Get(t)
            if v is not None:
                out.append(v.path)
    return out


def _dump(stage, root: str) -> dict:
    """The composed opinions of a prim subtree: per prim its type, and every
    property's value (default and samples) or targets / connections."""
    from pxr import Usd as _Usd

    out = {}
    for prim in _Usd.PrimRange(stage.GetPrimAtPath(root)):
        props = {}
        for p in prim.GetProperties():
            if isinstance(p, _Usd.Attribute):
                props[p.GetName()] = (str(p.Get()), [(t, str(p.Get(t)))
                                                      for t in p.GetTimeSamples()],
                                      [str(c) for c in p.GetConnections()])
            else:
                props[p.GetName()] = [str(t) for t in p.GetTargets()]
        out[str(prim.GetPath())] = (prim.GetTypeName(), props)
    return out


def test_an_unprocessed_mesh_sharing_the_material_keeps_it(shared_run):
    """The eye shares the patch's material: after process it still resolves that
    material, nothing in its network names a wrinkle texture, and no layer the run
    wrote holds an opinion on it; the patch gets a derived material of its own that
    specializes it (every input kept) with the wrinkle normal map."""
    d, src, s = shared_run
    assert s.validation_errors == []
    assert s.meshes == ["/World/Patch"]
    out = Usd.Stage.Open(str(d / "out.usda"))
    eye = out.GetPrimAtPath("/World/Eye")
    for purpose in (UsdShade.Tokens.allPurpose, UsdShade.Tokens.preview,
                    UsdShade.Tokens.full):
        mat, _ = UsdShade.MaterialBindingAPI(eye).ComputeBoundMaterial(purpose)
        assert mat.GetPath() == INPUT_MAT
    network = _network(mat)
    assert len(network) >= 2  # the material and its surface
    assert not any(p.GetName().startswith("skinWrinkles") for p in network)
    assert not any("_textures/" in v for p in network for v in _asset_values(p))
    assert not any(UsdShade.Shader(p).GetIdAttr().Get() == "UsdUVTexture"
                   for p in network if p.IsA(UsdShade.Shader))
    surf = mat.ComputeSurfaceSource()[0]
    assert not surf.GetInput("normal")
    # the original material's opinions: none in the layers the run wrote ...
    root = Sdf.Layer.FindOrOpen(str(d / "out.usda"))
    data = Sdf.Layer.FindOrOpen(str(d / "out.data.usdc"))
    for layer in (root, data):
        specs = []
        layer.Traverse(Sdf.Path.absoluteRootPath, specs.append)
        assert specs and not [p for p in specs if p.HasPrefix(Sdf.Path(INPUT_MAT))]
    # ... so the composed material is the input's, opinion for opinion
    assert _dump(out, INPUT_MAT) == _dump(Usd.Stage.Open(str(src)), INPUT_MAT)
    # the processed mesh's own material
    patch = out.GetPrimAtPath("/World/Patch")
    pmat, _ = UsdShade.MaterialBindingAPI(patch).ComputeBoundMaterial()
    assert pmat.GetPath() == MAT != INPUT_MAT
    assert pmat.GetBaseMaterialPath() == INPUT_MAT
    assert patch.GetRelationship("skinWrinkles:material").GetTargets() == [pmat.GetPath()]
    psurf = pmat.ComputeSurfaceSource()[0]
    assert psurf.GetInput("roughness").Get() == pytest.approx(0.42)  # inputs kept
    assert tuple(psurf.GetInput("diffuseColor").Get()) == pytest.approx((0.7, 0.5, 0.4))
    ntex = psurf.GetInput("normal").GetConnectedSources()[0][0].source.GetPrim()
    f = ntex.GetAttribute("inputs:file")
    assert f.GetTimeSamples() == s.frames
    for t in s.frames:
        p = d / f.Get(t).path
        assert p.parent.name == "Patch" and p.name.startswith("normal.") and p.is_file()
    # and the eye has no binding to any wrinkle material: validate is quiet
    from usdskin_wrinkles.usd.validation import material_issues

    assert material_issues(out) == []


def test_validate_warns_about_a_wrinkle_material_on_an_unprocessed_prim(shared_run,
                                                                        tmp_path):
    """Planting the patch's wrinkle material on the eye: validate warns, naming the
    eye, the binding, the material and the mesh it belongs to."""
    from usdskin_wrinkles.usd.validation import validate_stage

    d, _, _ = shared_run
    out = Usd.Stage.Open(str(d / "out.usda"))
    bad = tmp_path / "bad.usda"
    layer = Sdf.Layer.CreateNew(str(bad))
    layer.subLayerPaths = [str(d / "out.usda")]
    stage = Usd.Stage.Open(layer)
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/World/Eye")).Bind(
        UsdShade.Material(stage.GetPrimAtPath(MAT)))
    layer.Save()
    name = "WrinkleMaterialOnUnprocessedPrim"
    assert not [i for i in validate_stage(out, geometry=False) if i.error_name == name]
    issues = [i for i in validate_stage(Usd.Stage.Open(str(bad)), geometry=False)
              if i.error_name == name]
    assert len(issues) == 1
    (i,) = issues
    assert (i.prim, i.property, i.severity) == ("/World/Eye", "material:binding", "warning")
    assert MAT in i.message and "/World/Patch" in i.message and INPUT_MAT in i.message


# ---------------------------------------------------------------------------------
# issue 23: defaults beside the time samples, the normal-map encodings
# ---------------------------------------------------------------------------------


def test_time_sampled_material_inputs_default_to_the_rest_frame(tmp_path):
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive")
    out = tmp_path / "out.usda"
    assert process_stage(src, out, resolution=RES, frames="1:4").validation_errors == []
    stage = Usd.Stage.Open(str(out))
    mesh = stage.GetPrimAtPath("/World/Patch")
    attrs = [stage.GetAttributeAtPath(f"{MAT}/skinWrinkles_{k}Tex.inputs:file")
             for k in ("normal", "height")]
    attrs += [mesh.GetAttribute(f"skinWrinkles:{k}Map") for k in ("normal", "height")]
    attrs += [mesh.GetAttribute("primvars:skinWrinkles:compressionColor"),
              stage.GetAttributeAtPath("/World/SkinWrinklesViews/Patch_activation/bands"
                                       ".inputs:scale")]
    for a in attrs:
        times = a.GetTimeSamples()
        assert times[0] == 1.0 and len(times) == 4, a.GetPath()
        # the default is the first frame's value, and the samples still win at a time
        assert a.Get() == a.Get(times[0]), a.GetPath()
        if a.GetTypeName() == Sdf.ValueTypeNames.Asset:  # one texture per frame
            assert a.Get(times[-1]) != a.Get(), a.GetPath()
        assert a.GetResolveInfo(times[-1]).GetSource() == Usd.ResolveInfoSourceTimeSamples
    d = attrs[0].Get()
    assert d.path.endswith("normal.0001.exr") and Path(d.resolvedPath).is_file()
    # what the strain pass reports but no material reads keeps no default
    assert mesh.GetAttribute("primvars:skinWrinkles:strain").Get() is None


@pytest.mark.parametrize("encoding", ["unsigned", "signed"])
def test_exr_normal_encodings_decode_to_the_same_normal(tmp_path, encoding):
    """unsigned stores n·0.5 + 0.5 with scale 2, bias -1; signed stores n itself: the
    material's decode of each file is the same unit normal (within half precision)."""
    src = patch_stage(tmp_path / "in.usda")
    png = tmp_path / "png.usda"
    process_stage(src, png, resolution=RES, fmt="png", validate=False)
    out = tmp_path / "out.usda"
    assert process_stage(src, out, resolution=RES,
                         normal_encoding=encoding).validation_errors == []
    n = read(tmp_path / "out_textures" / "Patch" / "normal.exr")
    stage = Usd.Stage.Open(str(out))
    ntex = UsdShade.Shader(stage.GetPrimAtPath(f"{MAT}/skinWrinkles_normalTex"))
    if encoding == "unsigned":
        assert n.min() >= 0.0 and tuple(ntex.GetInput("scale").Get()) == (2, 2, 2, 1)
        assert tuple(ntex.GetInput("bias").Get()) == (-1, -1, -1, 0)
        dec = n * 2 - 1
    else:
        assert n.min() < 0.0 and not ntex.GetInput("scale") and not ntex.GetInput("bias")
        dec = n
    assert np.abs(np.linalg.norm(dec, axis=2) - 1).max() < 2e-3  # unit normals
    ref = read(tmp_path / "png_textures" / "Patch" / "normal.png") * 2 - 1  # 16 bits
    assert np.abs(dec - ref).max() < 2.0 ** -10 + 2.0 / 65535
    assert np.abs(dec[..., :2]).max() > 0.1  # the wrinkle tilts the normals


def test_normal_encoding_signed_needs_exr(tmp_path, capsys):
    src = patch_stage(tmp_path / "in.usda")
    rc = cli_main(["process", str(src), "-o", str(tmp_path / "out.usda"), "--format", "png",
                   "--normal-encoding", "signed"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "--normal-encoding signed" in err[0]
    assert not (tmp_path / "out.usda").exists()


@pytest.mark.render
def test_storm_decodes_both_exr_normal_encodings_alike(tmp_path):
    """Storm honours scale/bias: the unsigned (default) and signed EXR normal maps
    render the same wrinkle, within half-float rounding, and differ from the flat
    (relaxed) frame inside the band."""
    from render_utils import changed_mask, load_image, luminance, points_mask, require_storm
    from test_process_render import band_points, patch, render

    from usdskin_wrinkles.render import render_stage

    require_storm()
    src = patch(tmp_path / "dyn.usda", True, {0: 0.0, 1: 0.25, 2: 0.5}, "expressive")
    images = {}
    for enc in ("unsigned", "signed"):
        out = tmp_path / f"{enc}.usda"
        assert process_stage(src, out, normal_encoding=enc).validation_errors == []
        images[enc] = [load_image(p) for p in render(render_stage, out, tmp_path / enc,
                                                      [0, 2])]
    (relaxed, uns), (_, sig) = images["unsigned"], images["signed"]
    band = points_mask(band_points(0.5), tmp_path / "unsigned" / "unsigned.0002.png",
                       uns.shape[:2], radius_px=2.5)
    assert changed_mask(relaxed, uns)[band].mean() > 0.1  # the wrinkle shows
    assert np.abs(luminance(uns) - luminance(sig)).max() < 2.0 / 255
