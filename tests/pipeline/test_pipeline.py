"""The processor's structure (issue 10 items 3 and 4): per-frame records written once,
temporal smoothing while streaming, and per-mesh work done once."""

from __future__ import annotations

import sys

import forehead
import numpy as np
import pytest
from fixtures_stages import patch_stage
from pxr import Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.core import geometry, texspace
from usdskin_wrinkles.core.macro.fitted import CurveInfo
from usdskin_wrinkles.core.mechanics import bulge
from usdskin_wrinkles.core.mechanics.bulge import smooth_over_frames
from usdskin_wrinkles.pipeline import strain_pass as sp
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd import output_layer
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

RES = 32


def _curve(name: str, m: int, kind: str) -> CurveInfo:
    return CurveInfo(name=name, kind=kind, uv=np.zeros((m, 2)), band_size=1.0, depth=0.0,
                     bulge_height=1.0, gain=1.0, threshold=0.0, shape="cosine",
                     static_heights=np.zeros(m))


def _record(fi: int, rows: list[list[np.ndarray]]) -> sp.FrameRecord:
    return sp.FrameRecord(index=fi, time=float(fi), kept=True, meshes=tuple(
        sp.MeshFrame(curve_heights=tuple(r), curve_strains=tuple(np.zeros_like(x) for x in r))
        for r in rows))


@pytest.mark.parametrize("window", [0, 1, 2, 3, 4, 5, 8])
@pytest.mark.parametrize("n", [1, 2, 7, 13])
def test_streaming_heights_equal_smooth_over_frames_bit_for_bit(window, n):
    """CurveHeights gives every frame, as soon as its window was seen, exactly the
    values of a moving average over all frames at once (expressive curves only)."""
    rng = np.random.default_rng(window * 100 + n)
    curves = [[_curve("a", 5, "expressive"), _curve("b", 3, "static")],
              [_curve("c", 4, "expressive")]]
    raw = [[rng.uniform(0, 0.1, (n, len(c.uv))).astype(np.float32) for c in cs]
           for cs in curves]
    track = sp.CurveHeights(curves, n, window, static=False)
    half = window // 2 if window > 1 else 0
    final: dict = {}
    for fi in range(n):
        assert not track.ready(fi)
        track.add(_record(fi, [[r[fi] for r in rs] for rs in raw]))
        for fj in range(n):
            if track.ready(fj) and fj not in final:
                final[fj] = [track.frame(mi, fj) for mi in range(len(curves))]
        # a frame is final once the half window after it was seen, not later
        assert all(fj in final for fj in range(max(0, fi - half + 1)))
    for mi, cs in enumerate(curves):
        for ci, c in enumerate(cs):
            want = (smooth_over_frames(raw[mi][ci], window).astype(np.float32)
                    if c.kind == "expressive" else raw[mi][ci])
            got = np.stack([final[fi][mi][ci] for fi in range(n)])
            assert got.dtype == np.float32
            assert np.array_equal(got, want)
            assert np.array_equal(track.over(mi, ci, range(n)), want)


def test_curve_heights_refuse_an_unfinished_frame_and_out_of_order_frames():
    curves = [[_curve("a", 2, "expressive")]]
    track = sp.CurveHeights(curves, 5, 5, static=False)
    track.add(_record(0, [[np.zeros(2, np.float32)]]))
    with pytest.raises(ValueError, match="not final"):
        track.final(0, 0, 0)
    with pytest.raises(ValueError, match="added after"):
        track.add(_record(2, [[np.zeros(2, np.float32)]]))


def test_each_frame_is_written_once_with_its_smoothed_heights_and_a_bounded_lag(
        tmp_path, monkeypatch):
    """process writes every requested frame of the layer exactly once, through
    OutputLayer.write_frame, at most half a smoothing window after the strain pass
    yielded it (the records in between are all it holds), with the final heights:
    the moving average over every visited frame, margin frames included."""
    src = forehead.build(tmp_path / "in", frames=12, resolution=RES)
    smooth, half = 5, 2
    yielded: list[sp.FrameRecord] = []
    writes: list[tuple] = []
    real_pass, real_write = sp.strain_pass, output_layer.OutputLayer.write_frame

    def spy_pass(*a, **k):
        for rec in real_pass(*a, **k):
            yielded.append(rec)
            yield rec

    def spy_write(self, mo, t, values):
        writes.append((t, len(yielded), values))
        return real_write(self, mo, t, values)

    monkeypatch.setattr(sp, "strain_pass", spy_pass)
    monkeypatch.setattr(output_layer.OutputLayer, "write_frame", spy_write)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, smooth=smooth,
                      frames="3:8", validate=False)
    assert [w[0] for w in writes] == s.frames == [float(t) for t in range(3, 9)]
    visited = [r.time for r in yielded]
    assert visited == [float(t) for t in range(1, 11)]  # half a window of margin
    assert [r.kept for r in yielded] == [t in s.frames for t in visited]
    for t, n_seen, _ in writes:
        fi = visited.index(t)
        assert n_seen == min(fi + half + 1, len(visited))  # as soon as final, no later
    n_curves = len(yielded[0].meshes[0].curve_heights)
    for ci in range(n_curves):
        raw = np.stack([r.meshes[0].curve_heights[ci] for r in yielded])
        want = smooth_over_frames(raw, smooth).astype(np.float32)
        for t, _, values in writes:
            assert np.array_equal(values.curve_heights[ci], want[visited.index(t)])
    # the written values are in the layer
    from pxr import Usd

    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    prim = stage.GetPrimAtPath("/Forehead/Skin")
    name = next(iter(s.curve_heights))[1]  # curve 0 (plan order)
    attr = prim.GetAttribute(f"skinWrinkles:curve:{name}:heights")
    assert attr.GetTimeSamples() == s.frames
    t, _, values = writes[2]
    assert np.array_equal(np.asarray(attr.Get(t)), values.curve_heights[0])
    assert values.strain is not None and values.guides is not None


