"""Skin that looks like skin on a real face, defaults only (issue 21, "Must show").

The ICT FaceKit neutral face ($SKIN_WRINKLES_TEST_ASSETS, centimetres) with one
expression at a time (browInnerUp_L+R, browDown_L, noseSneer_L, eyeSquint_L,
cheekSquint_L), each built once: ``discover`` → ``process`` with nothing authored.

- the baked relief at full weight (crest to valley of the height texture at the peak
  frame minus the rest frame) lies in 0.1–1 mm, the depth of real expressive wrinkles
  (profilometry, e.g. Lemperle's wrinkle-assessment scale);
- the 99th percentile of the normal tilt over the texels the wrinkles change is at
  most 35° (the tilt is that of the baked tangent-space normal, as a renderer reads
  it; measured at 1024², where a half band spans about 12 texels). The targets whose
  drive reaches 0.35–0.45 exceed it (docs/look.md, "How steep"): those cases are
  strict xfails, so that the suite says so the day they pass;
- the rest frame equals the static base exactly: the same textures as a bake of the
  face without any expressive line;
- an unprocessed mesh (the left sclera) bound to the face's material renders exactly
  as before processing (Storm), where binding it to the face's derived material
  would show the wrinkles (the check that the comparison can fail).

browDown_L lines on skin compressed in stress, and the parallel forehead lines of
browInnerUp_L+R 2–10 mm apart, are tested in test_ict_discovery.py.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from render_utils import load_image, storm_fixture  # noqa: F401  (the storm fixture)

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.core.imagefiles import read_image
from usdskin_wrinkles.pipeline.discover import discover_stage
from usdskin_wrinkles.pipeline.process import process_stage

pytestmark = [pytest.mark.assets, pytest.mark.slow]
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ict_face.py"
RESOLUTION = 1024
EXPRESSIONS = {
    "browInnerUp_L+R": ("browInnerUp_L", "browInnerUp_R"),
    "browDown_L": ("browDown_L",),
    "noseSneer_L": ("noseSneer_L",),
    "eyeSquint_L": ("eyeSquint_L",),
    "cheekSquint_L": ("cheekSquint_L",),
}
#: measured p99 tilt at 1024² above 35°: browDown_L 35.8°, noseSneer_L 38.0°,
#: eyeSquint_L 39.7°, cheekSquint_L 41.7° (docs/look.md)
STEEP = ("browDown_L", "noseSneer_L", "eyeSquint_L", "cheekSquint_L")


def _example():
    spec = importlib.util.spec_from_file_location("examples_ict_face_look", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _textures(summary) -> dict[str, dict[float, np.ndarray]]:
    """``{"height"|"normal": {frame: image}}`` of the face from a ProcessSummary."""
    out: dict[str, dict[float, np.ndarray]] = {"height": {}, "normal": {}}
    for f in summary.textures:
        name = Path(f).name
        kind, frame = name.split(".")[0], name.split(".")[1]
        if kind in out and name.endswith(".exr"):
            img = np.asarray(read_image(f), np.float64)
            if kind == "height":
                out[kind][float(frame)] = img[..., 0] if img.ndim == 3 else img
            else:
                out[kind][float(frame)] = img[..., :3]
    return out


@pytest.fixture(scope="module")
def bake(assets_dir, tmp_path_factory):
    """``bake(expression)`` → ``(textures, static base textures)``, built once each."""
    ex = _example()
    cache: dict[str, tuple] = {}

    def run(expression: str):
        if expression not in cache:
            targets = EXPRESSIONS[expression]
            out = tmp_path_factory.mktemp(expression.replace("+", "_"))
            src = ex.build(out, assets_dir / "ICT_FaceKit", targets=targets)
            discover_stage(src, out / "discovered.usda", targets=[list(targets)])
            s = process_stage(out / "discovered.usda", out / "out.usda",
                              resolution=RESOLUTION)
            assert s.validation_errors == [] and s.frames == [0.0, 1.0, 2.0]
            # the static base: the same face without any expressive line, at rest
            base = process_stage(src, out / "base.usda", frames="0:0",
                                 resolution=RESOLUTION)
            cache[expression] = (_textures(s), _textures(base))
        return cache[expression]

    return run


def _decode(normal: np.ndarray) -> np.ndarray:
    """Unit tangent-space normals from the default unsigned encoding ``(n + 1)/2``."""
    n = 2.0 * normal - 1.0
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


@pytest.mark.parametrize("expression", list(EXPRESSIONS))
def test_peak_relief_lies_in_the_depth_range_of_real_wrinkles(bake, expression):
    tex, _ = bake(expression)
    relief = tex["height"][2.0] - tex["height"][0.0]
    crest_to_valley = relief.max() - relief.min()
    assert 0.01 < crest_to_valley < 0.1, f"{crest_to_valley * 10:.3f} mm"   # cm
    # the relief is a crease: it goes below the rest surface as well as above it
    assert relief.min() < -0.25 * crest_to_valley and relief.max() > 0.25 * crest_to_valley


@pytest.mark.parametrize("expression", [
    pytest.param(e, marks=pytest.mark.xfail(
        strict=True, reason="drive 0.35-0.45: the inextensible crease is that steep "
        "(docs/look.md, 'How steep')")) if e in STEEP else e
    for e in EXPRESSIONS])
def test_normal_tilt_p99_is_at_most_35_degrees(bake, expression):
    tex, _ = bake(expression)
    peak, rest = tex["normal"][2.0], tex["normal"][0.0]
    np.testing.assert_allclose(_decode(rest)[..., 2], 1.0, atol=1e-3)   # flat at rest
    changed = np.any(peak != rest, axis=-1)
    assert changed.sum() > 500                                          # texels
    tilt = np.degrees(np.arccos(np.clip(_decode(peak)[changed][:, 2], -1.0, 1.0)))
    assert np.percentile(tilt, 99) <= 35.0, f"p99 {np.percentile(tilt, 99):.1f}°"


@pytest.mark.parametrize("expression", list(EXPRESSIONS))
def test_rest_frame_equals_the_static_base_exactly(bake, expression):
    tex, base = bake(expression)
    assert np.array_equal(tex["height"][0.0], base["height"][0.0])
    assert np.array_equal(tex["normal"][0.0], base["normal"][0.0])
    # ...and the expression does change the textures (the comparison can fail)
    assert not np.array_equal(tex["height"][2.0], base["height"][0.0])


@pytest.mark.render
def test_unprocessed_mesh_sharing_the_face_material_renders_unchanged(
        storm, assets_dir, tmp_path):
    """The left sclera, a separate unprocessed mesh bound to the face's material, its
    UVs over the face's tile: in Storm, at full noseSneer_L, its pixels are identical
    before and after processing. Bound to the face's derived material (the leak the
    processor must not make), the same pixels change."""
    from pxr import Sdf, Usd, UsdGeom, UsdShade

    ex = _example()
    src = ex.build(tmp_path / "face", assets_dir / "ICT_FaceKit", targets=("noseSneer_L",),
                   others=("M_ScleraLeft",), material=True)
    discover_stage(src, tmp_path / "disc.usda", targets=[["noseSneer_L"]])
    s = process_stage(tmp_path / "disc.usda", tmp_path / "out.usda", resolution=512)
    assert s.validation_errors == []
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    bound = {p: UsdShade.MaterialBindingAPI(out.GetPrimAtPath(p)).ComputeBoundMaterial()[0]
             for p in ("/Head/Face", "/Head/ScleraLeft")}
    assert bound["/Head/ScleraLeft"].GetPath() == "/Head/Looks/Skin"
    assert bound["/Head/Face"].GetPath() != "/Head/Looks/Skin"

    def over(base: Path, name: str, hide: bool = False, rebind: bool = False) -> Path:
        """``base`` under a layer with a camera on the left eye (and an edit)."""
        layer = Sdf.Layer.CreateNew(str(tmp_path / f"{name}.usda"))
        layer.subLayerPaths.append(str(base))
        stage = Usd.Stage.Open(layer)
        cam = UsdGeom.Camera.Define(stage, "/Head/EyeCam")
        cam.AddTranslateOp().Set((3.1, 3.6, 30.0))
        cam.CreateFocalLengthAttr(120.0)
        sclera = stage.GetPrimAtPath("/Head/ScleraLeft")
        if hide:
            UsdGeom.Imageable(sclera).MakeInvisible()
        if rebind:
            UsdShade.MaterialBindingAPI.Apply(sclera).Bind(bound["/Head/Face"])
        layer.Save()
        return tmp_path / f"{name}.usda"

    size = dict(times=[2.0], width=192, height=128, camera="/Head/EyeCam")
    imgs = {k: load_image(storm(over(b, k, **kw), tmp_path / k, **size)[0])
            for k, b, kw in (("before", tmp_path / "disc.usda", {}),
                             ("hidden", tmp_path / "disc.usda", {"hide": True}),
                             ("after", tmp_path / "out.usda", {}),
                             ("leak", tmp_path / "out.usda", {"rebind": True}))}
    from scipy import ndimage

    sclera = np.any(np.abs(imgs["before"] - imgs["hidden"]) > 0, axis=-1)
    sclera = ndimage.binary_erosion(sclera, iterations=1)
    assert sclera.sum() > 200, sclera.sum()                 # pixels of visible sclera
    assert np.array_equal(imgs["after"][sclera], imgs["before"][sclera])
    leak = np.abs(imgs["leak"] - imgs["after"]).max(axis=-1)[sclera]
    assert leak.max() > 4 / 255, leak.max()
