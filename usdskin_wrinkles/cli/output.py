"""Machine-readable output of ``--json``: one JSON document per run, on stdout.

Every document is an object with at least::

    {"command": "process", "version": "0.1.0", "ok": true, "exit_code": 0, ...}

and, on failure, ``"error"``: the one-line message also printed to stderr. The
fields of each subcommand are described by :data:`SCHEMAS` (JSON Schema, draft
2020-12 subset) and in docs/cli.md. Standard library only.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

from usdskin_wrinkles import __version__

__all__ = ["emit", "emit_failure", "jsonable", "SCHEMAS", "BASE_SCHEMA"]


def jsonable(value: Any) -> Any:
    """Plain JSON values from USD/numpy/pathlib values: ``Sdf.AssetPath`` → its path,
    ``Gf`` vectors, ``Vt`` and numpy arrays → (nested) lists, non-finite floats → None."""
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if type(value).__name__ == "AssetPath":
        return value.path
    if type(value).__name__ == "Path" and hasattr(value, "pathString"):  # Sdf.Path
        return value.pathString
    if hasattr(value, "item") and not hasattr(value, "__len__"):  # numpy scalar
        return jsonable(value.item())
    if hasattr(value, "tolist"):
        return jsonable(value.tolist())
    if isinstance(value, list | tuple | set | frozenset) or hasattr(value, "__len__"):
        try:
            return [jsonable(v) for v in value]
        except TypeError:
            pass
    return str(value)


def emit(command: str, doc: Mapping[str, Any], exit_code: int = 0, stream=None) -> None:
    """Write the document of a finished run (``ok`` is ``exit_code == 0``)."""
    body = {"command": command, "version": __version__, "ok": exit_code == 0,
            "exit_code": int(exit_code)}
    body.update(jsonable(dict(doc)))
    out = stream if stream is not None else sys.stdout
    out.write(json.dumps(body, indent=2, allow_nan=False) + "\n")
    out.flush()


def emit_failure(command: str | None, message: str, exit_code: int, stream=None) -> None:
    """The document of a run that failed with the one-line ``message``."""
    emit(command or "", {"error": message}, exit_code or 1, stream)


# --------------------------------------------------------------------------- #
# schemas                                                                        #
# --------------------------------------------------------------------------- #

_STR = {"type": "string"}
_NUM = {"type": "number"}
_INT = {"type": "integer"}
_BOOL = {"type": "boolean"}
_STRS = {"type": "array", "items": _STR}
_NUMS = {"type": "array", "items": _NUM}
_FRAMES = {"type": "array", "items": {"type": ["number", "null"]}}


def _obj(required: dict[str, Any], optional: dict[str, Any] | None = None) -> dict:
    props = dict(required)
    props.update(optional or {})
    return {"type": "object", "required": sorted(required), "properties": props}


BASE_SCHEMA = _obj({"command": _STR, "version": _STR, "ok": _BOOL, "exit_code": _INT},
                   {"error": _STR})

_PROPERTY = _obj({"name": _STR, "base": _STR, "type": _STR, "authored": _BOOL,
                  "status": _STR, "time_samples": _NUMS},
                 {"value": {}, "layer": _STR})
_INSTANCE = _obj({"schema": _STR, "name": _STR,
                  "properties": {"type": "array", "items": _PROPERTY}})
_ISSUE = _obj({"severity": {"enum": ["error", "warning", "info"]}, "prim": _STR,
               "property": _STR, "message": _STR, "name": _STR})

SCHEMAS: dict[str, dict] = {
    "inspect": _obj({
        "stage": _STR,
        "meshes": {"type": "array", "items": _obj({
            "path": _STR, "type_name": _STR, "has_api": _BOOL,
            "properties": {"type": "array", "items": _PROPERTY},
            "curves": {"type": "array", "items": _INSTANCE},
            "muscles": {"type": "array", "items": _INSTANCE}})},
    }),
    "validate": _obj({
        "stage": _STR, "errors": _INT, "warnings": _INT,
        "issues": {"type": "array", "items": _ISSUE},
    }),
    "process": _obj({
        "input": _STR, "output": {"type": ["string", "null"]}, "layers": _STRS,
        "textures": _STRS, "frames": _FRAMES, "meshes": _STRS,
        "curves": {"type": "array", "items": _obj({
            "mesh": _STR, "curve": _STR, "max_height": _NUM, "heights": _NUMS},
            {"activation": _NUMS, "activation_attr": _STR})},
        "timings": {"type": "object", "additionalProperties": _NUM},
        "validation": _obj({"ran": _BOOL, "errors": _STRS, "input_errors": _STRS}),
    }, {
        # engine masks (--masks): one entry per mesh and group of four curves
        "masks": {"type": "array", "items": _obj({
            "mesh": _STR, "files": _STR, "channels": {"type": "array",
                                                      "items": {"type": ["string", "null"]}},
            "encoding": _STR})},
        "material": _obj({"displacement": _STR, "format": _STR, "mipmap": _BOOL,
                          "normal_convention": _STR, "network": _STR},
                         {"normal_encoding": _STR, "guides": _STR}),  # issue 23
    }),
    "simulate": _obj({
        "input": _STR, "output": _STR, "written": _STRS, "frames": _NUMS, "meshes": _STRS,
        "iterations": {"type": "object", "additionalProperties": {"type": "array",
                                                                  "items": _INT}},
        "residuals": {"type": "object", "additionalProperties": _NUMS},
        "seconds": _NUM,
    }),
    "apply": _obj({
        "layer": _STR, "prim": _STR, "in_place": _BOOL, "applied": _STRS, "authored": _STRS,
        "blocked": _STRS, "warnings": {"type": "array", "items": _ISSUE},
    }),
    "micro": _obj({"output": _STR, "size": {"type": "array", "items": _INT}},
                  {"normal": {"type": ["string", "null"]},
                   "preview": {"type": ["string", "null"]}}),
    "render": _obj({"stage": _STR, "images": _STRS}, {"python": _STR, "storm": _STR}),
    "plugin-path": _obj({"schema_plugin": _STR, "validator_plugin": _STR}),
    "discover": _obj({
        "input": _STR, "output": _STR,
        "curves": {"type": "array", "items": _obj({
            "mesh": _STR, "curve": _STR, "band_size": _NUM, "pose": _STR},
            {"full_drive": _NUM})},
    }, {
        "dropped": {"type": "array", "items": _obj({
            "mesh": _STR, "pose": _STR, "reason": _STR, "count": _INT})},
        "no_line": {"type": "array", "items": _obj({
            "mesh": _STR, "pose": _STR, "message": _STR})},
    }),
}
