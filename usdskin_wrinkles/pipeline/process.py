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

This module orchestrates; the parts live in :mod:`.options` (every option, declared
once, and its check), :mod:`.run_guard` (the run's transaction: lock, claims, folder
slots, resume records, rollback), :mod:`.backends` (where the passes run: in process,
``jobs`` processes, Dask; record replay around any), :mod:`.frames` (frame selection,
file names), :mod:`usdskin_wrinkles.usd.curves` (curve fitting), :mod:`.plan` (the
static plan), :mod:`.compose` (plans and one frame's composition), :mod:`.bake`
(one frame's textures), :mod:`usdskin_wrinkles.usd.output_layer` and
:mod:`usdskin_wrinkles.usd.output_validation`.

Farm splitting: run chunks with ``frames="A:B"`` and ``write_layer=False`` into a
shared texture folder, then one final run over all frames with
``reuse_textures=True``, which skips frames whose textures exist and writes the
layer (see docs/processor.md).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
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
    pass1_times,
)
from usdskin_wrinkles.pipeline.options import (
    OutputOptions,
    ProcessOptions,
    validate,
)
from usdskin_wrinkles.pipeline.outputs import (
    activations_step,
    mask_entries,
    views_step,
)
from usdskin_wrinkles.pipeline.progress import Progress as _Progress
from usdskin_wrinkles.pipeline.run_guard import RunGuard, both_slots

if TYPE_CHECKING:
    from usdskin_wrinkles.core.mesh import MeshData
    from usdskin_wrinkles.pipeline.compose import MeshPlan
    from usdskin_wrinkles.pipeline.strain_pass import MeshMechanics
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.output_layer import MeshOutput
    from usdskin_wrinkles.usd.params import MeshParams

log = logging.getLogger("usdskin_wrinkles.pipeline.process")

__all__ = ["process_stage", "ProcessSummary", "MeshJob"]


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


def _check_args(input, output, opts: ProcessOptions) -> _Paths:  # noqa: A002
    """Check the paths (one-line errors: a folder as INPUT or OUTPUT, a missing input,
    a wrong suffix) and resolve them; the other arguments are checked by
    :func:`.options.validate`."""
    from usdskin_wrinkles.pipeline import preflight as pre

    for name, v in (("input", input), ("output", output)):
        if not (v is None and name == "output") and not isinstance(v, str | os.PathLike):
            raise TypeError(f"process_stage: {name} must be a path (str or os.PathLike), "
                            f"got {type(v).__name__}")
    write_layer, textures_dir = opts.write_layer, opts.textures_dir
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
        from usdskin_wrinkles.pipeline._claims import refuse_unowned

        # issue 24: nothing beside OUTPUT is replaced unless this OUTPUT's claim names it
        beside = beside_output(paths.output)
        legacy = _claimed_by_its_textures(paths, beside)
        refuse_unowned([p for p in beside if p not in legacy], str(paths.output), force)
    return files


def _claimed_by_its_textures(paths: _Paths, beside: list[Path]) -> set[Path]:
    """An OUTPUT written before issue 24 has no claim beside it; what it wrote beside
    it (``beside``: its layers, clip and view folders) is proved its own when no claim
    names any of it and a texture claim in a folder its layers name is this OUTPUT's
    (a claims record, not a comment). Returns those paths (empty otherwise)."""
    from usdskin_wrinkles.pipeline._claims import CLAIM_GLOB, _read_claim, claimants
    from usdskin_wrinkles.usd.layer_stack import data_layer_path

    out = paths.output
    layers = [p for p in (out, data_layer_path(out)) if p is not None and p.is_file()]
    if not layers or any(claimants(p) for p in beside):
        return set()
    for folder in _previous_texture_dirs(paths, True):
        for c in Path(folder).glob(CLAIM_GLOB) if Path(folder).is_dir() else []:
            if _read_claim(c)[0] == str(out):
                return set(beside)
    return set()


def beside_output(output: Path) -> list[Path]:
    """Every file and folder a run may create beside OUTPUT (claimed by it, issue 24):
    OUTPUT, its data layer, its guides layer, its clip folders (``<stem>.clips/``,
    ``<stem>.clips.partial/``) and its view folder (``<stem>_views/``)."""
    from usdskin_wrinkles.usd.clips import clips_dir
    from usdskin_wrinkles.usd.layer_stack import data_layer_path

    out = [output]
    data = data_layer_path(output)
    if data is not None and data != output:
        out.append(data)
    clips = clips_dir(output)
    out += [output.with_name(output.stem + ".guides.usdc"), clips,
            clips.with_name(clips.name + ".partial"),
            output.with_name(output.stem + "_views")]
    return out


def _previous_texture_dirs(paths: _Paths, write_layer: bool) -> set[Path]:
    """The folders of every texture the existing OUTPUT (if this tool wrote it) names,
    read from its root and data layers without composing the input (opened
    anonymously: the layer registry never caches the old content)."""
    from usdskin_wrinkles.usd.layer_stack import data_layer_path
    from usdskin_wrinkles.usd.output_footprint import texture_dirs

    if not write_layer or paths.output is None or not paths.output.is_file():
        return set()
    from usdskin_wrinkles.usd.clips import clips_dir

    found = texture_dirs((paths.output, data_layer_path(paths.output)), paths.output.parent)
    clips = clips_dir(paths.output)  # a --clips output's samples live in its clips
    if clips.is_dir():
        found |= texture_dirs(sorted(clips.glob("clip.*.usd*")), clips)
    return found


def _check_textures(meshes: list, times: list, in_files, force: bool,
                    run: RunGuard) -> None:
    """Issue 11, before any texture is written: distinct frame labels, name lengths and
    frame counts, no texture path that is an input file or an existing file this tool
    did not write (unless ``force``); then the names are claimed as this tool's."""
    from usdskin_wrinkles.pipeline import preflight as pre
    from usdskin_wrinkles.pipeline._claims import refuse_foreign_files
    from usdskin_wrinkles.usd.layer_stack import refuse_input_overlap

    pre.check_frame_labels(times, frame_label)
    per_mesh = [[p for t in times for p in m.plan.texture_files(t)] for m in meshes]
    every = [p for files in per_mesh for p in files]
    pre.check_resources(len(times), every)
    refuse_input_overlap(None, {"a texture file": every}, files=in_files)
    if run.output is not None:  # issue 24: no two OUTPUTs claim one texture file
        from usdskin_wrinkles.pipeline._claims import refuse_other_owner, release_to

        refuse_other_owner(every, str(run.output), force)
        if force:
            release_to(every, str(run.output))
    refuse_foreign_files(every, force)
    run.existing |= {p for p in every if p.exists()}
    for m, files in zip(meshes, per_mesh, strict=True):
        run.claim(Path(m.tex_dir), [p.name for p in files])


def _select_and_check(stage, prims, input_name: str) -> tuple[list, list[MeshParams]]:
    """The meshes to process, each valid against our schema validators (after the
    checks of :func:`.preflight.check_meshes`), and their parameters read through the
    one table (``usd.params``)."""
    from usdskin_wrinkles.pipeline.preflight import check_meshes
    from usdskin_wrinkles.usd.params import read_mesh_params
    from usdskin_wrinkles.usd.selection import select_meshes, validate_inputs

    mesh_prims = select_meshes(stage, prims)
    if not mesh_prims:
        inside = _instanced_meshes(stage)
        if inside:  # the real problem, not "no mesh"
            raise WrinkleError(f"every mesh with SkinWrinklesAPI lies inside an instanceable "
                               f"prim ({len(inside)}, e.g. {inside[0]}): an output layer "
                               "cannot author opinions inside instances; make the prim "
                               "uninstanceable (instanceable = false) to bake it",
                               attr=str(input_name))
        raise WrinkleError("no mesh with SkinWrinklesAPI on the stage (or use --prim)",
                           attr=str(input_name))
    check_meshes(stage, mesh_prims)
    validate_inputs(mesh_prims)
    return mesh_prims, [read_mesh_params(p) for p in mesh_prims]


def _instanced_meshes(stage) -> list[str]:
    """Paths of the meshes with SkinWrinklesAPI inside instances (instance proxies)."""
    from usdskin_wrinkles.usd.stages import instanced_meshes

    return instanced_meshes(stage)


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


def _read(mesh_prims: list, mesh_params: list[MeshParams], resolutions: list[int],
          tex_root: Path, folder) -> list[MeshJob]:
    """Rest pose, mesh data and texture folder of every mesh (``resolutions``: texels
    per tile side, per mesh; ``folder``: the mesh's texture folder ``tex_root/<name>``
    -> the folder of this run, created: :meth:`.run_guard.RunGuard.folder`)."""
    from usdskin_wrinkles.core.naming import mesh_folders
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.mesh_data import read_mesh

    meshes = []
    # unique portable folders: /World/X/Patch and /World_X/Patch never share one
    folders = mesh_folders([str(p.GetPath()) for p in mesh_prims])
    for prim, params, res in zip(mesh_prims, mesh_params, resolutions, strict=True):
        d = Deformer(prim)
        rest = d.rest_points()
        md = read_mesh(prim, uv_primvar=params.uv_primvar, projection=params.projection,
                       projection_axis=params.projection_axis, rest_points=rest)
        if len(rest) != md.n_points:
            raise WrinkleError(f"rest pose has {len(rest)} points, the mesh {md.n_points}",
                               prim=md.path, attr=d.rest_source)
        subset = _check_uv_overlap(prim, md, params.face_subset)
        mtex = folder(tex_root / folders[md.path])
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
            if plan.curves:  # issue 22: the activation view is written with the frames
                from usdskin_wrinkles.usd.view_variants import view_texture_path

                mo.view_tex = view_texture_path(m.prim)
            layer.prepare_samples(mo, with_primvars=True, with_guides=True)
        m.out = mo
    return layer


def _write_frame(layer, meshes: list[MeshJob], rec, heights) -> None:
    """Write one frame of every mesh (the frame's final curve heights from
    ``heights``, a :class:`.strain_pass.CurveHeights`)."""
    from usdskin_wrinkles.usd.output_layer import FrameValues, relpath

    t = rec.time
    for mi, (m, mf) in enumerate(zip(meshes, rec.meshes, strict=True)):
        act, raw = heights.activation(mi, rec.index)  # this frame's own (issue 22)
        layer.write_frame(m.out, t, FrameValues(
            height_file=relpath(m.plan.texture("height", t), layer.out_dir),
            normal_file=relpath(m.plan.texture("normal", t), layer.out_dir),
            curve_heights=tuple(heights.frame(mi, rec.index)),
            curve_strains=mf.curve_strains, strain=mf.strain,
            strain_direction=mf.strain_direction, compression=mf.compression,
            guides=mf.guides, activation=act, activation_raw=raw))


def _strain_and_write(meshes: list[MeshJob], times: list, smooth: int, layer, static: bool,
                      quiet: bool, on_frame=None, record: list | None = None,
                      pass_fn=None, uv_strains=None):
    """Pass 1 over frames: curve heights of every frame (returned with the indices of
    the requested frames) and, with a layer, each requested frame written once.

    With temporal smoothing, pass 1 also visits half a window of frames beyond the
    requested range (inside the animated range), so that farm chunks smooth exactly
    like one run over all frames; a frame is written when the frames its smoothed
    heights depend on have been seen, so at most half a window of records is held.

    ``record``: a list that receives every visited frame's record, with the layer's
    fields (a farm chunk's :mod:`.records`); ``pass_fn``: the strain pass to run
    (a backend's, :meth:`.backends.Backend.strain_pass`: in process, Dask tasks or
    a record replay, the same records; default :func:`.strain_pass.strain_pass`);
    ``uv_strains``: the :class:`.strain_pass.UVStrains` that receives the texture-space
    strain tensors (its owner closes it).
    """
    from usdskin_wrinkles.pipeline.strain_pass import CurveHeights, UVStrains, strain_pass

    run_pass = pass_fn or strain_pass

    ptimes, first_kept = pass1_times(times, [m.deformer for m in meshes], smooth)
    kept = range(first_kept, first_kept + len(times))
    heights = CurveHeights([m.mech.curves for m in meshes], len(ptimes), smooth, static)
    if uv_strains is None:  # dynamic micro structure only (closed by the caller)
        uv_strains = UVStrains()
    pending: deque = deque()
    prog = _Progress(len(ptimes), quiet, "strain")
    fields = layer is not None or record is not None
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


def _bake(meshes: list[MeshJob], times: list, frame_heights: list, backend,
          quiet: bool, strains=None, finished=None) -> list[Path]:
    """The texture pass on ``backend`` (:meth:`.backends.Backend.bake`; SIGTERM stops
    it); returns every file, checked to exist. ``finished`` is called with the time of
    every finished frame (what a failed run records for its resume)."""
    plans = [m.plan for m in meshes]
    prog = _Progress(len(times), quiet, "bake")
    old_term = signal.getsignal(signal.SIGTERM)

    def _term(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    # (the CLI already turns SIGTERM into an interruption for the whole run)
    in_main = _is_main_thread() and old_term == signal.SIG_DFL
    if in_main:
        signal.signal(signal.SIGTERM, _term)
    t0 = _time.perf_counter()
    try:
        backend.bake(plans, times, frame_heights, strains, False, prog.step, finished)
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old_term)
    log.debug("texture pass (%s): %.2f s for %d frames", backend.name,
              _time.perf_counter() - t0, len(times))
    files = []
    for plan in plans:
        for t in times:
            for p in plan.texture_files(t):
                if not p.exists():
                    raise WrinkleError("texture missing after bake", prim=plan.path,
                                       attr=str(p), frame=t if t is not None else 0.0)
                files.append(p)
    return files


def _save_layer(layer, paths: _Paths, validate: bool, summary: ProcessSummary,
                clip_writer=None) -> None:
    """Save the layer(s) atomically (value clips with a ``clip_writer``). Verdict first
    (issue 24): UsdValidation of the staged layers runs before anything is renamed into
    place; an error the output adds refuses the commit (one line, ``WrinkleError``),
    errors the input already has are warnings over a committed output."""
    def verdict(pairs) -> None:
        from usdskin_wrinkles.usd.output_validation import validate_staged

        new, old = validate_staged(pairs, paths.input)
        summary.input_validation_errors = old
        for line in old:
            log.warning("validation (already in the input): %s", line)
        if new:
            more = f" (and {len(new) - 1} more)" if len(new) > 1 else ""
            raise WrinkleError(f"the output would not validate, nothing was "
                               f"written: {new[0]}{more}", attr=str(paths.output))

    check = verdict if validate else None
    summary.layers = layer.save(check) if clip_writer is None else clip_writer.save(check)
    log.info("wrote %s (%d frames, %d textures)", paths.output, len(summary.frames),
             len(summary.textures))


def process_stage(input, output=None, options: ProcessOptions | None = None,  # noqa: A002
                  **kwargs) -> ProcessSummary:
    """Bake wrinkles of ``input`` into ``output`` (see the module docstring).

    Args:
        input: the input stage file (never written).
        output: the output layer (``.usda``: small root + ``.data.usdc``); may be None
            only with ``write_layer=False``.
        options: a :class:`.options.ProcessOptions` (default: its defaults); each
            keyword below replaces one of its fields.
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
        reuse_textures: skip frames whose textures exist.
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
    # issue 11: the options' types and values, then the paths (nothing written)
    opts = validate(ProcessOptions.from_kwargs(options, **kwargs))
    paths = _check_args(input, output, opts)
    if paths.output is not None and opts.write_layer:
        from usdskin_wrinkles.usd.clips import check_clips_output

        check_clips_output(paths.output, opts.clips, paths.textures)
    from usdskin_wrinkles.pipeline.backends import open_backend

    # the one seam choosing where the passes run (a Dask client connects before any work)
    with open_backend(opts.jobs, opts.scheduler, paths.input) as backend:
        return _process(paths, input, opts, backend)


def _process(paths: _Paths, input, opts: ProcessOptions, backend) -> ProcessSummary:  # noqa: A002
    """:func:`process_stage` once the options are checked (``backend``: a
    :class:`.backends.Backend`): the paper's steps inside the run's
    :class:`.run_guard.RunGuard`."""
    from usdskin_wrinkles.pipeline.strain_pass import UVStrains
    from usdskin_wrinkles.usd.stages import open_stage

    out_opts = opts.output_options()
    stage = open_stage(str(paths.input))  # one-line WrinkleError on a bad file
    in_files = _preflight_stage(stage, paths, opts.write_layer, opts.force)
    mesh_prims, mesh_params = _select_and_check(stage, opts.prims, input)
    with_layer = paths.output is not None and opts.write_layer
    # the inputs are valid: now the folders are made and probed and OUTPUT locked
    with RunGuard(paths.textures, paths.output if with_layer else None) as run:
        if with_layer:  # claimed before anything is written beside OUTPUT
            run.claim_beside(beside_output(paths.output))
            run.watch(beside_output(paths.output)[-1])  # the views: new files go on failure
        summary = ProcessSummary(output=paths.output if opts.write_layer else None)
        lap = _Laps(summary.timings)
        # read: every mesh, in this run's texture-folder slot
        meshes, key_all, previous = _read_step(stage, mesh_prims, mesh_params, paths,
                                               opts, run)
        from usdskin_wrinkles.pipeline.preflight import check_memory

        check_memory(meshes, (opts.jobs or 1) if opts.scheduler is None else 1)  # before the plan
        backend.check([paths.input], sorted({m.tex_dir for m in meshes}))  # before the plan
        # plan: the static plan and the mechanics of every mesh; the frames; the claims
        _plan(meshes, out_opts.texfmt, set(), opts.smooth_radius)
        summary.meshes = [m.md.path for m in meshes]
        times = frame_times(stage, [m.deformer for m in meshes], opts.frames,
                            meshes[0].md.path)
        _check_textures(meshes, times, in_files, opts.force, run)
        static = times == [None]
        summary.frames = list(times)
        lap("plan")

        # strain: pass 1 over frames, each frame written to the layer once
        layer = _open_layer(paths, stage, meshes, out_opts, static) \
            if opts.write_layer else None
        clip_writer = _clip_writer(layer, times, opts.clips, static)
        run.abandon_on_failure(clip_writer)
        key = key_all if not static else None  # farm chunks record, a merge replays
        chunk_record = [] if key is not None and not opts.write_layer else None
        resume = (run.resume_records(key, strain=backend.records_strain)
                  if key is not None and with_layer else None)
        if opts.reuse_textures:  # what the records prove is replayed and reused
            backend = _replaying(backend, paths.textures, key)
        heights, kept, uv_strains = _strain_and_write(
            meshes, times, opts.smooth, layer, static, opts.quiet,
            clip_writer and clip_writer.frame_done,
            record=resume if resume is not None and resume.strain else chunk_record,
            pass_fn=backend.strain_pass, uv_strains=run.temporary(UVStrains()))
        if resume is not None:
            resume.flush()
        view_files = _strain_outputs(summary, meshes, heights, kept, layer, times, static,
                                     out_opts.masks)
        lap("strain")

        # bake: every frame's textures
        frame_heights = [[heights.frame_curves(mi, fi) for mi in range(len(meshes))]
                         for fi in kept]  # each frame's heights and its own activations
        finished = run.bake_started([m.plan for m in meshes])
        summary.textures = _bake(meshes, times, frame_heights, backend, opts.quiet,
                                 uv_strains.frames(kept, len(meshes)), finished)
        if chunk_record is not None:
            _write_chunk_record(paths.textures, key, chunk_record, meshes, times)
        summary.view_files = view_files
        lap("bake")

        # write and validate: the layer commits, then the old run's textures are stale
        if layer is not None:
            run.discard_on_failure(summary.textures)  # a refused verdict leaves no new file
            _save_layer(layer, paths, opts.validate, summary, clip_writer)
            run.commit(set(previous) | both_slots(m.tex_dir for m in meshes),
                       set(summary.textures))
        lap("layer")
        return summary


class _Laps:
    """``lap(name)``: the seconds since the previous lap, into ``timings[name]``."""

    def __init__(self, timings: dict) -> None:
        self.timings, self.t0 = timings, _time.perf_counter()

    def __call__(self, name: str) -> None:
        now = _time.perf_counter()
        self.timings[name], self.t0 = now - self.t0, now


def _read_step(stage, mesh_prims: list, mesh_params: list, paths: _Paths,
               opts: ProcessOptions, run: RunGuard) -> tuple[list[MeshJob], str, set]:
    """Every mesh read (:func:`_read`) in this run's texture-folder slot; returns the
    meshes, the run's record key (:func:`.records.run_key`: each mesh's resolution,
    resolved here once) and the texture folders the existing OUTPUT names."""
    from usdskin_wrinkles.pipeline import _records as records

    previous = _previous_texture_dirs(paths, opts.write_layer)
    res = [int(opts.resolution if opts.resolution is not None else mp.resolution)
           for mp in mesh_params]
    key = records.run_key(stage, [(str(p.GetPath()), r, mp) for p, r, mp in
                                  zip(mesh_prims, res, mesh_params, strict=True)], opts)
    slots = records.manifest_folders(paths.textures, key) if opts.reuse_textures else None
    meshes = _read(mesh_prims, mesh_params, res, paths.textures,
                   lambda f: run.folder(f, previous, opts.reuse_textures, slots))
    return meshes, key, previous


def _strain_outputs(summary: ProcessSummary, meshes: list[MeshJob], heights, kept,
                    layer, times: list, static: bool, masks: bool) -> list[Path]:
    """What the strain pass gives beside the frames: the heights in the summary, the
    activations (and masks), the view variants; returns the view files."""
    _note_heights(summary, meshes, heights, kept)
    summary.activations = activations_step(meshes, heights, kept, masks)
    summary.masks = mask_entries(meshes) if masks else []
    return views_step(meshes, layer, static) if layer is not None else []


def _write_chunk_record(tex_root: Path, key: str, chunk_record: list,
                        meshes: list[MeshJob], times: list) -> None:
    """A farm chunk's record (:func:`.records.write_record`), for the merge."""
    from usdskin_wrinkles.pipeline._records import write_record

    rpath = write_record(tex_root, key, chunk_record, [m.plan for m in meshes], times)
    log.info("farm record: %s", rpath)
    chunk_record.clear()


