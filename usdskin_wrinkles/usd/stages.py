"""Opening stages and one-line USD error messages (shared by authoring, validation,
the report and the pipeline; below them all, so none of them imports another for it).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager

from pxr import Tf, Usd

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["open_stage", "usd_error_text", "usd_errors_as", "layer_fingerprints", "asset_files",
           "instanced_meshes"]

_TF_ERROR = re.compile(r"Error in '[^']*' at line \d+ in file [^\n]*? : '(.*?)'"
                       r"(?=\s*(?:Error in '|$))", re.DOTALL)


def usd_error_text(exc: BaseException) -> str:
    """One line from a ``Tf.ErrorException``: the first (root-cause) message without
    USD's C++ ``Error in 'pxrInternal...::Func' at line N in file F :`` prefix.

    ``Usd.Stage.Open`` on a broken ``.usda`` raises two errors, the parser's
    (``file.usda:3:3: Expected } ...``) and ``Failed to open layer``; the first is kept.
    """
    text = str(exc).strip()
    messages = [" ".join(m.split()) for m in _TF_ERROR.findall(text)]
    messages = [m for m in messages if m]
    if messages:
        return messages[0]
    lines = [" ".join(ln.split()) for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else "unreadable"


@contextmanager
def usd_errors_as(message: str, **where) -> Iterator[None]:
    """A ``Tf.ErrorException`` raised inside becomes one :class:`WrinkleError` line,
    ``"<message>: <usd_error_text>"``, naming ``where`` (``prim``, ``attr``, ``frame``)
    and without the USD traceback."""
    try:
        yield
    except Tf.ErrorException as exc:
        raise WrinkleError(f"{message}: {usd_error_text(exc)}", **where) from None


def open_stage(path: str) -> Usd.Stage:
    """Open a stage file; raises :class:`WrinkleError` with one line on failure."""
    try:
        stage = Usd.Stage.Open(path)
    except Tf.ErrorException as exc:
        raise WrinkleError(f"{path}: cannot open stage: {usd_error_text(exc)}") from None
    if stage is None:
        raise WrinkleError(f"{path}: cannot open stage")
    return stage


def layer_fingerprints(stage: Usd.Stage) -> list[tuple]:
    """``[(real path, size, mtime ns)]`` of every file layer the stage uses, sorted
    (``(identifier, None, None)`` for a layer without a readable file; anonymous layers
    are left out): what the stage's content was read from."""
    out = []
    for layer in sorted(stage.GetUsedLayers(), key=lambda x: x.identifier):
        real = layer.realPath
        if real and os.path.exists(real):
            st = os.stat(real)
            out.append((real, st.st_size, st.st_mtime_ns))
        elif not layer.anonymous:
            out.append((layer.identifier, None, None))
    return out


def asset_files(stage, mesh_paths) -> set[str]:
    """Real paths of every file the asset-valued attributes of the prims ``mesh_paths``
    resolve to (defaults and every time sample; the curves' ``wrinkleMap`` images
    included): what a bake reads besides the layer stack."""
    import os

    from pxr import Sdf

    files: set[str] = set()
    for mp in mesh_paths:
        prim = stage.GetPrimAtPath(str(mp))
        if not prim:
            continue
        for attr in prim.GetAttributes():
            tn = attr.GetTypeName()
            if tn not in (Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray):
                continue
            for t in [None, *attr.GetTimeSamples()]:
                v = attr.Get() if t is None else attr.Get(t)
                vals = [v] if isinstance(v, Sdf.AssetPath) else list(v or [])
                files |= {os.path.realpath(a.resolvedPath) for a in vals
                          if isinstance(a, Sdf.AssetPath) and a.resolvedPath}
    return files


def instanced_meshes(stage) -> list[str]:
    """Paths of the meshes with SkinWrinklesAPI inside instances (instance proxies)."""
    from pxr import Usd, UsdGeom

    return [str(p.GetPath()) for p in stage.Traverse(Usd.TraverseInstanceProxies())
            if p.IsInstanceProxy() and p.IsA(UsdGeom.Mesh) and p.HasAPI("SkinWrinklesAPI")]
