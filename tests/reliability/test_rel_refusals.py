"""Issue 11, items 3, 5 and 6: everything the audit got wrong is refused with one line
(exit 1, nothing written), or handled. Each case exited 0 with a wrong output, gave a
traceback or named the wrong thing on commit 06b708d."""

from __future__ import annotations

import pytest
from pxr import Sdf, UsdGeom, Vt
from stages import digest_tree, patch

from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.process import process_stage


def _run(capsys, *argv) -> tuple[int, list[str]]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err.strip().splitlines()


def _refused(tmp_path, capsys, src, *extra, needle: str, where: str | None = None,
             status: int = 1):
    before = digest_tree(tmp_path)
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda", *extra)
    assert rc == status and len(err) == 1, err
    assert needle in err[0], err[0]
    if where:
        assert where in err[0], err[0]
    assert digest_tree(tmp_path) == before  # nothing written, no folder left


def _points(stage, path="/World/Patch"):
    return UsdGeom.Mesh(stage.GetPrimAtPath(path)).GetPointsAttr()


def test_time_sampled_topology(tmp_path, capsys):
    def extra(stage):
        c = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Patch")).GetFaceVertexCountsAttr()
        c.Set(c.Get(), 0)
        c.Set(Vt.IntArray([4] * 15 + [3]), 2)
    src = patch(tmp_path / "in.usda", frames=3, extra=extra)
    _refused(tmp_path, capsys, src, needle="topology changes over time",
             where="/World/Patch.faceVertexCounts")


def test_time_sampled_but_constant_topology_is_fine(tmp_path, capsys):
    def extra(stage):
        c = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Patch")).GetFaceVertexIndicesAttr()
        for t in range(3):
            c.Set(c.Get(), t)
    src = patch(tmp_path / "in.usda", frames=3, extra=extra)
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda")[0] == 0


def test_frame_steps_with_the_same_file_label(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=3)
    _refused(tmp_path, capsys, src, "--frames", "0:1:0.0001", needle="both give the texture "
             "label")


