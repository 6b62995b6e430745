"""Smoke runs of the examples that no other test runs: finger.py, palm.py,
paper_figures.py and demo.py (macro_figures.py is run by tests/core/test_macro.py and
forehead_muscles.py by tests/pipeline/test_simulate.py).

Every output is checked independently of the code that wrote it: the baked layers
are reopened and validated with UsdValidation, and the palm lines are furrows in the
height texture that OpenImageIO reads back (lower than the skin around them by about
the authored ``depth``).
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

import usdskin_wrinkles.usd  # noqa: F401  (schema plugin before pxr schemas)

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"examples_{name}_under_test",
                                                  EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def _read_image(path: Path) -> np.ndarray:
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return np.asarray(buf.get_pixels(oiio.FLOAT))


def _bake(name: str, tmp_path: Path, resolution: int):
    """Build the example's stage and process it; returns (module, stage, summary)."""
    from pxr import Usd

    from usdskin_wrinkles.pipeline.process import process_stage

    mod = _load(name)
    src = mod.build(tmp_path / name, resolution=resolution)
    assert src.is_file()
    summary = process_stage(src, tmp_path / name / f"{name}_wrinkles.usda",
                            resolution=resolution, fmt="exr", quiet=True)
    assert summary.output is not None and summary.output.is_file()
    assert all(p.is_file() for p in summary.layers + summary.textures)
    stage = Usd.Stage.Open(str(summary.output))
    return mod, stage, summary


def _validation_errors(stage) -> list:
    from usdskin_wrinkles.usd.validation import validate_stage

    return [str(i) for i in validate_stage(stage) if i.is_error]


def _height_map(stage, mesh_path: str) -> tuple[np.ndarray, Path]:
    """The mesh's authored height texture, resolved and read back: ``(H, W)``."""
    prim = stage.GetPrimAtPath(mesh_path)
    asset = prim.GetAttribute("skinWrinkles:heightMap").Get()
    assert asset is not None, f"{mesh_path} has no skinWrinkles:heightMap"
    path = Path(asset.resolvedPath)
    assert path.is_file(), asset
    img = _read_image(path)
    return (img[..., 0] if img.ndim == 3 else img), path


def _polylines(prim) -> dict[str, np.ndarray]:
    out = {}
    for attr in prim.GetAttributes():
        name = attr.GetName()
        if name.startswith("skinWrinkles:curve:") and name.endswith(":polyline"):
            out[name.split(":")[2]] = np.asarray(attr.Get(), np.float64)
    return out


@pytest.mark.parametrize("name,mesh,curves", [
    ("finger", "/Finger/Skin", None),
    ("palm", "/Palm/Skin", {"lifeLine", "headLine", "heartLine"}),
])
def test_static_example_bakes_and_validates(tmp_path, name, mesh, curves):
    mod, stage, summary = _bake(name, tmp_path, resolution=128)
    assert summary.frames == [None]  # static bake
    assert summary.meshes == [mesh]
    assert _validation_errors(stage) == []
    h, _ = _height_map(stage, mesh)
    assert h.shape == (128, 128) and np.isfinite(h).all() and h.std() > 0
    lines = _polylines(stage.GetPrimAtPath(mesh))
    assert lines and all(len(p) >= 2 and np.isfinite(p).all() for p in lines.values())
    # one baked polyline per authored curve (the finger's creases come from CREASES)
    assert set(lines) == (curves if curves is not None else {c[0] for c in mod.CREASES})


