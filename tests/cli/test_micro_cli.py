"""``usdskin-wrinkles micro``: outputs, units and bad input (exit status, one line)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from usdskin_wrinkles.cli import main


def read(path) -> np.ndarray:
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)


def test_micro_writes_height_normal_preview(tmp_path):
    out, nrm, prv = tmp_path / "h.exr", tmp_path / "n.exr", tmp_path / "p.png"
    rc = main(["-q", "micro", "-o", str(out), "--size", "96x64", "--levels", "2",
               "--cell-size", "24", "--ridge-height", "0.4", "--exponent", "2",
               "--normal", str(nrm), "--preview", str(prv), "--seed", "3"])
    assert rc == 0
    h = read(out)[..., 0]
    assert h.shape == (64, 96)
    assert h.min() >= 0 and 0.3 < h.max() <= 0.4                 # units of --ridge-height
    n = read(nrm)
    assert n.shape == (64, 96, 3)
    assert np.allclose(np.linalg.norm(n, axis=2), 1, atol=3e-3)
    p = oiio.ImageBuf(str(prv))
    assert p.spec().format == oiio.UINT8 and p.spec().width == 96
    # ridge height doubles -> heights double
    out2 = tmp_path / "h2.exr"
    assert main(["-q", "micro", "-o", str(out2), "--size", "96x64", "--levels", "2",
                 "--cell-size", "24", "--ridge-height", "0.8", "--exponent", "2",
                 "--seed", "3"]) == 0
    assert np.allclose(read(out2)[..., 0], 2 * h, rtol=1e-5, atol=1e-7)


def test_micro_tileable_png_normal(tmp_path):
    out, nrm = tmp_path / "h.exr", tmp_path / "n.png"
    assert main(["-q", "micro", "-o", str(out), "--size", "64", "--tileable",
                 "--cell-size", "16", "--levels", "1", "--normal", str(nrm),
                 "--anisotropy", "2", "--orientation", "30", "--shape", "min"]) == 0
    assert oiio.ImageBuf(str(nrm)).spec().format == oiio.UINT8


@pytest.mark.parametrize("args,needle", [
    (["--levels", "0"], "levels"),
    (["--levels", "7"], "levels"),
    (["--cell-size", "0"], "cellSize"),
    (["--cell-size", "-4"], "cellSize"),
    (["--cell-size", "6", "--levels", "3"], "finest level"),
    (["--exponent", "0"], "exponent"),
    (["--exponent", "-2"], "exponent"),
    (["--alpha", "1.2"], "alpha"),
    (["--alpha", "-0.5"], "alpha"),
    (["--shape", "blob"], "shape"),
    (["--size", "3000000"], "GiB"),
])
def test_bad_input_exits_nonzero_before_work(tmp_path, capsys, args, needle):
    out = tmp_path / "h.exr"
    argv = ["micro", "-o", str(out)] + (["--size", "64"] if "--size" not in args else [])
    rc = main(argv + args)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1 and needle in err[0] and err[0].startswith("usdskin-wrinkles: error")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_unwritable_output_folder(tmp_path, capsys):
    rc = main(["micro", "-o", str(tmp_path / "missing" / "h.exr"), "--size", "32"])
    assert rc != 0
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.subprocess
@pytest.mark.slow
def test_bad_size_is_argparse_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "usdskin_wrinkles", "micro", "-o",
                        str(tmp_path / "h.exr"), "--size", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "size" in r.stderr
