"""Real face, defaults only (issue 13): the ICT FaceKit neutral face with the
browInnerUp_L/R blend shapes ($SKIN_WRINKLES_TEST_ASSETS, centimetres).

- ``discover`` finds forehead lines within 5 mm of where the compression is largest,
  oriented across it within 15°;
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
    # discover authors only the control points, the band and the type: defaults rest
    for n in names:
        authored = {a.GetName().rsplit(":", 1)[-1] for a in prim.GetAttributes()
                    if a.GetName().startswith(f"skinWrinkles:curve:{n}:") and a.HasAuthoredValue()}
        assert authored == {"uvPoints", "bandSize", "type"}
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
        assert h[2].max() > 0.05  # cm: both brows raised, the forehead bulges
        assert np.all(h[2] >= h[1] - 1e-6)  # more weight, more bulge
        g = rest_guides[start[ci]:start[ci] + counts[ci]]
        chord = g[-1] - g[0]
        assert abs(chord[0]) > 2.0 * abs(chord[1])  # horizontal (x, not y)
        assert g[:, 1].min() > 4.0  # on the forehead, above the brows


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
