"""The processor: bake static and dynamic wrinkles of a stage (DESIGN §5, paper §3).

``process_stage(INPUT, OUTPUT, ...)`` reads every mesh with ``SkinWrinklesAPI``
(or the prims given) into a :class:`MeshJob` and runs short steps:

1. **select and check**: the meshes, their schema values (one-line errors);
2. **read**: rest pose, mesh data, resolution, texture folder;
3. **plan**, once per mesh: texture space (UV Jacobians, raster per UDIM tile,
   islands, texel size: :func:`.plan.mesh_surface`, shared with the curve probes),
   curve polylines (B-spline fit, projection to UV, deviation), the static base
   height = micro structure (paper §3.1.1, macro polylines as constraints) − macro
   furrows, and the :class:`MacroBands` of every tile (eq. 4); the strain analyzer
   and curve probes (:class:`.strain_pass.MeshMechanics`);
4. **frames**: the frames to bake;
5. **strain pass** over frames, streaming (flat memory): :func:`.strain_pass.strain_pass`
   yields one record per frame (strains, primvars, guides, curve heights; optional
   temporal smoothing of the heights); each requested frame is written to the
   output layer once, by :meth:`OutputLayer.write_frame`, as soon as its heights are
   final, and its per-face arrays are dropped;
6. **bake**, in ``jobs`` worker processes: height = base + bulge bands scaled by the
   frame's per-sample heights (only band windows are recomputed), normals from the
   per-texel world size, padding, atomic texture writes. A frame's textures depend
   only on the static plan and the frame's heights, so the bytes are identical
   whatever ``jobs`` is;
7. **layer**: the output layer(s), written last and atomically, then UsdValidation.

This module orchestrates; the parts live in :mod:`.frames` (frame selection, file
names), :mod:`usdskin_wrinkles.usd.curves` (curve fitting), :mod:`.plan` (the
static plan), :mod:`.compose` (plans and one frame's composition), :mod:`.bake`
(one frame's textures), :mod:`.workers` (the texture pass over frames),
:mod:`usdskin_wrinkles.usd.output_layer` and
:mod:`usdskin_wrinkles.usd.output_validation`.

Farm splitting: run chunks with ``frames="A:B"`` and ``write_layer=False`` into a
shared texture folder, then one final run over all frames with
``reuse_textures=True``, which skips frames whose textures exist and writes the
layer (see docs/processor.md).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import tempfile
import time as _time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.frames import (
    frame_label,
    frame_times,
    parse_frames,
    pass1_times,
    texture_name,
)
from usdskin_wrinkles.pipeline.outputs import (
    DEFAULT_DISPLACEMENT,
    OutputOptions,
    activations_step,
    mask_entries,
    output_options,
    views_step,
)
from usdskin_wrinkles.pipeline.progress import Progress as _Progress

if TYPE_CHECKING:
    from usdskin_wrinkles.core.mesh import MeshData
    from usdskin_wrinkles.pipeline.compose import MeshPlan
    from usdskin_wrinkles.pipeline.strain_pass import MeshMechanics
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.output_layer import MeshOutput
    from usdskin_wrinkles.usd.params import MeshParams

log = logging.getLogger("usdskin_wrinkles.pipeline.process")

__all__ = ["process_stage", "ProcessSummary", "MeshJob", "parse_frames", "texture_name"]


@dataclass
class ProcessSummary:
    """What a run wrote.

    Attributes:
        output: the output root layer (None with ``write_layer=False``).
        layers: every layer file written.
        textures: every texture file written or reused.
        frames: the baked time codes (``[None]`` for a static bake).
        max_heights: ``{(mesh path, curve name): largest bulge height over frames}``.
        validation_errors: UsdValidation errors the output adds (empty when clean).
        input_validation_errors: errors the input already had (reported only).
        meshes: processed mesh paths.
        curve_heights: ``{(mesh, curve): (T,) largest height per frame}``.
        activations: ``{(mesh, curve): (T,) activation in [0, 1] per frame}``.
        masks: with ``masks``, per mesh and group of four curves ``{"mesh", "files"
            (the texture path pattern, ``<frame>`` for the frame), "channels" (curve
            of R, G, B, A or None), "encoding"}``.
        timings: seconds spent in "plan" (static, once), "strain" (pass 1 and the
            layer's per-frame writes), "bake" (textures) and "layer" (saving +
            validation).
    """

    output: Path | None
    layers: list[Path] = field(default_factory=list)
    textures: list[Path] = field(default_factory=list)
    frames: list = field(default_factory=list)
    max_heights: dict = field(default_factory=dict)
    validation_errors: list[str] = field(default_factory=list)
    input_validation_errors: list[str] = field(default_factory=list)
    meshes: list[str] = field(default_factory=list)
    curve_heights: dict = field(default_factory=dict)
    activations: dict = field(default_factory=dict)
    masks: list = field(default_factory=list)
    view_files: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)


def _missing_dirs(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, outermost first."""
    out = []
    p = folder
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out[::-1]


