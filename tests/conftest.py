"""Shared fixtures. ``usdskin_wrinkles`` is imported first so the schema plugin
is registered before anything builds USD's schema registry.

The tests mirror the package's layers: ``core/``, ``usd/``, ``pipeline/``, ``cli/``,
``farm/``, ``render/`` (real Storm), ``examples/`` (the examples and the real assets),
``reliability/``, ``package/`` (the architecture guard) and ``tools/``. Helpers shared
across folders live here in ``tests/`` (``fixtures_meshes``, ``fixtures_stages``,
``render_utils``, ``dask_faults``, ``jsonschema_lite``) and import by name, like the
examples: pyproject.toml's ``pythonpath`` option puts ``tests/`` and ``examples/`` on
``sys.path``. Test file names stay unique across folders.

Markers (registered in pyproject.toml, ``--strict-markers``): ``render``, ``assets``,
``slow`` (> ~3 s), ``subprocess`` (spawns the CLI or another Python; every test that
uses the ``storm`` fixture gets it here) and ``dask``. ``make test-fast`` runs
``-m "not slow and not dask"``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import usdskin_wrinkles.usd  # noqa: F401  (registers the plugin; must come first)

REPO = Path(__file__).resolve().parent.parent

# The repo's render venv (`make render-env`), passed the way the Makefile passes it: the
# package itself never assumes a repo (it looks in the user cache after the variable).
_REPO_RENDER_PYTHON = REPO / ".venv-render" / "bin" / "python"
if not os.environ.get("USDSKIN_WRINKLES_RENDER_PYTHON") and _REPO_RENDER_PYTHON.exists():
    os.environ["USDSKIN_WRINKLES_RENDER_PYTHON"] = str(_REPO_RENDER_PYTHON)


@pytest.fixture(scope="session")
def assets_dir() -> Path:
    """The real third-party assets, or skip with a clear reason."""
    value = os.environ.get("SKIN_WRINKLES_TEST_ASSETS")
    if not value:
        pytest.skip("SKIN_WRINKLES_TEST_ASSETS is not set: real-asset tests skipped")
    path = Path(value)
    if not path.is_dir():
        pytest.skip(f"SKIN_WRINKLES_TEST_ASSETS={value} is not a folder")
    return path


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(autouse=True)
def _reset_package_logger():
    """``cli.configure_logging`` installs a handler on the package logger; undo it after
    each test so log capture (caplog) and levels never leak from one test to the next."""
    import logging

    logger = logging.getLogger("usdskin_wrinkles")
    saved = (list(logger.handlers), logger.level, logger.propagate)
    yield
    logger.handlers[:], logger.level, logger.propagate = saved


def pytest_collection_modifyitems(items) -> None:
    """A test that renders through the ``storm`` fixture spawns the render venv's Python:
    it carries the ``subprocess`` marker too."""
    for item in items:
        if "storm" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.subprocess)
