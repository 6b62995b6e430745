"""Compare two output folders (e.g. ``make demo`` before and after a change).

``python -m usdskin_wrinkles.tools.compare_outputs A_DIR B_DIR [--ignore GLOB ...]``

- **layers** (``.usda``, ``.usdc``, ``.usd``): each file is opened with pxr as a stage
  on its own and compared value by value: every prim (all prims, inactive and
  abstract included), its metadata, every attribute's metadata, default value and
  every time sample (time codes and values, arrays exactly, NaN equal to NaN), every
  relationship's targets, and the root layer's metadata. Asset paths are compared by
  their authored path with the folder itself (``A_DIR`` / ``B_DIR``) replaced, so
  two runs into different folders compare equal;
- **every other file** (textures and the rest): byte for byte.

A file present on one side only is a difference. Prints a summary (and the first
differences) and exits 1 on any difference, 0 when the folders are equivalent.
"""

from __future__ import annotations

import argparse
import fnmatch
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Comparison", "compare_dirs", "main"]

LAYER_SUFFIXES = (".usda", ".usdc", ".usd")
MAX_LISTED = 20


@dataclass
class Comparison:
    """What :func:`compare_dirs` found."""

    layers_equal: int = 0
    files_equal: int = 0
    attributes: int = 0
    samples: int = 0
    differences: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.differences


def _files(root: Path, ignore: list[str]) -> set[str]:
    out = set()
    for p in root.rglob("*"):
        # the tool's own bookkeeping (claims, farm and resume records) is not output
        if p.is_file() and not p.name.startswith(".usdskin-wrinkles."):
            rel = p.relative_to(root).as_posix()
            if not any(fnmatch.fnmatch(rel, g) for g in ignore):
                out.add(rel)
    return out


