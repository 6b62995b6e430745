"""``usdskin-wrinkles process``: bake static and dynamic wrinkles (DESIGN §5)."""

from __future__ import annotations

import argparse
import logging

from usdskin_wrinkles.pipeline.options import add_arguments

log = logging.getLogger("usdskin_wrinkles.cli.process")

__all__ = ["register", "run"]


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
    add_arguments(p)  # one flag per field of pipeline.options.ProcessOptions
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from usdskin_wrinkles.core.errors import UsageError, WrinkleError
    from usdskin_wrinkles.pipeline.options import from_namespace, is_usage, validate
    from usdskin_wrinkles.pipeline.process import process_stage
    from usdskin_wrinkles.usd.inputs import check_local_output, has_scheme, local_input

    try:  # the one check of every option
        opts = validate(from_namespace(args, quiet=args.quiet))
    except WrinkleError as exc:
        if is_usage(exc):  # exit status 2, like argparse's own
            raise UsageError(f"process: {exc}") from None
        raise
    if args.output is None and opts.write_layer:
        raise UsageError("process: -o OUTPUT is required (or --no-layer with --textures)")
    # URIs are refused here; the processor checks (and makes) local folders itself
    for option, value in (("-o", args.output), ("--textures", opts.textures_dir)):
        if value is not None and has_scheme(str(value)):
            check_local_output(value, option)
    summary = process_stage(local_input(args.input), args.output, opts)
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
            "material": {"displacement": opts.displacement, "format": opts.fmt,
                         "network": opts.material,
                         "mipmap": bool(opts.mipmap),
                         "normal_convention": opts.normal_convention,
                         "normal_encoding": opts.normal_encoding,
                         "guides": opts.guides},
            "timings": {k: float(v) for k, v in summary.timings.items()},
            "validation": {"ran": opts.validate and opts.write_layer,
                           "errors": list(summary.validation_errors),
                           "input_errors": list(summary.input_validation_errors)},
        }, rc)
    return rc
