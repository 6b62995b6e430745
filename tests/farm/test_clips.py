"""Issue 15 item 2: value-clip output (``process --clips CHUNK``, usd/clips.py).

The composed output read through the clips equals the single-layer output for every
attribute of every prim, at every baked frame and half-way between frames (across
chunk boundaries too); no layer holds the whole shot; the refusals."""

from __future__ import annotations

import os
from pathlib import Path

import forehead
import numpy as np
import pytest
from pxr import Sdf, Usd

import usdskin_wrinkles.usd  # noqa: F401
from usdskin_wrinkles.cli import main as cli_main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.process import process_stage

RES = 32
FRAMES = 10  # 11 frames 0..10


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    src = forehead.build(root / "in", frames=FRAMES, resolution=RES)
    (root / "one").mkdir()
    (root / "clip").mkdir()
    process_stage(src, root / "one" / "out.usda", resolution=RES, smooth=3, validate=False)
    s = process_stage(src, root / "clip" / "out.usda", resolution=RES, smooth=3, clips=3,
                      validate=True)
    return root, s


def _values(a, t):
    """The value at ``t``; an asset path as the file it resolves to, relative to the
    run's folder (the clips hold paths relative to their own folder)."""
    v = a.Get(t)
    if v is None:
        return None
    if isinstance(v, Sdf.AssetPath):
        assert v.resolvedPath, (a.GetPath(), t, v)  # the texture exists
        run_dir = Path(a.GetStage().GetRootLayer().realPath).parent
        return os.path.relpath(v.resolvedPath, run_dir)
    try:
        return np.asarray(v).tolist()
    except Exception:  # noqa: BLE001
        return v


def test_clips_equal_single_layer_at_every_frame(runs):
    root, summary = runs
    assert not summary.validation_errors
    one = Usd.Stage.Open(str(root / "one" / "out.usda"))
    clip = Usd.Stage.Open(str(root / "clip" / "out.usda"))
    prims_one = [p.GetPath() for p in one.TraverseAll()]
    assert prims_one == [p.GetPath() for p in clip.TraverseAll()]
    times = [float(t) for t in range(FRAMES + 1)] + [t + 0.5 for t in range(FRAMES)]
    n_attr = n_sampled = 0
    for path in prims_one:
        pa, pb = one.GetPrimAtPath(path), clip.GetPrimAtPath(path)
        assert [a.GetName() for a in pa.GetAttributes()] == \
            [a.GetName() for a in pb.GetAttributes()], path
        for a in pa.GetAttributes():
            b = pb.GetAttribute(a.GetName())
            n_attr += 1
            assert a.GetTypeName() == b.GetTypeName()
            assert a.GetMetadata("interpolation") == b.GetMetadata("interpolation")
            assert _values(a, Usd.TimeCode.Default()) == _values(b, Usd.TimeCode.Default())
            if a.GetNumTimeSamples():
                n_sampled += 1
                assert b.ValueMightBeTimeVarying(), a.GetPath()
            for t in times:
                va, vb = _values(a, t), _values(b, t)
                if t == int(t) or not isinstance(va, (list, float)) or va == vb:
                    assert va == vb, (a.GetPath(), t)  # the baked frames: exactly
                else:  # between frames: USD interpolates, the clip path in double
                    np.testing.assert_allclose(vb, va, rtol=1e-6, atol=1e-12,
                                               err_msg=f"{a.GetPath()} {t}")
    assert n_sampled >= 8 and n_attr > n_sampled  # strain primvars, curves, files, guides


def test_no_layer_holds_the_whole_shot(runs):
    root, summary = runs
    cdir = root / "clip" / "out.clips"
    clips = sorted(cdir.glob("clip.*.usdc"))
    assert [p.name for p in clips] == [f"clip.{k:04d}.usdc" for k in range(4)]
    spans = []
    for p in clips:
        layer = Sdf.Layer.OpenAsAnonymous(str(p))
        ts = sorted({t for path in _sampled_paths(layer) for t in
                     layer.ListTimeSamplesForPath(path)})
        spans.append((ts[0], ts[-1], len(ts)))
    # CHUNK frames each (+ the next chunk's first frame, for interpolation)
    assert spans == [(0, 3, 4), (3, 6, 4), (6, 9, 4), (9, 10, 2)]
    for name in ("out.usda", "out.data.usdc"):
        layer = Sdf.Layer.OpenAsAnonymous(str(root / "clip" / name))
        assert not any(layer.ListTimeSamplesForPath(p) for p in _sampled_paths(layer))
    assert set(summary.layers) >= set(clips)
    assert not (root / "clip" / "out.clips.partial").exists()


def _sampled_paths(layer):
    out = []
    layer.Traverse(layer.pseudoRoot.path, lambda p: out.append(p) if p.IsPropertyPath()
                   else None)
    return out


def test_rerun_with_clips_replaces_them(runs, tmp_path):
    root, _ = runs
    src = root / "in" / "forehead.usda"
    out = root / "clip" / "out.usda"
    process_stage(src, out, resolution=RES, smooth=3, clips=4, validate=False)
    assert len(list((root / "clip" / "out.clips").glob("clip.*.usdc"))) == 3
    stage = Usd.Stage.Open(str(out))
    assert stage.GetPrimAtPath("/Forehead").IsValid()


@pytest.mark.parametrize("value", ["0", "-2"])
def test_clips_size_must_be_positive(value, runs, tmp_path, capsys):
    root, _ = runs
    rc = cli_main(["process", str(root / "in" / "forehead.usda"), "-o",
                   str(tmp_path / "o.usda"), "--clips", value])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "--clips" in err
    with pytest.raises(WrinkleError, match="--clips"):
        process_stage(root / "in" / "forehead.usda", tmp_path / "o.usda", clips=int(value))


def test_mixing_clips_and_single_layer_refused(runs, capsys):
    root, _ = runs
    src = str(root / "in" / "forehead.usda")
    rc = cli_main(["process", src, "-o", str(root / "one" / "out.usda"), "--clips", "3"])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "single-layer" in err
    rc = cli_main(["process", src, "-o", str(root / "clip" / "out.usda")])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "--clips" in err


def test_clips_need_usda_output(runs, tmp_path):
    root, _ = runs
    with pytest.raises(WrinkleError, match=r"\.usda"):
        process_stage(root / "in" / "forehead.usda", tmp_path / "o.usdc", clips=3)