def _remove_empty_dirs(dirs: list[Path]) -> None:
    """Remove the folders this run created, innermost first, where they are still
    empty (textures already written are never removed)."""
    for p in sorted(dirs, key=lambda q: len(q.parts), reverse=True):
        try:
            p.rmdir()
        except OSError:
            pass


def _check_texture_dir(tex_root: Path, what: str = "texture directory") -> None:
    try:
        tex_root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", dir=tex_root)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise WrinkleError(f"{what} is not writable ({exc.strerror})",
                           attr=str(tex_root)) from None


@dataclass
class MeshJob:
    """One processed mesh: what is read, planned and written for it.

    Attributes:
        prim: the mesh ``Usd.Prim`` (input stage).
        params: its checked schema parameters (``usd.params.MeshParams``).
        deformer: ``usd.deform.Deformer`` (rest pose, per-frame points).
        md: ``usd.mesh_data.MeshData``.
        rest: ``(V, 3)`` rest points.
        res: texels per tile side.
        tex_dir: the mesh's texture folder.
        plan: :class:`.compose.MeshPlan` (static, shipped to texture workers).
        mech: :class:`.strain_pass.MeshMechanics` (strain analyzer, curve probes).
        out: ``usd.output_layer.MeshOutput`` (paths authored; None without a layer).
        face_subset: USD polygons of ``skinWrinkles:faceSubset`` (None: every face).
    """

    prim: object
    params: MeshParams
    deformer: Deformer
    md: MeshData
    rest: np.ndarray
    res: int
    tex_dir: Path
    plan: MeshPlan | None = None
    mech: MeshMechanics | None = None
    out: MeshOutput | None = None
    face_subset: np.ndarray | None = None


@dataclass(frozen=True)
class _Paths:
    """The checked paths of a run."""

    input: Path
    output: Path | None
    textures: Path


def _check_args(input, output, textures_dir, write_layer: bool) -> _Paths:  # noqa: A002
    """Check the paths (one-line errors: a folder as INPUT or OUTPUT, a missing input,
    a wrong suffix) and resolve them; the other arguments are checked by
    :func:`.preflight.check_process_args`."""
    from usdskin_wrinkles.pipeline import preflight as pre

    in_path = pre.check_input_path(input).resolve()
    if output is None and write_layer:
        raise WrinkleError("an OUTPUT layer is required (or use --no-layer)")
    out_path = pre.check_output_path(output) if output is not None else None
    if textures_dir is None:
        if out_path is None:
            raise WrinkleError("--textures is required with --no-layer")
        textures_dir = out_path.with_name(out_path.stem + "_textures")
    tex_root = Path(os.path.abspath(os.fspath(textures_dir)))
    # room for <mesh folder>/<texture name> under the limits
    pre.check_path_limits(tex_root / ("x" * 80) / ("x" * 40), "the texture folder")
    if tex_root.is_file():
        raise WrinkleError("--textures names a file, expected a folder", attr=str(tex_root))
    return _Paths(input=in_path, output=out_path, textures=tex_root)


def _preflight_stage(stage, paths: _Paths, write_layer: bool, force: bool):
    """Issue 11, before any work: no missing sublayer; OUTPUT, its data layer and the
    texture folder are no file of the input (sublayers, references, payloads, clips,
    through symlinks); an existing OUTPUT or data layer this tool did not write is kept
    unless ``force``. Returns the input's files (for the texture check)."""
    from usdskin_wrinkles.pipeline import preflight as pre
    from usdskin_wrinkles.usd.layer_stack import data_layer_path, refuse_input_overlap

    pre.check_stage(stage, paths.input)
    with_layer = paths.output is not None and write_layer
    data_path = data_layer_path(paths.output) if with_layer else None
    files = refuse_input_overlap(
        paths.input, {"OUTPUT": paths.output if with_layer else None,
                      "the data layer": data_path, "the texture folder": paths.textures},
        stage=stage)
    if with_layer:
        pre.check_existing_outputs([paths.output, data_path], force)
    return files


def _previous_texture_dirs(paths: _Paths, write_layer: bool) -> set[Path]:
    """The folders of every texture the existing OUTPUT (if this tool wrote it) names,
    read from its root and data layers without composing the input (opened
    anonymously: the layer registry never caches the old content)."""
    from usdskin_wrinkles.usd.layer_stack import data_layer_path
    from usdskin_wrinkles.usd.output_footprint import texture_dirs

    if not write_layer or paths.output is None or not paths.output.is_file():
        return set()
    return texture_dirs((paths.output, data_layer_path(paths.output)), paths.output.parent)


#: suffix of a mesh's second texture folder: a rerun writes into the folder the old
#: layer does not name, so the old output stays complete until the new layer commits
SLOT_SUFFIX = ".1"


