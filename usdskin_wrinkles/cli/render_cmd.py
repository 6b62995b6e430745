"""``usdskin-wrinkles render``: PNG previews of a stage with real Storm, headless.

    usdskin-wrinkles render STAGE -o OUTDIR [--frames FRAMES | --time T ...]
        [--camera PATH] [--frame-all] [--size WxH]
        [--light-dir x,y,z|auto|grazing|camera|none] [--faceted]
        [--view-dir x,y,z] [--purpose render|proxy|guide ...] [--complexity C]
        [--linear] [--prefix NAME] [--timeout S] [--render-python PY]
    usdskin-wrinkles render --setup

Prints the path of every image written. The work runs in the render venv:
``--render-python``, else ``$USDSKIN_WRINKLES_RENDER_PYTHON``, else the venv under the
user cache that ``render --setup`` makes; see docs/render.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from usdskin_wrinkles.core.errors import UsageError

#: The --light-dir words (the rest is x,y,z); the same as render.storm.LIGHT_MODES.
LIGHT_MODES = ("auto", "grazing", "camera", "none")


def parse_frames(text: str) -> list[float]:
    """``--frames`` → time codes: ``A:B[:STEP]`` (inclusive, STEP > 0, default 1), a single
    ``A``, or a render-farm list (``1001-1050``, ``1-100x2``, ``1,5,9``, ``1-10,20``); see
    :func:`usdskin_wrinkles.pipeline.frames.parse_frame_list`."""
    from usdskin_wrinkles.pipeline.frames import parse_frame_list

    frames = parse_frame_list(text)
    if frames is None:
        raise UsageError(f"--frames {text!r}: expected A:B[:STEP] or a frame list")
    return frames


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` (or a single ``N`` for a square image) → (width, height)."""
    parts = text.lower().split("x")
    try:
        dims = [int(p) for p in parts]
    except ValueError:
        raise UsageError(f"--size {text!r}: expected WxH, e.g. 512x512") from None
    if len(dims) == 1:
        dims = dims * 2
    if len(dims) != 2 or min(dims) < 1:
        raise UsageError(f"--size {text!r}: expected WxH with positive integers")
    return dims[0], dims[1]


def parse_vector(text: str, option: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise UsageError(f"{option} {text!r}: expected x,y,z") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values) or not any(values):
        raise UsageError(f"{option} {text!r}: expected three numbers x,y,z, not all zero")
    return values  # type: ignore[return-value]


