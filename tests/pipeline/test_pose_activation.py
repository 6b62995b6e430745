"""Issue 22: same pose, same wrinkle. A curve's activation is its frame's drive over
``fullDrive``, so activations, masks, artist wrinkle-map blends and the activation
view depend on the frame's pose alone: two shots sharing a pose, every chunking of a
shot (chunks alone and merged) and every ``--clips`` split give the same values and
the same bytes.

The stage: the 4 cm patch bound to a one-joint skeleton with one blend shape that
squashes it along y by ``1 − C·w`` (x unchanged). At weight ``w`` the skin is under
uniaxial compression ``(ε1, ε2) = (0, −C·w)`` (engineering strains of a uniform
scaling: exactly linear in ``w``), whose drive across the horizontal curves is
``C·w`` (docs/look.md). With ``fullDrive = C`` the activation is ``w`` itself: the
only error is the float32 of the points and tensors (< 1e-4; 5e-3 is asserted).
For a general blend shape the drive is linear in the weight only to first order in
the displacement gradient (``|Fn| − 1``); the uniform squash makes it exact.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fixtures_meshes import bind_squash_blend_shape, one_joint_blend_shape_rig
from fixtures_stages import patch_stage
from pxr import Sdf, Usd, Vt

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.process import process_stage
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

RES = 32
C = 0.4  # drive at full weight (uniaxial compression across the curves)


def _map_image(res: int) -> np.ndarray:
    c = (np.arange(res) + 0.5) / res
    ss = np.broadcast_to(c[None, :], (res, res))
    return (0.01 + 0.005 * np.sin(2 * np.pi * 6 * ss)).astype(np.float32)


def sheet(path: Path, weights: dict[float, float], wrinkle_map: bool = True,
          full_drive: float | None = C) -> Path:
    """The squashed patch (module doc), ``weights`` ``{time: w}``: curve ``line``
    (procedural, threshold 5 %) and curve ``upper`` (an artist wrinkle map when
    ``wrinkle_map``), both with ``fullDrive = full_drive`` (None: unauthored)."""
    from usdskin_wrinkles.core.imagefiles import write_height

    path.parent.mkdir(parents=True, exist_ok=True)
    if wrinkle_map:
        write_height(path.parent / "sculpt.exr", _map_image(RES))

    def extra(stage, mesh):
        c = SkinWrinkleCurveAPI(mesh.GetPrim(), "line")
        c.GetBulgeHeightAttr().Set(1.0)
        c.GetBandSizeAttr().Set(0.2)
        c.GetDepthAttr().Set(0.0)
        c.GetThresholdAttr().Set(0.05)
        c2 = SkinWrinkleCurveAPI.Apply(mesh.GetPrim(), "upper")
        c2.CreateUvPointsAttr(Vt.Vec2fArray([(0.2, 0.8), (0.5, 0.8), (0.8, 0.8)]))
        c2.CreateTypeAttr("expressive")
        c2.CreateBandSizeAttr(0.2)
        c2.CreateDepthAttr(0.0)
        for cc in (c, c2):
            if full_drive is not None:
                cc.CreateFullDriveAttr(float(full_drive))
        if wrinkle_map:
            c2.CreateWrinkleMapAttr(Sdf.AssetPath("./sculpt.exr"))

    src = patch_stage(path, kind="expressive", band=0.2, extra=extra)
    stage = Usd.Stage.Open(str(src))
    stage.SetStartTimeCode(min(weights))
    stage.SetEndTimeCode(max(weights))
    stage.SetTimeCodesPerSecond(24)
    stage.GetPrimAtPath("/World").SetTypeName("SkelRoot")
    skel, _ = one_joint_blend_shape_rig(stage, "/World/Skel", ["squash"], weights)
    mesh = stage.GetPrimAtPath("/World/Patch")
    bind_squash_blend_shape(stage, mesh, skel, -C)
    stage.GetRootLayer().Save()
    return src


def _files(tex_root: Path) -> dict[str, bytes]:
    """``{file name: bytes}`` of every frame texture and mask under ``tex_root``."""
    return {p.name: p.read_bytes() for p in tex_root.rglob("*.exr")
            if p.name.split(".")[0] in ("height", "normal", "mask")}


def _activation(stage_path: Path, name: str, raw: bool = False) -> dict[float, float]:
    st = Usd.Stage.Open(str(stage_path))
    a = st.GetPrimAtPath("/World/Patch").GetAttribute(
        f"skinWrinkles:curve:{name}:activation{'Raw' if raw else ''}")
    return {float(t): float(a.Get(t)) for t in a.GetTimeSamples()}


def _frame_files(files: dict[str, bytes], frame: int) -> dict[str, bytes]:
    tag = f".{frame:04d}."
    return {k.replace(tag, ".F."): v for k, v in files.items() if tag in k}


def test_two_shots_sharing_a_pose_give_the_same_bytes_and_activations(tmp_path):
    """Shot A reaches 30 % of the target, shot B 100 %; A's frame 2 and B's frame 1
    are the same pose (w = 0.3): the same textures, masks and wrinkle-map blend byte
    for byte and the same activations, and A's peak activation is 0.3 (not 1)."""
    a = sheet(tmp_path / "a" / "in.usda", {0: 0.0, 1: 0.15, 2: 0.3})
    b = sheet(tmp_path / "b" / "in.usda", {0: 0.0, 1: 0.3, 2: 0.65, 3: 1.0})
    sa = process_stage(a, tmp_path / "a" / "out.usda", resolution=RES, masks=True)
    sb = process_stage(b, tmp_path / "b" / "out.usda", resolution=RES, masks=True)
    assert sa.validation_errors == [] and sb.validation_errors == []
    fa = _frame_files(_files(tmp_path / "a" / "out_textures"), 2)
    fb = _frame_files(_files(tmp_path / "b" / "out_textures"), 1)
    assert sorted(fa) == sorted(fb) and {"height.F.exr", "normal.F.exr", "mask.F.exr"} \
        <= set(fa)
    for k in fa:
        assert fa[k] == fb[k], k
    for name in ("line", "upper"):
        act_a, act_b = _activation(tmp_path / "a" / "out.usda", name), \
            _activation(tmp_path / "b" / "out.usda", name)
        assert act_a[2.0] == act_b[1.0]
        assert max(act_a.values()) == pytest.approx(0.3, abs=5e-3)  # w, module doc
        assert act_b[3.0] == pytest.approx(1.0, abs=5e-3)
        assert act_b[2.0] == pytest.approx(0.65, abs=5e-3)
        raw_b = _activation(tmp_path / "b" / "out.usda", name, raw=True)
        assert raw_b[3.0] == pytest.approx(1.0, abs=5e-3)
    # the procedural wrinkle is there at the shared pose (0.12 > the 5 % threshold)
    assert sa.max_heights[("/World/Patch", "line")] > 0
    # the 30 % shot's map is blended at 0.3, not at its full sculpt
    from usdskin_wrinkles.core.imagefiles import read_image

    h = np.asarray(read_image(tmp_path / "a" / "out_textures" / "Patch" /
                              "height.0002.exr"), np.float64)
    h = h[..., 0] if h.ndim == 3 else h
    col = RES // 2
    row = int((1 - 0.8) * RES)  # the upper curve's line (row 0 is t = 1)
    m = _map_image(RES)
    assert h[row, col] == pytest.approx(act_a[2.0] * m[row, col], rel=1e-4)


