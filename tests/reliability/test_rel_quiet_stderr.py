"""Issue 24, cause 7: stderr holds nothing but our own lines. USD's native diagnostics
("Warning: in _ReportErrors ... Could not open asset") and numpy's RuntimeWarnings are
captured (``-v`` shows them as DEBUG lines); a refusal is exactly one line."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from pxr import Sdf, UsdGeom, Vt
from stages import patch


def _missing_payload(stage) -> None:
    prim = stage.DefinePrim("/World/Prop", "Xform")
    prim.GetPayloads().AddPayload(Sdf.Payload("./missing_prop.usda"))


def _cli(*argv) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usdskin_wrinkles", *map(str, argv)],
                          env=dict(os.environ), capture_output=True, text=True, timeout=120)


@pytest.mark.subprocess
def test_usd_warnings_of_the_input_do_not_reach_stderr(tmp_path):
    src = patch(tmp_path / "in.usda", frames=2, extra=_missing_payload)
    r = _cli("-q", "process", src, "-o", tmp_path / "out.usda")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    r = _cli("-v", "process", src, "-o", tmp_path / "o2.usda")
    assert r.returncode == 0
    native = [ln for ln in r.stderr.splitlines() if "native:" in ln]
    assert any("missing_prop.usda" in ln for ln in native), r.stderr
    assert all(ln.startswith(("DEBUG:", "INFO:", "WARNING:")) or "%" in ln or not ln
               for ln in r.stderr.splitlines()), r.stderr


@pytest.mark.subprocess
def test_a_refusal_after_library_warnings_is_one_line(tmp_path):
    def extra(stage):
        _missing_payload(stage)
        pts = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Patch")).GetPointsAttr()
        pts.Set(Vt.Vec3fArray([(1e30, 1e30, 1e30)] * len(pts.Get())))  # overflows float32 math

    src = patch(tmp_path / "in.usda", extra=extra)
    r = _cli("-q", "process", src, "-o", tmp_path / "out.usda")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert lines[0].startswith("usdskin-wrinkles: error:") and "/World/Patch" in lines[0]
    assert not (tmp_path / "out.usda").exists()


def test_python_warnings_become_one_log_line(capsys):
    import warnings

    from usdskin_wrinkles.cli import _library_output, configure_logging

    configure_logging(False, True)
    with _library_output(["inspect"]):
        warnings.warn_explicit("overflow encountered in multiply", RuntimeWarning,
                               "x.py", 1)
        warnings.warn_explicit("something odd\nsecond line", UserWarning, "y.py", 2)
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["DEBUG: RuntimeWarning: overflow encountered in multiply",
                   "WARNING: UserWarning: something odd"], err
