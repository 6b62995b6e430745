"""Public names of a package imported on first use (PEP 562), so that importing a layer
loads nothing heavy: ``import usdskin_wrinkles`` imports ``core``, and ``inspect``,
``validate`` and ``apply`` import ``usd``, without numpy.

A package lists its public names in a literal ``__all__`` and where each is defined in
a table, one line a submodule (``submodule: Name Name ...``), then sets::

    _EXPORTS = exports_table('''
        errors: WrinkleError UsageError
        micro: micro
    ''')
    __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

A name equal to its submodule's is the submodule itself (``micro: micro``).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping

__all__ = ["exports_table", "lazy_exports"]


def exports_table(table: str) -> dict[str, str]:
    """``{public name: submodule}`` from lines ``submodule: Name Name ...``."""
    out: dict[str, str] = {}
    for line in table.strip().splitlines():
        module, _, names = line.partition(":")
        out.update(dict.fromkeys(names.split(), module.strip()))
    return out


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
