"""Texture space: UDIM tiles, rasterisation, UV scale, islands, seams, padding."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from fixtures_meshes import cylinder

from usdskin_wrinkles.core import geometry as G
from usdskin_wrinkles.core import macro as M
from usdskin_wrinkles.core import raster
from usdskin_wrinkles.core import texspace as T


def strip_with_seam():
    """Two unit squares side by side in 3D (x in [0,2], y in [0,1], z=0) that share
    the edge x=1, with UVs in two separate islands: left -> s in [0.05, 0.45],
    right -> s in [0.55, 0.95]; t = 0.1 + 0.8 y for both."""
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)
    f = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    xy = v[f][..., :2]
    left = np.stack([0.05 + 0.4 * xy[..., 0], 0.1 + 0.8 * xy[..., 1]], -1)
    right = np.stack([0.55 + 0.4 * (xy[..., 0] - 1), 0.1 + 0.8 * xy[..., 1]], -1)
    tri_uv = np.where(np.array([1, 1, 0, 0], bool)[:, None, None], left, right)
    return v, f, tri_uv


def test_two_tiles_give_two_udims():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [2, 0, 0], [2, 1, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    # left square in tile 1001, right square in tile 1002 (s in [1.1, 1.9])
    tri_uv = v[f][..., :2] * 0.8 + 0.1
    tri_uv[2:, :, 0] = 1.1 + (v[f[2:]][..., 0] - 1) * 0.8
    assert T.udim_tiles(tri_uv) == [1001, 1002]
    rasters = T.rasterize(tri_uv, 32)
    assert sorted(rasters) == [1001, 1002]
    for r in rasters.values():
        # 0.8 x 0.8 of a 32 x 32 tile is covered: about 26 x 26 texels
        assert abs(int(r.mask.sum()) - 0.64 * 32 * 32) < 2 * 26
    assert T.tile_of(np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [3.2, 2.7]])).tolist() == \
        [1001, 1002, 1011, 1024]


def test_only_tiles_with_faces_are_listed():
    # a face touching s = 1.0 with a vertex does not put tile 1002 in use
    tri_uv = np.array([[[0.2, 0.2], [1.0, 0.2], [0.5, 0.8]]])
    assert T.udim_tiles(tri_uv) == [1001]
    assert list(T.rasterize(tri_uv, 16)) == [1001]


def test_rasterized_barycentrics_reconstruct_texel_centres():
    v, f, tri_uv = strip_with_seam()
    res = 64
    (r,) = T.rasterize(tri_uv, res).values()
    ii, jj = np.nonzero(r.mask)
    px = T.uv_to_px(tri_uv[r.face[ii, jj]], 1001, res)  # (K,3,2)
    rec = np.einsum("kc,kcd->kd", r.bary[ii, jj].astype(np.float64), px)
    np.testing.assert_allclose(rec, np.c_[jj + 0.5, ii + 0.5], atol=1e-4)
    assert np.all(r.bary[ii, jj] >= -1e-6)
    # coverage equals the UV area in texels (two 0.4 x 0.8 rectangles)
    assert abs(int(r.mask.sum()) - 2 * 0.32 * res * res) < 0.05 * 2 * 0.32 * res * res
    assert np.all(r.face[~r.mask] == -1)


def test_lengths_convert_to_texels_by_local_uv_scale():
    # left square: 1 unit across -> 0.4 in s, 0.8 in t; right square the same but we
    # stretch it in 3D by 2 along x: twice the scene units per texel along s.
    v, f, tri_uv = strip_with_seam()
    v = v.copy()
    v[[2, 5], 0] = 3.0  # right square now spans x in [1, 3]
    res = 100
    jac, valid = G.uv_jacobians(tri_uv, v[f])
    assert valid.all()
    (r,) = T.rasterize(tri_uv, res).values()
    tws = T.texel_world_size(r, jac)
    left = T.uv_to_px(np.array([0.25, 0.5]), 1001, res).astype(int)
    right = T.uv_to_px(np.array([0.75, 0.5]), 1001, res).astype(int)
    np.testing.assert_allclose(tws[left[1], left[0]], [1 / (0.4 * res), 1 / (0.8 * res)],
                               rtol=1e-5)
    np.testing.assert_allclose(tws[right[1], right[0]], [2 / (0.4 * res), 1 / (0.8 * res)],
                               rtol=1e-5)
    pj = T.pixel_jacobians(jac, res)
    # 0.5 scene units along x (pixel x) -> 0.5 * 0.4 * 100 = 20 px on the left face
    got = T.scene_length_to_px(0.5, pj[[0, 2]], np.array([[1.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(got, [20.0, 10.0], rtol=1e-9)
    # and along pixel y (t): 0.5 * 0.8 * 100 = 40 px on both
    got = T.scene_length_to_px(0.5, pj[[0, 2]], np.array([[0.0, 1.0], [0.0, -1.0]]))
    np.testing.assert_allclose(got, [40.0, 40.0], rtol=1e-9)


def test_degenerate_uv_triangles_are_skipped_without_nan(caplog):
    v, f, tri_uv = strip_with_seam()
    f = np.vstack([f, [[0, 1, 2]]])
    tri_uv = np.vstack([tri_uv, [[[0.6, 0.5], [0.6, 0.5], [0.6, 0.5]]]])  # zero area
    with caplog.at_level(logging.WARNING, logger="usdskin_wrinkles.core.texspace"):
        rasters = T.rasterize(tri_uv, 32)
    assert any("degenerate UV" in rec.message for rec in caplog.records)
    r = rasters[1001]
    assert not np.any(r.face == 4)
    assert np.all(np.isfinite(r.bary))
    jac, valid = G.uv_jacobians(tri_uv, v[f])
    assert valid.tolist() == [True, True, True, True, False]
    assert np.all(np.isfinite(jac))
    assert np.all(np.isfinite(T.texel_world_size(r, jac)))
    assert G.degenerate_triangles(np.array([[[0, 0], [1, 1], [2, 2]]], float)).tolist() == [True]


def test_uv_islands_follow_shared_uv_edges():
    v, f, tri_uv = strip_with_seam()
    isl = T.uv_islands(tri_uv, f)
    assert isl[0] == isl[1] and isl[2] == isl[3] and isl[0] != isl[2]
    # the same mesh with one continuous chart is one island
    cont = v[f][..., :2] * np.array([0.45, 0.8]) + 0.05
    assert len(np.unique(T.uv_islands(cont, f))) == 1


def test_seam_crossing_curve_appears_on_both_islands():
    v, f, tri_uv = strip_with_seam()
    res = 128
    isl = T.uv_islands(tri_uv, f)
    (r,) = T.rasterize(tri_uv, res).values()
    img = T.island_image(r, isl)
    jac, _ = G.uv_jacobians(tri_uv, v[f])
    pj = T.pixel_jacobians(jac, res)
    ctrl = np.array([[0.2, 0.45, 0.0], [1.0, 0.5, 0.0], [1.8, 0.55, 0.0]])
    samples = M.fit_curve(ctrl, "interpolate", 2, n_samples=400)
    band = 0.1
    runs = T.curve_runs(samples, v, f, tri_uv, isl, res, extend_px=band * 0.8 * res + 2)
    assert sorted(run.island for run in runs) == sorted({int(isl[0]), int(isl[2])})
    assert [run.taper_start for run in runs] == [True, False]
    assert [run.taper_end for run in runs] == [False, True]
    curves = [run.to_macro_curve(run.half_width_px(band, pj), 0.01, 0.05, "cosine",
                                 allowed=img == run.island) for run in runs]
    h = M.macro_height((res, res), curves)
    for lab in (isl[0], isl[2]):
        assert np.count_nonzero(h[img == lab]) > 200
    # both runs share the curve's samples: the seam point (x = 1) maps to the right
    # edge of the left chart and the left edge of the right chart
    seam = np.argmin(np.abs(samples[:, 0] - 1.0))
    for run in runs:
        assert seam in run.sample_index
    # the band reaches the seam edge of each island at full height (no taper at a cut)
    x_left_edge = int(0.45 * res) - 1
    x_right_edge = int(0.55 * res) + 1
    assert h[:, x_left_edge].max() > 0.045 and h[:, x_right_edge].max() > 0.045
    # and nothing is painted in the gap between the islands
    gap = slice(int(0.45 * res) + 1, int(0.55 * res) - 1)
    assert np.all(h[:, gap] == 0.0)


def test_uv_points_outside_every_island_raise():
    v, f, tri_uv = strip_with_seam()
    rasters = T.rasterize(tri_uv, 64)
    T.check_uv_points(np.array([[0.2, 0.5], [0.7, 0.5]]), rasters)
    with pytest.raises(ValueError, match=r"uvPoints\[1\].*outside every UV island"):
        T.check_uv_points(np.array([[0.2, 0.5], [0.5, 0.5]]), rasters)  # in the gap
    with pytest.raises(ValueError, match=r"uvPoints\[0\].*tile 1002"):
        T.check_uv_points(np.array([[1.5, 0.5], [0.2, 0.5]]), rasters)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_uv_points_raise_a_clear_error_without_warnings(bad):
    import warnings

    v, f, tri_uv = strip_with_seam()
    rasters = T.rasterize(tri_uv, 64)
    pts = np.array([[0.2, 0.5], [bad, 0.5], [0.7, 0.5]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning on the way
        with pytest.raises(ValueError, match=r"uvPoints must be finite.*uvPoints\[1\]") as e:
            T.check_uv_points(pts, rasters)
        assert "tile" not in str(e.value)
        with pytest.raises(ValueError, match="uvPoints must be finite"):
            T.uv_curve_runs(pts, 64)
        # a non-finite UV has no tile (never a huge negative number)
        assert T.tile_of(np.array([[bad, 0.5], [0.5, bad], [0.5, 0.5]])).tolist() == \
            [-1, -1, 1001]


def test_uv_curve_runs_per_tile():
    poly = M.sample_polyline(np.array([[0.5, 0.5], [1.5, 0.5]]), spacing=0.01)
    runs = T.uv_curve_runs(poly, 64)
    assert [r.tile for r in runs] == [1001, 1002]
    np.testing.assert_allclose(runs[1].polyline_px[0], [-32.0, 32.0])


def test_pad_fills_outside_with_nearest_inside_value():
    img = np.zeros((8, 8), np.float32)
    mask = np.zeros((8, 8), bool)
    mask[2:4, 2:4] = True
    img[2:4, 2:4] = [[1, 2], [3, 4]]
    out = raster.dilate(img, mask)
    np.testing.assert_array_equal(out[2:4, 2:4], img[2:4, 2:4])
    assert out[0, 0] == 1 and out[0, 7] == 2 and out[7, 0] == 3 and out[7, 7] == 4
    near = raster.dilate(img, mask, pixels=1.0)
    assert near[1, 2] == 1 and near[0, 0] == 0
    with pytest.raises(ValueError, match="mask shape"):
        raster.dilate(img, mask[:4])




def test_curve_across_a_wraparound_seam_is_cut_and_baked_on_both_sides():
    pts, tris, tri_uv = cylinder(n_around=32)
    res = 128
    isl = T.uv_islands(tri_uv, tris)
    assert len(np.unique(isl)) == 1  # one chart, with a seam inside it
    a = np.linspace(-0.6, 0.6, 7)
    ctrl = np.c_[np.cos(a), np.sin(a), np.full(7, 1.5)]
    samples = M.fit_curve(ctrl, "interpolate", 3, n_samples=300)
    runs = T.curve_runs(samples, pts, tris, tri_uv, isl, res, extend_px=10)
    assert len(runs) == 2
    for run in runs:  # no segment jumps across the texture
        assert np.linalg.norm(np.diff(run.polyline_px, axis=0), axis=1).max() < 3.0
    jac, _ = G.uv_jacobians(tri_uv, pts[tris])
    pj = T.pixel_jacobians(jac, res)
    h = M.macro_height((res, res), [r.to_macro_curve(r.half_width_px(0.2, pj), 0.01, 0.05,
                                                     "cosine") for r in runs])
    cols = np.nonzero(np.any(h != 0, axis=0))[0]
    # 0.6 rad of arc on each side of the seam: about 0.0955 of the texture width
    width = 0.6 / (2 * np.pi) * res
    assert cols.min() == 0 and cols.max() == res - 1
    assert set(cols) <= set(range(int(width) + 2)) | set(range(res - int(width) - 2, res))
    # full bulge height right at the seam on both sides (no taper at the cut)
    assert h[:, 0].max() > 0.045 and h[:, -1].max() > 0.045