def test_palm_lines_are_furrows_in_the_height_texture(tmp_path):
    mod, stage, _ = _bake("palm", tmp_path, resolution=128)
    prim = stage.GetPrimAtPath("/Palm/Skin")
    h, _ = _height_map(stage, "/Palm/Skin")
    rows, cols = h.shape

    def at(px):  # bilinear at pixel coordinates (x right, y down; texel centre +0.5)
        return map_coordinates(h, [px[:, 1] - 0.5, px[:, 0] - 0.5], order=1, mode="nearest")

    lines = _polylines(prim)
    assert set(lines) == {"lifeLine", "headLine", "heartLine"}
    for name, uv in lines.items():
        px = np.c_[uv[:, 0] * cols, (1.0 - uv[:, 1]) * rows]  # tile 1001
        tangent = np.gradient(px, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        normal = np.c_[-tangent[:, 1], tangent[:, 0]]
        band_px = (prim.GetAttribute(f"skinWrinkles:curve:{name}:bandSize").Get()
                   * mod.UV_SCALE * cols)  # planar UVs: a uniform scale
        depth = prim.GetAttribute(f"skinWrinkles:curve:{name}:depth").Get()
        inner = slice(3, -3)  # away from the tapered ends
        on = at(px)[inner]
        near = np.minimum(at(px + 0.5 * band_px * normal), at(px - 0.5 * band_px * normal))
        far = 0.5 * (at(px + 1.5 * band_px * normal) + at(px - 1.5 * band_px * normal))
        # the line is lower than the skin on both sides nearly everywhere ...
        assert np.mean(on < near[inner]) > 0.9, name
        # ... by about the furrow depth below the surrounding skin
        assert far[inner].mean() - on.mean() > 0.5 * depth, name
        # and the mean cross profile has its minimum on the line
        offsets = np.linspace(-1.5, 1.5, 13)
        profile = [at(px + k * band_px * normal)[inner].mean() for k in offsets]
        assert int(np.argmin(profile)) == 6, (name, np.round(profile, 4))


def test_paper_figures_write_into_the_given_folder(tmp_path, monkeypatch, capsys):
    """``paper_figures.py --out DIR`` (never the committed docs/images from a test)."""
    mod = _load("paper_figures")
    out = tmp_path / "figs"
    monkeypatch.setattr(sys, "argv", ["paper_figures.py", "--out", str(out)])
    mod.main()
    expected = [f"fig4{t}.png" for t in "abcd"] + [f"fig5_level{k}.png" for k in (1, 2, 3)] \
        + ["fig6.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted(expected)
    printed = capsys.readouterr().out
    images = {}
    for name in expected:
        assert str(out / name) in printed
        img = _read_image(out / name)
        assert img.shape[0] >= 64 and img.shape[1] >= 64
        assert img.std() > 0.02, name  # not blank
        images[name] = img
    # the four ridges of Fig. 4 differ (exponent n and ridge height H(C) change)
    fig4 = [images[f"fig4{t}.png"] for t in "abcd"]
    for i in range(4):
        for j in range(i + 1, 4):
            assert fig4[i].shape != fig4[j].shape or np.abs(fig4[i] - fig4[j]).max() > 0.1
    # each level of Fig. 5 adds furrows: more dark pattern pixels
    dark = [np.mean(images[f"fig5_level{k}.png"] < 0.5) for k in (1, 2, 3)]
    assert dark[0] < dark[1] < dark[2]


_PATH_LINE = re.compile(r"^\s*(output stage|data layer|preview|docs image)\s*:\s*(\S.*)$")
_TEXTURES_LINE = re.compile(r"^\s*textures\s*:\s*(\d+) files in (.+)$")


@pytest.mark.slow
def test_demo_runs_and_every_printed_path_exists(tmp_path, capsys):
    from pxr import Usd

    mod = _load("demo")
    out = tmp_path / "demo"
    assert mod.main(["--out", str(out), "--resolution", "64"]) == 0
    text = capsys.readouterr().out
    paths, texture_folders = [], []
    for line in text.splitlines():
        if m := _PATH_LINE.match(line):
            paths.append(Path(m.group(2).strip()))
        elif m := _TEXTURES_LINE.match(line):
            folders = [Path(f.strip()) for f in m.group(2).split(",")]
            texture_folders.append((int(m.group(1)), folders))
    stages = [p for p in paths if p.suffix == ".usda"]
    # forehead, muscle-driven forehead, palm, dynamic micro patch, and (issue 13) the
    # ICT face when the assets are there (else the demo says it skipped it)
    ict = 0 if "real face (ICT FaceKit): skipped" in text else 1
    assert ict or "ICT FaceKit OBJs are not in" in text
    assert len(stages) == 4 + ict, text
    assert len(texture_folders) == 4 + ict, text
    for p in paths:
        assert p.exists(), f"printed but missing: {p}"
        assert out in p.parents, f"{p} is outside --out"
    for count, folders in texture_folders:
        assert all(f.is_dir() for f in folders)
        assert sum(len([q for q in f.iterdir() if q.is_file()]) for f in folders) >= count
    # the printed "no errors" is re-checked here, independently
    assert "validation errors" not in text
    for p in stages:
        assert _validation_errors(Usd.Stage.Open(str(p))) == [], p
    previews = [p for p in paths if p.suffix == ".png"]
    if "previews skipped" not in text:
        # 2 + 2 + 1 + 3 Storm frames (+ the ICT face at rest and at its peak, framed on
        # its wrinkles, and the whole head)
        assert len(previews) == 8 + 3 * ict, text
        for p in previews:
            assert _read_image(p).std() > 0.01, p