def _slot(folder: Path, previous: set[Path], reuse: bool,
          recorded: set[Path] | None = None) -> Path:
    """The texture folder of a mesh for this run: ``folder``, or ``folder.1`` when the
    existing OUTPUT names ``folder`` (and not ``folder.1``). With ``reuse`` (a farm
    merge, or a failed run resumed) the folder the records' manifests name (``recorded``):
    ``folder.1`` where a failed rerun wrote beside a complete output, else ``folder``,
    where farm chunks write."""
    other = folder.with_name(folder.name + SLOT_SUFFIX)
    if reuse:
        return other if (recorded and other in recorded and folder not in recorded
                         and other not in previous) else folder
    if folder not in previous:
        return folder
    return other if other not in previous else folder


def _check_textures(meshes: list, times: list, in_files, force: bool,
                    new_claims: list[Path], output: str | None) -> None:
    """Issue 11, before any texture is written: distinct frame labels, name lengths and
    frame counts, no texture path that is an input file or an existing file this tool
    did not write (unless ``force``); then the names are claimed as this tool's."""
    from usdskin_wrinkles.pipeline import preflight as pre
    from usdskin_wrinkles.pipeline.claims import claim, refuse_foreign_files
    from usdskin_wrinkles.usd.layer_stack import refuse_input_overlap

    pre.check_frame_labels(times, frame_label)
    per_mesh = [[p for t in times for p in m.plan.texture_files(t)] for m in meshes]
    every = [p for files in per_mesh for p in files]
    pre.check_resources(len(times), every)
    refuse_input_overlap(None, {"a texture file": every}, files=in_files)
    refuse_foreign_files(every, force)
    for m, files in zip(meshes, per_mesh, strict=True):
        path, created = claim(Path(m.tex_dir), [p.name for p in files], output)
        if created:
            new_claims.append(path)


def _select_and_check(stage, prims, input_name: str) -> tuple[list, list[MeshParams]]:
    """The meshes to process, each valid against our schema validators (after the
    checks of :func:`.preflight.check_meshes`), and their parameters read through the
    one table (``usd.params``)."""
    from usdskin_wrinkles.pipeline.preflight import check_meshes
    from usdskin_wrinkles.usd.params import read_mesh_params
    from usdskin_wrinkles.usd.selection import select_meshes, validate_inputs

    mesh_prims = select_meshes(stage, prims)
    if not mesh_prims:
        raise WrinkleError("no mesh with SkinWrinklesAPI on the stage (or use --prim)",
                           attr=str(input_name))
    check_meshes(stage, mesh_prims)
    validate_inputs(mesh_prims)
    return mesh_prims, [read_mesh_params(p) for p in mesh_prims]


def _check_uv_overlap(prim, md, face_subset: str):
    """Refuse overlapping UV charts (issue 13): one line naming the tile and the two
    face sets; returns the polygons of ``skinWrinkles:faceSubset`` (None: all)."""
    from usdskin_wrinkles.usd.uv_checks import subset_faces, uv_overlaps

    subset = subset_faces(prim, face_subset, md.n_faces)
    try:
        found = uv_overlaps(prim, md, face_subset)
    except ValueError as exc:  # too many texels to check: bake, but say so
        log.warning("%s: UV overlap not checked: %s", md.path, exc)
        found = []
    if found:
        more = f" (and {len(found) - 1} more overlapping pair(s))" if len(found) > 1 else ""
        raise WrinkleError(found[0] + more, prim=md.path, attr=f"primvars:{md.uv_primvar}")
    return subset


def _read(mesh_prims: list, mesh_params: list[MeshParams], resolution, tex_root: Path,
          made_dirs: list[Path], previous: set[Path] | None = None, reuse: bool = False,
          recorded: set[Path] | None = None) -> list[MeshJob]:
    """Rest pose, mesh data, resolution and texture folder (created) of every mesh."""
    from usdskin_wrinkles.core.naming import mesh_folders
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh

    meshes = []
    # unique portable folders: /World/X/Patch and /World_X/Patch never share one
    folders = mesh_folders([str(p.GetPath()) for p in mesh_prims])
    for prim, params in zip(mesh_prims, mesh_params, strict=True):
        d = Deformer(prim)
        rest = d.rest_points()
        md = read_mesh(prim, uv_primvar=params.uv_primvar, projection=params.projection,
                       projection_axis=params.projection_axis, rest_points=rest)
        if len(rest) != md.n_points:
            raise WrinkleError(f"rest pose has {len(rest)} points, the mesh {md.n_points}",
                               prim=md.path, attr=d.rest_source)
        subset = _check_uv_overlap(prim, md, params.face_subset)
        res = int(resolution if resolution is not None else params.resolution)
        mtex = _slot(tex_root / folders[md.path], previous or set(), reuse, recorded)
        made_dirs += [p for p in _missing_dirs(mtex) if p not in made_dirs]
        mtex.mkdir(parents=True, exist_ok=True)
        meshes.append(MeshJob(prim=prim, params=params, deformer=d, md=md, rest=rest, res=res,
                              tex_dir=mtex, face_subset=subset))
    return meshes


