"""``simulate``: drive a skin mesh by its muscles and write time-sampled points (paper §3.2.1).

Every Mesh with at least one ``SkinMuscleAPI`` instance is read once by
:func:`usdskin_wrinkles.usd.skin_model.read_skin_model` (rest pose, topology, material,
muscles and their time-sampled ``contraction``, attachment).

Each frame is solved with :class:`usdskin_wrinkles.core.mechanics.biomech.SkinSimulator`
(warm-started from the previous frame). The result goes into a NEW layer OUTPUT
that sublayers INPUT by a relative path and copies its ``defaultPrim``,
``timeCodesPerSecond``, ``framesPerSecond``, start/end time codes, ``upAxis`` and
``metersPerUnit`` (shared :class:`usdskin_wrinkles.usd.output_layer.OutputLayer`):
time-sampled ``points`` and ``extent`` per frame
(:class:`usdskin_wrinkles.usd.skin_model.SimulatedPoints`), and ``skinWrinkles:restPoints``
(the rest pose used) when the input did not author it, so ``process`` measures
strain against the same rest pose. The topology is untouched. When OUTPUT ends
in ``.usda`` the samples go into ``<stem>.data.usdc`` beside it. INPUT is never
written; layers are saved atomically (temporary file + ``os.replace``).

Frames: ``frames="A:B[:STEP]"``; default the stage's time range when authored,
else the range of the contraction samples.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.core.mechanics.biomech import SkinSimulator
from usdskin_wrinkles.pipeline.progress import Progress

if TYPE_CHECKING:
    from usdskin_wrinkles.usd.skin_model import SkinModel

__all__ = ["simulate_stage", "SimulationSummary", "check_output_writable"]

log = logging.getLogger("usdskin_wrinkles.pipeline.simulate")


@dataclass
class SimulationSummary:
    """What a run did: written files, frames and per-frame solver statistics."""

    written: list[Path]
    frames: list[float]
    meshes: list[str]
    iterations: dict[str, list[int]] = field(default_factory=dict)
    residuals: dict[str, list[float]] = field(default_factory=dict)
    seconds: float = 0.0


def _frame_list(stage, models: list[SkinModel], frames) -> list[float]:
    from usdskin_wrinkles.pipeline.frames import parse_frame_list

    if frames is None or isinstance(frames, str):
        listed = parse_frame_list(frames)
        if listed is not None:
            return listed
        spec = None
    elif isinstance(frames, tuple):
        spec = frames
    else:
        return sorted({float(f) for f in frames})
    if spec is None:
        if stage.HasAuthoredTimeCodeRange():
            a, b, step = stage.GetStartTimeCode(), stage.GetEndTimeCode(), 1.0
        else:
            times = sorted({t for m in models for t in m.sample_times})
            if not times:
                raise WrinkleError("no frames to simulate: the stage has no time range and "
                                   "no contraction is time-sampled (use --frames A:B)",
                                   prim=models[0].path)
            a, b, step = times[0], times[-1], 1.0
    else:
        a, b, step = spec
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    out = [a + i * step for i in range(max(n, 0))]
    if not out:
        raise WrinkleError(f"--frames {frames!r} selects no frame")
    return out


def check_output_writable(output_path: str | os.PathLike) -> None:
    """Fail before any work when OUTPUT cannot be written.

    The folder of ``output_path`` must exist, be a folder and accept a new file: a
    temporary file is created there and removed again (the same operation the atomic
    save does at the end, so a read-only folder, a path under a regular file or a
    pseudo file system is reported before the solve, not after it).

    Raises:
        WrinkleError: one line naming OUTPUT and the problem.
    """
    out = Path(output_path)
    if out.is_dir():
        raise WrinkleError("OUTPUT is a folder, expected a layer file name",
                           attr=str(output_path))
    folder = out.resolve().parent
    if not folder.exists():
        raise WrinkleError(f"output folder {folder} does not exist", attr=str(output_path))
    if not folder.is_dir():
        raise WrinkleError(f"output folder {folder} is not a folder", attr=str(output_path))
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{out.stem}.probe.", dir=folder)
    except OSError as exc:
        raise WrinkleError(f"output folder {folder} is not writable: "
                           f"{exc.strerror or exc}", attr=str(output_path)) from None
    os.close(fd)
    os.unlink(probe)


def simulate_stage(input_path: str | os.PathLike, output_path: str | os.PathLike,
                   frames: str | tuple[float, float, float] | list[float] | None = None,
                   prims: list[str] | None = None, quiet: bool = False,
                   force: bool = False) -> SimulationSummary:
    """Simulate every muscle-driven mesh of INPUT and write OUTPUT.

    Args:
        input_path: input stage (never written).
        output_path: new layer (``.usdc`` recommended; ``.usda`` gets a ``.data.usdc``).
        frames: a ``--frames`` string (``"A:B[:STEP]"`` or a farm list such as
            ``"1-10,20"``, see :func:`~usdskin_wrinkles.pipeline.frames.parse_frame_list`),
            ``(A, B, STEP)`` or a list of time codes; default see module docstring.
        prims: restrict to these mesh paths.
        quiet: no progress on stderr.
        force: overwrite an existing OUTPUT or data layer this tool did not write.

    Returns:
        :class:`SimulationSummary`.

    Raises:
        WrinkleError: unreadable input, OUTPUT equal to INPUT, an OUTPUT folder that
            is missing or not writable (checked before the solve), no muscle-driven
            mesh, bad muscle/attachment data, a solve that does not converge.
    """
    from usdskin_wrinkles.usd.stages import open_stage

    t0 = _time.perf_counter()
    from usdskin_wrinkles.pipeline._lock import OutputLock
    from usdskin_wrinkles.pipeline.preflight import check_existing_outputs, check_stage
    from usdskin_wrinkles.usd.layer_stack import data_layer_path, refuse_input_overlap

    in_path = Path(input_path)
    if in_path.is_dir():
        raise WrinkleError("INPUT is a folder, expected a stage file", attr=str(in_path))
    if not in_path.is_file():
        raise WrinkleError("input stage not found", attr=str(in_path))
    stage = open_stage(str(in_path))
    check_stage(stage, in_path)
    check_output_writable(output_path)
    # the input is never written: OUTPUT and its data layer are no file of the input
    # (sublayer, reference, payload, clip, through symlinks); issue 11
    refuse_input_overlap(in_path, {"OUTPUT": Path(output_path),
                                   "the data layer": data_layer_path(output_path)},
                         stage=stage)
    check_existing_outputs([Path(output_path).absolute(), data_layer_path(output_path)],
                           force)
    with OutputLock(output_path):
        return _simulate(stage, in_path, output_path, frames, prims, quiet, t0)


def _simulate(stage, in_path, output_path, frames, prims, quiet, t0) -> SimulationSummary:
    from usdskin_wrinkles.usd.output_layer import OutputLayer
    from usdskin_wrinkles.usd.skin_model import SimulatedPoints, muscle_meshes, read_skin_model

    wanted = set(prims or [])
    models = [read_skin_model(prim) for prim in muscle_meshes(stage, wanted)]
    if not models:
        raise WrinkleError("no Mesh with SkinMuscleAPI found" + (
            f" among {sorted(wanted)}" if wanted else ""), attr=str(in_path))
    frame_list = _frame_list(stage, models, frames)

    out = OutputLayer(in_path, output_path, stage, tool="simulate")
    out.root.comment = "Written by usdskin-wrinkles simulate; sublayers the input."
    if not stage.HasAuthoredTimeCodeRange():
        out.root.startTimeCode = frame_list[0]
        out.root.endTimeCode = frame_list[-1]
    summary = SimulationSummary(written=[], frames=frame_list, meshes=[m.path for m in models])
    for model in models:
        progress = Progress(len(frame_list), quiet, f"simulate {model.path}")
        sim = SkinSimulator(model.rest, model.faces, model.attachment, model.muscles,
                            youngs_modulus=model.youngs_modulus,
                            poisson_ratio=model.poisson_ratio, prim=model.path)
        samples = SimulatedPoints(out, model)
        its, res = [], []
        for t in frame_list:
            result = sim.solve(model.contractions(t), frame=t)
            pts = result.points.astype(np.float32)
            if not np.isfinite(pts).all():  # pragma: no cover - solve() already checks
                raise WrinkleError("solve produced NaN", prim=model.path, attr="points",
                                   frame=t)
            samples.write(t, pts)
            its.append(result.iterations)
            res.append(result.residual)
            log.debug("%s frame %g: %d iterations, residual %.2g", model.path, t,
                      result.iterations, result.residual)
            progress.step()
        summary.iterations[model.path] = its
        summary.residuals[model.path] = res
        log.info("%s: %d frames, %d-%d iterations per frame, max residual %.2g", model.path,
                 len(frame_list), min(its), max(its), max(res))
    summary.written = out.save()
    summary.seconds = _time.perf_counter() - t0
    log.info("wrote %s", ", ".join(str(p) for p in summary.written))
    return summary
