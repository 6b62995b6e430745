"""Validation of the processor's output (docs/processor.md, "Validation").

The output stage is validated with our validators and every UsdValidation validator.
Errors the output *adds* are errors; errors the input already had are reported
separately (not blamed on the bake). usd-core's normal-map validator cannot resolve
``<UDIM>`` paths; ``validation.validate_stage`` checks every tile file itself and
drops that one false positive.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["validate_output"]


def _validation_errors(stage) -> list[str]:
    """Error lines of UsdValidation (our validators and USD's standard ones).

    ``validation.validate_stage`` already drops usd-core's ``<UDIM>`` false positive
    when every tile file exists.
    """
    from usdskin_wrinkles.usd.validation import validate_stage

    # geometry (UV overlap) was checked on the input before baking; the output adds none
    return [str(i) for i in validate_stage(stage, geometry=False) if i.is_error]


def _normalise(line: str) -> str:
    return re.sub(r"root layer <[^>]*>", "root layer <>", line)


def _derived_bases(stage) -> dict[str, str]:
    """``{derived material path: base material path}`` of every material the processor
    derived (``<material>_<mesh>_skinWrinkles``, specializing the input's): what such a
    material inherits is the input's, so an error it inherits is the input's too."""
    from pxr import UsdShade

    out = {}
    for prim in stage.Traverse():
        if prim.GetName().endswith("_skinWrinkles") and prim.IsA(UsdShade.Material):
            base = UsdShade.Material(prim).GetBaseMaterialPath()
            if not base.isEmpty:
                out[str(prim.GetPath())] = str(base)
    return out


def _as_input(line: str, bases: dict[str, str]) -> str:
    """``line`` with a derived material's path replaced by its base material's (the
    longest derived path first, so nested names never clash)."""
    for derived in sorted(bases, key=len, reverse=True):
        line = re.sub(re.escape(derived) + r"(?=[/.:\s]|$)", bases[derived], line)
    return line


def validate_output(out_path: Path, in_path: Path) -> tuple[list[str], list[str]]:
    """``(new, inherited)``: errors the output adds, and errors already in the input.

    The processor must add no error; problems of the input itself (for example a
    token-typed ``inputs:varname`` in a third-party asset) are reported, not blamed
    on the bake, also where a derived material inherits them from the input's
    material through ``specializes``.
    """
    from pxr import Usd

    out_stage = Usd.Stage.Open(str(out_path))
    out_lines = _validation_errors(out_stage)
    if not out_lines:
        return [], []
    in_keys = {_normalise(ln) for ln in _validation_errors(Usd.Stage.Open(str(in_path)))}
    bases = _derived_bases(out_stage)

    def inherited(ln: str) -> bool:
        return _normalise(ln) in in_keys or _normalise(_as_input(ln, bases)) in in_keys

    new = [ln for ln in out_lines if not inherited(ln)]
    old = [ln for ln in out_lines if inherited(ln)]
    return new, old
