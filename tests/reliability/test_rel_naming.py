"""Issue 11, item 3: texture folders can't collide; prim names that are long, unicode or
unsafe still give valid, unique, portable names (hypothesis properties), and the
processor uses them (``/World/X/Patch`` and ``/World_X/Patch`` got one folder on
06b708d)."""

from __future__ import annotations

import re

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pxr import Usd
from stages import add_mesh

from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.naming import MAX_LEN, mesh_folders

PORTABLE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
RESERVED = {"con", "prn", "aux", "nul", *(f"com{i}" for i in range(10)),
            *(f"lpt{i}" for i in range(10))}

# prim names: USD identifiers (ASCII or, since USD 24, UTF-8 XID), plus hostile text
name = st.one_of(
    st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True),
    st.text(min_size=1, max_size=40),
    st.sampled_from(["CON", "nul", "Com1", "a.b", ".hidden", "-x", "Ünïcødé", "面",
                     "a" * 400, "Patch", "patch", "PATCH"]),
)
paths = st.lists(st.lists(name, min_size=1, max_size=4).map(lambda p: "/" + "/".join(p)),
                 min_size=1, max_size=12, unique=True)


def _portable(f: str) -> bool:
    return (bool(PORTABLE.match(f)) and len(f) <= MAX_LEN
            and f.split(".")[0].lower() not in RESERVED)


@pytest.mark.slow
@given(paths)
def test_folders_are_unique_portable_and_stable(ps):
    out = mesh_folders(ps)
    assert set(out) == set(ps)
    folders = list(out.values())
    assert len({f.casefold() for f in folders}) == len(folders)  # case-insensitive FS too
    assert all(_portable(f) for f in folders), folders
    assert mesh_folders(list(reversed(ps))) == out  # independent of the order


safe_leaf = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,20}", fullmatch=True).filter(
    lambda n: n.lower() not in RESERVED)


@given(st.lists(safe_leaf, min_size=1, max_size=10,
                unique_by=lambda n: n.casefold()), st.lists(safe_leaf, max_size=3))
def test_safe_unique_names_keep_their_historical_folder(leaves, parents):
    """Meshes whose names are portable and distinct keep ``<mesh name>/`` (the layout
    every earlier output used)."""
    ps = ["/" + "/".join([*parents, leaf]) for leaf in leaves]
    assert mesh_folders(ps) == dict(zip(ps, leaves, strict=True))


def test_the_audit_collision_gets_two_folders():
    out = mesh_folders(["/World/X/Patch", "/World_X/Patch"])
    assert len(set(out.values())) == 2
    # the historical names where they were already distinct
    assert mesh_folders(["/World/Patch", "/World/B/Patch"]) == {
        "/World/Patch": "World_Patch", "/World/B/Patch": "World_B_Patch"}
    assert mesh_folders(["/World/Skin"]) == {"/World/Skin": "Skin"}


def test_processor_bakes_colliding_paths_into_two_folders(tmp_path, capsys):
    stage = Usd.Stage.CreateNew(str(tmp_path / "in.usda"))
    stage.SetMetadata("metersPerUnit", 0.01)
    add_mesh(stage, "/World/X/Patch")
    add_mesh(stage, "/World_X/Patch", offset=(10.0, 0.0, 0.0))
    stage.GetRootLayer().Save()
    out = tmp_path / "out.usda"
    assert main(["-q", "process", str(tmp_path / "in.usda"), "-o", str(out)]) == 0
    comp = Usd.Stage.Open(str(out))
    files = set()
    for mesh in ("/World/X/Patch", "/World_X/Patch"):
        f = comp.GetPrimAtPath(mesh).GetAttribute("skinWrinkles:heightMap").Get().path
        assert (tmp_path / f).is_file()
        files.add(f)
    assert len(files) == 2  # each mesh names its own texture
    assert len([p for p in (tmp_path / "out_textures").iterdir()]) == 2
