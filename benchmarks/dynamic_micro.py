"""Per-frame cost of the dynamic micro structure (issue 16) as a ratio to today's
per-frame bake, in the same run (target ≤ 2×).

The forehead example at 2048² (three micro levels, cell 32/16/8 texels at this
resolution is not what the scene gives: its ``micro:cellSize`` sets it), compressed at
frame 12. Both plans are built from the same stage, one with ``micro:dynamic`` off,
one with it on. Per frame:

* static: :func:`usdskin_wrinkles.pipeline.bake.bake_frame` (compose, normals in the
  bands' window, pad, write height + normal EXR);
* dynamic: the strain pass's texture-space tensors of the frame
  (``MeshMechanics.uv_strain``) + ``bake_frame`` with them (texel strain field,
  principal stretches, basis blend, full normal map, pad, write).

The one-off cost of the blur basis (FFT, per tile and process) is reported apart.
Each timing is the best of ``repeats`` runs.

Run: ``.venv/bin/python benchmarks/dynamic_micro.py [SIZE] [REPEATS]`` (default 2048 5).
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


def main(res: int, repeats: int) -> None:
    import forehead
    from pxr import Usd

    from usdskin_wrinkles.pipeline.bake import bake_frame
    from usdskin_wrinkles.pipeline.plan import build_plan
    from usdskin_wrinkles.pipeline.strain_pass import MeshMechanics
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import read_mesh_params

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = forehead.build(tmp / "in", frames=24, resolution=256)
        stage = Usd.Stage.Open(str(src))
        prim = stage.GetPrimAtPath("/Forehead/Skin")
        d = Deformer(prim)
        rest = d.rest_points()
        md = read_mesh(prim, rest_points=rest)
        pts = dict(d.frames([12.0]))[12.0]
        plans = {}
        for dyn in (False, True):
            prim.GetAttribute("skinWrinkles:micro:dynamic").Set(dyn)
            params = read_mesh_params(prim)
            out = tmp / f"tex_{dyn}"
            out.mkdir()
            t0 = time.perf_counter()
            plan, fitted = build_plan(params, md, rest, res, "exr", out, set())
            t_plan = time.perf_counter() - t0
            mech = MeshMechanics.build(params, d, md, rest, fitted)
            plans[dyn] = (plan, mech, t_plan)
        rng = np.random.default_rng(0)
        plan_s, _, tp_s = plans[False]
        plan_d, mech_d, tp_d = plans[True]
        heights = [np.full(len(c.uv), 0.08) * (1 + 0.1 * rng.uniform(size=len(c.uv)))
                   for c in plan_s.curves]
        t0 = time.perf_counter()
        plan_d.tiles[0].dynamic.basis.basis  # noqa: B018  (build the basis once)
        t_basis = time.perf_counter() - t0

        def static() -> None:
            bake_frame(plan_s, 12.0, heights)

        def dynamic() -> None:
            bake_frame(plan_d, 12.0, heights, uv_strain=mech_d.uv_strain(pts))

        # interleave: the machine is shared
        t_s, t_d = [], []
        for _ in range(repeats):
            t_s.append(best(static, 1))
            t_d.append(best(dynamic, 1))
        ts, td = min(t_s), min(t_d)
        print(f"{res}x{res}: plan static {tp_s:.2f} s, dynamic {tp_d:.2f} s (+ basis "
              f"{t_basis:.2f} s once per tile and process); per frame: static bake "
              f"{ts * 1e3:.0f} ms, dynamic {td * 1e3:.0f} ms -> ratio {td / ts:.2f} "
              f"(target <= 2)")


if __name__ == "__main__":
    a = sys.argv[1:]
    main(int(a[0]) if a else 2048, int(a[1]) if len(a) > 1 else 5)