def _partitions(draw, n: int) -> list[tuple[int, int]]:
    from hypothesis import strategies as st

    cuts = sorted(draw(st.sets(st.integers(1, n - 1), max_size=n - 1)))
    edges = [0, *cuts, n]
    return [(edges[i], edges[i + 1] - 1) for i in range(len(edges) - 1)]


SHOT = {0: 0.0, 1: 0.2, 2: 0.55, 3: 1.0, 4: 0.8, 5: 0.3}


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("onerun")
    src = sheet(root / "in.usda", SHOT)
    process_stage(src, root / "one" / "out.usda", resolution=RES, masks=True,
                  validate=False)
    return root, src, _files(root / "one" / "out_textures")


@pytest.mark.slow
def test_random_chunkings_give_the_one_run_bytes(one_run, tmp_path_factory):
    """For random splits of the shot into chunks (``--masks``, an artist wrinkle map):
    every chunk run alone (its own texture folder, no merge) and the merge of the
    chunks (``--reuse-textures`` over one folder, baked again here: the records are
    of the same inputs) give every frame's files byte for byte as one run, and the
    merged layer the same activations."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    root, src, ref = one_run
    ref_act = {n: _activation(root / "one" / "out.usda", n) for n in ("line", "upper")}
    n = len(SHOT)

    @settings(max_examples=5, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.data())
    def check(data):
        chunks = _partitions(data.draw, n)
        run = tmp_path_factory.mktemp("chunks")
        shared = run / "farm" / "out_textures"
        for a, b in chunks:
            alone = run / f"alone{a}"
            process_stage(src, None, textures_dir=alone, frames=f"{a}:{b}",
                          resolution=RES, masks=True, write_layer=False, validate=False)
            got = _files(alone)
            assert got and all(got[k] == ref[k] for k in got), (chunks, a, b)
            process_stage(src, None, textures_dir=shared, frames=f"{a}:{b}",
                          resolution=RES, masks=True, write_layer=False, validate=False)
        process_stage(src, run / "farm" / "out.usda", textures_dir=shared,
                      resolution=RES, masks=True, reuse_textures=True, validate=False)
        merged = _files(shared)
        assert merged == ref, chunks
        for name, acts in ref_act.items():
            assert _activation(run / "farm" / "out.usda", name) == acts

    check()


def _all_values(stage_path: Path, times: list[float]) -> dict:
    """Every attribute of every prim: ``{(prim, attr): [default, value at each time]}``;
    asset paths as the files they resolve to (relative to the output's folder)."""
    import os

    st = Usd.Stage.Open(str(stage_path))
    base = stage_path.parent
    out = {}
    for prim in st.TraverseAll():
        for a in prim.GetAttributes():
            vals = []
            for t in [Usd.TimeCode.Default(), *times]:
                v = a.Get(t)
                if isinstance(v, Sdf.AssetPath):  # the file: inside the output's folder
                    # relative to it (the texture folders), else absolute (the input's)
                    r = v.resolvedPath
                    v = (os.path.relpath(r, base) if r.startswith(str(base) + os.sep)
                         else r) if r else v.path
                elif v is not None and hasattr(v, "__len__") and not isinstance(v, str):
                    v = np.asarray(v).tolist()
                vals.append(v)
            out[(str(prim.GetPath()), a.GetName())] = vals
    return out


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 4])
def test_clips_give_every_attribute_of_the_single_layer_output(one_run, n, tmp_path):
    """``--clips N``: every attribute of the single-layer output, the activation view's
    ``bands.inputs:scale`` and the activations included, has the same value at every
    frame (and the same default)."""
    root, src, _ = one_run
    times = [float(t) for t in SHOT]
    single = _all_values(root / "one" / "out.usda", times)
    process_stage(src, tmp_path / "out.usda", resolution=RES, masks=True, clips=n,
                  validate=False)
    clipped = _all_values(tmp_path / "out.usda", times)
    assert sorted(single) == sorted(clipped)
    view = [k for k in single if k[1] == "inputs:scale" and k[0].endswith("_activation/bands")]
    assert view and all(v is not None for v in single[view[0]][1:])
    for key, vals in single.items():
        assert clipped[key] == vals, key


