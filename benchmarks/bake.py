"""Per-frame texture bake at 2048² and 4096², as a ratio to OpenImageIO writing the
same images alone (issue #5, DESIGN §9: target ≤ 1.5).

The per-frame bake is what ``process`` does for every frame after the static plan
is built: compose height = base + bulge bands scaled by the frame's heights,
recompute the normal map inside the bands' window, pad, and write the height
(EXR float) and normal (EXR half) images atomically. The baseline writes the very
same two arrays with the same OpenImageIO settings (zip EXR) and nothing else.
``--mipmap`` (issue 14) writes the same two images as tiled, mipmapped EXR through
OpenImageIO's ``make_texture``; its cost is printed as a ratio to the plain write.

Run: ``.venv/bin/python benchmarks/bake.py [SIZES...]`` (default 2048 4096).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import usdskin_wrinkles.usd  # noqa: F401  (schema plugin first)

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "examples"))
from _timing import best  # noqa: E402


def main(sizes: list[int]) -> None:
    import forehead
    from pxr import Usd

    from usdskin_wrinkles.core.texformat import TextureFormat
    from usdskin_wrinkles.pipeline.bake import bake_frame, write_texture
    from usdskin_wrinkles.pipeline.compose import compose_tile
    from usdskin_wrinkles.pipeline.plan import build_plan
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import read_mesh_params

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = forehead.build(tmp / "in", frames=24, resolution=256)
        stage = Usd.Stage.Open(str(src))
        prim = stage.GetPrimAtPath("/Forehead/Skin")
        prim.GetAttribute("skinWrinkles:micro:levels").Set(1)
        d = Deformer(prim)
        rest = d.rest_points()
        md = read_mesh(prim, rest_points=rest)
        for res in sizes:
            out = tmp / f"tex{res}"
            out.mkdir()
            t0 = time.perf_counter()
            plan, curves3 = build_plan(read_mesh_params(prim), md, rest, res, "exr", out,
                                       set())
            t_plan = time.perf_counter() - t0
            rng = np.random.default_rng(0)
            heights = [np.full(len(c.uv), 0.08) * (1 + 0.1 * rng.uniform(size=len(c.uv)))
                       for c in plan.curves]
            height, normal = compose_tile(plan.tiles[0], heights)
            t_bake = best(lambda: bake_frame(plan, 12.0, heights))  # noqa: B023
            t_compose = best(lambda: compose_tile(plan.tiles[0], heights))  # noqa: B023

            def write_only() -> None:
                write_texture(out / "h.exr", height, "height", "exr", 1.0)  # noqa: B023
                write_texture(out / "n.exr", normal, "normal", "exr", 1.0)  # noqa: B023

            t_write = best(write_only)
            mip = TextureFormat(mipmap=True)

            def write_mipmapped() -> None:
                write_texture(out / "hm.exr", height, "height", mip, 1.0)  # noqa: B023
                write_texture(out / "nm.exr", normal, "normal", mip, 1.0)  # noqa: B023

            t_mip = best(write_mipmapped)
            print(f"{res}x{res}: plan (once) {t_plan:.2f} s; per frame: bake {t_bake*1e3:.0f} ms "
                  f"(compose+normals {t_compose*1e3:.0f} ms), OIIO write alone "
                  f"{t_write*1e3:.0f} ms -> ratio {t_bake / t_write:.2f} (target <= 1.5); "
                  f"mipmapped write {t_mip*1e3:.0f} ms -> {t_mip / t_write:.2f}x the write")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [2048, 4096])
