"""Author the skin-wrinkle schemas on a mesh: the engine of ``usdskin-wrinkles apply``.

:func:`apply` opens a stage, applies ``SkinWrinklesAPI`` (and, on request, one
``SkinWrinkleCurveAPI`` and one ``SkinMuscleAPI`` instance) to a Mesh, sets
properties from ``NAME=VALUE`` strings parsed by the property's Sdf value type,
validates the composed result with our validators, and only then writes, atomically:

* with ``output``: a layer ``output`` that sublayers the input by a relative
  path and copies its ``defaultPrim``, ``timeCodesPerSecond``,
  ``framesPerSecond``, start/end time codes, ``upAxis`` and ``metersPerUnit``
  (an existing ``output`` that already sublayers the input is updated);
* with ``in_place=True`` (``--in-place``) instead: the input's root layer, in place.

Without either it refuses in one line and writes nothing: the tool never writes its
input unless asked to.

Any problem raises :class:`~usdskin_wrinkles.core.errors.WrinkleError` with one line
naming the prim, the property and the problem, and nothing is written.

Property names (``NAME`` in ``NAME=VALUE``), with or without the
``skinWrinkles:`` prefix:

* ``micro:levels``, ``bandSize``... a base name. SkinWrinklesAPI names come
  first; a curve or muscle name applies to the instance given by ``curve`` or
  ``muscle``.
* ``curve:<wrinkle>:<name>`` / ``muscle:<muscle>:<name>``: a named instance,
  applied when missing.
* ``NAME@TIME=VALUE`` sets a time sample (only non-uniform properties, e.g.
  ``muscle:jaw:contraction@24=1``).

Values: numbers (``3``, ``0.25``), booleans (``true``/``false``), tokens
(checked against ``allowedTokens``), strings and asset paths as written, tuples
as ``x,y,z`` and arrays as ``x,y,z;x,y,z`` (scalar arrays also ``1,2,3``);
a relationship takes prim paths separated by ``,``.
"""

from __future__ import annotations

import difflib
import logging
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pxr import Sdf, Tf, Usd, UsdGeom

from usdskin_wrinkles.core.atomic import fsync_dir, fsync_file
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.usd.schema import (
    NAMESPACE,
    PropertyInfo,
    SkinMuscleAPI,
    SkinWrinkleCurveAPI,
    SkinWrinklesAPI,
)
from usdskin_wrinkles.usd.stages import open_stage, usd_error_text
from usdskin_wrinkles.usd.validation import Issue, validate_prim

__all__ = [
    "ApplyResult",
    "CurveSpec",
    "apply",
    "author",
    "parse_value",
    "parse_tuples",
    "resolve_property",
    "new_sublayer",
    "write_layer_atomic",
]

log = logging.getLogger("usdskin_wrinkles.usd.authoring")

# layer metadata copied from the input's root layer into a new output layer
_COPIED_METADATA = ("defaultPrim", "timeCodesPerSecond", "framesPerSecond",
                    "startTimeCode", "endTimeCode", "upAxis", "metersPerUnit")


@dataclass(frozen=True)
class CurveSpec:
    """One curve for :func:`apply`'s ``curves``: instance ``name``, its control points
    (``uv_points`` ``"u,v;u,v;..."`` or ``points`` ``"x,y,z;..."``) and ``sets``, the
    ``NAME=VALUE`` strings of its own properties (bare names go to this curve)."""

    name: str
    uv_points: str | None = None
    points: str | None = None
    sets: tuple[str, ...] = ()


