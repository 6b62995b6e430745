"""The docstring examples of the package run as doctests (issue 20, item 5).

Every module whose source holds a ``>>>`` example is imported and its examples run
with :mod:`doctest`; a failing example fails the test (the examples' values are closed
forms, written in the docstring beside them). Modules that import pxr get
``import usdskin_wrinkles.usd`` first, which registers the schema plugin; without a
usable pxr they are skipped.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

import usdskin_wrinkles

PKG_DIR = Path(usdskin_wrinkles.__file__).resolve().parent
#: never imported by a usd-core process (it runs in the render venv)
NOT_IMPORTABLE = {"render/storm_worker.py"}


def modules_with_examples() -> list[str]:
    names = []
    for path in sorted(PKG_DIR.rglob("*.py")):
        rel = path.relative_to(PKG_DIR).as_posix()
        if rel in NOT_IMPORTABLE or ">>>" not in path.read_text(encoding="utf-8"):
            continue
        parts = ["usdskin_wrinkles", *Path(rel).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        names.append(".".join(parts))
    return names


def test_the_examples_are_found():
    found = set(modules_with_examples())
    # the core kernels with closed-form examples, and a pxr one
    for name in ("core.geometry", "core.mesh", "core.mechanics.tension_field",
                 "core.mechanics.buckling", "core.mechanics.strain", "usd.schema"):
        assert f"usdskin_wrinkles.{name}" in found


@pytest.mark.parametrize("name", modules_with_examples())
def test_docstring_examples_run(name):
    needs_usd = name.startswith(("usdskin_wrinkles.usd", "usdskin_wrinkles.render",
                                 "usdskin_wrinkles.tools"))
    if needs_usd:
        pytest.importorskip("pxr")
        importlib.import_module("usdskin_wrinkles.usd")  # registers the schema plugin
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(module, name) if t.examples]
    assert tests, f"{name} has '>>>' but doctest finds no example"
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
