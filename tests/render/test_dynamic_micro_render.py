"""Dynamic micro structure seen by real Storm (issue 16, "Render"): the squeezed and
the stretched frames of ``examples/micro_patch.py`` differ from each other, and from
the static micro structure, inside the deformed disc only."""

from __future__ import annotations

from pathlib import Path

import micro_patch
import numpy as np
import pytest
from pxr import Usd
from render_utils import (  # noqa: F401  (storm_fixture provides the storm fixture)
    changed_mask,
    load_image,
    luminance,
    polygon_mask,
    project,
    storm_fixture,
)

from usdskin_wrinkles.pipeline.process import process_stage

pytestmark = [pytest.mark.render, pytest.mark.slow]

IMG = 256


def _render(storm, stage: Path, out: Path, times: list) -> list[Path]:
    return storm(stage, out, times=times, width=IMG, height=IMG, view_dir=(0.0, 0.0, 1.0),
                 light_dir=(-0.5, 0.6, 0.62), color_correction="disabled")


def _disc(image: Path, radius: float, shape: tuple[int, int]) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    ring = np.stack([radius * np.cos(t), radius * np.sin(t), np.zeros_like(t)], axis=1)
    return polygon_mask(project(ring, image), shape)


def test_squeezed_and_stretched_differ_inside_the_deformed_disc_only(storm, tmp_path):
    sq, st = micro_patch.SQUEEZED, micro_patch.STRETCHED
    src = micro_patch.build(tmp_path / "in", resolution=256)
    s = process_stage(src, tmp_path / "dyn" / "out.usda", frames=f"{sq},{st}")
    assert s.validation_errors == []
    stage = Usd.Stage.Open(str(src))
    stage.GetPrimAtPath("/MicroPatch/Skin").GetAttribute("skinWrinkles:micro:dynamic").Set(False)
    stage.GetRootLayer().Save()
    process_stage(src, tmp_path / "static" / "out.usda", frames=f"{sq}")
    squeezed, stretched = _render(storm, tmp_path / "dyn" / "out.usda", tmp_path / "r1",
                                  [sq, st])
    (static_sq,) = _render(storm, tmp_path / "static" / "out.usda", tmp_path / "r2", [sq])
    a, b, c = load_image(squeezed), load_image(stretched), load_image(static_sq)
    shape = a.shape[:2]
    surface = (a[..., 3] > 0.999) & (b[..., 3] > 0.999) & (c[..., 3] > 0.999)
    # the disc where points move (radius R), with a margin of 3 grid cells for the
    # vertex averaging of the strain and the normal stencil
    cell = micro_patch.SIZE / (micro_patch.N - 1)
    inside = _disc(squeezed, micro_patch.RADIUS, shape) & surface
    outside = ~_disc(squeezed, micro_patch.RADIUS + 3 * cell, shape) & surface
    assert inside.sum() > 1000 and outside.sum() > 1000
    # dynamic vs static micro structure at the squeezed frame (same geometry)
    ch = changed_mask(a, c)
    assert not ch[outside].any()
    assert ch[inside].mean() > 0.2
    # squeezed vs stretched
    ch = changed_mask(a, b)
    assert not ch[outside].any()
    assert ch[inside].mean() > 0.2
    # at the centre (squeeze 0.7 vs stretch 1.3 along x) the stretched furrows are
    # blurred and the squeezed ones sharpened: less shading contrast, and less than the
    # static micro structure's
    centre = _disc(squeezed, micro_patch.RADIUS / 2, shape) & surface
    la, lb, lc = luminance(a)[centre], luminance(b)[centre], luminance(c)[centre]
    assert lb.std() < 0.8 * lc.std() < 0.8 * la.std()
