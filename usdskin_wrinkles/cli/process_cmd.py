"""``usdskin-wrinkles process``: bake static and dynamic wrinkles (DESIGN §5)."""

from __future__ import annotations

import argparse
import logging
import os

log = logging.getLogger("usdskin_wrinkles.cli.process")

FRAMES_HELP = ("frames to bake: A:B[:STEP] or a farm list (1001-1050, 1-100x2, 1,5,9, "
               "1-10,20); default: the stage's animated range ('all')")


def default_jobs() -> int:
    """The number of cores this process may run on (``os.sched_getaffinity``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "process",
        help="bake wrinkle textures, strain primvars and materials into a new layer",
        description="Read every mesh with SkinWrinklesAPI (or --prim), measure strain on "
        "each frame, and write height/normal textures plus an OUTPUT layer that "
        "sublayers INPUT. INPUT is never written. INPUT may be any identifier the asset "
        "resolver resolves to a local file; OUTPUT must be a writable local file.",
    )
    p.add_argument("input", metavar="INPUT", help="input stage")
    p.add_argument("-o", "--output", metavar="OUTPUT",
                   help="output layer (.usda: small root + <stem>.data.usdc)")
    p.add_argument("--textures", metavar="DIR",
                   help="texture folder (default: <OUTPUT stem>_textures beside OUTPUT)")
    p.add_argument("--frames", metavar="FRAMES", help=FRAMES_HELP)
    p.add_argument("--resolution", type=int, metavar="N",
                   help="texels per tile side (default: skinWrinkles:resolution)")
    p.add_argument("--format", choices=("exr", "png", "png8"), default="exr", dest="fmt",
                   help="exr: float height, half normal; png: 16-bit; png8: 8-bit normal "
                   "maps (16-bit heights). Every file is tagged raw (data, not colour)")
    p.add_argument("--mipmap", nargs="?", const="exr", choices=("exr", "tx"), default=None,
                   help="tiled, mipmapped EXR through OpenImageIO make_texture (as maketx "
                   "does), named .exr or, with 'tx', .tx")
    p.add_argument("--normal-convention", choices=("opengl", "directx"), default="opengl",
                   help="normal-map green: opengl (+Y = +t, default) or directx (flipped); "
                   "the material undoes it, so Storm shades both the same")
    # issue 23 (hostsout): checked by pipeline.outputs.output_options (one-line errors)
    p.add_argument("--normal-encoding", default="unsigned", metavar="{unsigned,signed}",
                   help="EXR normal maps: unsigned (default) n*0.5+0.5 in [0, 1] with the "
                   "material's scale 2 and bias -1, as PNG (Storm, Blender and MaterialX "
                   "all decode it); signed: [-1, 1] half floats (Blender misreads them)")
    p.add_argument("--guides", default="output", metavar="{output,layer,none}",
                   help="the guide BasisCurves: in the output (default), in a layer of "
                   "their own that the output sublayers (<stem>.guides.usdc), or none "
                   "(what usdchecker --arkit accepts)")
    p.add_argument("--displacement", choices=("none", "height"), default=None,
                   help="none (default): the normal map alone shows the wrinkles; height: "
                   "connect the height map to the material's displacement and author the "
                   "displacement bound for Karma, RenderMan and Arnold")
    p.add_argument("--material", choices=("preview", "materialx", "both"), default="preview",
                   help="the wrinkle network: UsdPreviewSurface (default), MaterialX "
                   "(ND_* nodes, outputs:mtlx:surface) instead, or both")
    p.add_argument("--masks", action="store_true",
                   help="also write per-frame RGBA engine masks (4 curves per image: band "
                   "weight x activation)")
    p.add_argument("--prim", action="append", metavar="PATH", dest="prims",
                   help="process this mesh (repeatable); default every SkinWrinklesAPI mesh")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes for the texture pass (bytes identical for any N; "
                   "default: the usable cores, os.sched_getaffinity)")
    p.add_argument("--smooth-radius", type=float, default=0.0, metavar="R",
                   help="area-weighted spatial average of the strain across each wrinkle "
                   "over a disc of radius R on the rest surface, scene units (0: off)")
    p.add_argument("--smooth", type=int, default=0, metavar="FRAMES",
                   help="centred moving average of curve heights over FRAMES (0: off)")
    p.add_argument("--no-layer", action="store_true",
                   help="farm chunk: write the textures only (no OUTPUT layer)")
    p.add_argument("--reuse-textures", action="store_true",
                   help="skip frames whose textures exist (final merge of farm chunks)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing OUTPUT, data layer or texture that "
                   "usdskin-wrinkles did not write (refused otherwise)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the strain pass and the bake as Dask tasks: tcp://HOST:PORT "
                   "of a running dask scheduler, its scheduler file (*.json), or local:N "
                   "for N local worker processes (needs pip install "
                   "'usdskin-wrinkles[dask]'; workers share the filesystem)")
    p.add_argument("--clips", type=int, metavar="CHUNK",
                   help="long shots: write the time samples as value clips of CHUNK frames "
                   "each (<stem>.clips/), assembled by the data layer (OUTPUT .usda)")
    p.add_argument("--no-validate", action="store_true",
                   help="skip UsdValidation of the output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from usdskin_wrinkles.core.errors import UsageError
    from usdskin_wrinkles.pipeline.frames import parse_frame_list
    from usdskin_wrinkles.pipeline.process import process_stage
    from usdskin_wrinkles.usd.inputs import check_local_output, has_scheme, local_input

    if args.output is None and not args.no_layer:
        raise UsageError("process: -o OUTPUT is required (or --no-layer with --textures)")
    jobs = default_jobs() if args.jobs is None else args.jobs
    if jobs < 1:
        raise UsageError("process: --jobs must be >= 1")
    if args.smooth < 0:
        raise UsageError(f"process: --smooth must be >= 0 frames, got {args.smooth}")
    if args.resolution is not None:
        from usdskin_wrinkles.usd.params import override_problem

        why = override_problem("SkinWrinklesAPI", "resolution", args.resolution)
        if why:  # the limit of skinWrinkles:resolution, which --resolution overrides
            raise UsageError(f"--resolution: {why}")
    if args.clips is not None and args.clips <= 0:
        raise UsageError(f"process: --clips must be >= 1 frames, got {args.clips}")
    if args.scheduler is not None:  # one line (install hint, bad address) before any work
        from usdskin_wrinkles.pipeline.dask_backend import parse_scheduler, require_dask

        parse_scheduler(args.scheduler)
        require_dask()
    frames = parse_frame_list(args.frames)  # one line on a bad list, before any work
    if args.mipmap and args.fmt != "exr":
        raise UsageError(f"process: --mipmap needs --format exr, got {args.fmt}")
    from usdskin_wrinkles.pipeline.process import DEFAULT_DISPLACEMENT

    displacement = args.displacement or DEFAULT_DISPLACEMENT
    # URIs are refused here; the processor checks (and makes) local folders itself
    for option, value in (("-o", args.output), ("--textures", args.textures)):
        if value is not None and has_scheme(str(value)):
            check_local_output(value, option)
    summary = process_stage(
        local_input(args.input), args.output, textures_dir=args.textures,
        frames=args.frames if frames is None else frames,
        resolution=args.resolution, fmt=args.fmt, prims=args.prims, jobs=jobs,
        smooth=args.smooth, smooth_radius=args.smooth_radius, write_layer=not args.no_layer,
        reuse_textures=args.reuse_textures, quiet=args.quiet,
        validate=not args.no_validate, force=args.force, displacement=displacement,
        mipmap={None: False, "exr": True, "tx": "tx"}[args.mipmap],
        normal_convention=args.normal_convention, masks=args.masks,
        material=args.material,
        scheduler=args.scheduler, clips=args.clips,
        normal_encoding=args.normal_encoding, guides=args.guides,
    )
    for (mesh, curve), h in sorted(summary.max_heights.items()):
        log.info("%s curve %s: max bulge height %.4g", mesh, curve, h)
    rc = 1 if summary.validation_errors else 0
    if args.json:
        from usdskin_wrinkles.cli.output import emit

        emit("process", {
            "input": args.input,
            "output": str(summary.output) if summary.output is not None else None,
            "layers": [str(p) for p in summary.layers],
            "textures": [str(p) for p in summary.textures],
            "frames": list(summary.frames), "meshes": list(summary.meshes),
            "curves": [{"mesh": mesh, "curve": curve, "max_height": float(h),
                        "heights": [float(x) for x in summary.curve_heights.get((mesh, curve),
                                                                                 [])],
                        "activation": [float(x) for x in
                                       summary.activations.get((mesh, curve), [])],
                        "activation_attr": f"skinWrinkles:curve:{curve}:activation"}
                       for (mesh, curve), h in sorted(summary.max_heights.items())],
            "masks": summary.masks,
            "material": {"displacement": displacement, "format": args.fmt,
                         "network": args.material,
                         "mipmap": bool(args.mipmap),
                         "normal_convention": args.normal_convention,
                         "normal_encoding": args.normal_encoding,
                         "guides": args.guides},
            "timings": {k: float(v) for k, v in summary.timings.items()},
            "validation": {"ran": not args.no_validate and not args.no_layer,
                           "errors": list(summary.validation_errors),
                           "input_errors": list(summary.input_validation_errors)},
        }, rc)
    return rc
