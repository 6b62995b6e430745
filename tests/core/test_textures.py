"""Normal-map convention (DESIGN §6), previews, atomic writes and dilation."""

from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest

from usdskin_wrinkles.core import imagefiles, raster, shading
from usdskin_wrinkles.core.errors import WrinkleError


def ramp_s(h: int = 16, w: int = 24, slope: float = 0.5) -> np.ndarray:
    """Height rising toward +s (image right): slope in height units per texel."""
    return np.tile(np.arange(w, dtype=np.float32) * slope, (h, 1))


def ramp_t(h: int = 16, w: int = 24, slope: float = 0.5) -> np.ndarray:
    """Height rising toward +t, i.e. up the image (row 0 is t = 1)."""
    return np.tile((h - 1 - np.arange(h, dtype=np.float32))[:, None] * slope, (1, w))


def test_ramp_in_s_tilts_normal_toward_minus_x():
    n = shading.height_to_normal(ramp_s(slope=0.5), 1.0)
    assert n.shape == (16, 24, 3) and n.dtype == np.float32
    expect = np.array([-0.5, 0.0, 1.0]) / np.sqrt(1.25)
    assert np.allclose(n, expect, atol=1e-6)


def test_ramp_in_t_tilts_normal_toward_minus_y():
    n = shading.height_to_normal(ramp_t(slope=0.5), 1.0)
    expect = np.array([0.0, -0.5, 1.0]) / np.sqrt(1.25)
    assert np.allclose(n, expect, atol=1e-6)


def test_texel_size_scales_slope_per_axis():
    # world size 2 along s, 0.25 along t: slopes 0.5/2 and 0.5/0.25
    h = ramp_s(slope=0.5) + ramp_t(slope=0.5)
    for ts in ((2.0, 0.25), np.broadcast_to(np.array([2.0, 0.25], np.float32), (16, 24, 2))):
        n = shading.height_to_normal(h, ts)
        expect = np.array([-0.25, -2.0, 1.0]) / np.linalg.norm([-0.25, -2.0, 1.0])
        assert np.allclose(n, expect, atol=1e-6)
    n1 = shading.height_to_normal(h, 2.0)
    expect = np.array([-0.25, -0.25, 1.0]) / np.linalg.norm([-0.25, -0.25, 1.0])
    assert np.allclose(n1, expect, atol=1e-6)


def test_normals_unit_length_and_wrap():
    rng = np.random.default_rng(0)
    h = rng.random((20, 30)).astype(np.float32)
    n = shading.height_to_normal(h, 0.3)
    assert np.allclose(np.linalg.norm(n, axis=2), 1, atol=1e-5)
    assert np.all(n[..., 2] > 0)
    # periodic texture: wrap uses the opposite border as neighbour
    x = np.arange(32, dtype=np.float32)
    sine = np.tile(np.sin(2 * np.pi * x / 32), (4, 1))
    nw = shading.height_to_normal(sine, 1.0, wrap=True)
    slope = -nw[..., 0] / nw[..., 2]
    exact = np.cos(2 * np.pi * x / 32) * np.sin(2 * np.pi / 32)  # central difference
    assert np.allclose(slope, exact, atol=1e-5)


def test_bad_texel_size():
    with pytest.raises(ValueError, match="texel_size"):
        shading.height_to_normal(np.zeros((4, 4)), 0.0)
    with pytest.raises(ValueError, match="texel_size"):
        shading.height_to_normal(np.zeros((4, 4)), np.ones((3, 3, 2)))


def test_shade_preview_is_lambert():
    flat = shading.shade_preview(np.zeros((8, 8)), 1.0, light=(0, 0, 1), ambient=0.0)
    assert np.all(flat == 255)
    # facing the light (ramp rising away from the light tilts the normal toward it)
    lit = shading.shade_preview(ramp_s(slope=1.0), 1.0, light=(-1, 0, 1), ambient=0.0)
    away = shading.shade_preview(ramp_s(slope=1.0), 1.0, light=(1, 0, 1), ambient=0.0)
    assert np.all(lit == 255)                   # n ∥ light
    assert np.all(away == 0)                    # n ⟂ light: cos = 0
    half = shading.shade_preview(ramp_s(slope=1.0), 1.0, light=(0, 0, 1), ambient=0.0)
    assert np.allclose(half, 255 / np.sqrt(2), atol=1)


def test_write_height_float_exr_roundtrip(tmp_path):
    h = np.random.default_rng(1).random((17, 23)).astype(np.float32) * 0.37
    path = tmp_path / "h.exr"
    imagefiles.write_height(path, h)
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    assert spec.format == oiio.FLOAT and spec.nchannels == 1
    assert np.array_equal(buf.get_pixels(oiio.FLOAT)[..., 0], h)
    assert [p.name for p in tmp_path.iterdir()] == ["h.exr"]   # no temp file left