def render(
    stage: str | Path,
    output: str | Path,
    frames: str | None = None,
    time: Sequence[float] | None = None,
    camera: str | None = None,
    size: str | tuple[int, int] = (512, 512),
    light_dir: str | Sequence[float] = "auto",
    view_dir: str | Sequence[float] | None = None,
    purpose: Sequence[str] | None = None,
    complexity: float = 1.0,
    linear: bool = False,
    prefix: str | None = None,
    timeout: float = 600.0,
    show_progress: bool = False,
    render_python: str | None = None,
    view: str | None = None,
    frame_all: bool = False,
    faceted: bool = False,
) -> list[Path]:
    """Python form of ``usdskin-wrinkles render`` (same parameters); returns the
    PNG paths. ``frames`` is ``A:B[:STEP]``; ``time`` a list of time codes;
    neither: the stage's start time (or the default time). Every argument is checked
    before the render worker starts."""
    from usdskin_wrinkles.render import render_stage

    if frames is not None and time:
        raise UsageError("give --frames or --time, not both")
    times = parse_frames(frames) if frames is not None else (list(time) if time else None)
    width, height = parse_size(size) if isinstance(size, str) else size
    if isinstance(light_dir, str) and light_dir not in LIGHT_MODES:
        light_dir = parse_vector(light_dir, "--light-dir")
    if isinstance(view_dir, str):
        view_dir = parse_vector(view_dir, "--view-dir")
    if not (math.isfinite(complexity) and 1.0 <= complexity <= 2.0):
        raise UsageError(f"--complexity {complexity:g}: must lie in [1.0, 2.0]")
    if not (math.isfinite(timeout) and timeout > 0):
        raise UsageError(f"--timeout {timeout:g}: must be a positive number of seconds")
    out = Path(output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {out}: exists and is not a folder (-o names the folder the "
                         "images go into)")

    progress = None
    if show_progress:
        from usdskin_wrinkles.pipeline.progress import Progress

        bars: dict[str, Progress] = {}

        def progress(done: int, total: int) -> None:
            bar = bars.setdefault("bar", Progress(total, False, "render", unit="images"))
            bar.step(done - bar.n)

    return render_stage(
        stage, output, times=times, camera=camera, width=width, height=height,
        light_dir=light_dir, view_dir=view_dir,
        purposes=tuple(purpose) if purpose else ("render",), complexity=complexity,
        color_correction="disabled" if linear else "sRGB", prefix=prefix, timeout=timeout,
        progress=progress, python=render_python, view=view,
        frame="all" if frame_all else "wrinkles", smooth=not faceted,
    )


def _run(args: argparse.Namespace) -> int:
    if args.setup:
        from usdskin_wrinkles.render.storm import render_available, setup_render_venv

        def say(line: str) -> None:
            print(line, file=sys.stderr, flush=True)

        python = setup_render_venv(args.render_python_venv, quiet=args.quiet,
                                   progress=None if args.quiet else say)
        ok, why = render_available(python)
        if args.json:
            from usdskin_wrinkles.cli.output import emit

            emit("render", {"stage": "", "images": [], "python": str(python), "storm": why,
                            **({} if ok else {"error": why})}, 0 if ok else 1)
        else:
            print(python)
        if not ok:
            print(f"usdskin-wrinkles: error: {why}", file=sys.stderr)
        return 0 if ok else 1
    if args.stage is None or args.output is None:
        raise UsageError("render: STAGE and -o OUTDIR are required (or --setup)")
    paths = render(args.stage, args.output, frames=args.frames, time=args.time,
                   camera=args.camera, size=args.size, light_dir=args.light_dir,
                   view_dir=args.view_dir, purpose=args.purpose, complexity=args.complexity,
                   linear=args.linear, prefix=args.prefix, timeout=args.timeout,
                   show_progress=not args.quiet, render_python=args.render_python,
                   view=args.view, frame_all=args.frame_all, faceted=args.faceted)
    if args.json:
        from usdskin_wrinkles.cli.output import emit

        emit("render", {"stage": args.stage, "images": [str(p) for p in paths]})
        return 0
    for path in paths:
        print(path)
    return 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "render",
        help="render PNG previews of a stage with Storm (headless)",
        description="Render PNG previews of STAGE with real Storm (Hydra), headless, "
        "through the render venv (make render-env). Writes OUTDIR/<prefix>.<frame>.png "
        "and OUTDIR/<prefix>.render.json (camera matrices per image); prints the PNG "
        "paths. The stage is never written. The render venv is --render-python, else "
        "$USDSKIN_WRINKLES_RENDER_PYTHON, else the venv `render --setup` makes under "
        "${XDG_CACHE_HOME:-~/.cache}/usdskin-wrinkles/render-venv.",
    )
    parser.add_argument("stage", nargs="?", help="stage to render (.usd, .usda, .usdc, .usdz)")
    parser.add_argument("-o", "--output", metavar="OUTDIR",
                        help="folder for the PNG images (required unless --setup)")
    parser.add_argument("--setup", action="store_true",
                        help="create the render venv under the user cache (pip install "
                        "bpy, numpy, PyOpenGL), check Storm, print its Python")
    parser.add_argument("--venv", dest="render_python_venv", metavar="DIR",
                        help="with --setup: make the venv in DIR instead")
    parser.add_argument("--render-python", metavar="PY",
                        help="the render venv's Python (default: "
                        "$USDSKIN_WRINKLES_RENDER_PYTHON, else the managed venv)")
    when = parser.add_mutually_exclusive_group()
    when.add_argument("--frames", metavar="FRAMES",
                      help="frames: A:B[:STEP] or a farm list (1001-1050, 1-100x2, 1,5,9); "
                      "default: the stage's start time")
    when.add_argument("--time", type=float, action="append", metavar="T",
                      help="a time code to render (repeatable)")
    parser.add_argument("--camera", metavar="PATH",
                        help="UsdGeom.Camera prim to render through (default: a camera "
                        "framing the wrinkled skin of the processed meshes, or the whole "
                        "stage when nothing wrinkles)")
    parser.add_argument("--frame-all", action="store_true",
                        help="frame the whole stage instead of the wrinkled skin")
    parser.add_argument("--size", default="512x512", metavar="WxH",
                        help="image size in pixels (default 512x512)")
    parser.add_argument("--light-dir", default="auto", metavar="x,y,z",
                        help="world direction towards one distant light; 'auto' (default: "
                        "a key from the upper left, a fill and a rim), "
                        "'grazing' (one harsh light from the upper left, shows every "
                        "bump), 'camera' (head light) or 'none' (the stage's own lights)")
    parser.add_argument("--faceted", action="store_true",
                        help="draw the processed meshes as authored (default: smooth "
                        "normals, catmullClark in the render's session layer)")
    parser.add_argument("--view-dir", metavar="x,y,z",
                        help="direction from the scene towards the framing camera "
                        "(default +Z, or -Y for Z-up stages)")
    parser.add_argument("--purpose", action="append", choices=("render", "proxy", "guide"),
                        help="purposes to draw besides default (repeatable; default render)")
    parser.add_argument("--view", choices=("shaded", "compression", "activation"),
                        default=None,
                        help="select this skinWrinklesView variant on every processed mesh "
                        "(compression: a colour ramp of the strain primvar; activation: "
                        "bands coloured by their curves' activation)")
    parser.add_argument("--complexity", type=float, default=1.0,
                        help="Storm refinement complexity, 1.0 to 2.0 (default 1.0)")
    parser.add_argument("--linear", action="store_true",
                        help="write linear values (no sRGB display transform)")
    parser.add_argument("--prefix", help="image name prefix (default: the stage's name)")
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="seconds before the render is abandoned (default 600)")
    parser.set_defaults(func=_run)
    return parser


__all__ = ["parse_frames", "parse_size", "parse_vector", "register", "render"]
