"""The bone attachment of a muscle-driven skin: ``primvars:skinWrinkles:attachment``.

``simulate`` holds vertex ``v`` to its rest position with a spring of weight
``a_v`` in [0, 1] (:mod:`usdskin_wrinkles.core.mechanics.biomech`, "Attachment to
bone"); without any attached vertex the skin's rigid motion is undetermined and it
refuses the mesh. This module authors the primvar (``apply --attachment``, and the
default ``apply --muscle`` derives) and says what ``simulate`` would refuse in it
(:func:`attachment_problems`, run by ``validate``'s MuscleChecker).

Authoring (``spec``):

- ``"border"`` (the default for a new muscle): ``1`` on the vertices of the mesh's
  border edges (edges used by one face: where a skin patch continues into the rest of
  the skin) and :data:`LOOSE` (``1e-3``, the loose areolar tissue over the bone)
  elsewhere, as the forehead example does on its top band; a closed mesh gets
  :data:`LOOSE` everywhere. Vertex interpolation, ``float[]``.
- a number ``w`` in (0, 1]: the same weight on every vertex (constant interpolation).
"""

from __future__ import annotations

import math

from pxr import Sdf, Usd, UsdGeom, Vt

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["ATTACHMENT", "PRIMVAR", "LOOSE", "author_attachment", "attachment_problems",
           "border_vertices", "has_attachment"]

PRIMVAR = "skinWrinkles:attachment"
ATTACHMENT = f"primvars:{PRIMVAR}"
LOOSE = 1e-3


def _point_count(prim: Usd.Prim) -> int:
    """The mesh's number of points: of its default value, else of its earliest time
    sample (an animated mesh may author only samples)."""
    attr = UsdGeom.Mesh(prim).GetPointsAttr()
    points = attr.Get()
    if points is None:
        samples = attr.GetTimeSamples()
        points = attr.Get(samples[0]) if samples else None
    return 0 if points is None else len(points)


def border_vertices(counts, indices, n_points: int):
    """``(n_points,)`` bool: the vertices of the border edges (used by exactly one face).

    ``counts`` ``(F,)`` and ``indices`` ``(sum counts,)`` are the mesh's
    faceVertexCounts/faceVertexIndices. Numpy, imported here only (``apply`` without a
    muscle never loads it).
    """
    import numpy as np

    counts = np.asarray(counts, dtype=np.int64)
    idx = np.asarray(indices, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nxt = np.arange(1, len(idx) + 1)
    nxt[np.cumsum(counts) - 1] = starts  # each face's last corner closes to its first
    edges = np.sort(np.stack([idx, idx[nxt]], axis=1), axis=1)
    unique, n_faces = np.unique(edges, axis=0, return_counts=True)
    out = np.zeros(n_points, dtype=bool)
    out[unique[n_faces == 1].ravel()] = True
    return out


def author_attachment(prim: Usd.Prim, spec: str) -> str:
    """Author ``primvars:skinWrinkles:attachment`` on ``prim`` at the stage's edit target
    from ``spec`` (``"border"`` or a weight in (0, 1], see the module doc). Returns the
    line ``apply`` prints. Raises :class:`WrinkleError` (one line) on a bad spec."""
    where = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    n_points = _point_count(prim)
    pv_api = UsdGeom.PrimvarsAPI(prim)
    text = str(spec).strip()
    if text == "border":
        import numpy as np

        counts = mesh.GetFaceVertexCountsAttr().Get()
        indices = mesh.GetFaceVertexIndicesAttr().Get()
        if not n_points or not counts or not indices or sum(counts) != len(indices):
            raise WrinkleError("cannot derive the border attachment: the mesh has no "
                               "points or inconsistent faces", prim=where, attr=ATTACHMENT)
        border = border_vertices(counts, indices, n_points)
        weights = np.where(border, 1.0, LOOSE).astype(np.float32)
        pv = pv_api.CreatePrimvar(PRIMVAR, Sdf.ValueTypeNames.FloatArray,
                                  UsdGeom.Tokens.vertex)
        pv.Set(Vt.FloatArray.FromNumpy(weights))
        n = int(border.sum())
        if not n:
            return f"{ATTACHMENT} = {LOOSE:g} on every vertex (a closed mesh: no border)"
        return f"{ATTACHMENT} = 1 on the {n} border vertices, {LOOSE:g} elsewhere"
    try:
        weight = float(text)
    except ValueError:
        raise WrinkleError(f"--attachment {text!r}: expected 'border' or a weight in (0, 1]",
                           prim=where, attr=ATTACHMENT) from None
    if not (math.isfinite(weight) and 0 < weight <= 1):
        raise WrinkleError(f"--attachment {text}: the weight must lie in (0, 1]",
                           prim=where, attr=ATTACHMENT)
    pv = pv_api.CreatePrimvar(PRIMVAR, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.constant)
    pv.Set(Vt.FloatArray([weight]))
    return f"{ATTACHMENT} = {weight:g} on every vertex (constant)"


def has_attachment(prim: Usd.Prim) -> bool:
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(PRIMVAR)
    return bool(pv) and pv.HasValue()


def attachment_problems(prim: Usd.Prim) -> list[tuple[str, str, str]]:
    """What ``simulate`` would refuse in the attachment of a mesh with muscles, as
    ``(severity, error name, message)``: a missing primvar is a warning (the mesh is
    fine for ``process``; only ``simulate`` needs it), a malformed one an error (an
    unsupported interpolation, a count other than the points', values outside [0, 1]
    or not finite, every weight 0)."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(PRIMVAR)
    if not pv or not pv.HasValue():
        return [("warning", "AttachmentMissing",
                 "no attachment primvar: no vertex is attached to the bone, so simulate "
                 "refuses this mesh (author one with apply --attachment border|WEIGHT)")]
    interp = pv.GetInterpolation()
    values = pv.ComputeFlattened()
    values = list(values) if values is not None else []
    n_points = _point_count(prim)
    if interp == UsdGeom.Tokens.constant:
        if not values:
            return [("error", "AttachmentCount", "has no value")]
        values = values[:1]
    elif interp not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        return [("error", "AttachmentInterpolation",
                 f"interpolation {interp!r} is not supported (use vertex or constant)")]
    elif len(values) != n_points:
        return [("error", "AttachmentCount",
                 f"has {len(values)} values for {n_points} points")]
    if not all(math.isfinite(v) and 0 <= v <= 1 for v in values):
        return [("error", "AttachmentRange", "has weights outside [0, 1] or not finite")]
    if not any(v > 0 for v in values):
        return [("error", "AttachmentZero",
                 "no attached vertex (all attachment weights are 0): the skin's rigid "
                 "motion is undetermined, so simulate refuses this mesh")]
    return []
