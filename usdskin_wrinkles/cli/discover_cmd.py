"""``usdskin-wrinkles discover``: find wrinkle curves in the deformation (issue 13, 21)."""

from __future__ import annotations

import argparse

from usdskin_wrinkles.core.errors import UsageError

_NO_VALUE = object()


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "discover",
        help="find wrinkle curves where the skin compresses and author them in a new layer",
        description="From the deformation of each mesh (its blend-shape targets, or the "
        "frames of its animation), find where the skin would carry compressive stress "
        "(the drive max(0, -(e2 + nu*e1)) of the principal strains e1 >= e2, nu the "
        "mesh's skinWrinkles:poissonRatio), trace wrinkle lines across the compression "
        "one spacing apart and author them as SkinWrinkleCurveAPI instances (uvPoints, "
        "bandSize = spacing/2, depth 0, fullDrive) in OUTPUT, a new layer that sublayers "
        "INPUT. INPUT is never written; `process OUTPUT` bakes the curves.",
    )
    p.add_argument("input", metavar="INPUT", help="input stage")
    p.add_argument("-o", "--output", metavar="OUTPUT", required=True,
                   help="new layer (.usda/.usdc/.usd) that sublayers INPUT")
    p.add_argument("--prim", action="append", metavar="PATH", dest="prims",
                   help="mesh to analyse (repeatable); default every SkinWrinklesAPI mesh")
    p.add_argument("--frames", metavar="A:B[:STEP]",
                   help="use these frames of the animation (default: one pose per "
                   "blend-shape target when the mesh has them, else the animated range)")
    p.add_argument("--targets", action="append", metavar="A[+B...]",
                   help="blend-shape target group (repeatable): the targets joined by + "
                   "at full weight form one pose; default one pose per target")
    p.add_argument("--min-drive", "--min-compression", type=float, default=None,
                   metavar="C", dest="min_drive",
                   help="least wrinkle drive (contraction beyond the Poisson contraction) "
                   "of a line (default: the skin's buckling onset strain, 11 %% at the "
                   "default stiffness ratio)")
    p.add_argument("--spacing", type=float, default=None, metavar="S",
                   help="distance between parallel lines, scene units (default: the skin's "
                   "buckling wavelength from skinThickness and stiffnessRatio; an explicit "
                   "value also authors bandSize = S/2)")
    p.add_argument("--max-curves", type=int, default=None, metavar="N",
                   help="most wrinkle lines per mesh and pose (default: no limit); what "
                   "it drops is reported")
    p.add_argument("--static-depth", nargs="?", type=float, default=None,
                   const=_NO_VALUE, metavar="D",
                   help="give the discovered curves a static furrow of depth D, scene "
                   "units (default: none, depth 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import logging

    from usdskin_wrinkles.pipeline.discover import discover_stage

    if args.static_depth is _NO_VALUE:
        raise UsageError("--static-depth: needs a depth D (scene units), e.g. "
                           "--static-depth 0.01")
    targets = [t.split("+") for t in args.targets] if args.targets else None
    s = discover_stage(args.input, args.output, prims=args.prims, frames=args.frames,
                       min_drive=args.min_drive, max_curves=args.max_curves,
                       targets=targets, spacing=args.spacing,
                       static_depth=args.static_depth)
    log = logging.getLogger("usdskin_wrinkles.cli.discover")
    for mesh, curves in s.curves.items():
        log.info("%s: %d curve(s): %s", mesh, len(curves),
                 ", ".join(f"{n} (band {b:.3g}, {lbl})" for n, b, lbl in curves) or "none")
    log.info("wrote %s", s.output)
    if getattr(args, "json", False):
        from usdskin_wrinkles.cli.output import emit

        emit("discover", {
            "input": args.input, "output": str(s.output),
            "curves": [{"mesh": mesh, "curve": n, "band_size": float(b), "pose": lbl,
                        "full_drive": float(s.full_drive[(mesh, n)])}
                       for mesh, cs in s.curves.items() for n, b, lbl in cs],
            "dropped": [{"mesh": m, "pose": p, "reason": r, "count": int(c)}
                        for m, p, r, c in s.dropped],
            "no_line": [{"mesh": m, "pose": p, "message": msg} for m, p, msg in s.no_line]})
    return 0