def _plan(meshes: list[MeshJob], fmt, warned: set, smooth_radius: float = 0.0) -> None:
    """The static plan and the mechanics of every mesh. The mesh's texture space (UV
    Jacobians, rasters, islands: :func:`.plan.mesh_surface`) is computed once, used by
    both and then dropped (the probes keep the Jacobians of their samples only)."""
    from usdskin_wrinkles.pipeline.plan import build_plan, mesh_surface
    from usdskin_wrinkles.pipeline.strain_pass import MeshMechanics

    for m in meshes:
        surface = mesh_surface(m.md, m.rest, m.res, face_subset=m.face_subset)
        m.plan, fitted = build_plan(m.params, m.md, m.rest, m.res, fmt, m.tex_dir, warned,
                                    surface=surface)
        m.mech = MeshMechanics.build(m.params, m.deformer, m.md, m.rest, fitted,
                                     jacobians=surface.jacobians,
                                     smooth_radius=smooth_radius)
        maps = {ci: c for ci, c in enumerate(m.params.curves) if c.wrinkle_map}
        if maps:  # artist wrinkle maps replace those curves' procedural bulges
            from usdskin_wrinkles.pipeline import wrinkle_maps

            wrinkle_maps.attach(m.plan, {ci: wrinkle_maps.load_map(c.wrinkle_map,
                                                                   c.bulge_height)
                                         for ci, c in maps.items()})


def _open_layer(paths: _Paths, stage, meshes: list[MeshJob], opts: OutputOptions,
                static: bool):
    """The output layer with every static opinion (materials, UVs, polylines, guide
    curves) and the specs of the time samples."""
    from usdskin_wrinkles.usd.output_layer import OutputLayer

    layer = OutputLayer(paths.input, paths.output, stage, guides=opts.guides)
    taken: set[str] = set()
    for m in meshes:
        md, plan = m.md, m.plan
        mo = layer.setup_material(m.prim, md.uv_primvar, opts.texfmt, taken, plan.png_range,
                                  displacement=opts.displacement, material=opts.material)
        if md.projected:
            layer.set_projected_uv(md.path, md.uv_primvar, md.face_varying_uv())
        for c in plan.curves:
            layer.set_polyline(md.path, c.name, c.uv)
        mo.curve_names = [c.name for c in plan.curves]
        if plan.curves and opts.guides != "none":
            mo.guides_path = layer.define_guides(m.prim, mo.curve_names,
                                                 [len(c.uv) for c in plan.curves])
        if not static:
            layer.prepare_samples(mo, with_primvars=True, with_guides=True)
        m.out = mo
    return layer


def _write_frame(layer, meshes: list[MeshJob], rec, heights) -> None:
    """Write one frame of every mesh (the frame's final curve heights from
    ``heights``, a :class:`.strain_pass.CurveHeights`)."""
    from usdskin_wrinkles.usd.output_layer import FrameValues, relpath

    t = rec.time
    for mi, (m, mf) in enumerate(zip(meshes, rec.meshes, strict=True)):
        layer.write_frame(m.out, t, FrameValues(
            height_file=relpath(m.plan.texture("height", t), layer.out_dir),
            normal_file=relpath(m.plan.texture("normal", t), layer.out_dir),
            curve_heights=tuple(heights.frame(mi, rec.index)),
            curve_strains=mf.curve_strains, strain=mf.strain,
            strain_direction=mf.strain_direction, compression=mf.compression,
            guides=mf.guides))


def _strain_and_write(meshes: list[MeshJob], times: list, smooth: int, layer, static: bool,
                      quiet: bool, on_frame=None, record: list | None = None,
                      recorded=None, pass_fn=None):
    """Pass 1 over frames: curve heights of every frame (returned with the indices of
    the requested frames) and, with a layer, each requested frame written once.

    With temporal smoothing, pass 1 also visits half a window of frames beyond the
    requested range (inside the animated range), so that farm chunks smooth exactly
    like one run over all frames; a frame is written when the frames its smoothed
    heights depend on have been seen, so at most half a window of records is held.

    ``record``: a list that receives every visited frame's record, with the layer's
    fields (a farm chunk's :mod:`.records`); ``recorded``: a :class:`.records.Recorded`
    whose frames are replayed instead of measured (the final merge); ``pass_fn``: the
    strain pass to run (default :func:`.strain_pass.strain_pass`; with Dask,
    :func:`.dask_strain.dask_strain_pass`: frame chunks as tasks, same records).
    """
    from usdskin_wrinkles.pipeline.strain_pass import CurveHeights, UVStrains, strain_pass

    run_pass = pass_fn or strain_pass  # the one seam choosing the backend

    ptimes, first_kept = pass1_times(times, [m.deformer for m in meshes], smooth)
    kept = range(first_kept, first_kept + len(times))
    heights = CurveHeights([m.mech.curves for m in meshes], len(ptimes), smooth, static)
    uv_strains = UVStrains()  # dynamic micro structure only
    pending: deque = deque()
    prog = _Progress(len(ptimes), quiet, "strain")
    fields = layer is not None or record is not None
    if recorded is not None and recorded.frames:
        from usdskin_wrinkles.pipeline.records import replay_strain_pass

        visits = replay_strain_pass(run_pass, [m.mech for m in meshes], ptimes, kept,
                                    fields, static, recorded, step=prog.step)
    else:
        visits = run_pass([m.mech for m in meshes], ptimes, kept, fields=fields,
                          static=static, step=prog.step)
    with contextlib.closing(visits):  # an interruption stops (and cancels) the pass now
        _consume(visits, meshes, heights, uv_strains, pending, layer, record, on_frame)
    if pending:  # pragma: no cover - every frame is final once all were seen
        raise RuntimeError("strain pass ended with frames not written")
    return heights, kept, uv_strains


