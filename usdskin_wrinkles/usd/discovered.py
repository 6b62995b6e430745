"""USD side of wrinkle discovery: poses in, ``SkinWrinkleCurveAPI`` instances out.

:func:`blend_shape_targets` reads a mesh's UsdSkel blend-shape targets (offsets at
full weight, inbetweens ignored) so that :mod:`usdskin_wrinkles.pipeline.discover`
can discover a curve set per target or per group of targets.
:func:`author_lines` turns :class:`usdskin_wrinkles.core.discovery.WrinkleLine`
polylines into texture-space curves: every line is split where it crosses a UV seam
(a curve lives in one UV island and tile, without a jump in texture space),
resampled to a few control points by arc length and authored as
``SkinWrinkleCurveAPI:<name>`` with ``uvPoints``,
``bandSize`` (half the spacing: a band is half a wavelength wide), ``type =
expressive`` and ``depth`` (0: no static furrow, unless the user sets one); the
reference drive ``fullDrive`` is measured on the authored curve afterwards
(``pipeline.discover.reference_drives``, the processor's own statistic); every other
parameter keeps its (unit-resolved) default. :func:`select_meshes` and
:func:`open_layer_stage` keep pxr out of the pipeline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.usd.schema import SkinWrinkleCurveAPI

__all__ = ["blend_shape_targets", "split_by_island", "control_points", "AuthoredCurve",
           "author_lines", "author_full_drive", "select_meshes", "open_layer_stage",
           "skin_poisson_ratio"]


def select_meshes(stage: Usd.Stage, prims: Sequence[str] | None, input_name: str
                  ) -> list[Usd.Prim]:
    """The meshes to analyse: ``prims`` (each must be a Mesh), else every Mesh with
    SkinWrinklesAPI (none: one-line error naming ``input_name``)."""
    if prims:
        meshes = []
        for p in prims:
            prim = stage.GetPrimAtPath(p)
            if not prim or not prim.IsA(UsdGeom.Mesh):
                raise WrinkleError("is not a Mesh on the stage", prim=p)
            meshes.append(prim)
        return meshes
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)
              and p.HasAPI("SkinWrinklesAPI")]
    if not meshes:
        raise WrinkleError(f"{input_name}: no mesh with SkinWrinklesAPI (name one with --prim)")
    return meshes


def open_layer_stage(layer: Sdf.Layer) -> Usd.Stage:
    """A stage on ``layer`` (its edit target), to author the discovered curves."""
    return Usd.Stage.Open(layer)


def skin_poisson_ratio(prim: Usd.Prim) -> float:
    """The mesh's ``skinWrinkles:poissonRatio`` (authored or default, checked
    against the limit table)."""
    from usdskin_wrinkles.usd.params import read_mesh_params

    return float(read_mesh_params(prim).poisson_ratio)


def blend_shape_targets(prim: Usd.Prim, rest: np.ndarray) -> dict[str, np.ndarray]:
    """``{blend shape name: (V, 3) rest + offsets}`` of the mesh's UsdSkel targets (full
    weight, in the mesh's bind space, the space of the rest pose); empty without any."""
    binding = UsdSkel.BindingAPI(prim)
    names_attr = binding.GetBlendShapesAttr()
    names = list(names_attr.Get() or []) if names_attr else []
    rel = binding.GetBlendShapeTargetsRel()
    targets = list(rel.GetTargets()) if rel else []
    out = {}
    for name, path in zip(names, targets, strict=False):
        shape = UsdSkel.BlendShape(prim.GetStage().GetPrimAtPath(path))
        if not shape:
            raise WrinkleError(f"blend shape target {path} is not a BlendShape",
                               prim=str(prim.GetPath()), attr="skel:blendShapeTargets")
        off = np.asarray(shape.GetOffsetsAttr().Get() or [], np.float64).reshape(-1, 3)
        idx_attr = shape.GetPointIndicesAttr()
        idx = idx_attr.Get() if idx_attr and idx_attr.HasAuthoredValue() else None
        pose = np.array(rest, np.float64, copy=True)
        if idx is None:
            if len(off) != len(rest):
                raise WrinkleError(f"has {len(off)} offsets, the mesh has {len(rest)} points",
                                   prim=str(path), attr="offsets")
            pose += off
        else:
            idx = np.asarray(idx, np.int64)
            if len(idx) != len(off) or (len(idx) and (idx.min() < 0 or idx.max() >= len(rest))):
                raise WrinkleError("pointIndices do not match offsets or the mesh",
                                   prim=str(path), attr="pointIndices")
            pose[idx] += off
        out[str(name)] = pose
    return out


