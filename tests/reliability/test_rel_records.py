"""Issue 24, cause 6: the record key covers every file the bake reads. A wrinkle map
re-exported between the farm chunks and their merge makes the merge bake again, with
a log line naming the file; the merged textures are those of a clean run with the new
map."""

from __future__ import annotations

import logging
import os

import numpy as np
from fixtures_stages import patch_stage
from pxr import Sdf
from stages import digest_tree

from usdskin_wrinkles.core.imagefiles import write_height
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

RES = 32


def _map(res: int, freq: float) -> np.ndarray:
    s = (np.arange(res) + 0.5) / res
    return np.broadcast_to((0.01 + 0.005 * np.sin(2 * np.pi * freq * s))[None, :],
                           (res, res)).astype(np.float32)


def _stage(tmp_path):
    def extra(stage, mesh):
        c = SkinWrinkleCurveAPI(mesh.GetPrim(), "line")
        c.GetBulgeHeightAttr().Set(1.0)
        c.GetBandSizeAttr().Set(0.2)
        c.GetDepthAttr().Set(0.0)
        c.GetThresholdAttr().Set(0.01)
        mesh.GetPrim().GetAttribute("skinWrinkles:curve:line:wrinkleMap").Set(
            Sdf.AssetPath("./sculpt.exr"))

    return patch_stage(tmp_path / "in.usda", kind="expressive", animate=True, extra=extra)


def _textures(folder):
    return {k: v for k, v in digest_tree(folder).items()
            if not os.path.basename(k).startswith(".")}


def test_a_reexported_wrinkle_map_between_chunk_and_merge_is_baked_again(tmp_path, caplog):
    write_height(tmp_path / "sculpt.exr", _map(RES, 6))
    src = _stage(tmp_path)
    tex = tmp_path / "farm"
    process_stage(src, None, write_layer=False, textures_dir=tex, resolution=RES,
                  quiet=True)
    chunk = _textures(tex)
    # the artist re-exports the map (other content, later mtime)
    write_height(tmp_path / "sculpt.exr", _map(RES, 2))
    st = os.stat(tmp_path / "sculpt.exr")
    os.utime(tmp_path / "sculpt.exr", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    with caplog.at_level(logging.INFO, logger="usdskin_wrinkles"):
        process_stage(src, tmp_path / "m.usda", textures_dir=tex, resolution=RES,
                      reuse_textures=True, quiet=True)
    said = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert any("sculpt.exr changed since this record was written" in m for m in said), said
    # what a clean run with the new map bakes, byte for byte
    clean = tmp_path / "clean"
    process_stage(src, tmp_path / "c.usda", textures_dir=clean, resolution=RES, quiet=True)
    merged, fresh = _textures(tex), _textures(clean)
    assert merged == fresh
    assert merged != chunk  # the map changes the bytes: the old textures were not kept


def test_an_unchanged_wrinkle_map_is_reused(tmp_path, caplog):
    write_height(tmp_path / "sculpt.exr", _map(RES, 6))
    src = _stage(tmp_path)
    tex = tmp_path / "farm"
    process_stage(src, None, write_layer=False, textures_dir=tex, resolution=RES,
                  quiet=True)
    with caplog.at_level(logging.INFO, logger="usdskin_wrinkles"):
        process_stage(src, tmp_path / "m.usda", textures_dir=tex, resolution=RES,
                      reuse_textures=True, quiet=True)
    msgs = [r.getMessage() for r in caplog.records]
    assert not any("changed since" in m or "no farm record matches" in m for m in msgs), msgs


def test_the_key_names_the_wrinkle_map(tmp_path):
    from pxr import Usd

    from usdskin_wrinkles.pipeline._records import asset_fingerprints

    write_height(tmp_path / "sculpt.exr", _map(RES, 6))
    stage = Usd.Stage.Open(str(_stage(tmp_path)))
    fps = asset_fingerprints(stage, ["/World/Patch"])
    assert [os.path.basename(f[0]) for f in fps] == ["sculpt.exr"]
    assert fps[0][1] == os.path.getsize(tmp_path / "sculpt.exr")