def _consume(visits, meshes: list[MeshJob], heights, uv_strains, pending: deque, layer,
             record, on_frame) -> None:
    """Feed the strain pass's records to the heights, the texture-space strains, a
    record list and the layer (each requested frame written once its heights are
    final)."""
    for rec in visits:
        heights.add(rec)
        uv_strains.add(rec)
        if record is not None:
            record.append(rec)
        if layer is None:
            continue
        if rec.kept:
            pending.append(rec)
        while pending and heights.ready(pending[0].index):
            done = pending.popleft()
            _write_frame(layer, meshes, done, heights)
            if on_frame is not None:  # e.g. clips.ClipWriter.frame_done
                on_frame(done.time)


def _bake(meshes: list[MeshJob], times: list, frame_heights: list, jobs: int,
          reuse_textures: bool, quiet: bool, strains: list | None = None,
          client=None, finished=None) -> list[Path]:
    """The texture pass (``jobs`` workers, or Dask tasks with a ``client``; SIGTERM
    stops it); returns every file, checked to exist. ``finished`` is called with the
    time of every finished frame (what a failed run records for its resume)."""
    plans = [m.plan for m in meshes]
    prog = _Progress(len(times), quiet, "bake")
    if client is not None:  # the one seam choosing the backend
        from usdskin_wrinkles.pipeline.dask_backend import bake_frames_dask

        def run() -> None:
            bake_frames_dask(client, plans, times, frame_heights,
                             skip_existing=reuse_textures, step=prog.step, strains=strains,
                             finished=finished)
    else:
        from usdskin_wrinkles.pipeline.workers import bake_frames

        def run() -> None:
            bake_frames(plans, times, frame_heights, jobs=jobs, skip_existing=reuse_textures,
                        step=prog.step, strains=strains, finished=finished)
    old_term = signal.getsignal(signal.SIGTERM)

    def _term(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    # (the CLI already turns SIGTERM into an interruption for the whole run)
    in_main = _is_main_thread() and old_term == signal.SIG_DFL
    if in_main:
        signal.signal(signal.SIGTERM, _term)
    t0 = _time.perf_counter()
    try:
        run()
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old_term)
    log.debug("texture pass: %.2f s for %d frames", _time.perf_counter() - t0, len(times))
    files = []
    for plan in plans:
        for t in times:
            for p in plan.texture_files(t):
                if not p.exists():
                    raise WrinkleError("texture missing after bake", prim=plan.path,
                                       attr=str(p), frame=t if t is not None else 0.0)
                files.append(p)
    return files


def _bake_reusing(meshes: list[MeshJob], times: list, frame_heights: list, jobs: int,
                  quiet: bool, client, tex_root: Path, recorded,
                  strains: list | None = None, finished=None) -> list[Path]:
    """The texture pass of a merge over recorded chunks: only frames whose files match
    their manifest entry (size and SHA-256, under a key that hashes every input) are
    reused; every other frame is baked again (issue 11: reuse only what is provably
    the same)."""
    from usdskin_wrinkles.pipeline.records import verified_frames

    plans = [m.plan for m in meshes]
    ok = verified_frames(tex_root, recorded, plans, times)
    listed = {fi for fi, t in enumerate(times)
              if (repr(float(t)) if t is not None else "static") in recorded.textures}
    unlisted = [fi for fi in range(len(times)) if fi not in listed]
    if unlisted:
        log.info("bake: %d frame(s) no manifest names are baked again", len(unlisted))
    todo = sorted([fi for fi in listed if times[fi] not in ok] + unlisted)
    if finished is not None:
        for t in times:
            if t in ok:
                finished(t)
    if todo:
        _bake(meshes, [times[fi] for fi in todo], [frame_heights[fi] for fi in todo],
              jobs, False, quiet,
              [strains[fi] for fi in todo] if strains is not None else None, client,
              finished)
    log.info("bake: %d of %d frames reused (manifest matches)", len(ok), len(times))
    return [p for plan in plans for t in times for p in plan.texture_files(t)]


