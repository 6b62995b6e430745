"""Real face, defaults only (issues 13, 21): the ICT FaceKit neutral face with the
browInnerUp_L/R blend shapes ($SKIN_WRINKLES_TEST_ASSETS, centimetres).

- ``discover`` finds forehead lines within 5 mm of where the compression is largest,
  oriented across it within 15°; browInnerUp_L+R gives several parallel forehead
  lines 2–10 mm apart;
- browDown_L lines lie on skin compressed in stress (ε2 + ν·ε1 < 0), not only in
  strain; noseSneer_L mirrored in x gives the mirrored lines;
- browInnerUp_L+R with the discovered curves and every default gives horizontal
  forehead bulges;
- a curve on a region that does not deform (the chin: strain noise below 0.1 %)
  stays exactly 0.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.core.mechanics.bulge import locate_samples
from usdskin_wrinkles.core.mechanics.strain import StrainAnalyzer
from usdskin_wrinkles.pipeline.discover import discover_stage
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.deform import Deformer
from usdskin_wrinkles.usd.discovered import blend_shape_targets
from usdskin_wrinkles.usd.mesh_data import read_mesh
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

pytestmark = [pytest.mark.assets, pytest.mark.slow]
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ict_face.py"


def _example():
    spec = importlib.util.spec_from_file_location("examples_ict_face_under_test", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def face(assets_dir, tmp_path_factory):
    ex = _example()
    out = tmp_path_factory.mktemp("ict")
    src = ex.build(out, assets_dir / "ICT_FaceKit")
    disc = out / "discovered.usda"
    summary = discover_stage(src, disc, targets=[list(ex.TARGETS)])
    return ex, src, disc, summary


def _raw_compression(src: Path):
    """Per-triangle compression of the L+R pose, computed here (not by discover)."""
    stage = Usd.Stage.Open(str(src))
    prim = stage.GetPrimAtPath("/Head/Face")
    rest = Deformer(prim).rest_points()
    md = read_mesh(prim)
    shapes = blend_shape_targets(prim, rest)
    pose = rest + sum(p - rest for p in shapes.values())
    an = StrainAnalyzer(rest, md.weld[md.tris])
    r = an.analyze(pose, rest_direction=True)
    return rest, md, -np.asarray(r.principal[:, 1]), np.asarray(r.rest_direction)


def test_discover_finds_forehead_lines_across_the_largest_compression(face):
    _ex, src, _disc, summary = face
    rest, md, comp, direction = _raw_compression(src)
    i = int(np.argmax(comp))
    at = rest[md.tris[i]].mean(axis=0)
    assert comp[i] > 0.2 and at[1] > 5.0  # the brows raise the forehead skin
    lines = summary.lines["/Head/Face"]
    assert len(lines) >= 2
    dist = [np.linalg.norm(ln.points - at, axis=1) for ln in lines]
    k = int(np.argmin([d.min() for d in dist]))
    j = int(np.argmin(dist[k]))
    assert dist[k][j] < 0.5  # cm: within 5 mm of the largest compression
    tangent = lines[k].tangents()[j]
    angle = np.degrees(np.arccos(abs(float(np.dot(tangent, direction[i])))))
    assert angle > 90 - 15  # across the compression, within 15°


def test_brow_raise_gives_horizontal_forehead_bulges_with_defaults(face, tmp_path):
    _ex, src, disc, summary = face
    stage = Usd.Stage.Open(str(disc))
    prim = stage.GetPrimAtPath("/Head/Face")
    names = [c.GetName() for c in SkinWrinkleCurveAPI.GetAll(prim)]
    assert names and all(n.startswith("browInnerUp_L_browInnerUp_R_") for n in names)
    # discover authors the control points, the type, depth 0 (no static furrow) and
    # the reference drive: every other parameter keeps its default, the band too (half
    # the skin's buckling wavelength, which is also the lines' spacing)
    from usdskin_wrinkles.usd.params import read_mesh_params

    lam = 2 * np.pi * 0.05 * (10 / 3) ** (1 / 3)  # cm: 0.5 mm layer, ratio 10
    bands = {c.name: c.band_size for c in read_mesh_params(prim).curves}
    for n in names:
        authored = {a.GetName().rsplit(":", 1)[-1] for a in prim.GetAttributes()
                    if a.GetName().startswith(f"skinWrinkles:curve:{n}:") and a.HasAuthoredValue()}
        assert authored == {"uvPoints", "type", "depth", "fullDrive"}
        assert prim.GetAttribute(f"skinWrinkles:curve:{n}:depth").Get() == 0.0
        assert bands[n] == pytest.approx(lam / 2, rel=1e-5)
    s = process_stage(disc, tmp_path / "out.usda", resolution=256)
    assert s.validation_errors == []
    assert s.frames == [0.0, 1.0, 2.0]
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    guides = out.GetPrimAtPath("/Head/Face_skinWrinkleGuides")
    counts = np.asarray(guides.GetAttribute("curveVertexCounts").Get())
    rest_guides = np.asarray(guides.GetAttribute("points").Get(0.0), np.float64)
    start = np.r_[0, np.cumsum(counts)[:-1]]
    for ci, n in enumerate(names):
        h = s.curve_heights[("/Head/Face", n)]
        assert h[0].max() == 0.0  # rest: no bulge
        assert h[2].max() > 0.01  # cm: both brows raised, the forehead wrinkles
        assert np.all(h[2] >= h[1] - 1e-6)  # more weight, more bulge
        g = rest_guides[start[ci]:start[ci] + counts[ci]]
        chord = g[-1] - g[0]
        if np.linalg.norm(chord) > 3.0:  # the long lines run across the forehead (x, not
            # y), within 30° of horizontal: the ones near the brows follow their arch
            assert abs(chord[1]) < np.tan(np.radians(30)) * abs(chord[0])
        assert g[:, 1].min() > 4.0  # on the forehead, above the brows
    # issue 22: discover's fullDrive is the processor's own statistic at the target's
    # full weight, so process gives activation 1 there (within 2 %: the bake fits the
    # curve at 256² here, discover at the mesh's resolution), 0 at rest; frame 1 is
    # half the weight (drive ~ linear in the weight for these strains)
    mesh = out.GetPrimAtPath("/Head/Face")
    for n in names:
        full = prim.GetAttribute(f"skinWrinkles:curve:{n}:fullDrive").Get()
        assert full == pytest.approx(summary.full_drive[("/Head/Face", n)], rel=1e-6)
        raw = mesh.GetAttribute(f"skinWrinkles:curve:{n}:activationRaw")
        act = mesh.GetAttribute(f"skinWrinkles:curve:{n}:activation")
        assert raw.Get(0.0) == 0.0 and act.Get(0.0) == 0.0
        assert raw.Get(2.0) == pytest.approx(1.0, abs=0.02), n
        assert act.Get(2.0) == pytest.approx(1.0, abs=0.02), n
        assert 0.3 < raw.Get(1.0) < 0.7, n
    # the baked relief (crest to valley) at full weight lies in the measured range of
    # real expressive wrinkles, 0.1-1 mm (Lemperle's scale); the rest frame is flat
    from usdskin_wrinkles.core.imagefiles import read_image

    heights = {}
    for f in s.textures:
        name = Path(f).name
        if name.startswith("height.") and name.endswith(".exr"):
            img = np.asarray(read_image(f), np.float64)
            heights[name] = img[..., 0] if img.ndim == 3 else img
    assert len(heights) == 3, sorted(heights)
    rest_h = heights.pop(min(heights))
    peak_h = heights[max(heights)] - rest_h
    assert np.abs(rest_h).max() == 0.0
    assert 0.01 < peak_h.max() - peak_h.min() < 0.1  # cm


def test_a_region_that_does_not_deform_stays_exactly_zero(face, tmp_path):
    _ex, src, disc, _summary = face
    rest, md, comp, _ = _raw_compression(src)
    chin = (md.uv.mean(axis=1), rest[md.tris].mean(axis=1))
    cen3 = chin[1]
    sel = (cen3[:, 1] < -6) & (cen3[:, 2] > 5)
    assert 0 < comp[sel].max() < 1e-3  # blend-shape noise, below 0.1 %
    uv = chin[0][sel]
    order = np.argsort(uv[:, 0])
    pick = uv[order][np.linspace(0, len(order) - 1, 4).astype(int)]
    from pxr import Sdf

    from usdskin_wrinkles.usd.authoring import new_sublayer, write_layer_atomic

    base = Sdf.Layer.FindOrOpen(str(disc))
    layer = new_sublayer(base, tmp_path / "chin.usda")  # a layer over the discovered one
    stage = Usd.Stage.Open(layer)
    api = SkinWrinkleCurveAPI.Apply(stage.GetPrimAtPath("/Head/Face"), "chin")  # defaults
    api.CreateUvPointsAttr(Vt.Vec2fArray.FromNumpy(pick.astype(np.float32)))
    write_layer_atomic(layer, tmp_path / "chin.usda", sublayer_abs=base.realPath)
    s = process_stage(tmp_path / "chin.usda", tmp_path / "out.usda", resolution=256)
    assert s.validation_errors == []
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    strains = out.GetPrimAtPath("/Head/Face").GetAttribute("skinWrinkles:curve:chin:strains")
    across = np.abs(np.asarray(strains.Get(2.0)))
    assert 0 < across.max() < 1e-3  # the skin there is not still: only noise
    h = s.curve_heights[("/Head/Face", "chin")]
    assert np.all(h == 0.0)  # exactly 0 at every frame


def test_whole_head_uv_overlap_is_reported_and_face_subset_bakes(assets_dir, tmp_path,
                                                                   capsys):
    """The issue's case: the whole head as one mesh, the eyes' UVs over the face in
    tile 1001. validate and process name it; faceSubset = Face bakes the face skin."""
    from usdskin_wrinkles.cli import main
    from usdskin_wrinkles.core.errors import WrinkleError

    ex = _example()
    src = ex.build(tmp_path / "head", assets_dir / "ICT_FaceKit", group=None)
    assert main(["validate", "--ours-only", str(src)]) == 1
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "UV triangles overlap" in ln]
    assert any("tile 1001" in ln and "GeomSubset 'Face'" in ln and "GeomSubset 'Eye" in ln
               for ln in lines), lines
    with pytest.raises(WrinkleError, match=r"/Head/Face\.primvars:st: UV triangles overlap "
                       r"in tile 1001"):
        process_stage(src, tmp_path / "out.usda", resolution=64)
    stage = Usd.Stage.Open(str(src))
    stage.GetPrimAtPath("/Head/Face").GetAttribute("skinWrinkles:faceSubset").Set("Face")
    stage.GetRootLayer().Save()
    assert main(["validate", "--ours-only", str(src)]) == 0
    s = process_stage(src, tmp_path / "out.usda", resolution=128)
    assert s.validation_errors == []


def test_one_curve_set_per_blend_shape_target(face, tmp_path):
    """Without --targets every blend-shape target is its own pose: browInnerUp_L and
    browInnerUp_R each get forehead curves, on their own side of the face."""
    _ex, src, _disc, _summary = face
    s = discover_stage(src, tmp_path / "per_target.usda")
    curves = s.curves["/Head/Face"]
    labels = {lbl for _, _, lbl in curves}
    assert labels == {"browInnerUp_L", "browInnerUp_R"}
    side = {}
    for lbl in labels:
        names = [n for n, _, lb in curves if lb == lbl]
        assert names and all(n.startswith(f"{lbl}_") for n in names)
    stage = Usd.Stage.Open(str(tmp_path / "per_target.usda"))
    prim = stage.GetPrimAtPath("/Head/Face")
    rest = Deformer(prim).rest_points()
    md = read_mesh(prim)
    for lbl in labels:
        xs = []
        for name, _, lb in curves:
            if lb != lbl:
                continue
            uvp = np.asarray(SkinWrinkleCurveAPI(prim, name).GetUvPointsAttr().Get())
            f, b = locate_samples(uvp, md.uv)
            xs.append(np.einsum("mk,mkd->md", b, rest[md.tris[f]])[:, 0].mean())
        side[lbl] = float(np.mean(xs))
    # the two targets act on opposite sides of the forehead (x = 0 is the midline)
    assert side["browInnerUp_L"] * side["browInnerUp_R"] < 0


def test_brow_raise_gives_parallel_forehead_lines_2_to_10_mm_apart(face):
    """The long horizontal forehead lines (≥ 3 cm), crossed by the vertical x = 0 on
    the forehead, follow each other 2–10 mm apart (the default spacing is 6 mm)."""
    _ex, _src, _disc, summary = face
    long = [ln for ln in summary.lines["/Head/Face"] if ln.length > 3.0]
    assert len(long) >= 4  # several parallel lines
    ys = []
    for ln in long:
        chord = ln.points[-1] - ln.points[0]
        assert abs(chord[0]) > 2.0 * abs(chord[1])  # horizontal
        i = int(np.argmin(np.abs(ln.points[:, 0])))
        if abs(ln.points[i, 0]) < 0.3:  # crosses the midline
            ys.append(ln.points[i, 1])
    gaps = np.diff(np.sort(ys))
    assert len(gaps) >= 3
    assert np.all((gaps > 0.2) & (gaps < 1.0))  # cm


@pytest.fixture(scope="module")
def single_targets(assets_dir, tmp_path_factory):
    """``{target: (rest, welded tris, pose, poisson)}`` of browDown_L and noseSneer_L."""
    from usdskin_wrinkles.usd.params import read_mesh_params

    ex = _example()
    out = {}
    for name in ("browDown_L", "noseSneer_L"):
        src = ex.build(tmp_path_factory.mktemp(name), assets_dir / "ICT_FaceKit",
                       targets=(name,))
        stage = Usd.Stage.Open(str(src))
        prim = stage.GetPrimAtPath("/Head/Face")
        rest = Deformer(prim).rest_points()
        md = read_mesh(prim, rest_points=rest)
        out[name] = (rest, md.weld[md.tris], blend_shape_targets(prim, rest)[name],
                     float(read_mesh_params(prim).poisson_ratio))
    return out


def test_brow_lowerer_lines_lie_on_skin_compressed_in_stress(single_targets):
    from usdskin_wrinkles.core.discovery import discover
    from usdskin_wrinkles.pipeline.discover import line_spacing

    rest, tris, pose, nu = single_targets["browDown_L"]
    found = discover(rest, tris, [pose], line_spacing(0.05, 10.0), poisson=nu)
    assert len(found.lines) >= 3
    pr = np.asarray(StrainAnalyzer(rest, tris).analyze(pose).principal, np.float64)
    in_stress = pr[:, 1] + nu * pr[:, 0] < 0  # plane-stress minor stress < 0
    strain_only = (pr[:, 1] < 0) & ~in_stress  # contracts, but only by Poisson
    assert strain_only.sum() > 100  # the target has such skin...
    faces = np.concatenate([ln.faces for ln in found.lines])
    assert in_stress[faces].mean() > 0.95  # ...and the lines are on compressed skin
    assert strain_only[faces].mean() < 0.02
    for ln in found.lines:
        # the left brow (+x), or the glabella within 5 mm of the midline
        assert ln.points[:, 0].mean() > -0.5


def test_mirrored_nose_sneer_gives_mirrored_lines(single_targets):
    """The same target mirrored in x (triangles as they are): the lines, mirrored
    back, are the lines of the original (measured: 23 of 25 identical to 1e-6 cm)."""
    from scipy.spatial import cKDTree

    from usdskin_wrinkles.core.discovery import discover

    rest, tris, pose, nu = single_targets["noseSneer_L"]
    flip = np.array([-1.0, 1.0, 1.0])
    a = discover(rest, tris, [pose], 0.6, poisson=nu).lines
    b = discover(rest * flip, tris, [pose * flip], 0.6, poisson=nu).lines
    assert len(a) >= 5 and len(a) == len(b)

    def dense(p: np.ndarray, k: int = 20) -> np.ndarray:
        s = np.linspace(0, 1, k, endpoint=False)[None, :, None]
        return np.concatenate([(p[:-1, None] * (1 - s) + p[1:, None] * s).reshape(-1, 3),
                               p[-1:]])

    trees = [cKDTree(dense(ln.points * flip)) for ln in b]
    dev = np.array([min(t.query(ln.points)[0].max() for t in trees) for ln in a])
    length = np.array([ln.length for ln in a])
    assert np.mean(dev < 0.01) >= 0.9  # lines within 0.1 mm of a mirrored one
    assert length[dev < 0.01].sum() >= 0.9 * length.sum()