def test_prim_named_twice(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    _refused(tmp_path, capsys, src, "--prim", "/World/Patch", "--prim", "/World/Patch",
             needle="names this mesh twice", where="/World/Patch")


@pytest.mark.parametrize("path, typ", [
    ("/World/Patch_skinWrinkleGuides", "BasisCurves"),
    ("/World/SkinWrinklesMaterials", "Scope"),
    ("/World/SkinWrinklesMaterials/Patch", "Material"),
])
def test_prims_the_output_would_create_exist_with_another_type(tmp_path, capsys, path, typ):
    def extra(stage):
        stage.DefinePrim(path, "Sphere" if typ != "Scope" else "Xform")
    src = patch(tmp_path / "in.usda", extra=extra)
    _refused(tmp_path, capsys, src, needle=f"the output would define a {typ} here",
             where=path)


def test_mesh_with_zero_points(tmp_path, capsys):
    def extra(stage):
        _points(stage).Set(Vt.Vec3fArray())
    src = patch(tmp_path / "in.usda", extra=extra)
    _refused(tmp_path, capsys, src, needle="mesh has 0 points", where="/World/Patch.points")


def test_missing_sublayer_names_the_input(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    layer = Sdf.Layer.FindOrOpen(str(src))
    layer.subLayerPaths.append("./gone.usda")
    layer.Save()
    _refused(tmp_path, capsys, src, needle="INPUT sublayers './gone.usda'", where=str(src))


def test_directory_as_input(tmp_path, capsys):
    patch(tmp_path / "in.usda")
    before = digest_tree(tmp_path)
    rc, err = _run(capsys, "-q", "process", tmp_path, "-o", tmp_path / "out.usda")
    assert rc == 1 and len(err) == 1 and "INPUT is a folder" in err[0]
    assert digest_tree(tmp_path) == before


def test_directory_as_output(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    (tmp_path / "out.usda").mkdir()
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda")
    assert rc == 1 and len(err) == 1 and "OUTPUT is a folder" in err[0]
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path)
    assert rc == 1 and len(err) == 1 and "OUTPUT is a folder" in err[0]


@pytest.mark.parametrize("scale, needle", [(1e20, "overflow float32"),
                                           (1e-20, "too small for float32")])
def test_coordinates_that_break_float32(tmp_path, capsys, scale, needle):
    src = patch(tmp_path / "in.usda", scale=scale)
    _refused(tmp_path, capsys, src, needle=needle, where="/World/Patch.points")


@pytest.mark.parametrize("scale", [1e6, 1e-6])
def test_large_and_small_but_sane_scales_still_bake(tmp_path, capsys, scale):
    src = patch(tmp_path / "in.usda", scale=scale)
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda")
    assert rc == 0, err


@pytest.mark.parametrize("kw, exc, needle", [
    ({"jobs": 0}, WrinkleError, "jobs must be >= 1"),
    ({"jobs": "2"}, TypeError, "jobs must be an int"),
    ({"jobs": True}, TypeError, "jobs must be an int"),
    ({"resolution": "abc"}, TypeError, "resolution must be an int"),
    ({"resolution": 64.5}, WrinkleError, "--resolution: 64.5 is not an integer"),
    ({"prims": "/World/Patch"}, TypeError, "prims must be a list of prim paths"),
    ({"prims": [1]}, TypeError, "prims must hold prim path strings"),
    ({"frames": (0, 2)}, WrinkleError, "frames: expected a string"),
    ({"frames": (2, 0, 1)}, WrinkleError, "need A <= B"),
    ({"smooth": 1.5}, TypeError, "smooth must be an int"),
    ({"fmt": 3}, TypeError, "fmt must be 'exr', 'png' or 'png8'"),
    ({"fmt": "tif"}, WrinkleError, "must be 'exr', 'png' or 'png8'"),
    ({"write_layer": "no"}, TypeError, "write_layer must be a bool"),
    ({"textures_dir": 5}, TypeError, "textures_dir must be a path"),
])
def test_python_api_wrong_types_and_values(tmp_path, kw, exc, needle):
    src = patch(tmp_path / "in.usda")
    with pytest.raises(exc, match=needle.replace("(", r"\(")) as info:
        process_stage(src, tmp_path / "out.usda", **kw)
    assert type(info.value) is exc  # not a numpy/Tf error deep inside
    assert not (tmp_path / "out.usda").exists()


def test_python_api_accepts_a_frames_tuple(tmp_path):
    src = patch(tmp_path / "in.usda", frames=3)
    s = process_stage(src, tmp_path / "out.usda", frames=(0, 2, 1))
    assert s.frames == [0.0, 1.0, 2.0]


# ---- item 3: files this tool did not write -----------------------------------------


@pytest.mark.slow
def test_foreign_texture_is_not_overwritten_without_force(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    tex = tmp_path / "out_textures" / "Patch"
    tex.mkdir(parents=True)
    (tex / "height.exr").write_bytes(b"somebody else's painting")
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda")
    assert rc == 1 and len(err) == 1 and "was not written by usdskin-wrinkles" in err[0]
    assert (tex / "height.exr").read_bytes() == b"somebody else's painting"
    assert not (tmp_path / "out.usda").exists()
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda", "--force")
    assert rc == 0 and (tex / "height.exr").read_bytes() != b"somebody else's painting"


def test_rerun_over_its_own_output_needs_no_force(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=3)
    out = tmp_path / "out.usda"
    assert _run(capsys, "-q", "process", src, "-o", out)[0] == 0
    assert _run(capsys, "-q", "process", src, "-o", out)[0] == 0
    # farm chunks and the merge claim their own frames
    assert _run(capsys, "-q", "process", src, "--no-layer", "--textures", tmp_path / "t",
                "--frames", "0:1")[0] == 0
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "m.usda", "--textures",
                tmp_path / "t", "--reuse-textures")[0] == 0


@pytest.mark.parametrize("name", ["out.usda", "out.data.usdc"])
def test_foreign_output_layer_is_not_overwritten_without_force(tmp_path, capsys, name):
    src = patch(tmp_path / "in.usda")
    foreign = tmp_path / name
    Sdf.Layer.CreateNew(str(foreign)).Save()  # a layer somebody else wrote
    before = foreign.read_bytes()
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda")
    assert rc == 1 and len(err) == 1 and "not written by usdskin-wrinkles" in err[0]
    assert foreign.read_bytes() == before
    assert _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda", "--force")[0] == 0


# ---- item 5: resource limits before work ---------------------------------------------


def test_absurd_frame_count_is_refused_before_work(tmp_path, capsys):
    src = patch(tmp_path / "in.usda", frames=3)
    # a bad --frames value is a usage error (status 2), refused before the stage is read
    _refused(tmp_path, capsys, src, "--frames", "0:2:0.000001",
             needle="frames in one run is more than", status=2)


def test_over_long_texture_folder_is_refused(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    deep = tmp_path
    for _ in range(20):
        deep = deep / ("d" * 250)
    rc, err = _run(capsys, "-q", "process", src, "-o", tmp_path / "out.usda", "--textures",
                   deep)
    assert rc == 1 and len(err) == 1, err
    assert not (tmp_path / ("d" * 250)).exists()
