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

__all__ = ["validate_output", "validate_staged"]


def _validation_errors(stage) -> list[str]:
    """Error lines of UsdValidation (our validators and USD's standard ones).

    ``validation.validate_stage`` already drops usd-core's ``<UDIM>`` false positive
    when every tile file exists.
    """
    from usdskin_wrinkles.usd.validation import validate_stage

    # geometry (UV overlap) was checked on the input before baking; the output adds none
    return [str(i) for i in validate_stage(stage, geometry=False) if i.is_error]


def _normalise(line: str) -> str:
    """``line`` without the name of the stage's root layer (the input's and the
    output's differ): in "root layer <...>", and as the layer an unresolvable
    dependency is reported against (a missing payload of the input is the input's)."""
    line = re.sub(r"root layer <[^>]*>", "root layer <>", line)
    return re.sub(r"^(error: )[^\n]*?(: Found unresolvable external dependency)",
                  r"\1<root>\2", line)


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

    return _split(Usd.Stage.Open(str(out_path)), in_path)


def _split(out_stage, in_path: Path, names: dict[str, str] | None = None
           ) -> tuple[list[str], list[str]]:
    """``(new, inherited)`` errors of ``out_stage`` against the input's (``names``:
    staged file names to report as the final ones)."""
    from pxr import Usd

    out_lines = _validation_errors(out_stage)
    for staged, final in (names or {}).items():
        out_lines = [ln.replace(staged, final) for ln in out_lines]
    if not out_lines:
        return [], []
    in_keys = {_normalise(ln) for ln in _validation_errors(Usd.Stage.Open(str(in_path)))}
    bases = _derived_bases(out_stage)

    def inherited(ln: str) -> bool:
        return _normalise(ln) in in_keys or _normalise(_as_input(ln, bases)) in in_keys

    new = [ln for ln in out_lines if not inherited(ln)]
    old = [ln for ln in out_lines if inherited(ln)]
    return new, old


def validate_staged(pairs: list[tuple[object, Path]], in_path: Path
                    ) -> tuple[list[str], list[str]]:
    """The verdict before the commit (issue 24): ``(new, inherited)`` errors of the
    output that ``pairs`` (``(Sdf layer, destination)``, root last, as
    ``OutputLayer.save`` writes them) will make, validated before anything is renamed
    into place. Each layer is exported to a hidden file beside its destination
    (``.<stem>.verdict-<hex><suffix>``: relative asset paths resolve as they will, and
    the validators that read files find them), the root's sublayers pointed at the
    staged copies; the stage they compose is validated and the staged files removed on
    every exit (an interrupt included)."""
    import contextlib
    import os
    import uuid

    from pxr import Sdf, Usd

    from usdskin_wrinkles.usd.output_layer import _export_to

    tag = uuid.uuid4().hex[:12]
    staged: list[Path] = []
    names: dict[str, str] = {}
    by_final: dict[str, str] = {}
    for _, dest in pairs:
        dest = Path(dest)
        ident = dest.with_name(f".{dest.stem}.verdict-{tag}{dest.suffix}")
        names[ident.name], by_final[dest.name] = dest.name, ident.name
    stage = None
    try:
        for layer, dest in pairs:
            dest = Path(dest)
            copy = Sdf.Layer.CreateAnonymous(dest.suffix)
            copy.TransferContent(layer)
            copy.subLayerPaths = ["./" + by_final[p[2:]]
                                  if p.startswith("./") and p[2:] in by_final else p
                                  for p in copy.subLayerPaths]
            target = dest.with_name(by_final[dest.name])
            staged.append(target)
            _export_to(copy, str(target), dest)  # one line on any failure
        stage = Usd.Stage.Open(str(staged[-1]), Usd.Stage.LoadAll)
        return _split(stage, Path(in_path), names)
    finally:
        del stage
        for f in staged:
            with contextlib.suppress(OSError):
                os.unlink(f)
