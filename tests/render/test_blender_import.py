"""Blender's USD importer (issue 23, items 1 and 2), headless ``bpy`` in the render
environment's Python (``USDSKIN_WRINKLES_RENDER_PYTHON``) in a subprocess: a processed
dynamic output imports with its mesh, its bound material and the wrinkle normal map
(the texture files' default values), and a small Cycles CPU render differs from the
flat skin where the wrinkles are and matches it elsewhere (the default unsigned EXR
encoding decodes right; the signed one tilts every flat normal)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from fixtures_stages import PATCH_RES as RES
from fixtures_stages import patch_stage

from usdskin_wrinkles.pipeline.process import process_stage

_SCRIPT = r'''
import json, sys
import bpy
from mathutils import Vector

usd, png, report = sys.argv[-3:]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=usd)
meshes = [ob for ob in bpy.data.objects if ob.type == "MESH"]
info = {"meshes": [ob.name for ob in meshes], "images": [], "normal_maps": 0}
ob = meshes[0]
for slot in ob.material_slots:
    mat = slot.material
    if mat is None or not mat.use_nodes:
        continue
    for n in mat.node_tree.nodes:
        if n.type == "TEX_IMAGE":
            feeds = [link.to_node.type for out in n.outputs for link in out.links]
            info["images"].append({"material": mat.name, "file": bpy.path.abspath(
                n.image.filepath) if n.image else None, "feeds": feeds})
        if n.type == "NORMAL_MAP":
            info["normal_maps"] += 1
# an orthographic camera along the patch's normal, a grazing sun
bpy.context.view_layer.update()
world = [ob.matrix_world @ Vector(c) for c in ob.bound_box]
centre = sum(world, Vector()) / 8
normal = (ob.matrix_world.to_3x3() @ ob.data.polygons[0].normal).normalized()
size = max((max(v[i] for v in world) - min(v[i] for v in world)) for i in range(3))
cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
cam.data.type = "ORTHO"
cam.data.ortho_scale = size * 0.9
cam.location = centre + normal * size * 3
cam.rotation_euler = normal.to_track_quat("Z", "Y").to_euler()
sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
sun.data.energy = 4.0
tilt = normal.orthogonal().normalized()
sun.rotation_euler = (normal + tilt * 1.2).normalized().to_track_quat("Z", "Y").to_euler()
scene = bpy.context.scene
for o in (cam, sun):
    scene.collection.objects.link(o)
scene.camera = cam
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 8
scene.cycles.use_denoising = False
scene.render.resolution_x = scene.render.resolution_y = 96
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = "PNG"
scene.view_settings.view_transform = "Standard"
scene.render.filepath = png
bpy.ops.render.render(write_still=True)
json.dump(info, open(report, "w"))
'''


def _render_python() -> str:
    py = os.environ.get("USDSKIN_WRINKLES_RENDER_PYTHON")
    if not py or not Path(py).exists():
        pytest.skip("bpy not found: set USDSKIN_WRINKLES_RENDER_PYTHON to a Python "
                    "with the bpy module")
    probe = subprocess.run([py, "-c", "import bpy"], capture_output=True, timeout=300)
    if probe.returncode:
        pytest.skip(f"bpy not found in {py}: import bpy failed")
    return py


def _blender(py: str, usd: Path, tmp: Path, name: str) -> tuple[dict, np.ndarray]:
    script = tmp / "import.py"
    script.write_text(_SCRIPT)
    png, report = tmp / f"{name}.png", tmp / f"{name}.json"
    r = subprocess.run([py, str(script), str(usd), str(png), str(report)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and report.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    img = oiio.ImageBuf(str(png)).get_pixels(oiio.FLOAT)[..., :3]
    return json.loads(report.read_text()), img


def test_blender_imports_the_wrinkle_normal_map_and_renders_it(tmp_path):
    py = _render_python()
    src = patch_stage(tmp_path / "in.usda", animate=True, kind="expressive")
    # frames 2-4: the rest frame of the run (its default textures) is compressed
    out = tmp_path / "out.usda"
    assert process_stage(src, out, resolution=RES, frames="2:4").validation_errors == []
    signed = tmp_path / "signed.usda"
    process_stage(src, signed, resolution=RES, frames="2:4", normal_encoding="signed")

    info, wrinkled = _blender(py, out, tmp_path, "out")
    assert info["meshes"] == ["Patch"]
    normal = [i for i in info["images"] if i["file"] and "normal" in Path(i["file"]).name]
    assert len(normal) == 1 and info["normal_maps"] >= 1
    assert Path(normal[0]["file"]).resolve() == (
        tmp_path / "out_textures" / "Patch" / "normal.0002.exr").resolve()
    assert "NORMAL_MAP" in normal[0]["feeds"]

    _, flat = _blender(py, src, tmp_path, "flat")
    _, misread = _blender(py, signed, tmp_path, "signed")
    diff = np.abs(wrinkled - flat).max(axis=2)
    # the wrinkles show (a band across the patch), the flat skin elsewhere is unchanged
    assert diff.max() > 0.1
    assert 0.01 < np.mean(diff > 0.05) < 0.5
    assert np.median(diff) < 0.02
    # the [-1, 1] encoding that Blender reads as [0, 1] tilts the flat skin too
    assert np.median(np.abs(misread - flat).max(axis=2)) > 5 * max(np.median(diff), 0.005)
