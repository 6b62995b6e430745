"""End-to-end wall time of ``process`` on CesiumMan's 48-frame UsdSkel walk at 1024²,
with ``--jobs 1`` and ``--jobs 2`` (issue #5).

CesiumMan comes from the real assets (``$SKIN_WRINKLES_TEST_ASSETS``, default
``../shared/assets``). A wrapper layer sublayers the untouched ``CesiumMan.usdz``
and applies ``SkinWrinklesAPI`` with an expressive curve behind the left knee (as in
``tests/examples/test_real_assets.py``).

Prints the speed-up ratio of ``--jobs 2`` over ``--jobs 1`` (texture pass and whole
run, best of REPEATS alternating runs, because the machine may be shared).

Run: ``.venv/bin/python benchmarks/cesiumman.py [RESOLUTION [REPEATS]]``.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import usdskin_wrinkles.usd  # noqa: F401  (schema plugin first)

REPO = Path(__file__).resolve().parent.parent
MESH = "/CesiumMan/Geom/Z_UP/Armature/Skeleton_torso_joint_1_3/Cesium_Man_2"


def wrapper(usdz: Path, out: Path) -> Path:
    from pxr import Sdf, Usd, Vt

    from usdskin_wrinkles.usd.authoring import new_sublayer
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI, SkinWrinklesAPI

    new_sublayer(Sdf.Layer.FindOrOpen(str(usdz)), out).Export(str(out))
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath(MESH)
    rest = Deformer(prim).rest_points()
    ring = rest[(np.abs(rest[:, 2] - 0.352) < 0.02) & (np.abs(rest[:, 1] - 0.082) < 0.07)]
    back = ring[ring[:, 0] < np.percentile(ring[:, 0], 25)]
    pts = back[np.argsort(back[:, 1])][np.linspace(0, len(back) - 1, 4).astype(int)]
    api = SkinWrinklesAPI.Apply(prim)
    api.CreateMicroLevelsAttr(2)
    api.CreateMicroCellSizeAttr(0.01)
    api.CreateMicroRidgeHeightAttr(0.0005)
    c = SkinWrinkleCurveAPI.Apply(prim, "kneeBack")
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    c.CreateTypeAttr("expressive")
    c.CreateBandSizeAttr(0.03)
    c.CreateDepthAttr(0.001)
    c.CreateBulgeHeightAttr(0.01)
    stage.GetRootLayer().Save()
    return out


def tree_digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.exr")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def main(res: int, repeats: int = 2) -> None:
    from usdskin_wrinkles.pipeline.process import process_stage

    assets = Path(os.environ.get("SKIN_WRINKLES_TEST_ASSETS", REPO.parent / "shared" / "assets"))
    usdz = assets / "CesiumMan_usdz" / "CesiumMan.usdz"
    if not usdz.is_file():
        print(f"skipped: {usdz} not found (set SKIN_WRINKLES_TEST_ASSETS)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = wrapper(usdz, tmp / "cesium.usda")
        digests: dict[int, set[str]] = {1: set(), 2: set()}
        best: dict[int, tuple[float, float]] = {}
        # alternate 1, 2, 1, 2: the machine is shared, keep the best of each
        for run, jobs in enumerate((1, 2) * repeats):
            out = tmp / f"run{run}"
            out.mkdir()
            t0 = time.perf_counter()
            s = process_stage(src, out / "out.usda", resolution=res, jobs=jobs, validate=False)
            wall = time.perf_counter() - t0
            digests[jobs].add(tree_digest(out))
            bake = s.timings["bake"]
            prev = best.get(jobs, (float("inf"), float("inf")))
            best[jobs] = (min(prev[0], wall), min(prev[1], bake))
            print(f"CesiumMan {len(s.frames)} frames at {res}x{res}, --jobs {jobs}: "
                  f"{wall:.1f} s wall, texture pass {bake:.2f} s "
                  f"({bake / len(s.frames) * 1e3:.0f} ms/frame), max knee bulge "
                  f"{max(s.max_heights.values()):.4g} m; "
                  + ", ".join(f"{k} {v:.1f} s" for k, v in s.timings.items()), flush=True)
        (w1, b1), (w2, b2) = best[1], best[2]
        print(f"speed-up --jobs 2 vs 1 (best of {repeats}, {os.cpu_count()} CPUs): texture pass "
              f"{b1 / b2:.2f}x ({b1:.2f} s -> {b2:.2f} s), whole run {w1 / w2:.2f}x "
              f"({w1:.1f} s -> {w2:.1f} s; the static plan is serial)")
        print("textures identical for --jobs 1 and 2:",
              len(digests[1] | digests[2]) == 1)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1024,
         int(sys.argv[2]) if len(sys.argv) > 2 else 2)