class _Normalizer:
    """Values made comparable: Vt arrays → numpy, asset paths with the folder replaced."""

    def __init__(self, root: Path) -> None:
        self.roots = sorted({str(root), str(root.resolve())}, key=len, reverse=True)

    def path(self, s: str) -> str:
        for r in self.roots:
            s = s.replace(r, "<DIR>")
        return s

    def __call__(self, v):  # noqa: ANN001, ANN204
        from pxr import Sdf

        if isinstance(v, Sdf.AssetPath):
            return ("asset", self.path(v.path))
        if isinstance(v, Sdf.AssetPathArray):
            return ("assets", tuple(self.path(a.path) for a in v))
        if isinstance(v, dict):
            return {k: self(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return type(v)(self(x) for x in v)
        if isinstance(v, str):
            return self.path(v)
        if hasattr(v, "__len__") and type(v).__module__.startswith("pxr.Vt"):
            try:
                return np.asarray(v)
            except (TypeError, ValueError):
                return tuple(self(x) for x in v)
        if isinstance(v, Sdf.Path) or type(v).__name__.endswith("ListOp"):
            return self.path(str(v))
        return v


def _equal(a, b) -> bool:  # noqa: ANN001
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" and b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # pragma: no cover - exotic value types
        return repr(a) == repr(b)


def _short(v) -> str:  # noqa: ANN001
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _compare_layer(rel: str, a_file: Path, b_file: Path, na: _Normalizer, nb: _Normalizer,
                   result: Comparison) -> None:
    from pxr import Usd

    diffs: list[str] = []

    def check(what: str, va, vb) -> None:  # noqa: ANN001
        va, vb = na(va), nb(vb)
        if not _equal(va, vb):
            diffs.append(f"{rel}: {what}: {_short(va)} != {_short(vb)}")

    sa, sb = Usd.Stage.Open(str(a_file)), Usd.Stage.Open(str(b_file))
    ra_, rb_ = sa.GetRootLayer(), sb.GetRootLayer()
    la, lb = ra_.pseudoRoot, rb_.pseudoRoot
    keys = sorted((set(la.ListInfoKeys()) | set(lb.ListInfoKeys())) - {"subLayerOffsets"})
    for k in keys:
        check(f"layer metadata {k}", la.GetInfo(k) if la.HasInfo(k) else None,
              lb.GetInfo(k) if lb.HasInfo(k) else None)
    check("layer sublayer offsets",
          [(o.offset, o.scale) for o in ra_.subLayerOffsets],
          [(o.offset, o.scale) for o in rb_.subLayerOffsets])
    pa = {str(p.GetPath()): p for p in sa.TraverseAll()}
    pb = {str(p.GetPath()): p for p in sb.TraverseAll()}
    for path in sorted(set(pa) ^ set(pb)):
        diffs.append(f"{rel}: prim {path} only in {'A' if path in pa else 'B'}")
    for path in sorted(set(pa) & set(pb)):
        a, b = pa[path], pb[path]
        check(f"{path} metadata", a.GetAllMetadata(), b.GetAllMetadata())
        aa = {x.GetName(): x for x in a.GetAttributes()}
        ab = {x.GetName(): x for x in b.GetAttributes()}
        for name in sorted(set(aa) ^ set(ab)):
            diffs.append(f"{rel}: attribute {path}.{name} only in "
                         f"{'A' if name in aa else 'B'}")
        for name in sorted(set(aa) & set(ab)):
            x, y = aa[name], ab[name]
            where = f"{path}.{name}"
            result.attributes += 1
            check(f"{where} metadata", x.GetAllMetadata(), y.GetAllMetadata())
            check(f"{where} default", x.Get(Usd.TimeCode.Default()),
                  y.Get(Usd.TimeCode.Default()))
            ta, tb = x.GetTimeSamples(), y.GetTimeSamples()
            if list(ta) != list(tb):
                diffs.append(f"{rel}: {where} time samples {_short(list(ta))} != "
                             f"{_short(list(tb))}")
                continue
            for t in ta:
                result.samples += 1
                check(f"{where} at t={t:g}", x.Get(t), y.Get(t))
        ra = {r.GetName(): r for r in a.GetRelationships()}
        rb = {r.GetName(): r for r in b.GetRelationships()}
        for name in sorted(set(ra) | set(rb)):
            check(f"{path}.{name} targets",
                  [str(t) for t in ra[name].GetTargets()] if name in ra else None,
                  [str(t) for t in rb[name].GetTargets()] if name in rb else None)
    if diffs:
        result.differences.extend(diffs)
    else:
        result.layers_equal += 1


def compare_dirs(a_dir: str | Path, b_dir: str | Path, ignore: list[str] | None = None
                 ) -> Comparison:
    """Compare two folders (see the module docstring); ``ignore``: globs of relative
    paths to leave out."""
    a_root, b_root = Path(a_dir), Path(b_dir)
    ignore = list(ignore or [])
    result = Comparison()
    fa, fb = _files(a_root, ignore), _files(b_root, ignore)
    for rel in sorted(fa ^ fb):
        result.differences.append(f"{rel}: only in {'A' if rel in fa else 'B'}")
    na, nb = _Normalizer(a_root), _Normalizer(b_root)
    for rel in sorted(fa & fb):
        a, b = a_root / rel, b_root / rel
        if a.suffix in LAYER_SUFFIXES:
            _compare_layer(rel, a, b, na, nb, result)
        elif a.read_bytes() == b.read_bytes():
            result.files_equal += 1
        else:
            result.differences.append(f"{rel}: bytes differ")
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m usdskin_wrinkles.tools.compare_outputs",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("a_dir", type=Path)
    parser.add_argument("b_dir", type=Path)
    parser.add_argument("--ignore", action="append", default=[], metavar="GLOB",
                        help="relative paths to leave out (repeatable), e.g. '*/preview/*'")
    args = parser.parse_args(argv)
    for d in (args.a_dir, args.b_dir):
        if not d.is_dir():
            print(f"error: {d} is not a folder", file=sys.stderr)
            return 2
    import usdskin_wrinkles.usd  # noqa: F401  (the schema plugin, before any stage opens)

    r = compare_dirs(args.a_dir, args.b_dir, args.ignore)
    print(f"A: {args.a_dir}\nB: {args.b_dir}")
    print(f"layers equivalent: {r.layers_equal} ({r.attributes} attributes, "
          f"{r.samples} time samples compared)")
    print(f"other files byte-identical: {r.files_equal}")
    if r.ok:
        print("no differences")
        return 0
    print(f"{len(r.differences)} difference(s):")
    for line in r.differences[:MAX_LISTED]:
        print(f"  {line}")
    if len(r.differences) > MAX_LISTED:
        print(f"  ... and {len(r.differences) - MAX_LISTED} more")
    return 1


if __name__ == "__main__":
    sys.exit(main())
