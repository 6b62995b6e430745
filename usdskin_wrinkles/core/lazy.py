"""Public names of a package imported on first use (PEP 562), so that importing a layer
loads nothing heavy: ``import usdskin_wrinkles`` imports ``core``, and ``inspect``,
``validate`` and ``apply`` import ``usd``, without numpy.

A package lists ``{public name: the submodule that defines it}`` and sets::

    __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

A name that maps to itself is a subpackage (``"micro": "micro"``).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package`` for ``exports``."""

    def __getattr__(name: str) -> object:  # noqa: N807 - the module hook's own name
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = importlib.import_module(f"{package}.{exports[name]}")
        return module if exports[name] == name else getattr(module, name)

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
