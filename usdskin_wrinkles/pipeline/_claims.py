"""Which texture files this tool wrote (issue 11, item 3: never overwrite a file the tool
did not write without ``--force``).

Before a run writes any texture into a mesh folder it records the names it is about to
write in a claim file ``.usdskin-wrinkles.<key>.claim`` in that folder, written
atomically: JSON ``{"output": OUTPUT or null, "names": [...]}``. ``<key>`` is a hash of
OUTPUT and the sorted names, so a rerun of the same frames reuses its claim and
concurrent farm chunks (different frames) never write the same claim file. A texture
file is the tool's when a claim in its folder names it; an existing file no claim names
is somebody else's. After a layer commits, :func:`remove_stale` deletes the files that
this OUTPUT's earlier runs claimed and the new layer no longer names (item 2).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path

from usdskin_wrinkles.core.atomic import atomic_path
from usdskin_wrinkles.core.errors import WrinkleError

__all__ = ["claimed_names", "claim", "drop_unused_claim", "refuse_foreign_files",
           "claimants", "refuse_other_owner", "refuse_unowned", "release_to",
           "remove_stale", "CLAIM_GLOB"]

CLAIM_GLOB = ".usdskin-wrinkles.*.claim"


def _read_claim(path: Path) -> tuple[str | None, set[str]]:
    """``(output, names)`` of a claim file (``(None, set())`` when unreadable)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None, set()
    if isinstance(data, dict):
        out, names = data.get("output"), data.get("names")
    else:
        out, names = None, data
    if not isinstance(names, list):
        return None, set()
    return (out if isinstance(out, str) else None), {n for n in names if isinstance(n, str)}


def claimed_names(folder: Path) -> set[str]:
    """Every file name a claim in ``folder`` names (unreadable claims are ignored)."""
    out: set[str] = set()
    for f in Path(folder).glob(CLAIM_GLOB):
        out |= _read_claim(f)[1]
    return out


def claim(folder: Path, names: Iterable[str], output: str | None = None
          ) -> tuple[Path, bool]:
    """Record ``names`` (file names in ``folder``) as written by this tool for
    ``output`` (None: a farm chunk without a layer); returns the claim file and whether
    this call created it."""
    names = sorted(set(names))
    key = hashlib.sha1("\n".join([str(output), *names]).encode("utf-8")).hexdigest()[:16]
    path = Path(folder) / f".usdskin-wrinkles.{key}.claim"
    if path.exists() and set(names) <= _read_claim(path)[1]:
        return path, False
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps({"output": output, "names": names}) + "\n",
                             encoding="utf-8")
    return path, True


def remove_stale(folders: Iterable[Path], output: str, keep: set[Path]) -> int:
    """After ``output`` committed: delete the files its claims in ``folders`` name that
    are not in ``keep`` (the files the new layer names), the claims left naming nothing,
    and folders left empty. Files other outputs or farm chunks also claim, and files no
    claim names, are never touched. Returns the number of files removed."""
    keep = {Path(p).resolve() for p in keep}
    removed = 0
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            continue
        claims = {c: _read_claim(c) for c in folder.glob(CLAIM_GLOB)}
        # a file another output (or a farm chunk) also claims is still someone's
        others = {n for owner, names in claims.values() if owner != output for n in names}
        for c, (owner, names) in claims.items():
            if owner != output:
                continue
            left = []
            for n in names:
                f = folder / n
                if f.resolve() in keep:
                    left.append(n)
                elif n in others:
                    continue
                elif f.is_file() and not f.is_symlink():
                    f.unlink()
                    removed += 1
            if not left:
                c.unlink()
            elif len(left) < len(names):
                with atomic_path(c) as tmp:
                    Path(tmp).write_text(json.dumps({"output": owner, "names": sorted(left)})
                                         + "\n", encoding="utf-8")
        try:
            folder.rmdir()  # only when empty
        except OSError:
            pass
    return removed


def drop_unused_claim(path: Path) -> None:
    """Remove a claim none of whose files exists (a run that failed before writing)."""
    names = _read_claim(path)[1]
    if not any((Path(path).parent / n).exists() for n in names):
        try:
            Path(path).unlink()
        except OSError:
            pass