def test_full_drive_must_be_positive(tmp_path, capsys):
    """``fullDrive`` ≤ 0: one line naming the prim and the curve, nothing written."""
    for bad in (0.0, -0.1):
        src = sheet(tmp_path / f"bad{bad}" / "in.usda", {0: 0.0, 1: 1.0},
                    wrinkle_map=False, full_drive=bad)
        out = tmp_path / f"bad{bad}" / "out.usda"
        with pytest.raises(WrinkleError) as exc:
            process_stage(src, out, resolution=RES)
        msg = str(exc.value)
        assert "\n" not in msg
        assert "/World/Patch" in msg and "skinWrinkles:curve:line:fullDrive" in msg
        assert not out.exists() and not (out.parent / "out_textures").exists()


def test_a_wrinkle_map_without_reference_uses_the_documented_default(tmp_path):
    """No ``fullDrive`` authored: the default reference 0.2 (activation = C·w / 0.2),
    and ``inspect`` shows it as a default with its source."""
    from usdskin_wrinkles.core.mechanics.activation import DEFAULT_FULL_DRIVE
    from usdskin_wrinkles.usd.report import format_reports, inspect_stage

    src = sheet(tmp_path / "in.usda", {0: 0.0, 1: 0.25, 2: 0.5}, full_drive=None)
    process_stage(src, tmp_path / "out.usda", resolution=RES, validate=False)
    raw = _activation(tmp_path / "out.usda", "upper", raw=True)
    for t, w in ((0.0, 0.0), (1.0, 0.25), (2.0, 0.5)):
        assert raw[t] == pytest.approx(C * w / DEFAULT_FULL_DRIVE, abs=5e-3)
    # the schema's fallback is that documented default
    fallback = SkinWrinkleCurveAPI.FindPropertyInfo("fullDrive").fallback
    assert fallback == pytest.approx(DEFAULT_FULL_DRIVE, rel=1e-6)
    reports = inspect_stage(Usd.Stage.Open(str(src)))
    curve = next(c for c in reports[0].curves if c.name == "upper")
    prop = next(p for p in curve.properties if p.base == "fullDrive")
    assert not prop.authored and prop.value == pytest.approx(DEFAULT_FULL_DRIVE)
    assert prop.status.startswith("default: ") and "ICT" in prop.status
    text = format_reports(reports)
    assert "fullDrive" in text and "default: a full expression" in text


