"""``usdskin-wrinkles discover``: wrinkle curves found in the deformation (issue 13, 21).

Orchestration only: for every selected mesh, the rest pose and the poses (the frames
of its animation, or one pose per blend-shape target or group of targets) are read
through :mod:`usdskin_wrinkles.usd.deform` / :mod:`usdskin_wrinkles.usd.discovered`,
the lines are found by :func:`usdskin_wrinkles.core.discovery.discover` (the
tension-field drive with the mesh's ``skinWrinkles:poissonRatio``, lines one
``spacing`` apart) and authored as ``SkinWrinkleCurveAPI`` instances (``uvPoints``,
``bandSize`` = spacing / 2, ``depth`` 0 unless asked, ``fullDrive``) in a new layer that
sublayers INPUT (INPUT is never written). ``process`` bakes them as they are. What
is dropped, and why, and a pose with compression but no line, are logged and kept in
:class:`DiscoverSummary`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from usdskin_wrinkles.core.errors import WrinkleError

log = logging.getLogger("usdskin_wrinkles.pipeline.discover")

__all__ = ["DiscoverSummary", "discover_stage", "NOISE_DRIVE", "line_spacing",
           "reference_drives"]

#: a drive below this is rounding noise (a stretch with exact Poisson contraction)
NOISE_DRIVE = 1e-6

def line_spacing(thickness: float, stiffness_ratio: float) -> float:
    """Spacing of parallel discovered lines: the skin's buckling wavelength
    ``λ = 2·(λ/2)`` of :func:`usdskin_wrinkles.usd.params.half_wavelength` (Cerda &
    Mahadevan 2003; ``docs/look.md``), in the unit of ``thickness`` (scene units)."""
    from usdskin_wrinkles.usd.params import half_wavelength

    return 2.0 * half_wavelength(thickness, stiffness_ratio)


@dataclass
class DiscoverSummary:
    """What :func:`discover_stage` wrote.

    Attributes:
        output: the layer written.
        curves: ``{mesh: [(name, band, pose)]}``.
        lines: ``{mesh: [WrinkleLine]}``.
        full_drive: ``{(mesh, curve): reference drive}`` (``fullDrive``).
        dropped: ``[(mesh, pose, reason, count)]`` lines traced and not kept.
        no_line: ``[(mesh, pose, message)]`` poses with compression but no line.
    """

    output: Path
    curves: dict[str, list[tuple[str, float, str]]] = field(default_factory=dict)
    lines: dict[str, list] = field(default_factory=dict)
    full_drive: dict[tuple[str, str], float] = field(default_factory=dict)
    dropped: list[tuple[str, str, str, int]] = field(default_factory=list)
    no_line: list[tuple[str, str, str]] = field(default_factory=list)


def _poses(prim, deformer, rest, frames, targets):
    """``[(label, [poses])]``: one entry per blend-shape group, else one for the frames."""
    from usdskin_wrinkles.pipeline.frames import frame_times
    from usdskin_wrinkles.usd.discovered import blend_shape_targets

    shapes = blend_shape_targets(prim, rest) if frames is None else {}
    if shapes:
        groups = [list(g) for g in targets] if targets else [[n] for n in shapes]
        out = []
        for g in groups:
            missing = [n for n in g if n not in shapes]
            if missing:
                raise WrinkleError(f"no blend shape {missing[0]!r} (have: "
                                   f"{', '.join(shapes)})", prim=str(prim.GetPath()),
                                   attr="skel:blendShapes")
            pose = rest + sum(shapes[n] - rest for n in g)
            out.append(("+".join(g), [pose]))
        return out
    if targets:
        raise WrinkleError("--targets given but the mesh has no blend shapes",
                           prim=str(prim.GetPath()), attr="skel:blendShapes")
    times = frame_times(prim.GetStage(), [deformer], frames, str(prim.GetPath()))
    if times == [None]:
        raise WrinkleError("nothing deforms: no time samples, skinning or blend shapes",
                           prim=str(prim.GetPath()), attr="points")
    return [("frames", [p for _, p in deformer.frames(times)])]


def reference_drives(oprim, deformer, md, rest, curves: Sequence[tuple[str, list]]
                     ) -> dict[str, float]:
    """Author, on the output layer's mesh ``oprim``, every discovered curve's
    ``fullDrive`` (issue 22) and return ``{curve: fullDrive}``.

    The statistic is the processor's own: the curve is read back from the composed
    output (its authored ``uvPoints`` and parameters), fitted like ``process`` fits it
    (:func:`usdskin_wrinkles.usd.curves.read_curves` at the mesh's resolution), probed
    like the strain pass probes it (:class:`.strain_pass.MeshMechanics`, no spatial
    smoothing) and measured by
    :func:`usdskin_wrinkles.core.mechanics.activation.curve_drive` of its
    ``across_strains`` in each of its group's poses: the largest is the reference, so
    ``process`` at that pose gives activation 1. ``curves``: ``[(name, poses (V, 3))]``.
    A curve whose drive is 0 after the fit keeps the default (logged)."""
    from usdskin_wrinkles.core.mechanics.activation import across_strains, curve_drive
    from usdskin_wrinkles.pipeline.plan import mesh_surface
    from usdskin_wrinkles.pipeline.strain_pass import MeshMechanics
    from usdskin_wrinkles.usd.curves import read_curves
    from usdskin_wrinkles.usd.discovered import author_full_drive
    from usdskin_wrinkles.usd.params import read_mesh_params

    if not curves:
        return {}
    poses = dict(curves)
    params = read_mesh_params(oprim)
    mine = [cp for cp in params.curves if cp.name in poses]
    res = int(params.resolution)
    surf = mesh_surface(md, rest, res)
    fitted = read_curves(mine, md, rest, surf.rasters, res, surf.scene_per_texel)
    mech = MeshMechanics.build(params, deformer, md, rest, fitted, jacobians=surf.jacobians)
    out = {}
    for cp, probe in zip(mine, mech.probes, strict=True):
        if probe is None:  # pragma: no cover - discover authors expressive curves
            continue
        drive = max(curve_drive(across_strains(probe.wrinkle_stretch(p)))
                    for p in poses[cp.name])
        if not drive > 0:
            log.warning("%s: curve %s: no drive under the fitted curve; fullDrive left "
                        "at its default", oprim.GetPath(), cp.name)
            out[cp.name] = float(cp.full_drive)
            continue
        out[cp.name] = author_full_drive(oprim, cp.name, drive)
    return out


def discover_stage(input_path: str | os.PathLike, output: str | os.PathLike,
                   prims: Sequence[str] | None = None, frames: str | None = None,
                   min_drive: float | None = None, max_curves: int | None = None,
                   targets: Sequence[Sequence[str]] | None = None,
                   spacing: float | None = None,
                   static_depth: float | None = None) -> DiscoverSummary:
    """Discover wrinkle curves on the meshes of ``input_path`` and write ``output``.

    Args:
        input_path: input stage (never written).
        output: new layer (.usda/.usdc/.usd) that sublayers the input.
        prims: mesh paths (default: every mesh with SkinWrinklesAPI).
        frames: ``A:B[:STEP]`` of the animation to use (default: blend-shape targets
            when the mesh has them, else the animated range).
        min_drive: least wrinkle drive (excess contraction beyond Poisson) of a line
            (default: the mesh's buckling onset strain ``ε_c = ¼·(3/r)^⅔`` from
            ``skinWrinkles:stiffnessRatio``, 11 % at the default: below it the skin does
            not buckle and the bake gives no height, so no line is worth authoring).
        max_curves: most lines per mesh and pose group (default: no limit; what a
            limit drops is reported).
        targets: groups of blend-shape names (``[["browInnerUp_L",
            "browInnerUp_R"]]``: one pose with both at full weight); default one group
            per target.
        spacing: distance between parallel lines, scene units (default: the mesh's
            buckling wavelength from ``skinWrinkles:skinThickness`` and
            ``skinWrinkles:stiffnessRatio``, :func:`line_spacing`; the curves then
            author no ``bandSize``, whose default is half that wavelength).
        static_depth: static furrow depth of the discovered curves, scene units
            (default None: 0, no furrow at rest).
    """
    from usdskin_wrinkles.core.discovery import discover
    from usdskin_wrinkles.pipeline import preflight as pre
    from usdskin_wrinkles.usd.authoring import new_sublayer, write_layer_atomic
    from usdskin_wrinkles.usd.deform import Deformer
    from usdskin_wrinkles.usd.discovered import (
        author_lines,
        open_layer_stage,
        select_meshes,
        skin_poisson_ratio,
    )
    from usdskin_wrinkles.usd.layer_stack import refuse_input_overlap
    from usdskin_wrinkles.usd.mesh_data import read_mesh
    from usdskin_wrinkles.usd.params import onset_strain, skin_layer, stage_meters_per_unit
    from usdskin_wrinkles.usd.stages import open_stage

    in_path = os.fspath(pre.check_input_path(input_path))
    out_path = os.fspath(pre.check_output_path(output))
    if min_drive is not None and not 0 < float(min_drive) < 1:
        raise WrinkleError(f"--min-drive: {min_drive} is outside (0, 1)")
    if max_curves is not None and int(max_curves) < 1:
        raise WrinkleError(f"--max-curves: {max_curves} is outside [1, inf)")
    if spacing is not None and not float(spacing) > 0:
        raise WrinkleError(f"--spacing: {spacing} is outside (0, inf)")
    if static_depth is not None and not float(static_depth) >= 0:
        raise WrinkleError(f"--static-depth: {static_depth} is outside [0, inf) "
                           "(skinWrinkles:curve:<name>:depth)")
    stage = open_stage(in_path)
    pre.check_stage(stage, in_path)
    # OUTPUT is no file of the input (root, sublayers, references, clips, symlinks)
    refuse_input_overlap(in_path, {"OUTPUT": out_path}, stage=stage)
    meshes = select_meshes(stage, prims, os.fspath(input_path))
    layer = new_sublayer(stage.GetRootLayer(), out_path)
    layer.documentation = "Wrinkle curves discovered by usdskin-wrinkles discover."
    out_stage = open_layer_stage(layer)
    summary = DiscoverSummary(output=Path(out_path))
    for prim in meshes:
        path = str(prim.GetPath())
        deformer = Deformer(prim)
        rest = deformer.rest_points()
        md = read_mesh(prim, rest_points=rest)
        if md.uv is None:
            raise WrinkleError("discover needs texture coordinates", prim=path,
                               attr=f"primvars:{md.uv_primvar}")
        mpu = stage_meters_per_unit(prim)
        skin = skin_layer(prim, mpu)
        gap = float(spacing) if spacing is not None else \
            line_spacing(skin["skinThickness"], skin["stiffnessRatio"])
        least = float(min_drive) if min_drive is not None else \
            onset_strain(skin["stiffnessRatio"])
        poisson = skin_poisson_ratio(prim)
        tris = md.weld[md.tris]
        oprim = out_stage.GetPrimAtPath(path)
        if not oprim.HasAPI("SkinWrinklesAPI"):
            oprim.ApplyAPI("SkinWrinklesAPI")
        summary.curves[path], summary.lines[path] = [], []
        pending: list[tuple[str, list]] = []  # (curve, its group's poses)
        for label, poses in _poses(prim, deformer, rest, frames, targets):
            try:
                found = discover(rest, tris, poses, gap, poisson=poisson,
                                 min_drive=least,
                                 max_curves=None if max_curves is None else int(max_curves))
            except ValueError as exc:
                raise WrinkleError(str(exc), prim=path) from None
            lines = found.lines
            prefix = "discovered" if label == "frames" else \
                "".join(ch if ch.isalnum() else "_" for ch in label) + "_"
            if not (prefix[0].isalpha() or prefix[0] == "_"):
                prefix = "t" + prefix  # an instance name must be an identifier
            authored = author_lines(oprim, md, lines, prefix=prefix,
                                    static_depth=float(static_depth or 0.0),
                                    author_band=spacing is not None)
            summary.lines[path] += lines
            summary.curves[path] += [(a.name, a.band, label) for a in authored]
            pending += [(a.name, poses) for a in authored]
            log.info("%s: %s: %d wrinkle line(s), %d curve(s), spacing %.4g", path, label,
                     len(lines), len(authored), gap)
            for reason, count in found.dropped.items():
                summary.dropped.append((path, label, reason, count))
                log.warning("%s: %s: dropped %d line(s): %s", path, label, count, reason)
            if not lines and found.peak_drive > NOISE_DRIVE:
                x, y, z = (float(v) for v in found.peak_at)
                msg = (f"compression but no wrinkle line: largest drive {found.peak_drive:.3g} "
                       f"at ({x:.4g}, {y:.4g}, {z:.4g}) (--min-drive {least:.3g})")
                summary.no_line.append((path, label, msg))
                log.warning("%s: %s: %s", path, label, msg)
        full = reference_drives(oprim, deformer, md, rest, pending)
        summary.full_drive.update({(path, n): v for n, v in full.items()})
    root = stage.GetRootLayer()
    write_layer_atomic(layer, out_path, sublayer_abs=root.realPath or root.identifier)
    return summary