def _remove_stale(meshes: list[MeshJob], paths: _Paths, previous: set[Path],
                  summary: ProcessSummary) -> None:
    """After the commit: remove the textures this OUTPUT's earlier runs wrote (its
    claims) that the new layer does not name, in both folders of every mesh."""
    from usdskin_wrinkles.pipeline.claims import remove_stale

    folders = set(previous)
    for m in meshes:
        base = Path(m.tex_dir)
        if base.name.endswith(SLOT_SUFFIX):
            base = base.with_name(base.name[:-len(SLOT_SUFFIX)])
        folders |= {base, base.with_name(base.name + SLOT_SUFFIX)}
    n = remove_stale(sorted(folders), str(paths.output), set(summary.textures))
    if n:
        log.info("removed %d stale texture(s) of the previous run", n)


def _save_layer(layer, paths: _Paths, validate: bool, summary: ProcessSummary,
                clip_writer=None) -> None:
    """Save the layer(s) atomically (value clips with a ``clip_writer``), then
    UsdValidation of the output."""
    summary.layers = layer.save() if clip_writer is None else clip_writer.save()
    log.info("wrote %s (%d frames, %d textures)", paths.output, len(summary.frames),
             len(summary.textures))
    if validate:
        from usdskin_wrinkles.usd.output_validation import validate_output

        summary.validation_errors, summary.input_validation_errors = validate_output(
            paths.output, paths.input)
        for line in summary.input_validation_errors:
            log.warning("validation (already in the input): %s", line)
        for line in summary.validation_errors:
            log.error("validation: %s", line)


def process_stage(input, output=None, textures_dir=None, frames=None,  # noqa: A002
                  resolution: int | None = None, fmt: str = "exr", prims=None,
                  jobs: int = 1, smooth: int = 0, write_layer: bool = True,
                  reuse_textures: bool = False, quiet: bool = True,
                  validate: bool = True, force: bool = False,
                  smooth_radius: float = 0.0,
                  displacement: str = DEFAULT_DISPLACEMENT, mipmap: bool | str = False,
                  normal_convention: str = "opengl", masks: bool = False,
                  material: str = "preview", scheduler: str | None = None,
                  clips: int | None = None, normal_encoding: str = "unsigned",
                  guides: str = "output") -> ProcessSummary:
    """Bake wrinkles of ``input`` into ``output`` (see the module docstring).

    Args:
        input: the input stage file (never written).
        output: the output layer (``.usda``: small root + ``.data.usdc``); may be None
            only with ``write_layer=False``.
        textures_dir: texture folder (default ``<output stem>_textures`` beside
            OUTPUT); textures go to ``DIR/<mesh name>/``.
        frames: ``"A:B[:STEP]"`` or None for the stage's animated range (a single
            static frame when nothing is animated).
        resolution: texels per tile side (default ``skinWrinkles:resolution``).
        fmt: ``"exr"``, ``"png"`` (16-bit) or ``"png8"`` (8-bit normal maps).
        prims: mesh paths to process (default: every mesh with SkinWrinklesAPI).
        jobs: worker processes for the texture pass.
        smooth: centred moving-average window (frames) on curve heights (0 = off).
        smooth_radius: area-weighted spatial average of the strain across each wrinkle
            over a disc of this radius on the rest surface, in scene units (0 = off).
        write_layer: False for farm chunks (textures only).
        reuse_textures: skip frames whose texture files already exist.
        quiet: no progress output.
        validate: run UsdValidation on the written output.
        force: overwrite an existing OUTPUT, data layer or texture file that this tool
            did not write (refused otherwise).
        displacement: ``"none"`` (default: the normal map alone) or ``"height"`` (the
            material's displacement output and the renderers' displacement bound).
        mipmap: tiled, mipmapped EXR (``True``: ``.exr``; ``"tx"``: ``.tx``).
        normal_convention: ``"opengl"`` or ``"directx"`` (green flipped).
        masks: per-frame RGBA engine wrinkle masks (:mod:`.masks`).
        material: ``"preview"`` (UsdPreviewSurface), ``"materialx"`` (a MaterialX
            network instead) or ``"both"``.
        scheduler: bake the textures as Dask tasks (:mod:`.dask_backend`):
            ``"tcp://HOST:PORT"`` or ``"local:N"``; ``jobs`` is then unused.
        clips: write the time samples as value clips of ``clips`` frames each
            (:mod:`usdskin_wrinkles.usd.clips`; OUTPUT ``.usda``).
        normal_encoding: EXR normal maps ``"unsigned"`` (``n·0.5 + 0.5``, scale 2 and
            bias −1: every importer decodes it) or ``"signed"`` ([-1, 1]).
        guides: the guide BasisCurves ``"output"`` (in the output layer), ``"layer"``
            (``<stem>.guides.usdc``, sublayered) or ``"none"`` (omitted).

    Returns:
        :class:`ProcessSummary`.
    """
    from usdskin_wrinkles.pipeline.preflight import check_process_args

    # issue 11: the Python API's types and values, then the paths (nothing written)
    prims = check_process_args(
        input=input, output=output, textures_dir=textures_dir, frames=frames,
        resolution=resolution, fmt=fmt, prims=prims, jobs=jobs, smooth=smooth,
        write_layer=write_layer, reuse_textures=reuse_textures, force=force)
    paths = _check_args(input, output, textures_dir, write_layer)
    if not (isinstance(smooth_radius, int | float) and not isinstance(smooth_radius, bool)
            and math.isfinite(smooth_radius) and smooth_radius >= 0):
        raise WrinkleError(f"--smooth-radius must be >= 0 scene units, got {smooth_radius}")
    opts = output_options(fmt, mipmap, normal_convention, displacement, masks, material,
                          normal_encoding, guides)
    if paths.output is not None and write_layer:
        from usdskin_wrinkles.usd.clips import check_clips_output

        check_clips_output(paths.output, clips)
        if clips is not None and opts.guides == "layer":  # issue 23 (hostsout)
            raise WrinkleError("--guides layer cannot be combined with --clips (the clips "
                               "hold every time sample)")
    farm = contextlib.ExitStack()  # the Dask client (connected before any work)
    if scheduler is not None:
        from usdskin_wrinkles.pipeline.dask_backend import connect

        client = farm.enter_context(connect(scheduler))
    else:
        client = None
    with farm:
        return _process(paths, prims, input, frames, resolution, fmt, jobs, smooth,
                        write_layer, reuse_textures, quiet, validate, force, client, clips,
                        float(smooth_radius), opts)