@dataclass
class ApplyResult:
    """What :func:`apply` did: the layer it wrote and the opinions in it."""

    layer: str
    prim: str
    applied: list[str] = field(default_factory=list)
    authored: list[str] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)
    warnings: list[Issue] = field(default_factory=list)
    in_place: bool = False
    notes: list[str] = field(default_factory=list)  # e.g. the attachment it derived

    def summary(self) -> str:
        lines = [f"wrote {self.layer}" + (" (in place)" if self.in_place else "")]
        for name in self.applied:
            lines.append(f"  applied {name} to {self.prim}")
        for name in self.authored:
            lines.append(f"  set {self.prim}.{name}")
        for name in self.blocked:
            lines.append(f"  blocked {self.prim}.{name}")
        for note in self.notes:
            lines.append(f"  {note}")
        for issue in self.warnings:
            lines.append(f"  {issue}")
        return "\n".join(lines)


# --------------------------------------------------------------------------- #
# value parsing                                                                 #
# --------------------------------------------------------------------------- #

_INT_TYPES = {"int", "uint", "int64", "uint64", "uchar"}
_FLOAT_TYPES = {"float", "double", "half", "timecode"}
_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def _number(text: str, integer: bool) -> float | int:
    text = text.strip()
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not {'an integer' if integer else 'a number'}") from None
    if not integer and not math.isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def parse_tuples(text: str, dim: int, integer: bool = False) -> list[tuple]:
    """``"x,y,z;x,y,z"`` -> ``[(x, y, z), (x, y, z)]``, each tuple of length ``dim``.

    Raises ``ValueError`` naming the offending item.
    """
    items = [item for item in text.strip().strip("[]").split(";") if item.strip()]
    out = []
    for k, item in enumerate(items):
        parts = [p for p in item.strip().strip("()").split(",")]
        if len(parts) != dim:
            raise ValueError(
                f"item {k + 1} {item.strip()!r} has {len(parts)} component"
                f"{'s' if len(parts) != 1 else ''}, expected {dim}")
        out.append(tuple(_number(p, integer) for p in parts))
    return out


def parse_value(text: str, type_name: Sdf.ValueTypeName,
                allowed_tokens: Sequence[str] = ()) -> Any:
    """Parse a command-line string into a value of the Sdf type ``type_name``.

    Raises ``ValueError`` with a message suited to follow ``"<property>: "``.
    """
    scalar = type_name.scalarType
    kind = str(scalar)
    default = scalar.defaultValue
    dim = len(default) if hasattr(default, "__len__") and not isinstance(default, str) else 0

    def one(item: str) -> Any:
        if kind == "bool":
            low = item.strip().lower()
            if low in _TRUE:
                return True
            if low in _FALSE:
                return False
            raise ValueError(f"{item!r} is not a boolean (true/false)")
        if kind in _INT_TYPES:
            return _number(item, integer=True)
        if kind in _FLOAT_TYPES:
            return _number(item, integer=False)
        if kind == "token":
            token = item.strip()
            if allowed_tokens and token not in allowed_tokens:
                raise ValueError(f"{token!r} is not one of {', '.join(allowed_tokens)}")
            return token
        if kind == "string":
            return item
        if kind == "asset":
            return Sdf.AssetPath(item.strip())
        raise ValueError(f"values of type {type_name} cannot be set from the command line")

    if type_name.isArray:
        if dim:
            return parse_tuples(text, dim, integer=kind.startswith("int"))
        if kind in ("string", "token", "asset"):
            items = [s for s in text.split(";")] if ";" in text else text.split(",")
        else:
            items = text.replace(";", ",").split(",")
        items = [s for s in items if s.strip()] if text.strip() else []
        return [one(s) for s in items]
    if dim:
        (value,) = parse_tuples(text, dim, integer=kind.startswith("int")) or [None]
        if value is None:
            raise ValueError(f"empty value, expected {dim} components")
        return value
    return one(text)


# --------------------------------------------------------------------------- #
# property names                                                                #
# --------------------------------------------------------------------------- #


def _valid_path(text: str) -> bool:
    valid = Sdf.Path.IsValidPathString(text)
    return bool(valid[0] if isinstance(valid, tuple) else valid)


