"""Skip markers for tests that need an OpenUSD API newer than the oldest we support
(24.8). Each names the missing API, so a run on an old usd-core says exactly what it
left out (``from usd_markers import needs_validator_registration``; ``tests/`` is on
``sys.path`` under pytest's rootdir-relative imports)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from usdskin_wrinkles.usd.compat import CAN_REGISTER_VALIDATORS, UsdValidation, version_text


def _has_usdgenschema() -> bool:
    spec = importlib.util.find_spec("pxr")
    return bool(spec and any((Path(p) / "Usd" / "usdGenSchema.py").is_file()
                             for p in spec.submodule_search_locations or ()))


needs_usd_validation = pytest.mark.skipif(
    UsdValidation is None,
    reason=f"OpenUSD {version_text()} has no pxr.UsdValidation module")

needs_validator_registration = pytest.mark.skipif(
    not CAN_REGISTER_VALIDATORS,
    reason=f"OpenUSD {version_text()} lacks UsdValidation.ValidationRegistry."
    "RegisterPrimValidator/RegisterPluginPrimValidator (Python validators, usd-core 26.5+)")

needs_usdgenschema = pytest.mark.skipif(
    not _has_usdgenschema(),
    reason=f"usd-core {version_text()} ships no pxr/Usd/usdGenSchema.py")
