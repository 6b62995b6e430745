"""``usdskin-wrinkles apply``: author the skin-wrinkle schemas from the shell."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from usdskin_wrinkles.core.errors import UsageError

HELP = "apply SkinWrinklesAPI (and curves or a muscle) to a Mesh"

DESCRIPTION = """\
Apply SkinWrinklesAPI to the Mesh PRIM of STAGE, optionally with
SkinWrinkleCurveAPI instances (one per --curve group, or from --curves-file) and
one SkinMuscleAPI (--muscle) instance, and set properties. The opinions go
into a new layer OUT that sublayers STAGE (-o OUT; relative path; defaultPrim,
timeCodesPerSecond, framesPerSecond, start/end, upAxis and metersPerUnit
copied), or into STAGE itself with --in-place; without either, apply refuses
and writes nothing. An existing OUT that already sublayers STAGE is updated.
A muscle on a mesh without primvars:skinWrinkles:attachment (the bone
attachment simulate needs) gets one: --attachment border (the default: 1 on
the mesh's border vertices, 0.001 elsewhere) or a weight in (0, 1] on every
vertex. The result is validated before anything is written; on any problem
one error line is printed, the exit status is non-zero and no file is
touched."""

EPILOG = """\
property names (--set NAME=VALUE), with or without the 'skinWrinkles:' prefix:
  micro:levels=3            a SkinWrinklesAPI property
  bandSize=0.4              a curve (muscle) property goes to --curve (--muscle)
  curve:brow:bandSize=0.4   a named curve instance (applied if missing)
  muscle:jaw:radius=2       a named muscle instance (applied if missing)
  muscle:jaw:contraction@24=1   NAME@TIME=VALUE authors a time sample
values are parsed by the property's USD type: ints, floats, true/false,
tokens (checked against allowedTokens), strings, asset paths, tuples 'x,y,z',
arrays 'x,y,z;x,y,z' (scalar arrays also '1,2,3'); a relationship takes prim
paths separated by ','. Negative numbers work as typed: --points "-3,7,1;..."
(or --points=-3,7,1;...).

several curves in one call: repeat '--curve NAME (--uv-points|--points) ...
[--set PROP=VALUE ...]' groups; a --set after the second or a later --curve
belongs to that curve. Or --curves-file curves.json / curves.csv:
  JSON  [{"name": "brow", "uv_points": [[0.2, 0.8], [0.8, 0.8]],
          "set": {"bandSize": 0.4}}, ...]   ("points" for mesh space)
  CSV   curve,u,v  (or curve,x,y,z): one row per control point, grouped by curve

examples:
  usdskin-wrinkles apply face.usda /Face --set micro:levels=3 -o face_wrinkles.usda
  usdskin-wrinkles apply face.usda /Face --curve brow \\
      --uv-points "0.2,0.8;0.5,0.85;0.8,0.8" --set bandSize=0.4 -o face_wrinkles.usda
  usdskin-wrinkles apply face.usda /Face --curve brow --uv-points "0.2,0.8;0.8,0.8" \\
      --curve crow --uv-points "0.1,0.5;0.1,0.6" --set bandSize=0.2 -o face_wrinkles.usda
  usdskin-wrinkles apply face.usda /Face --muscle frontalis \\
      --path "0,9,1;0,12,1" --set muscle:frontalis:contraction@10=0.8 -o face_wrinkles.usda
"""


class _Groups:
    """Collects ``--curve`` groups: each --curve starts one; --uv-points/--points and
    (from the second group on) --set go to the latest group."""

    @staticmethod
    def groups(namespace: argparse.Namespace) -> list[dict]:
        if getattr(namespace, "curve_groups", None) is None:
            namespace.curve_groups = []
        return namespace.curve_groups


class _CurveAction(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        groups = _Groups.groups(namespace)
        pending = getattr(namespace, "pending_points", None)
        group = {"name": values, "uv_points": None, "points": None, "sets": []}
        if not groups and pending:
            group[pending[0]] = pending[1]
            namespace.pending_points = None
        groups.append(group)


class _PointsAction(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        key = "uv_points" if option_string == "--uv-points" else "points"
        groups = _Groups.groups(namespace)
        if not groups:
            if getattr(namespace, "pending_points", None):
                parser.error("give one --uv-points or --points per --curve")
            namespace.pending_points = (key, values)
            return
        group = groups[-1]
        if group["uv_points"] is not None or group["points"] is not None:
            parser.error(f"--curve {group['name']} already has control points: start a new "
                         "--curve NAME group for the next curve")
        group[key] = values


class _SetAction(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        groups = _Groups.groups(namespace)
        if len(groups) >= 2:
            groups[-1]["sets"].append(values)
        else:
            namespace.sets.append(values)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "apply", help=HELP, description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("stage", metavar="STAGE", help="input stage (.usda/.usdc/.usd)")
    parser.add_argument("prim", metavar="PRIM", help="path of the Mesh prim, e.g. /Face")
    parser.add_argument("--set", dest="sets", metavar="NAME=VALUE", action=_SetAction,
                        default=[], help="set a property (repeatable; see below)")
    parser.add_argument("--curve", metavar="NAME", action=_CurveAction, dest="curve_groups",
                        default=None,
                        help="apply SkinWrinkleCurveAPI:NAME (a wrinkle line; repeatable)")
    parser.add_argument("--uv-points", metavar="U,V;U,V;...", action=_PointsAction,
                        dest="pending_points", default=None,
                        help="control points of the latest --curve, in texture space")
    parser.add_argument("--points", metavar="X,Y,Z;...", action=_PointsAction,
                        dest="pending_points", default=None,
                        help="control points of the latest --curve on the rest surface "
                        "(mesh space)")
    parser.add_argument("--curves-file", metavar="FILE",
                        help="more curves from a .json or .csv file (see below)")
    parser.add_argument("--muscle", metavar="NAME", help="apply SkinMuscleAPI:NAME")
    parser.add_argument("--path", metavar="X,Y,Z;...",
                        help="muscle fibre path, origin to insertion (mesh space)")
    parser.add_argument("--attachment", metavar="border|WEIGHT",
                        help="author primvars:skinWrinkles:attachment, the bone attachment "
                        "simulate needs: 'border' (1 on the border vertices, 0.001 "
                        "elsewhere; the default for a new --muscle on a mesh without one) or "
                        "a weight in (0, 1] on every vertex")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("-o", "--output", metavar="OUT",
                       help="new layer to write (sublayers STAGE; STAGE is never written)")
    where.add_argument("--in-place", action="store_true",
                       help="edit STAGE's root layer itself (one of -o and --in-place is "
                       "required)")
    parser.set_defaults(func=run)


def _points_text(value, where: str) -> str:
    if isinstance(value, str):
        return value
    try:
        return ";".join(",".join(repr(float(c)) for c in p) for p in value)
    except (TypeError, ValueError):
        raise UsageError(f"{where}: expected a list of [u, v] / [x, y, z] points") from None


def read_curves_file(path: str) -> list:
    """CurveSpecs from a JSON or CSV file (formats in ``apply --help``). UsageError on a bad
    file, with one line naming the file and the problem."""
    from usdskin_wrinkles.usd.authoring import CurveSpec

    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"--curves-file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:  # a binary file, or one cut in a character
        raise UsageError(f"--curves-file {path}: not UTF-8 text (byte {exc.start}): "
                         "expected JSON or CSV") from None
    if "\x00" in text:
        raise UsageError(f"--curves-file {path}: binary data (a NUL byte at character "
                         f"{text.index(chr(0))}): expected JSON or CSV")
    specs = []
    if file.suffix.lower() == ".csv":
        rows = list(csv.reader(text.splitlines()))
        if not rows:
            raise UsageError(f"--curves-file {path}: empty file")
        head = [c.strip().lower() for c in rows[0]]
        if head not in (["curve", "u", "v"], ["curve", "x", "y", "z"]):
            raise UsageError(f"--curves-file {path}: header must be 'curve,u,v' or "
                             f"'curve,x,y,z', got {','.join(rows[0])!r}")
        key = "uv_points" if head[1] == "u" else "points"
        grouped: dict[str, list[str]] = {}
        for n, row in enumerate(rows[1:], start=2):
            if not row or not "".join(row).strip():
                continue
            if len(row) != len(head):
                raise UsageError(f"--curves-file {path}: line {n} has {len(row)} fields, "
                                 f"expected {len(head)}")
            grouped.setdefault(row[0].strip(), []).append(",".join(c.strip() for c in row[1:]))
        for name, pts in grouped.items():
            specs.append(CurveSpec(name=name, **{key: ";".join(pts)}))
        return specs
    try:
        body = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"--curves-file {path}: not JSON ({exc.msg}, line {exc.lineno})"
                         ) from None
    items = body.get("curves") if isinstance(body, dict) else body
    if not isinstance(items, list):
        raise UsageError(f"--curves-file {path}: expected a list of curves or "
                         '{"curves": [...]}')
    for k, item in enumerate(items):
        where = f"--curves-file {path}: curve {k}"
        if not isinstance(item, dict) or not isinstance(item.get("name"), str):
            raise UsageError(f"{where}: each curve needs a \"name\"")
        unknown = set(item) - {"name", "uv_points", "points", "set"}
        if unknown:
            raise UsageError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
        sets = item.get("set", {})
        if not isinstance(sets, dict):
            raise UsageError(f"{where}: \"set\" must be an object of property: value")
        specs.append(CurveSpec(
            name=item["name"],
            uv_points=_points_text(item["uv_points"], where) if "uv_points" in item else None,
            points=_points_text(item["points"], where) if "points" in item else None,
            sets=tuple(f"{k2}={_value_text(v)}" for k2, v in sets.items())))
    return specs


def _value_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return ";".join(",".join(str(c) for c in v) if isinstance(v, list) else str(v)
                        for v in value)
    return str(value)


def run(args: argparse.Namespace) -> int:
    from usdskin_wrinkles.usd.authoring import CurveSpec, apply

    groups = list(args.curve_groups or [])
    pending = getattr(args, "pending_points", None)
    if pending and not groups:
        raise UsageError("--uv-points/--points need --curve NAME")
    first = groups[0] if groups else {"name": None, "uv_points": None, "points": None}
    extra = [CurveSpec(g["name"], g["uv_points"], g["points"], tuple(g["sets"]))
             for g in groups[1:]]
    if args.curves_file:
        extra += read_curves_file(args.curves_file)
    names = [n for n in [first["name"]] + [s.name for s in extra] if n]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"curve {dup[0]!r} is given twice")
    if args.output is None and not args.in_place:
        raise UsageError(f"{args.stage}: give -o OUT (a new layer that sublayers it) or "
                         "--in-place to edit it; nothing written")
    if args.output is not None:
        from usdskin_wrinkles.usd.inputs import check_local_output, has_scheme

        if has_scheme(str(args.output)):
            check_local_output(args.output)
    result = apply(args.stage, args.prim, sets=args.sets, curve=first["name"],
                   uv_points=first["uv_points"], points=first["points"], muscle=args.muscle,
                   path=args.path, output=args.output, curves=extra,
                   in_place=args.in_place, attachment=args.attachment)
    if args.json:
        from usdskin_wrinkles.cli.output import emit

        emit("apply", {"layer": result.layer, "prim": result.prim,
                       "in_place": result.in_place, "applied": result.applied,
                       "authored": result.authored, "blocked": result.blocked,
                       "warnings": [{"severity": i.severity, "prim": i.prim,
                                     "property": i.property, "message": i.message,
                                     "name": i.name} for i in result.warnings]})
    elif not args.quiet:
        print(result.summary(), file=sys.stdout)
    return 0