def test_without_a_layer_the_strain_pass_computes_primvars_for_the_farm_record(
        tmp_path, monkeypatch):
    """A farm chunk (no layer) measures the layer's fields too and records them, so that
    the final merge does not measure strain again (issue 15 item 3, pipeline/records)."""
    src = forehead.build(tmp_path / "in", frames=3, resolution=RES)
    seen: list[sp.FrameRecord] = []
    real_pass = sp.strain_pass

    def spy_pass(*a, **k):
        for rec in real_pass(*a, **k):
            seen.append(rec)
            yield rec

    monkeypatch.setattr(sp, "strain_pass", spy_pass)
    process_stage(src, None, textures_dir=tmp_path / "tex", resolution=RES,
                  write_layer=False)
    assert len(seen) == 4
    assert all(m.strain is not None and m.guides is not None for r in seen for m in r.meshes)
    from usdskin_wrinkles.pipeline._records import RECORD_GLOB

    assert len(list((tmp_path / "tex").glob(RECORD_GLOB))) == 1


def test_jacobians_and_closest_points_are_computed_once_per_mesh(tmp_path, monkeypatch):
    """A 3D curve across two UDIM tiles: the UV Jacobians once for the mesh (plan and
    probes share them), the curve's runs once (not per tile) from the closest points
    the curve fit found."""
    def extra(stage, mesh):
        c = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "across")
        pts = np.array([[0.4, 2.6, 0], [2.0, 2.7, 0], [3.6, 2.6, 0]], np.float32)
        c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
        c.CreateTypeAttr("expressive")
        c.CreateBandSizeAttr(0.3)

    src = patch_stage(tmp_path / "in.usda", uv_span=2.0, animate=True, extra=extra,
                      curve_uv=np.array([[0.3, 0.4], [1.0, 0.4], [1.7, 0.4]]))
    calls = {"tex_jac": 0, "probe_jac": 0, "runs": []}
    real_tex, real_probe, real_runs = (geometry.uv_jacobians, bulge.uv_jacobians,
                                       texspace.curve_runs)

    def tex_jac(*a, **k):
        calls["tex_jac"] += 1
        return real_tex(*a, **k)

    def probe_jac(*a, **k):
        calls["probe_jac"] += 1
        return real_probe(*a, **k)

    def runs(*a, **k):
        calls["runs"].append(k.get("projection"))
        return real_runs(*a, **k)

    monkeypatch.setattr(geometry, "uv_jacobians", tex_jac)
    monkeypatch.setattr(bulge, "uv_jacobians", probe_jac)
    monkeypatch.setattr(texspace, "curve_runs", runs)
    s = process_stage(src, tmp_path / "out.usda", resolution=RES, validate=False)
    tiles = sorted({p.name.split(".")[-2] for p in s.textures})
    assert tiles == ["1001", "1002"]
    assert s.max_heights[("/World/Patch", "across")] > 0
    assert calls["tex_jac"] == 1
    assert calls["probe_jac"] == 0
    assert len(calls["runs"]) == 1 and calls["runs"][0] is not None


@pytest.mark.subprocess
@pytest.mark.slow
def test_what_texture_workers_receive_needs_no_usd(tmp_path):
    """The plans shipped to texture workers, curves included (``CurveInfo`` is a core
    type), unpickle without the usd layer (so a worker never imports pxr), and bake the
    same bytes as the full plan."""
    import pickle
    import subprocess

    from pxr import Usd

    from usdskin_wrinkles.pipeline import bake
    from usdskin_wrinkles.pipeline import plan as plan_mod
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import read_mesh_params

    src = forehead.build(tmp_path / "in", frames=2, resolution=RES)
    stage = Usd.Stage.Open(str(src))
    prim = stage.GetPrimAtPath("/Forehead/Skin")
    rest = Deformer(prim).rest_points()
    md = read_mesh(prim, rest_points=rest)
    (tmp_path / "full").mkdir()
    plan, _ = plan_mod.build_plan(read_mesh_params(prim), md, rest, RES, "exr", tmp_path / "full",
                                  set())
    shipped = plan.for_frames()
    assert plan.curves and [c.name for c in shipped.curves] == [c.name for c in plan.curves]
    blob = pickle.dumps(shipped)
    code = ("import pickle, sys; pickle.loads(sys.stdin.buffer.read()); "
            "bad = [m for m in sys.modules if m == 'pxr' or m.startswith(('pxr.', "
            "'usdskin_wrinkles.usd'))]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], input=blob, capture_output=True,
                         check=True).stdout.decode().strip()
    assert out == "[]"
    heights = [np.linspace(0.0, 0.1, len(c.uv)) for c in plan.curves]
    (tmp_path / "shipped").mkdir()
    shipped.tex_dir = str(tmp_path / "shipped")
    bake.bake_frame(plan, 1.0, heights)
    bake.bake_frame(shipped, 1.0, heights)
    for name in ("height.0001.exr", "normal.0001.exr"):
        assert ((tmp_path / "full" / name).read_bytes()
                == (tmp_path / "shipped" / name).read_bytes())