def test_write_normal_exr_half_and_png_8bit(tmp_path):
    n = shading.height_to_normal(ramp_s(slope=0.5) + ramp_t(slope=0.2), 1.0)
    imagefiles.write_normal(tmp_path / "n.exr", n)
    buf = oiio.ImageBuf(str(tmp_path / "n.exr"))
    assert buf.spec().format == oiio.HALF and buf.spec().nchannels == 3
    assert np.allclose(buf.get_pixels(oiio.FLOAT), n, atol=1e-3)
    imagefiles.write_normal(tmp_path / "n.png", n)
    pb = oiio.ImageBuf(str(tmp_path / "n.png"))
    assert pb.spec().format == oiio.UINT8
    raw = pb.get_pixels(oiio.UINT8).astype(np.float32)
    assert np.allclose(raw / 255 * 2 - 1, n, atol=1.0 / 255 + 1e-6)   # scale 2, bias -1
    # -X tilt stored below mid-grey in red, -Y in green, +Z above mid-grey in blue
    assert raw[..., 0].max() < 127.5 and raw[..., 1].max() < 127.5 and raw[..., 2].min() > 200


def test_write_preview_and_permissions(tmp_path):
    img = shading.shade_preview(ramp_s(), 1.0)
    path = tmp_path / "p.png"
    imagefiles.write_preview(path, img)
    got = oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8)[..., 0]
    assert np.array_equal(got, img)
    mode = os.stat(path).st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask


def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "h.exr"
    imagefiles.write_height(path, np.ones((4, 4), np.float32))
    before = path.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(oiio.ImageOutput, "create", boom)
    with pytest.raises(RuntimeError):
        imagefiles.write_height(path, np.zeros((4, 4), np.float32))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["h.exr"]


def test_unwritable_destinations(tmp_path):
    with pytest.raises(WrinkleError, match="does not exist"):
        imagefiles.write_height(tmp_path / "nope" / "h.exr", np.zeros((2, 2)))
    with pytest.raises(WrinkleError, match="unsupported"):
        imagefiles.write_height(tmp_path / "h.jpg2", np.zeros((2, 2)))


def test_dilate_fills_nearest_within_radius():
    img = np.zeros((9, 9), np.float32)
    mask = np.zeros((9, 9), bool)
    mask[4, 2:4] = True
    img[4, 2], img[4, 3] = 1.0, 2.0
    out = raster.dilate(img, mask, pixels=2)
    assert out[4, 5] == 2.0 and out[4, 0] == 1.0        # nearest inside texel
    assert out[2, 3] == 2.0 and out[4, 6] == 0.0         # distance 2 filled, 3 not
    assert np.array_equal(out[mask], img[mask])          # inside untouched
    rgb = np.repeat(img[..., None], 3, axis=2)
    idx = raster.dilation_index(mask, 2)
    assert np.array_equal(raster.dilate(rgb, mask, index=idx)[..., 1], out)
    full = raster.dilate(img, mask)                    # no radius: everything filled
    assert np.all(full[~mask] > 0)


def test_images_carry_no_timestamp_so_equal_pixels_give_equal_bytes(tmp_path):
    """OpenImageIO stamps EXR files with the current time unless told not to; a bake
    must be a pure function of its pixels (process --jobs, farm merges)."""
    h = np.random.default_rng(2).random((8, 8)).astype(np.float32)
    imagefiles.write_height(tmp_path / "a.exr", h, compression="zip")
    imagefiles.write_normal(tmp_path / "n.exr", shading.height_to_normal(h, 1.0))
    for name in ("a.exr", "n.exr"):
        stamp = oiio.ImageInput.open(str(tmp_path / name)).spec().getattribute("DateTime")
        assert not stamp, (name, stamp)
    os.utime(tmp_path / "a.exr", (0, 0))
    imagefiles.write_height(tmp_path / "b.exr", h, compression="zip")
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()


def test_signed_16bit_png_height_stores_h_plus_a_over_2a(tmp_path):
    a = 0.25
    h = np.array([[-a, -a / 2, 0.0, a / 2, a, 2 * a]], np.float32)
    imagefiles.write_height(tmp_path / "h.png", h, height_range=a, signed=True)
    buf = oiio.ImageBuf(str(tmp_path / "h.png"))
    assert buf.spec().format == oiio.UINT16
    raw = buf.get_pixels(oiio.UINT16)[..., 0].astype(np.float64)
    expect = np.clip((h.astype(np.float64) + a) / (2 * a), 0, 1) * 65535
    assert np.all(np.abs(raw - expect) <= 0.5 + 1e-9)
    # the material's scale 2A, bias -A give the height back
    assert np.allclose(raw[0, :5] / 65535 * 2 * a - a, h[0, :5], atol=a / 65535 + 1e-7)


def test_every_writer_gives_ordinary_permissions(tmp_path):
    """mkstemp creates 0600 files; a baked texture must be readable like any new file."""
    umask = os.umask(0o027)
    os.umask(umask)
    expect = 0o666 & ~umask
    h = np.zeros((4, 4), np.float32)
    imagefiles.write_height(tmp_path / "h.exr", h)
    imagefiles.write_height(tmp_path / "h.png", h, height_range=1.0, signed=True)
    imagefiles.write_normal(tmp_path / "n.png", shading.height_to_normal(h), bits=16)
    for p in tmp_path.iterdir():
        assert os.stat(p).st_mode & 0o777 == expect, p.name
