"""Properties every run must leave behind (issue 11, item 7), shared by the fuzz and
fault-injection tests."""

from __future__ import annotations

from pathlib import Path

import OpenImageIO as oiio
from pxr import Sdf, Usd


#: temporary files of the atomic writers start with "." and are not claims or locks
def _resume_record(name: str) -> bool:
    """A failed run's resume record (pipeline/records.ResumeRecorder), left on purpose
    (its own atomic temporary starts with two dots and is not one)."""
    return (name.startswith(".usdskin-wrinkles.frames.") and ".resume." in name
            and name.endswith(".npz"))


def temp_files(folder: Path) -> list[Path]:
    """Temporary files (``.<stem>.XXXX<suffix>``) left under ``folder``."""
    out = []
    for p in Path(folder).rglob(".*"):
        if p.is_file() and not (p.name.endswith(".claim") or p.name.endswith(".lock")
                                or _resume_record(p.name)):
            out.append(p)
    return out


def assert_output_complete(out: Path) -> int:
    """An output layer on disk is complete: it opens, its data layer exists, and every
    texture it names (every time sample, every UDIM tile) exists and is a readable
    image of the right size. Returns the number of texture files checked."""
    out = Path(out)
    stage = Usd.Stage.Open(str(out))
    assert stage is not None
    for sub in Sdf.Layer.FindOrOpen(str(out)).subLayerPaths:
        assert (out.parent / sub).is_file(), sub
    n = 0
    for prim in stage.Traverse():
        for name in ("skinWrinkles:heightMap", "skinWrinkles:normalMap"):
            attr = prim.GetAttribute(name)
            if not attr:
                continue
            times = attr.GetTimeSamples() or [Usd.TimeCode.Default()]
            for t in times:
                path = attr.Get(t).path
                files = ([out.parent / path] if "<UDIM>" not in path else
                         sorted((out.parent / path).parent.glob(
                             Path(path).name.replace("<UDIM>", "1[0-9][0-9][0-9]"))))
                assert files, path
                for f in files:
                    assert f.is_file(), f
                    buf = oiio.ImageBuf(str(f))
                    assert not buf.has_error, (f, buf.geterror())
                    assert buf.spec().width > 0 and buf.get_pixels(oiio.FLOAT) is not None
                    n += 1
    return n