def refuse_foreign_files(paths: Iterable[Path], force: bool) -> None:
    """Raise when an existing file among ``paths`` is not claimed (unless ``force``)."""
    if force:
        return
    cache: dict[Path, set[str]] = {}
    for p in paths:
        p = Path(p)
        if not (p.exists() or p.is_symlink()):
            continue
        names = cache.get(p.parent)
        if names is None:
            names = cache[p.parent] = claimed_names(p.parent)
        if p.name not in names:
            raise WrinkleError("texture file exists and was not written by usdskin-wrinkles: "
                               "remove it, choose another --textures folder, or pass "
                               "--force to overwrite it", attr=str(p))


# ---------------------------------------------------------------- one owner per path
# (issue 24: ownership is proved by a claim naming the path, never by a comment)


def claimants(path: Path) -> set[str | None]:
    """The OUTPUTs (None: a farm chunk) whose claims in ``path``'s folder name it."""
    path = Path(path)
    if not path.parent.is_dir():
        return set()
    out: set[str | None] = set()
    for f in path.parent.glob(CLAIM_GLOB):
        owner, names = _read_claim(f)
        if path.name in names:
            out.add(owner)
    return out


def _same_output(a: str | None, b: str | None) -> bool:
    if a is None or b is None:
        return a is b
    return os.path.normcase(os.path.abspath(a)) == os.path.normcase(os.path.abspath(b))


def refuse_other_owner(paths: Iterable[Path], output: str | None, force: bool,
                       what: str = "texture file") -> None:
    """No two OUTPUTs claim one path: a path among ``paths`` that another OUTPUT's claim
    names is refused (one line naming that OUTPUT) unless ``force`` (farm chunks, which
    claim with no OUTPUT, share their files with the merge)."""
    if force:
        return
    cache: dict[Path, list[tuple[str | None, set[str]]]] = {}
    for p in paths:
        p = Path(p)
        claims = cache.get(p.parent)
        if claims is None:
            claims = cache[p.parent] = ([_read_claim(f) for f in p.parent.glob(CLAIM_GLOB)]
                                        if p.parent.is_dir() else [])
        for owner, names in claims:
            if owner is not None and p.name in names and not _same_output(owner, output):
                raise WrinkleError(f"{what} belongs to another OUTPUT ({owner}): choose "
                                   "another OUTPUT or --textures folder, or pass --force "
                                   "to take it over", attr=str(p))


def refuse_unowned(paths: Iterable[Path], output: str, force: bool) -> None:
    """Nothing beside OUTPUT is replaced unless this OUTPUT claims it: an existing file
    or folder among ``paths`` that no claim of ``output`` names is refused (one line:
    the other OUTPUT's, or not written by this tool) unless ``force``."""
    paths = [Path(p) for p in paths]
    refuse_other_owner(paths, output, force, what="path")
    if force:
        return
    for p in paths:
        if not (p.exists() or p.is_symlink()):
            continue
        if not any(_same_output(o, output) for o in claimants(p) if o is not None):
            kind = "folder" if p.is_dir() else "file"
            raise WrinkleError(f"a {kind} exists here that no claim of this OUTPUT names "
                               "(not written by usdskin-wrinkles for it): remove it, "
                               "choose another OUTPUT, or pass --force to replace it",
                               attr=str(p))


def release_to(paths: Iterable[Path], output: str | None) -> None:
    """``--force``: the names of ``paths`` leave every other OUTPUT's claims (the file
    now belongs to ``output`` alone)."""
    by_folder: dict[Path, set[str]] = {}
    for p in paths:
        by_folder.setdefault(Path(p).parent, set()).add(Path(p).name)
    for folder, names in by_folder.items():
        if not folder.is_dir():
            continue
        for c in folder.glob(CLAIM_GLOB):
            owner, claimed = _read_claim(c)
            if owner is None or _same_output(owner, output) or not claimed & names:
                continue
            left = sorted(claimed - names)
            if not left:
                c.unlink(missing_ok=True)
                continue
            with atomic_path(c) as tmp:
                Path(tmp).write_text(json.dumps({"output": owner, "names": left}) + "\n",
                                     encoding="utf-8")