def split_by_island(faces: np.ndarray, islands: np.ndarray, tiles: np.ndarray,
                    uv: np.ndarray | None = None, jump: float = 5.0) -> list[slice]:
    """Runs ``[slice]`` of consecutive samples in one UV island and one UDIM tile, and,
    with ``uv (N, 2)``, without a jump in texture space (a UV seam inside one island,
    e.g. the cut of a cylinder: a step ``jump`` times longer than the median step)."""
    key = islands[faces] * 100000 + tiles
    cutmask = key[1:] != key[:-1]
    if uv is not None and len(uv) > 2:
        step = np.linalg.norm(np.diff(uv, axis=0), axis=1)
        cutmask |= step > jump * max(float(np.median(step)), 1e-9)
    cut = np.flatnonzero(cutmask) + 1
    edges = np.r_[0, cut, len(faces)]
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def control_points(points: np.ndarray, uv: np.ndarray, spacing: float,
                   low: int = 4, high: int = 12) -> np.ndarray:
    """``(K, 2)`` texture-space control points, ``low <= K <= high``, evenly spaced by
    3D arc length (about one per ``spacing``) along a run of samples."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.r_[0.0, np.cumsum(seg)]
    k = int(np.clip(round(arc[-1] / max(spacing, 1e-30)) + 1, low, high))
    k = min(k, len(points))
    at = np.linspace(0.0, arc[-1], k)
    return np.stack([np.interp(at, arc, uv[:, 0]), np.interp(at, arc, uv[:, 1])], axis=1)


@dataclass
class AuthoredCurve:
    """One authored curve: instance name, ``(K, 2)`` uvPoints, band size, its line."""

    name: str
    uv_points: np.ndarray
    band: float
    line: int
    rest_points: np.ndarray  # (N, 3) the run's rest samples


def author_lines(prim: Usd.Prim, md, lines: Sequence, prefix: str = "discovered",
                 min_samples: int = 3, static_depth: float = 0.0,
                 author_band: bool = True) -> list[AuthoredCurve]:
    """Author every line of ``lines`` (``WrinkleLine``, faces indexing ``md.tris``) on
    ``prim`` (edit target: the output layer) as ``SkinWrinkleCurveAPI:<prefix><k>``
    (``<prefix><k>_<j>`` for the pieces of a line cut by UV seams), with ``depth =
    static_depth`` (scene units; 0: no static furrow).
    ``author_band`` False leaves ``bandSize`` unauthored (its default, half the
    skin's buckling wavelength, is then the line spacing's half)."""
    from usdskin_wrinkles.core.texspace import face_tiles, uv_islands

    islands = uv_islands(md.uv, md.tris)
    tiles = face_tiles(md.uv)
    taken = {c.GetName() for c in SkinWrinkleCurveAPI.GetAll(prim)}
    out = []
    for li, line in enumerate(lines):
        uv = np.einsum("nk,nkd->nd", line.bary, md.uv[line.faces])
        pieces = split_by_island(line.faces, islands, tiles[line.faces], uv)
        seg = np.r_[0.0, np.linalg.norm(np.diff(line.points, axis=0), axis=1)]
        # a piece shorter than a band size is no wrinkle of its own (a sliver of a chart)
        runs = [r for r in pieces if r.stop - r.start >= min_samples
                and seg[r.start + 1:r.stop].sum() >= line.band]
        for ri, r in enumerate(runs):
            name = f"{prefix}{li}" if len(runs) == 1 else f"{prefix}{li}_{ri}"
            while name in taken:
                name += "_"
            taken.add(name)
            cps = control_points(line.points[r], uv[r], 2.0 * line.band)
            api = SkinWrinkleCurveAPI.Apply(prim, name)
            api.CreateUvPointsAttr(Vt.Vec2fArray.FromNumpy(cps.astype(np.float32)))
            if author_band:
                api.CreateBandSizeAttr(float(line.band))
            api.CreateTypeAttr("expressive")
            api.CreateDepthAttr(float(static_depth))
            out.append(AuthoredCurve(name=name, uv_points=cps, band=float(line.band), line=li,
                                     rest_points=line.points[r]))
    return out


def author_full_drive(prim: Usd.Prim, name: str, drive: float) -> float:
    """Author ``skinWrinkles:curve:<name>:fullDrive`` (float, > 0) on ``prim`` (edit
    target: the output layer); returns the value as authored (float32)."""
    value = float(np.float32(drive))
    if not value > 0:
        raise WrinkleError(f"reference drive {value} is not > 0", prim=str(prim.GetPath()),
                           attr=f"skinWrinkles:curve:{name}:fullDrive")
    api = SkinWrinkleCurveAPI(prim, name)
    api.CreateFullDriveAttr(value)
    return value
