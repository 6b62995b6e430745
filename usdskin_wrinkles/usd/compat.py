"""What the host's OpenUSD offers, from 24.8 on (usd-core or a DCC's bundled pxr).

- :data:`USD_VERSION`: ``(year, month)`` of the loaded pxr's release, e.g. ``(25, 8)``.
- :data:`UsdValidation`: the ``pxr.UsdValidation`` module, or ``None`` where it does
  not exist (24.8 has no UsdValidation library).
- :data:`CAN_REGISTER_VALIDATORS`: whether Python code can register validators with
  ``UsdValidation.ValidationRegistry`` (``RegisterPrimValidator`` /
  ``RegisterPluginPrimValidator``, in usd-core from 26.5; missing in 24.8 to 26.3 and in
  Blender 5.0's 25.08). Where it is false, :mod:`usdskin_wrinkles.usd.validation` runs
  our validators itself, with the same messages.
"""

from __future__ import annotations

from types import ModuleType

from pxr import Usd

__all__ = ["USD_VERSION", "UsdValidation", "CAN_REGISTER_VALIDATORS", "REGISTRATION_API",
           "version_text"]

#: ``Usd.GetVersion()`` is ``(0, 25, 8)`` for the release USD calls 25.08.
USD_VERSION: tuple[int, int] = (int(Usd.GetVersion()[1]), int(Usd.GetVersion()[2]))

UsdValidation: ModuleType | None
try:
    from pxr import UsdValidation
except ImportError:  # usd-core 24.8
    UsdValidation = None

#: The registry methods our validators need.
REGISTRATION_API = ("RegisterPrimValidator", "RegisterPluginPrimValidator")

CAN_REGISTER_VALIDATORS = UsdValidation is not None and all(
    hasattr(UsdValidation.ValidationRegistry, name) for name in REGISTRATION_API)


def version_text() -> str:
    """``"25.8"``: the loaded USD's version as USD's releases name it."""
    return f"{USD_VERSION[0]}.{USD_VERSION[1]}"
