"""Stage inputs through USD's asset resolver, and the checks on outputs.

An INPUT may be any identifier the active ``Ar`` resolver resolves: a file path,
a path found on ``PXR_AR_DEFAULT_SEARCH_PATH``, a package path
(``shot.usdz[face.usda]``) or a URI of a site resolver. Read-only commands
(``inspect``, ``validate``) open it as such; commands that write a layer beside
the input (``process``, ``simulate``, ``apply``) need it to resolve to a local file.

OUTPUT must be a writable local file: an identifier with a URI scheme, a folder, a
missing or read-only folder and a read-only file are refused with one line.
"""

from __future__ import annotations

import os
import re

from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["resolve_input", "local_input", "open_input", "check_local_output", "has_scheme"]

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]+:")


def has_scheme(identifier: str) -> bool:
    """``omniverse://host/a.usd``, ``http://...``: a URI, not a local path (a Windows
    drive letter ``C:`` is a path)."""
    return bool(_SCHEME.match(identifier)) and not re.match(r"^[A-Za-z]:[\\/]", identifier)


def resolve_input(identifier: str | os.PathLike) -> str:
    """The resolved path of ``identifier`` (``Ar.GetResolver().Resolve``).

    Raises:
        WrinkleError: one line when the resolver cannot resolve it.
    """
    from pxr import Ar

    text = os.fspath(identifier)
    if not text:
        raise WrinkleError("empty stage identifier")
    resolved = str(Ar.GetResolver().Resolve(text))
    if not resolved:
        raise WrinkleError(f"{text}: stage does not exist (the asset resolver cannot "
                           "resolve it)")
    return resolved


def local_input(identifier: str | os.PathLike) -> str:
    """``identifier`` resolved to a local file path (for commands that write beside it)."""
    text = os.fspath(identifier)
    if os.path.isfile(text) and not has_scheme(text):
        return text
    if os.path.isdir(text) and not has_scheme(text):
        raise WrinkleError("INPUT is a folder, expected a stage file", attr=text)
    resolved = resolve_input(text)
    if not os.path.isfile(resolved):
        raise WrinkleError(f"{text}: resolves to {resolved}, which is not a local file "
                           "(this command writes a layer that sublayers its input)")
    return resolved


def open_input(identifier: str | os.PathLike):
    """Open the stage ``identifier`` names (any resolvable identifier)."""
    from usdskin_wrinkles.usd.stages import open_stage

    text = os.fspath(identifier)
    resolve_input(text)
    return open_stage(text)


def check_local_output(path: str | os.PathLike, option: str = "-o",
                       creates_folders: bool = False) -> None:
    """Refuse, with one line, an OUTPUT that is not a writable local file.

    ``creates_folders``: the command makes missing folders itself (``process``), so
    the nearest existing folder above OUTPUT must be writable instead.
    """
    text = os.fspath(path)
    if has_scheme(text):
        raise WrinkleError(f"{option} {text}: outputs must be local files, not asset-resolver "
                           "identifiers or URIs")
    full = os.path.abspath(text)
    if os.path.isdir(full):
        raise WrinkleError(f"{option} {text}: is a folder, expected a file name")
    folder = os.path.dirname(full)
    if creates_folders:
        while not os.path.exists(folder) and os.path.dirname(folder) != folder:
            folder = os.path.dirname(folder)
    if not os.path.exists(folder):
        raise WrinkleError(f"{option} {text}: output folder {folder} does not exist")
    if not os.path.isdir(folder):
        raise WrinkleError(f"{option} {text}: output folder {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise WrinkleError(f"{option} {text}: output folder {folder} is not writable")
    if os.path.exists(full) and not os.access(full, os.W_OK):
        raise WrinkleError(f"{option} {text}: output file is read-only")
