"""Checks before any work (issue 11): arguments, paths, the input stage, resource limits.

Every check raises one :class:`WrinkleError` (or ``TypeError`` for a wrong Python
type) naming the parameter, prim or file; nothing has been written when it does.

- (the options' values and types, item 6: :func:`.options.validate`);
- :func:`check_input_path`, :func:`check_output_path`: a folder given as INPUT or
  OUTPUT, a missing input;
- :func:`check_stage`: a missing sublayer (named against INPUT, not OUTPUT);
- :func:`check_meshes`: 0 points, time-sampled topology, coordinates that break float32
  arithmetic, prims the output would create that exist with another type;
- :func:`check_frame_labels`: two frames that would get the same file label;
- :func:`check_resources`: absurd frame counts, texture memory, file-name lengths
  (item 5);
- :func:`check_existing_outputs`: an existing OUTPUT or data layer that this tool did
  not write is not overwritten without ``force`` (item 3).
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.frames import MAX_FRAMES

__all__ = ["check_input_path", "check_output_path", "check_stage", "check_meshes",
           "check_frame_labels", "check_resources", "check_existing_outputs",
           "check_path_limits", "OUR_COMMENT", "COORD_MAX", "EXTENT_MIN"]

#: the root layer comment of every layer this tool writes starts with this
OUR_COMMENT = "Written by usdskin-wrinkles"
#: largest |coordinate| accepted: squares and cross products must stay far inside
#: float32 (max 3.4e38) after a few multiplications
COORD_MAX = 1e15
#: smallest mesh extent accepted: squared lengths and triangle areas must stay far
#: above float32's smallest normal number (1.2e-38)
EXTENT_MIN = 1e-12
_NAME_MAX = 255  # bytes in one file name (ext4, APFS, NTFS)
#: longest OUTPUT file name: the longest name derived from it is the staged guides layer
#: of the verdict, ``.<stem>.guides.verdict-<12 hex>.usdc`` (stem + 33 bytes), then the
#: lock's stale name ``.<name>.lock.stale.<pid>`` (name + 19 bytes for a 7-digit pid)
OUTPUT_NAME_MAX = _NAME_MAX - 40


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def check_path_limits(path: Path, what: str) -> None:
    """Refuse a path with a component over 255 bytes or longer than the system's
    ``PATH_MAX`` (the file system would fail with ENAMETOOLONG mid-run)."""
    p = Path(os.path.abspath(os.fspath(path)))
    for part in p.parts:
        if len(part.encode("utf-8", "surrogateescape")) > _NAME_MAX:
            raise WrinkleError(f"{what} has a file or folder name longer than {_NAME_MAX} "
                               "bytes", attr=f"{str(p)[:80]}...")
    if len(str(p).encode("utf-8", "surrogateescape")) >= 4096:
        raise WrinkleError(f"{what} is longer than the system limit (4096 bytes)",
                           attr=f"{str(p)[:80]}...")


def check_input_path(input) -> Path:  # noqa: A002
    """INPUT as an absolute path; refuse a folder or a missing file."""
    p = Path(os.path.abspath(os.fspath(input)))
    check_path_limits(p, "INPUT")
    if p.is_dir():
        raise WrinkleError("INPUT is a folder, expected a stage file", attr=os.fspath(input))
    if not p.is_file():
        raise WrinkleError("input stage does not exist", attr=os.fspath(input))
    return p


def check_output_path(output) -> Path:
    """OUTPUT as an absolute path; refuse a folder, a wrong suffix."""
    p = Path(os.path.abspath(os.fspath(output)))
    check_path_limits(p, "OUTPUT")
    if p.is_dir():
        raise WrinkleError("OUTPUT is a folder, expected a layer file name "
                           "(.usda, .usdc or .usd)", attr=os.fspath(output))
    if p.suffix not in (".usda", ".usdc", ".usd"):
        raise WrinkleError("OUTPUT must end in .usda, .usdc or .usd", attr=os.fspath(output))
    n = len(p.name.encode("utf-8", "surrogateescape"))
    if n > OUTPUT_NAME_MAX:
        raise WrinkleError(f"OUTPUT's file name is {n} bytes; at most {OUTPUT_NAME_MAX} "
                           "leave room for the files named after it (lock, data and guides "
                           f"layers, temporaries; a file name may have {_NAME_MAX})",
                           attr=f"{str(p)[:80]}...")
    return p


def check_stage(stage, input_path) -> None:
    """Refuse a missing sublayer of the input (one line naming INPUT and the sublayer)."""
    from usdskin_wrinkles.usd.layer_stack import missing_sublayers

    missing = missing_sublayers(stage)
    if missing:
        layer, sub = missing[0]
        where = "" if os.path.realpath(layer) == os.path.realpath(input_path) \
            else f" (in {layer})"
        raise WrinkleError(f"INPUT sublayers {sub!r}{where}, which does not exist",
                           attr=os.fspath(input_path))


def _sampled_differs(attr) -> bool:
    """Whether a time-sampled int array attribute takes more than one value."""
    times = attr.GetTimeSamples()
    if not times:
        return False
    ref = attr.Get()
    ref = np.asarray(ref if ref is not None else attr.Get(times[0]))
    for t in times:
        v = np.asarray(attr.Get(t))
        if v.shape != ref.shape or not np.array_equal(v, ref):
            return True
    return False


def check_meshes(stage, mesh_prims) -> None:
    """Per selected mesh, before validation and any work: points exist, topology is not
    animated, coordinates fit float32 arithmetic, and the prims the output would
    define do not exist in the input with another type."""
    from usdskin_wrinkles.usd.mesh_data import read_points
    from usdskin_wrinkles.usd.output_footprint import output_prims

    for prim in mesh_prims:
        path = str(prim.GetPath())
        value = read_points(prim)
        if value is None:
            continue  # no points at all: the deformer names the missing rest pose
        pts = np.asarray(value, np.float64).reshape(-1, 3)
        if len(pts) == 0:
            raise WrinkleError("mesh has 0 points (points is an empty array)",
                               prim=path, attr="points")
        for name in ("faceVertexCounts", "faceVertexIndices"):
            a = prim.GetAttribute(name)
            if a and _sampled_differs(a):
                raise WrinkleError("topology changes over time (time samples with "
                                   "different values): wrinkles need a fixed topology",
                                   prim=path, attr=name)
        finite = pts[np.isfinite(pts).all(axis=1)]
        if len(finite):
            big = float(np.abs(finite).max())
            extent = float((finite.max(axis=0) - finite.min(axis=0)).max())
            if big > COORD_MAX:
                raise WrinkleError(f"coordinates up to {big:.3g} overflow float32 arithmetic "
                                   f"(limit {COORD_MAX:g}): rescale the mesh or its "
                                   "metersPerUnit", prim=path, attr="points")
            if extent < EXTENT_MIN:
                raise WrinkleError(f"mesh extent {extent:.3g} is too small for float32 "
                                   f"arithmetic (limit {EXTENT_MIN:g}): rescale the mesh",
                                   prim=path, attr="points")
        for p, typ in output_prims(prim):
            other = stage.GetPrimAtPath(p)
            if other and other.GetTypeName() and other.GetTypeName() != typ:
                raise WrinkleError(f"the output would define a {typ} here, but the input "
                                   f"has a {other.GetTypeName()}: rename or remove it",
                                   prim=p)


def check_frame_labels(times: list, label) -> None:
    """Refuse two frames whose texture files would get the same label."""
    seen: dict[str, float] = {}
    for t in times:
        if t is None:
            continue
        lab = label(t)
        if lab in seen and seen[lab] != t:
            raise WrinkleError(f"{seen[lab]!r} and {t!r} both give the texture "
                               f"label {lab!r}: use a STEP of at least 0.001", attr="frames")
        seen[lab] = t


def check_resources(n_frames: int, tex_paths: list[Path]) -> None:
    """Absurd frame counts and file names too long for the file system (item 5); the
    memory per tile is checked by the plan (as ``micro`` does)."""
    if n_frames > MAX_FRAMES:
        raise WrinkleError(f"{n_frames} frames in one run is more than {MAX_FRAMES}: split "
                           "the range into farm chunks", attr="frames")
    try:
        path_max = os.pathconf(str(tex_paths[0].parent) if tex_paths else "/", "PC_PATH_MAX")
    except (OSError, ValueError):
        path_max = 4096
    for p in tex_paths:
        if len(p.name.encode("utf-8")) > _NAME_MAX:
            raise WrinkleError(f"texture file name is longer than {_NAME_MAX} bytes",
                               attr=str(p))
        if len(str(p).encode("utf-8")) >= path_max:
            raise WrinkleError(f"texture path is longer than the system limit ({path_max})",
                               attr=str(p))


def _written_by_us(path: Path) -> bool:
    from usdskin_wrinkles.usd.output_footprint import layer_comment

    comment = layer_comment(path)
    return comment is not None and comment.startswith(OUR_COMMENT)


def check_existing_outputs(paths: Sequence[Path | None], force: bool) -> None:
    """An existing layer file among ``paths`` that this tool did not write (its comment
    does not start with :data:`OUR_COMMENT`) is refused unless ``force``."""
    if force:
        return
    from usdskin_wrinkles.pipeline._claims import refuse_other_owner

    # issue 24: a layer another OUTPUT's claim names is that OUTPUT's, whatever the comment
    named = [Path(p) for p in paths if p is not None]
    if named:
        refuse_other_owner(named, str(named[0]), force, what="path")
    for p in paths:
        if p is not None and p.exists() and not _written_by_us(p):
            raise WrinkleError("exists and was not written by usdskin-wrinkles: remove it, "
                               "choose another OUTPUT, or pass --force to overwrite it",
                               attr=str(p))


#: bytes per texel each process holding a mesh's static plan keeps (the base height
#: float32 4, the raster's triangle index int32 4 and barycentric weights 3 float32 12,
#: the per-texel world size 2 float32 8)
PLAN_BYTES_PER_TEXEL = 28
#: bytes per texel of one frame being baked (height float32 4, normal 3 float32 12, the
#: encoded image written: up to 3 float32 12)
FRAME_BYTES_PER_TEXEL = 28


def mem_available() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (None where unknown)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def uv_tiles(uv) -> int:
    """Number of UDIM tiles the triangles of ``uv`` (``(F, 3, 2)``) fall in (>= 1)."""
    if uv is None or len(uv) == 0:
        return 1
    c = np.nan_to_num(np.asarray(uv, np.float64).mean(axis=1), nan=0.0, posinf=0.0,
                      neginf=0.0)
    tiles = np.unique(np.floor(np.clip(c, -1e6, 1e6)).astype(np.int64), axis=0)
    return max(1, len(tiles))


def check_memory(meshes: Sequence, jobs: int) -> None:
    """Refuse, before the plan and the bake, a resolution whose images cannot fit in the
    memory available: per mesh ``tiles × res²`` texels, each held by the parent's and
    every worker's plan (:data:`PLAN_BYTES_PER_TEXEL`) plus one frame per worker
    (:data:`FRAME_BYTES_PER_TEXEL`); a lower bound (temporaries add to it). One line
    with the GiB needed and available."""
    avail = mem_available()
    if avail is None:
        return
    workers = max(1, int(jobs))
    procs = workers + (1 if workers > 1 else 0)
    need = 0
    for m in meshes:
        texels = uv_tiles(getattr(m.md, "uv", None)) * int(m.res) ** 2
        need += texels * (PLAN_BYTES_PER_TEXEL * procs + FRAME_BYTES_PER_TEXEL * workers)
    if need > avail:
        gib = 1024 ** 3
        big = max(meshes, key=lambda m: int(m.res))
        raise WrinkleError(f"resolution {int(big.res)} needs at least {need / gib:.1f} GiB "
                           f"of memory ({workers} worker(s)), {avail / gib:.1f} GiB are "
                           "available: lower --resolution (or --jobs)",
                           prim=big.md.path, attr="skinWrinkles:resolution")
