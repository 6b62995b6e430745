"""Dynamic micro structure (issue 16, ``core/micro/dynamic.py``): strain pulled back to
texture space, the strain-dependent directional filter, and the processor option."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg, ndimage

from usdskin_wrinkles.core.micro import MicroParams, micro_height
from usdskin_wrinkles.core.micro.dynamic import (
    DEAD_ZONE,
    DynamicMicroParams,
    MicroBasis,
    TexelStrainField,
    dynamic_micro_height,
    face_strain_tensors,
    principal_stretches,
    texture_metric,
    uv_vertex_ids,
)

N = 192
CELL = 12.0
PARAMS = DynamicMicroParams(stretch_blur=0.5, compression_sharpen=2.0, cell=CELL)


def _field(l_s: float, l_t: float, phi: float = 0.0, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    """Uniform principal stretches: ``l_s`` along the texture angle ``phi``, ``l_t`` across."""
    lam = np.empty((n, n, 2), np.float32)
    lam[..., 0], lam[..., 1] = l_s, l_t
    ph = np.empty((n, n, 2), np.float32)
    ph[..., 0], ph[..., 1] = phi, np.mod(phi + np.pi / 2, np.pi)
    return lam, ph


def _energies(h: np.ndarray, m: int = 30) -> tuple[float, float]:
    """Mean squared finite differences along s (columns) and t (rows), border cropped."""
    ds = np.diff(h.astype(np.float64), axis=1)[m:-m, m:-m]
    dt = np.diff(h.astype(np.float64), axis=0)[m:-m, m:-m]
    return float((ds ** 2).mean()), float((dt ** 2).mean())


@pytest.fixture(scope="module")
def micro() -> np.ndarray:
    return micro_height(N, MicroParams(levels=2, cell_size=2 * CELL, seed=3)).reshape(N, N)


@pytest.fixture(scope="module")
def separable() -> np.ndarray:
    """``h = a(s) + b(t)`` with independent random profiles: a filter along s changes
    ``∂h/∂t`` not at all (b is constant along s)."""
    rng = np.random.default_rng(7)
    a = ndimage.gaussian_filter1d(rng.normal(size=N), 1.0)
    b = ndimage.gaussian_filter1d(rng.normal(size=N), 1.0)
    return (a[None, :] + b[:, None]).astype(np.float32)


def test_rest_is_identity_bit_for_bit(micro):
    out = dynamic_micro_height(micro, *_field(1.0, 1.0), PARAMS)
    assert np.array_equal(out, micro)
    # within the dead zone too
    out = dynamic_micro_height(micro, *_field(1.0 + DEAD_ZONE / 2, 1.0 - DEAD_ZONE / 2), PARAMS)
    assert np.array_equal(out, micro)
    # and D = 0 (rest) gives stretches of exactly 1
    g0 = np.tile(np.array([[2.0, 3.0, 0.5]], np.float32), (5, 1))
    inv = np.linalg.inv(np.array([[2.0, 0.5], [0.5, 3.0]]))
    g0_inv = np.tile(np.array([[inv[0, 0], inv[1, 1], inv[0, 1]]], np.float32), (5, 1))
    lam, _ = principal_stretches(np.zeros((5, 3), np.float32), g0, g0_inv)
    assert np.array_equal(lam, np.ones((5, 2), np.float32))


def test_stretch_blurs_along_and_not_across(separable, micro):
    e0s, e0t = _energies(separable)
    es, et = _energies(dynamic_micro_height(separable, *_field(1.3, 1.0), PARAMS))
    assert es < 0.6 * e0s
    assert et == pytest.approx(e0t, rel=1e-4)
    # the real furrow net (its furrows run every way, so a blur along s also smooths
    # ∂h/∂t a little): the along-s energy drops clearly more than the across one
    m0s, m0t = _energies(micro)
    ms, mt = _energies(dynamic_micro_height(micro, *_field(1.3, 1.0), PARAMS))
    assert ms / m0s < 0.8 * (mt / m0t)


def test_compression_sharpens_along_s_and_deepens_furrows_across_s(separable):
    e0s, e0t = _energies(separable)
    out = dynamic_micro_height(separable, *_field(0.8, 1.0), PARAMS)
    es, et = _energies(out)
    assert es > 1.2 * e0s
    assert et == pytest.approx(e0t, rel=1e-4)
    # V-furrows running along t (varying in s): deeper under compression along s
    x = np.arange(N)
    prof = np.abs(((x % 16) - 8.0) / 8.0)  # 0 in the furrow, 1 on the ridge
    grooves = np.tile(prof.astype(np.float32), (N, 1))
    sh = dynamic_micro_height(grooves, *_field(0.8, 1.0), PARAMS)
    c = slice(30, -30)
    depth0 = grooves[c, c].mean() - grooves[c, c].min()
    depth = sh[c, c].mean() - sh[c, c].min()
    assert depth > 1.1 * depth0
    # a compression across s leaves them as they are (they do not vary along t)
    across = dynamic_micro_height(grooves, *_field(1.0, 0.8), PARAMS)
    assert np.allclose(across[c, c], grooves[c, c], atol=1e-5)


def test_rotation_covariance(micro):
    basis = MicroBasis(micro, CELL)
    for lam in ((1.3, 1.0), (1.0, 0.8)):
        r0 = dynamic_micro_height(micro, *_field(*lam, 0.0), PARAMS, basis) - micro
        rot = np.rot90(micro).copy()  # counter-clockwise: +s goes to +t
        r90 = dynamic_micro_height(rot, *_field(*lam, np.pi / 2), PARAMS) - rot
        c = slice(20, -20)
        assert np.allclose(np.rot90(r0)[c, c], r90[c, c], atol=1e-5 * np.abs(r0).max())
    # an angle between the basis orientations, with a resampled pattern
    th = 30.0
    big = micro_height(2 * N, MicroParams(levels=1, cell_size=2 * CELL, seed=5)).reshape(2 * N,
                                                                                          2 * N)
    rot = ndimage.rotate(big, th, reshape=False, order=3).astype(np.float32)
    r0 = dynamic_micro_height(big, *_field(1.3, 1.0, 0.0, 2 * N), PARAMS) - big
    rt = dynamic_micro_height(rot, *_field(1.3, 1.0, np.radians(th), 2 * N), PARAMS) - rot
    r0_rot = ndimage.rotate(r0, th, reshape=False, order=3)
    c = slice(N - 60, N + 60)
    a, b = r0_rot[c, c].ravel(), rt[c, c].ravel()
    assert np.corrcoef(a, b)[0, 1] > 0.9
    # and it is far from the unrotated response (the test can fail)
    assert np.corrcoef(r0[c, c].ravel(), b)[0, 1] < 0.5


def test_monotone_in_strain(micro):
    basis = MicroBasis(micro, CELL)
    es = [_energies(dynamic_micro_height(micro, *_field(lam, 1.0), PARAMS, basis))[0]
          for lam in (1.0, 1.05, 1.1, 1.2, 1.4)]
    assert all(b < a for a, b in zip(es, es[1:], strict=False))
    ec = [_energies(dynamic_micro_height(micro, *_field(lam, 1.0), PARAMS, basis))[0]
          for lam in (1.0, 0.95, 0.9, 0.8, 0.7)]
    assert all(b > a for a, b in zip(ec, ec[1:], strict=False))
    mags = [np.abs(dynamic_micro_height(micro, *_field(lam, 1.0), PARAMS, basis) - micro).mean()
            for lam in (1.02, 1.1, 1.3)]
    assert mags[0] < mags[1] < mags[2]


def test_texture_space_tensor_matches_the_strain_analyzer_and_eigenproblem():
    from usdskin_wrinkles.core.geometry import uv_jacobians
    from usdskin_wrinkles.core.mechanics.strain import StrainAnalyzer, rest_frames

    rng = np.random.default_rng(1)
    rest = rng.normal(size=(3 * 20, 3))
    tris = np.arange(3 * 20).reshape(-1, 3)
    uv = rng.uniform(size=(20, 3, 2))
    f = np.eye(3) + 0.2 * rng.normal(size=(20, 3, 3))
    pts = np.einsum("fij,fcj->fci", f, rest[tris]).reshape(-1, 3)
    jr, _ = uv_jacobians(uv, rest[tris])
    jd, _ = uv_jacobians(uv, pts[tris])
    d = face_strain_tensors(jr, jd).astype(np.float64)
    # (T): D = 2 J_locᵀ E J_loc with E from the rosette analyser in the face frame
    e = StrainAnalyzer(rest, tris).tensor(pts)
    fr = rest_frames(rest, tris)
    b = np.stack([fr.x_axis, fr.y_axis], axis=2)  # (F, 3, 2)
    jl = np.einsum("fki,fkj->fij", b, jr)
    em = np.stack([np.stack([e[:, 0], e[:, 2] / 2], 1), np.stack([e[:, 2] / 2, e[:, 1]], 1)], 1)
    want = 2 * np.einsum("fki,fkl,flj->fij", jl, em, jl)
    assert np.allclose(d[:, 0], want[:, 0, 0], rtol=1e-4, atol=1e-6)
    assert np.allclose(d[:, 1], want[:, 1, 1], rtol=1e-4, atol=1e-6)
    assert np.allclose(d[:, 2], want[:, 0, 1], rtol=1e-4, atol=1e-6)
    # principal stretches: the generalised eigenproblem D v = μ G₀ v
    g0 = texture_metric(jr)
    inv = np.linalg.inv(np.stack([np.stack([g0[:, 0], g0[:, 2]], 1),
                                  np.stack([g0[:, 2], g0[:, 1]], 1)], 1))
    lam, phi = principal_stretches(d, g0.astype(np.float32),
                                   np.stack([inv[:, 0, 0], inv[:, 1, 1], inv[:, 0, 1]], 1)
                                   .astype(np.float32))
    for i in range(20):
        gm = np.array([[g0[i, 0], g0[i, 2]], [g0[i, 2], g0[i, 1]]])
        dm = np.array([[d[i, 0], d[i, 2]], [d[i, 2], d[i, 1]]])
        mu = linalg.eigh(dm, gm, eigvals_only=True)[::-1]
        assert np.allclose(lam[i] ** 2 - 1, mu, rtol=1e-3, atol=1e-4)
        v = np.array([np.cos(phi[i, 0]), np.sin(phi[i, 0])])
        assert (v @ dm @ v) / (v @ gm @ v) == pytest.approx(mu[0], rel=1e-3, abs=1e-4)


def test_texel_field_interpolates_linearly_and_splits_seams():
    # two triangles of a square sharing an edge; a third disconnected in UV (a seam)
    face = np.array([[0, 1], [2, -1]])
    bary = np.full((2, 2, 3), 1 / 3, np.float32)
    vert = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 2]])
    uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]],
                   [[5, 5], [6, 5], [6, 6]]], float)
    ids = uv_vertex_ids(vert, uv)
    assert len(np.unique(ids)) == 7  # the third face's corners are new UV vertices
    g0 = np.tile([1.0, 1.0, 0.0], (3, 1))
    fld = TexelStrainField(face, bary, ids, np.ones(3), g0)
    assert list(fld.index) == [0, 1, 2]
    const = np.tile([0.3, -0.2, 0.1], (3, 1))
    assert np.allclose(fld.to_texels(const), const[:3], atol=1e-7)
    vals = np.array([[1.0, 0, 0], [3.0, 0, 0], [7.0, 0, 0]])
    got = fld.to_texels(vals)[:, 0]
    # shared vertices 0 and 2 average faces 0 and 1 (equal areas): 2; vertex 1 only
    # face 0 (1); vertex 3 only face 1 (3); the seam face keeps its own 7
    assert got == pytest.approx([(2 + 1 + 2) / 3, (2 + 2 + 3) / 3, 7.0])


def test_process_dynamic_changes_textures_only_where_strained(tmp_path):
    import forehead
    import OpenImageIO as oiio
    from fixtures_stages import dynamic_forehead_stage
    from pxr import Usd

    from usdskin_wrinkles.pipeline.process import process_stage

    src = dynamic_forehead_stage(tmp_path)
    process_stage(str(src), str(tmp_path / "dyn" / "out.usda"))
    # texture workers (which build the blur basis themselves) write the same bytes
    process_stage(str(src), str(tmp_path / "dyn2" / "out.usda"), jobs=2)
    tex = tmp_path / "dyn" / "out_textures" / "Skin"
    files = sorted(p.name for p in tex.iterdir() if not p.name.startswith("."))
    assert len(files) == 6
    for name in files:
        assert (tex / name).read_bytes() == (
            tmp_path / "dyn2" / "out_textures" / "Skin" / name).read_bytes(), name
    stage = Usd.Stage.Open(str(src))
    stage.GetPrimAtPath("/Forehead/Skin").GetAttribute("skinWrinkles:micro:dynamic").Set(False)
    stage.GetRootLayer().Save()
    process_stage(str(src), str(tmp_path / "static" / "out.usda"))

    def read(kind: str, tree: str, frame: int) -> np.ndarray:
        f = tmp_path / tree / "out_textures" / "Skin" / f"{kind}.{frame:04d}.exr"
        return oiio.ImageBuf(str(f)).get_pixels(oiio.FLOAT)

    for frame in (0, 2):  # rest frames: bit for bit
        assert np.array_equal(read("height", "dyn", frame), read("height", "static", frame))
    a, b = read("height", "dyn", 1), read("height", "static", 1)
    res = a.shape[0]
    s = (np.arange(res) + 0.5) / res
    x = forehead.uv_to_rest_xy(np.stack([s, np.full(res, 0.5)], 1))[:, 0]
    still = x < 0.5  # faces with every vertex at rest (grid step 0.25 cm) and their neighbours
    assert np.array_equal(a[:, still], b[:, still])
    assert np.array_equal(read("normal", "dyn", 1)[:, still],
                          read("normal", "static", 1)[:, still])
    squeezed = (x > 1.8) & (x < 4.5)
    rows = slice(int(0.35 * res), int(0.65 * res))
    assert (a[rows][:, squeezed] != b[rows][:, squeezed]).mean() > 0.9


def test_schema_attributes_are_checked(tmp_path):
    import forehead
    from pxr import Usd

    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.usd.params import read_mesh_params

    stage = Usd.Stage.Open(str(forehead.build(tmp_path, frames=2, resolution=64)))
    prim = stage.GetPrimAtPath("/Forehead/Skin")
    p = read_mesh_params(prim).micro
    assert (p.dynamic, p.stretch_blur, p.compression_sharpen) == (False, 0.5, 2.0)
    prim.GetAttribute("skinWrinkles:micro:dynamic").Set(True)
    prim.GetAttribute("skinWrinkles:micro:compressionSharpen").Set(3.5)
    p = read_mesh_params(prim).micro
    assert (p.dynamic, p.compression_sharpen) == (True, 3.5)
    prim.GetAttribute("skinWrinkles:micro:stretchBlur").Set(-1.0)
    with pytest.raises(WrinkleError, match="micro:stretchBlur"):
        read_mesh_params(prim)