def test_worker_processes_bake_the_frames_activations(one_run, tmp_path):
    """``--jobs 2``: the frames' activations travel to the worker processes with their
    heights (pickled ``compose.FrameCurves``): the same masks and map blends, byte for
    byte."""
    root, src, ref = one_run
    process_stage(src, tmp_path / "out.usda", resolution=RES, masks=True, jobs=2,
                  validate=False)
    got = _files(tmp_path / "out_textures")
    assert got == ref and any(k.startswith("mask.") for k in got)


def test_frame_curves_pickle_with_their_activation():
    import pickle

    from usdskin_wrinkles.pipeline.compose import FrameCurves

    fc = FrameCurves([np.arange(3, dtype=np.float32)], [0.25])
    back = pickle.loads(pickle.dumps(fc))
    assert isinstance(back, FrameCurves) and np.array_equal(back[0], fc[0])
    assert back.activation.tolist() == [0.25]


def test_a_resumed_run_gives_the_one_run_masks_and_maps(one_run, tmp_path, monkeypatch):
    """A run that fails at frame 3 (after frames 0-2 are baked), resumed with
    ``--reuse-textures``: frames 3-5 baked by the resume, 0-2 kept, every mask and map
    blend the bytes of one clean run and the activations the same."""
    from usdskin_wrinkles.pipeline import _workers as workers
    from usdskin_wrinkles.pipeline import bake

    root, src, ref = one_run
    real = bake.bake_frame

    def failing(plan, t, *a, **k):
        if t == 3.0:
            raise WrinkleError("injected failure", prim=plan.path, frame=t)
        return real(plan, t, *a, **k)

    with monkeypatch.context() as m:
        m.setattr(workers, "bake_frame", failing)
        with pytest.raises(WrinkleError, match="injected failure"):
            process_stage(src, tmp_path / "out.usda", resolution=RES, masks=True, jobs=1,
                          validate=False)
    process_stage(src, tmp_path / "out.usda", resolution=RES, masks=True, jobs=1,
                  reuse_textures=True, validate=False)
    assert _files(tmp_path / "out_textures") == ref
    for name in ("line", "upper"):
        assert _activation(tmp_path / "out.usda", name) == \
            _activation(root / "one" / "out.usda", name)