def _clip_writer(layer, times: list, clips: int | None, static: bool):
    """A ``usd.clips.ClipWriter`` for ``--clips`` (None without a layer or clips)."""
    if layer is None or clips is None:
        return None
    if static:
        raise WrinkleError("--clips needs an animated bake (no animated frames)",
                           attr="--clips")
    from usdskin_wrinkles.usd.clips import ClipWriter

    return ClipWriter(layer, times, clips)


def _replaying(backend, tex_root: Path, key: str | None):
    """``--reuse-textures``: ``backend`` wrapped in :class:`.backends.replay.Replay`
    when farm records of ``key`` exist (a warning when none proves a texture)."""
    from usdskin_wrinkles.pipeline._records import load_records
    from usdskin_wrinkles.pipeline.backends.replay import Replay

    recorded = load_records(tex_root, key) if key is not None else None
    if recorded is None or not recorded.textures:
        log.warning("--reuse-textures: no farm record matches these inputs "
                    "(no manifest proves a texture the same): every frame is "
                    "baked again")
    return Replay(backend, recorded, tex_root) if recorded is not None else backend


def _note_heights(summary: ProcessSummary, meshes: list[MeshJob], heights, kept) -> None:
    """Per curve, the largest height of the run and of every kept frame."""
    for mi, m in enumerate(meshes):
        for ci, c in enumerate(m.plan.curves):
            h = heights.over(mi, ci, kept)
            summary.max_heights[(m.plan.path, c.name)] = float(h.max()) if len(h) else 0.0
            summary.curve_heights[(m.plan.path, c.name)] = h.max(axis=1).copy()


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