def _strip_ns(name: str) -> str:
    return name[len(NAMESPACE) + 1:] if name.startswith(NAMESPACE + ":") else name


def resolve_property(name: str, curve: str | None = None, muscle: str | None = None
                     ) -> tuple[type, str, PropertyInfo]:
    """Map a user-facing property name to ``(schema class, instance name, info)``.

    ``name`` may carry the ``skinWrinkles:`` prefix. ``curve:<wrinkle>:<prop>``
    and ``muscle:<muscle>:<prop>`` name an instance; a bare curve (muscle)
    property goes to ``curve`` (``muscle``). Raises ``ValueError``.
    """
    base = _strip_ns(name.strip())
    for cls, key in ((SkinWrinkleCurveAPI, "curve"), (SkinMuscleAPI, "muscle")):
        if base.startswith(key + ":"):
            instance, _, prop = base[len(key) + 1:].partition(":")
            if not prop:
                raise ValueError(f"{name!r}: expected {key}:<name>:<property>")
            why = cls.WhyInvalidInstanceName(instance)
            if why:
                raise ValueError(why)
            info = cls.FindPropertyInfo(prop)
            if info is None:
                raise ValueError(_unknown(prop, cls))
            return cls, instance, info
    info = SkinWrinklesAPI.FindPropertyInfo(base)
    if info is not None:
        return SkinWrinklesAPI, "", info
    for cls, instance, key, flag in ((SkinWrinkleCurveAPI, curve, "curve", "--curve"),
                                     (SkinMuscleAPI, muscle, "muscle", "--muscle")):
        info = cls.FindPropertyInfo(base)
        if info is not None:
            if not instance:
                raise ValueError(
                    f"{base!r} is a {cls._schema_name} property: give {flag} NAME or write "
                    f"{key}:NAME:{base}")
            return cls, instance, info
    raise ValueError(_unknown(base, SkinWrinklesAPI, SkinWrinkleCurveAPI, SkinMuscleAPI))


