"""Validation of the processor's output (docs/processor.md, "Validation").

The output stage is validated with our validators and every UsdValidation validator.
Errors the output *adds* are errors; errors the input already had are reported
separately (not blamed on the bake). usd-core's normal-map validator cannot resolve
``<UDIM>`` paths; the processor checks every tile file itself, so that one false
positive is dropped.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["validate_output"]


def _udim_false_positive(line: str) -> bool:
    """usd-core's NormalMapTextureValidator cannot resolve ``<UDIM>`` asset paths.

    The processor checks every tile file itself before writing the layer, so an
    'unresolvable inputs:file' error on a ``<UDIM>`` path of ours is dropped.
    """
    return "<UDIM>" in line and "unresolvable" in line and "skinWrinkles_" in line


def _validation_errors(stage) -> list[str]:
    """Error lines of UsdValidation (our validators and USD's standard ones)."""
    try:
        from .validation import validate_stage

        issues = validate_stage(stage)
        lines = [str(i) for i in issues if getattr(i, "is_error", False)]
    except ImportError:  # pragma: no cover - validation.py is part of the package
        from pxr import UsdValidation

        ctx = UsdValidation.ValidationContext(
            UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
        lines = [e.GetErrorAsString() for e in ctx.Validate(stage)
                 if e.GetType() == UsdValidation.ValidationErrorType.Error]
    return [ln for ln in lines if not _udim_false_positive(ln)]


def _normalise(line: str) -> str:
    return re.sub(r"root layer <[^>]*>", "root layer <>", line)


def validate_output(out_path: Path, in_path: Path) -> tuple[list[str], list[str]]:
    """``(new, inherited)``: errors the output adds, and errors already in the input.

    The processor must add no error; problems of the input itself (for example a
    token-typed ``inputs:varname`` in a third-party asset) are reported, not blamed
    on the bake.
    """
    from pxr import Usd

    out_lines = _validation_errors(Usd.Stage.Open(str(out_path)))
    if not out_lines:
        return [], []
    in_keys = {_normalise(ln) for ln in _validation_errors(Usd.Stage.Open(str(in_path)))}
    new = [ln for ln in out_lines if _normalise(ln) not in in_keys]
    old = [ln for ln in out_lines if _normalise(ln) in in_keys]
    return new, old