def _process(paths: _Paths, prims, input, frames, resolution, fmt, jobs, smooth,  # noqa: A002
             write_layer, reuse_textures, quiet, validate, force, client, clips,
             smooth_radius: float, opts: OutputOptions) -> ProcessSummary:
    """:func:`process_stage` once the arguments are checked (``client``: Dask or None;
    ``opts``: the output options, :func:`.outputs.output_options`)."""
    from usdskin_wrinkles.pipeline.claims import drop_unused_claim
    from usdskin_wrinkles.pipeline.lock import OutputLock
    from usdskin_wrinkles.usd.authoring import open_stage

    stage = open_stage(str(paths.input))  # one-line WrinkleError on a bad file
    in_files = _preflight_stage(stage, paths, write_layer, force)
    mesh_prims, mesh_params = _select_and_check(stage, prims, input)
    # the inputs are valid: now create and probe the folders (before the expensive work);
    # a failure before any texture is written removes the (empty) folders this run made
    with_layer = paths.output is not None and write_layer
    clip_writer = None
    made_dirs = _missing_dirs(paths.textures)
    new_claims: list[Path] = []
    lock = OutputLock(paths.output) if with_layer else None
    if with_layer:
        made_dirs += [p for p in _missing_dirs(paths.output.parent) if p not in made_dirs]
    resume, baking, finished = None, False, None  # a run's record for a rerun on failure
    committed = False
    try:
        _check_texture_dir(paths.textures)
        if with_layer:
            _check_texture_dir(paths.output.parent, what="output folder")
            lock.acquire()  # one line naming the holder when another run writes OUTPUT
        summary = ProcessSummary(output=paths.output if write_layer else None)

        clock = _time.perf_counter()
        previous = _previous_texture_dirs(paths, write_layer)
        from usdskin_wrinkles.pipeline import records as farm_records

        # what this run's records are keyed by (records.run_key; nothing read yet)
        key_all = farm_records.run_key(
            stage, [(str(p.GetPath()), resolution if resolution is not None
                     else mp.resolution, mp) for p, mp in zip(mesh_prims, mesh_params,
                                                               strict=True)],
            f"{opts.texfmt!r}|masks={opts.masks}", smooth, smooth_radius)
        meshes = _read(mesh_prims, mesh_params, resolution, paths.textures, made_dirs,
                       previous, reuse_textures,
                       farm_records.manifest_folders(paths.textures, key_all)
                       if reuse_textures else None)
        if client is not None:  # one line naming the path and the worker, before the plan
            from usdskin_wrinkles.pipeline.dask_backend import check_workers

            check_workers(client, [paths.input], sorted({m.tex_dir for m in meshes}))
        _plan(meshes, opts.texfmt, set(), float(smooth_radius))
        summary.meshes = [m.md.path for m in meshes]
        times = frame_times(stage, [m.deformer for m in meshes], frames, meshes[0].md.path)
        _check_textures(meshes, times, in_files, force, new_claims,
                        str(paths.output) if with_layer else None)
        static = times == [None]
        summary.frames = list(times)
        summary.timings["plan"] = _time.perf_counter() - clock

        clock = _time.perf_counter()
        layer = _open_layer(paths, stage, meshes, opts, static) if write_layer else None
        if layer is not None and clips is not None:
            if static:
                raise WrinkleError("--clips needs an animated bake (no animated frames)",
                                   attr="--clips")
            from usdskin_wrinkles.usd.clips import ClipWriter

            clip_writer = ClipWriter(layer, times, clips)
        # farm chunks record their per-frame results; a merge replays them (issue 15)
        key = key_all if not static else None
        chunk_record = [] if key is not None and not write_layer else None
        # a layered run records its own work, so that a rerun resumes after a failure
        # (records.ResumeRecorder): its finished frames' manifest, and on Dask also its
        # strain results as they arrive; removed once the layer commits
        resume = (farm_records.ResumeRecorder(paths.textures, key,
                                              strain=client is not None)
                  if key is not None and with_layer else None)
        recorded = (farm_records.load_records(paths.textures, key)
                    if key is not None and reuse_textures else None)
        pass_fn = None
        if client is not None:  # strain chunks as Dask tasks (workers read INPUT)
            from usdskin_wrinkles.pipeline.dask_strain import dask_strain_pass

            pass_fn = dask_strain_pass(client, str(paths.input))
        heights, kept, uv_strains = _strain_and_write(
            meshes, times, smooth, layer, static, quiet,
            clip_writer and clip_writer.frame_done,
            record=resume if resume is not None and resume.strain else chunk_record,
            recorded=recorded,
            pass_fn=pass_fn)
        if resume is not None:
            resume.flush()
        for mi, m in enumerate(meshes):
            for ci, c in enumerate(m.plan.curves):
                h = heights.over(mi, ci, kept)
                summary.max_heights[(m.plan.path, c.name)] = float(h.max()) if len(h) else 0.0
                summary.curve_heights[(m.plan.path, c.name)] = h.max(axis=1).copy()
        summary.activations = activations_step(meshes, heights, kept, layer, times, static,
                                           opts.masks)
        summary.masks = mask_entries(meshes) if opts.masks else []
        view_files = views_step(meshes, layer, times, static, summary.activations) \
            if layer is not None else []
        summary.timings["strain"] = _time.perf_counter() - clock

        clock = _time.perf_counter()
        frame_heights = [[heights.frame(mi, fi) for mi in range(len(meshes))] for fi in kept]
        strains = uv_strains.frames(kept, len(meshes))
        if resume is not None:  # finished frames noted as they land
            plans = [m.plan for m in meshes]

            def finished(t, plans=plans):
                resume.finished(plans, t)
        baking = True
        if recorded is not None and recorded.textures:
            summary.textures = _bake_reusing(meshes, times, frame_heights, jobs, quiet,
                                             client, paths.textures, recorded, strains,
                                             finished)
        else:
            if reuse_textures:
                log.warning("--reuse-textures: no farm record matches these inputs "
                            "(no manifest proves a texture the same): every frame is "
                            "baked again")
            summary.textures = _bake(meshes, times, frame_heights, jobs, False,
                                     quiet, strains, client, finished)
        if chunk_record is not None:
            rpath = farm_records.write_record(paths.textures, key, chunk_record,
                                              [m.plan for m in meshes], times)
            log.info("farm record: %s", rpath)
            chunk_record.clear()
        summary.view_files = view_files
        summary.timings["bake"] = _time.perf_counter() - clock

        clock = _time.perf_counter()
        if layer is not None:
            _save_layer(layer, paths, validate, summary, clip_writer)
            committed = True  # from here on an interruption leaves the new output
            # committed: now the old run's textures are stale (a merge's too: only files
            # this OUTPUT claims that the new layer does not name; the chunks' are kept)
            _remove_stale(meshes, paths, previous, summary)
            if key is not None:  # committed: a failed run's resume records are spent
                farm_records.discard_resume_records(paths.textures, key)
        summary.timings["layer"] = _time.perf_counter() - clock
        return summary
    except BaseException:
        if resume is not None and committed:  # interrupted after the commit: spent
            farm_records.discard_resume_records(paths.textures, resume.key)
        elif resume is not None:
            _keep_for_resume(resume, baking)
        if clip_writer is not None:
            clip_writer.abandon()
        for cpath in new_claims:  # a run that wrote no texture leaves no claim
            drop_unused_claim(cpath)
        _remove_empty_dirs(made_dirs)
        raise
    finally:
        if lock is not None:
            lock.release()


def _keep_for_resume(resume, baking: bool) -> None:
    """A run failed or was interrupted: once its bake had started and finished a frame,
    record the finished frames' textures (beside a Dask run's strain records) and say
    how to resume; before that (bad input found by the strain pass, or nothing baked),
    remove its records."""
    if not baking or not resume.n_finished:
        resume.discard()
        return
    try:
        resume.flush_finished()  # the frames noted since the last batch (no hashing)
    except BaseException as exc:  # noqa: BLE001 - a best effort: the run already failed
        # (a second Ctrl-C lands here too: the cleanup after it still runs and the
        # first failure is the one re-raised; the write is atomic)
        log.warning("resume record not written (%s)", type(exc).__name__
                    if not str(exc) else exc)
        return
    log.warning("%d frame(s) finished; the same command with --reuse-textures resumes "
                "(%sbakes only the rest)", resume.n_finished,
                "replays the strain pass, " if resume.strain else "")


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