def _unknown(base: str, *classes: type) -> str:
    known = [i.base for cls in classes for i in cls.GetSchemaPropertyInfos()]
    close = difflib.get_close_matches(base, known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    owners = "/".join(c._schema_name for c in classes)
    return f"unknown property {base!r}: not a {owners} property{hint}"


def _split_assignment(text: str) -> tuple[str, float | None, str]:
    """``"NAME@TIME=VALUE"`` -> ``(NAME, TIME or None, VALUE)``; raises ``ValueError``."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise ValueError(f"--set {text!r}: expected NAME=VALUE")
    name = name.strip()
    time = None
    if "@" in name:
        name, _, when = name.partition("@")
        try:
            time = float(when)
        except ValueError:
            raise ValueError(f"--set {text!r}: {when!r} is not a time code") from None
    return name, time, value


# --------------------------------------------------------------------------- #
# authoring on a prim (current edit target)                                     #
# --------------------------------------------------------------------------- #


def _ensure_applied(prim: Usd.Prim, cls: type, instance: str, result: ApplyResult) -> None:
    if instance:
        if prim.HasAPI(cls._schema_name, instance):
            return
        ok, why = cls.CanApply(prim, instance)
        if not ok:
            raise WrinkleError(f"cannot apply {cls._schema_name}:{instance}: {why}",
                               prim=str(prim.GetPath()))
        cls.Apply(prim, instance)
        result.applied.append(f"{cls._schema_name}:{instance}")
    else:
        if prim.HasAPI(cls._schema_name):
            return
        ok, why = cls.CanApply(prim)
        if not ok:
            raise WrinkleError(f"cannot apply {cls._schema_name}: {why}", prim=str(prim.GetPath()))
        cls.Apply(prim)
        result.applied.append(cls._schema_name)


def _set(prim: Usd.Prim, info: PropertyInfo, instance: str, value: Any, time: float | None,
         result: ApplyResult) -> None:
    full = info.name(instance)
    where = str(prim.GetPath())
    if info.is_relationship:
        rel = prim.CreateRelationship(full, custom=False)
        rel.SetTargets([Sdf.Path(p) for p in value])
    else:
        attr = prim.CreateAttribute(full, info.type_name, custom=False,
                                    variability=info.variability)
        ok = attr.Set(value) if time is None else attr.Set(value, Usd.TimeCode(time))
        if not ok:
            raise WrinkleError(f"could not set {value!r} ({info.type_name})", prim=where,
                               attr=full)
    if full not in result.authored:
        result.authored.append(full)


def _exclusive(prim: Usd.Prim, curve: SkinWrinkleCurveAPI, keep: str,
               result: ApplyResult) -> None:
    """Block the other control-point array when one is authored (points vs uvPoints)."""
    other = curve.GetPointsAttr() if keep == "uvPoints" else curve.GetUvPointsAttr()
    if other and other.HasAuthoredValue():
        other.Block()
        result.blocked.append(other.GetName())


def author(prim: Usd.Prim, sets: Sequence[str] = (), curve: str | None = None,
           uv_points: str | None = None, points: str | None = None,
           muscle: str | None = None, path: str | None = None,
           result: ApplyResult | None = None, attachment: str | None = None) -> ApplyResult:
    """Author on ``prim`` at the stage's current edit target (no validation, no saving).

    Parameters are those of :func:`apply`. A muscle on a mesh without
    ``primvars:skinWrinkles:attachment`` gets the ``"border"`` attachment unless
    ``attachment`` names another (:mod:`usdskin_wrinkles.usd.attachment`).
    Raises :class:`WrinkleError`.
    """
    where = str(prim.GetPath())
    result = result or ApplyResult(layer="", prim=where)
    if not prim.IsA(UsdGeom.Mesh):
        ok, why = SkinWrinklesAPI.CanApply(prim)
        raise WrinkleError(f"is a {prim.GetTypeName() or 'typeless prim'}, not a Mesh: {why}",
                           prim=where)
    if (uv_points is not None or points is not None) and not curve:
        raise WrinkleError("--uv-points/--points need --curve NAME", prim=where)
    if uv_points is not None and points is not None:
        raise WrinkleError("give either --uv-points or --points, not both", prim=where)
    if path is not None and not muscle:
        raise WrinkleError("--path needs --muscle NAME", prim=where)
    for cls, name in ((SkinWrinkleCurveAPI, curve), (SkinMuscleAPI, muscle)):
        if name is not None:
            why = cls.WhyInvalidInstanceName(name)
            if why:
                raise WrinkleError(f"{cls._schema_name}: {why}", prim=where)

    # parse everything before touching the stage
    assignments = []
    for text in sets:
        try:
            name, time, value_text = _split_assignment(text)
            cls, instance, info = resolve_property(name, curve, muscle)
        except ValueError as exc:
            raise WrinkleError(str(exc), prim=where) from None
        full = info.name(instance)
        if time is not None and info.is_uniform:
            raise WrinkleError(f"is uniform: it cannot have time samples (drop @{time:g})",
                               prim=where, attr=full)
        try:
            if info.is_relationship:
                value = [p.strip() for p in value_text.split(",") if p.strip()]
                for p in value:
                    if not _valid_path(p):
                        raise ValueError(f"{p!r} is not a prim path")
            else:
                value = parse_value(value_text, info.type_name, info.allowed_tokens)
        except ValueError as exc:
            raise WrinkleError(f"bad value for {info.type_name or 'rel'}: {exc}", prim=where,
                               attr=full) from None
        assignments.append((cls, instance, info, value, time))
    curve_points = None
    if uv_points is not None or points is not None:
        key, dim, text = ("uvPoints", 2, uv_points) if uv_points is not None else \
            ("points", 3, points)
        try:
            curve_points = (key, parse_tuples(text, dim))
        except ValueError as exc:
            raise WrinkleError(f"--{'uv-points' if key == 'uvPoints' else 'points'}: {exc}",
                               prim=where, attr=f"{NAMESPACE}:curve:{curve}:{key}") from None
    muscle_path = None
    if path is not None:
        try:
            muscle_path = parse_tuples(path, 3)
        except ValueError as exc:
            raise WrinkleError(f"--path: {exc}", prim=where,
                               attr=f"{NAMESPACE}:muscle:{muscle}:path") from None

    _ensure_applied(prim, SkinWrinklesAPI, "", result)
    if curve:
        _ensure_applied(prim, SkinWrinkleCurveAPI, curve, result)
        if curve_points is not None:
            key, value = curve_points
            api = SkinWrinkleCurveAPI(prim, curve)
            _set(prim, api.FindPropertyInfo(key), curve, value, None, result)
            _exclusive(prim, api, key, result)
    if muscle:
        _ensure_applied(prim, SkinMuscleAPI, muscle, result)
        if muscle_path is not None:
            _set(prim, SkinMuscleAPI.FindPropertyInfo("path"), muscle, muscle_path, None, result)
    for cls, instance, info, value, time in assignments:
        if cls is not SkinWrinklesAPI:
            _ensure_applied(prim, cls, instance, result)
        _set(prim, info, instance, value, time, result)
        if cls is SkinWrinkleCurveAPI and info.base in ("points", "uvPoints"):
            _exclusive(prim, SkinWrinkleCurveAPI(prim, instance), info.base, result)
    from usdskin_wrinkles.usd.attachment import ATTACHMENT, author_attachment, has_attachment

    if attachment is not None or (muscle and not has_attachment(prim)):
        what = author_attachment(prim, "border" if attachment is None else attachment)
        if ATTACHMENT not in result.authored:
            result.authored.append(ATTACHMENT)
        result.notes.append(what)
    return result


# --------------------------------------------------------------------------- #
# layers and files                                                              #
# --------------------------------------------------------------------------- #


def new_sublayer(input_layer: Sdf.Layer, out_path: str | os.PathLike) -> Sdf.Layer:
    """An anonymous layer, in ``out_path``'s file format, that sublayers ``input_layer``.

    The sublayer path is absolute while the layer lives in memory (so it
    composes); :func:`write_layer_atomic` with ``relative_to=input_layer`` makes
    it relative to ``out_path`` on disk. Copies the metadata listed in
    ``_COPIED_METADATA`` where the input authors it.
    """
    ext = Path(out_path).suffix or ".usda"
    layer = Sdf.Layer.CreateAnonymous("apply" + ext)
    layer.subLayerPaths.append(input_layer.realPath or input_layer.identifier)
    src, dst = input_layer.pseudoRoot, layer.pseudoRoot
    for key in _COPIED_METADATA:
        if src.HasInfo(key):
            dst.SetInfo(key, src.GetInfo(key))
    layer.documentation = "Skin-wrinkle schema opinions authored by usdskin-wrinkles apply."
    return layer


def _relative(target: str, start_dir: str) -> str:
    rel = os.path.relpath(target, start_dir)
    rel = rel.replace(os.sep, "/")
    return rel if rel.startswith(".") else "./" + rel


def write_layer_atomic(layer: Sdf.Layer, dest: str | os.PathLike,
                       sublayer_abs: str | None = None) -> None:
    """Export ``layer`` to ``dest`` through a temporary file in the same folder.

    ``sublayer_abs``: an absolute sublayer path of ``layer`` that is rewritten
    relative to ``dest``'s folder in the written file. Raises :class:`WrinkleError`.
    """
    dest = os.path.abspath(os.fspath(dest))
    folder = os.path.dirname(dest)
    if not os.path.isdir(folder):
        raise WrinkleError(f"{dest}: output folder {folder} does not exist")
    out = layer
    if sublayer_abs is not None:
        out = Sdf.Layer.CreateAnonymous("write" + (Path(dest).suffix or ".usda"))
        out.TransferContent(layer)
        paths = list(out.subLayerPaths)
        out.subLayerPaths[:] = [_relative(p, folder) if p == sublayer_abs else p for p in paths]
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{Path(dest).name}.", suffix=Path(dest).suffix,
                                   dir=folder)
    except OSError as exc:
        raise WrinkleError(f"{dest}: cannot write to {folder}: {exc.strerror}") from None
    os.close(fd)
    try:
        try:
            ok = out.Export(tmp)
        except Tf.ErrorException as exc:
            raise WrinkleError(f"{dest}: export failed: {usd_error_text(exc)}") from None
        if not ok:
            raise WrinkleError(f"{dest}: export failed")
        mode = os.stat(dest).st_mode & 0o777 if os.path.exists(dest) else _default_mode()
        os.chmod(tmp, mode)
        fsync_file(tmp)
        os.replace(tmp, dest)
        fsync_dir(folder)
    except OSError as exc:
        raise WrinkleError(f"{dest}: cannot write: {exc.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _default_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def apply(stage: str | os.PathLike, prim: str, sets: Sequence[str] = (),
          curve: str | None = None, uv_points: str | None = None, points: str | None = None,
          muscle: str | None = None, path: str | None = None,
          output: str | os.PathLike | None = None,
          curves: Sequence[CurveSpec] = (), *, in_place: bool = False,
          attachment: str | None = None) -> ApplyResult:
    """Author the skin-wrinkle schemas on ``prim`` of ``stage`` (see the module doc).

    Parameters
    ----------
    stage : path of the input stage (never written when ``output`` is given).
    prim : path of a Mesh prim.
    sets : ``NAME=VALUE`` or ``NAME@TIME=VALUE`` strings.
    curve, uv_points, points : wrinkle instance name and its control points
        (``"u,v;u,v"`` texture space or ``"x,y,z;..."`` rest surface).
    muscle, path : muscle instance name and its fibre path ``"x,y,z;..."``.
    output : the layer to write (a new layer that sublayers ``stage``).
    in_place : edit ``stage``'s root layer itself instead (exclusive with ``output``;
        one of the two is required).
    attachment : ``"border"`` or a weight in (0, 1] for
        ``primvars:skinWrinkles:attachment`` (:mod:`usdskin_wrinkles.usd.attachment`);
        a muscle on a mesh without one gets ``"border"``.
    curves : more curves authored in the same call, each a :class:`CurveSpec`
        (its ``sets`` name their properties bare: ``bandSize=0.4``). All of them,
        with ``curve``, are validated together and written in one save.

    Returns an :class:`ApplyResult`; raises :class:`WrinkleError` with nothing written.
    """
    in_path = os.path.abspath(os.fspath(stage))
    if output is None and not in_place:
        raise WrinkleError(f"{os.fspath(stage)}: give -o OUT (a new layer that sublayers it) "
                           "or --in-place to edit it; nothing written")
    if output is not None and in_place:
        raise WrinkleError(f"{os.fspath(stage)}: give -o OUT or --in-place, not both")
    if not os.path.isfile(in_path):
        raise WrinkleError(f"{os.fspath(stage)}: stage file does not exist")
    out_path = os.path.abspath(os.fspath(output)) if output is not None else None
    if out_path is not None:
        if os.path.isdir(out_path):
            raise WrinkleError(f"{os.fspath(output)}: -o must name a layer file, not a folder")
        if Path(out_path).suffix.lower() not in (".usda", ".usdc", ".usd"):
            raise WrinkleError(f"{os.fspath(output)}: output must end in .usda, .usdc or .usd")
        if _same_file(out_path, in_path):
            raise WrinkleError(f"{os.fspath(output)}: -o is the input stage itself; "
                               "use --in-place to edit it, or choose another file")
        folder = os.path.dirname(out_path)
        if os.path.exists(folder) and not os.path.isdir(folder):
            raise WrinkleError(f"{os.fspath(output)}: output folder {folder} is not a folder")
        if not os.path.isdir(folder):
            raise WrinkleError(f"{os.fspath(output)}: output folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise WrinkleError(f"{os.fspath(output)}: output folder {folder} is not writable")
        if os.path.exists(out_path) and not os.access(out_path, os.W_OK):
            raise WrinkleError(f"{os.fspath(output)}: output file is read-only")
    elif not os.access(in_path, os.W_OK) or not os.access(os.path.dirname(in_path), os.W_OK):
        raise WrinkleError(f"{os.fspath(stage)}: stage is read-only; write a new layer with -o OUT")

    input_stage = open_stage(in_path)
    input_layer = input_stage.GetRootLayer()
    if out_path is not None:
        # the input is never written: -o is no file of the input (sublayer, reference,
        # payload, clip, through symlinks); shared with process and simulate (issue 11)
        from usdskin_wrinkles.usd.layer_stack import refuse_input_overlap

        refuse_input_overlap(in_path, {"-o": out_path}, stage=input_stage)
    if in_path.lower().endswith(".usdz") and out_path is None:
        raise WrinkleError(f"{os.fspath(stage)}: cannot edit a .usdz package in place; use -o")

    # The layer to author into, and the stage that composes it.
    sublayer_abs = None
    if out_path is None:
        work_stage, layer, reload = input_stage, input_layer, True
    elif os.path.exists(out_path):
        work_stage = open_stage(out_path)
        layer, reload = work_stage.GetRootLayer(), True
        if not any(u.realPath and _same_file(u.realPath, in_path)
                   for u in work_stage.GetUsedLayers()):
            raise WrinkleError(f"{os.fspath(output)}: exists and does not sublayer "
                               f"{os.fspath(stage)}; remove it or choose another file")
    else:
        layer = new_sublayer(input_layer, out_path)
        sublayer_abs = layer.subLayerPaths[0]
        work_stage, reload = Usd.Stage.Open(layer), False

    written = out_path or in_path
    result = ApplyResult(layer=written, prim=str(prim), in_place=out_path is None)
    try:
        if not _valid_path(str(prim)) or not str(prim).startswith("/"):
            raise WrinkleError(f"{prim!r} is not an absolute prim path")
        target = work_stage.GetPrimAtPath(str(prim))
        if not target:
            raise WrinkleError(f"{prim}: no such prim in {os.fspath(stage)}")
        if target.IsInstanceProxy() or target.IsInPrototype():
            raise WrinkleError("is inside an instance: author on the prototype's source "
                               "(or make the instance non-instanceable)", prim=str(prim))
        work_stage.SetEditTarget(Usd.EditTarget(layer))
        try:
            author(target, sets, curve=curve, uv_points=uv_points, points=points,
                   muscle=muscle, path=path, result=result, attachment=attachment)
            for spec in curves:
                author(target, spec.sets, curve=spec.name, uv_points=spec.uv_points,
                       points=spec.points, result=result)
        except Tf.ErrorException as exc:
            raise WrinkleError(f"USD refused the edit: {usd_error_text(exc)}",
                               prim=str(prim)) from None
        issues = validate_prim(target)
        errors = [i for i in issues if i.is_error]
        if errors:  # the validator's line, as validate and process print it
            more = f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})" \
                if len(errors) > 1 else ""
            raise WrinkleError(errors[0].message + more, prim=errors[0].prim,
                               attr=errors[0].property or None)
        result.warnings = [i for i in issues if not i.is_error]
        write_layer_atomic(layer, written, sublayer_abs=sublayer_abs)
    except BaseException:
        if reload:
            layer.Reload(force=True)  # drop the in-memory edits
        raise
    log.debug("apply wrote %s", written)
    return result
