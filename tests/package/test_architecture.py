"""Guards that keep the layout of docs/architecture.md true.

The imports of every module of the package are read with ``ast`` (module level,
inside functions, under ``if TYPE_CHECKING:``, and ``importlib.import_module("...")``
with a literal name) and checked against one explicit rule table:

* no import cycle between modules;
* no ``pxr`` import under ``core/``;
* ``pxr`` imported only under ``usd/``, ``render/`` and ``tools/``, and by the CLI's
  preload (:data:`PXR_ALLOWED`);
* no import that points up a layer (cli/render/tools > pipeline > usd > core; the
  top-level ``usdskin_wrinkles/__init__.py`` may import core only);
* the texture rooms (:data:`TEXTURE_ROOMS`: bake, compose, workers, masks, frames)
  reach no ``usd/`` module, directly or through what they import.

The checkers take the package folder, so each rule is also shown to fail on a
violation planted in a temporary copy of the package.

A second test imports and uses every core module in a fresh interpreter in which
``pxr`` cannot be imported.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import usdskin_wrinkles

PKG_DIR = Path(usdskin_wrinkles.__file__).resolve().parent
ROOT = "usdskin_wrinkles"

#: Layer of each top-level part of the package ("" is the package's own __init__).
LAYER_OF_PART = {
    "": "root",
    "core": "core",
    "usd": "usd",
    "pipeline": "pipeline",
    "cli": "app",
    "render": "app",
    "tools": "app",
    "__main__": "app",
}

#: The layers each layer may import (imports point one way only:
#: app (cli, render, tools) -> pipeline -> usd -> core). ``root`` is the top-level
#: package: it imports core only, and everything above core may import it (for
#: ``plugin_path`` and the error types it re-exports).
MAY_IMPORT = {
    "root": {"core"},
    "core": {"core"},
    "usd": {"core", "usd", "root"},
    "pipeline": {"core", "usd", "pipeline", "root"},
    "app": {"core", "usd", "pipeline", "app", "root"},
}

#: Third-party imports forbidden per layer.
FORBIDDEN_EXTERNAL = {"core": {"pxr"}, "root": {"pxr"}}

#: Where pxr may be imported: ``{module or package: None (anywhere in it) or the one
#: function of the module that may}``. Everything else reaches USD through ``usd/``.
PXR_ALLOWED: dict[str, str | None] = {
    f"{ROOT}.usd": None,
    f"{ROOT}.render": None,  # the Storm renders (the render venv's own pxr)
    f"{ROOT}.tools": None,  # developer tools: schema generation and docs, compare_outputs
    f"{ROOT}.cli": "_heavy_imports",  # the preload, with signals deferred (issue 12)
}

#: The texture rooms: the per-frame bake and what texture workers import. They reach
#: no ``usd/`` module (plans reach them as numpy arrays and core classes).
TEXTURE_ROOMS = tuple(f"{ROOT}.pipeline.{m}"
                      for m in ("bake", "compose", "workers", "masks", "frames"))


def module_name(path: Path, pkg_dir: Path = PKG_DIR) -> str:
    rel = path.relative_to(pkg_dir.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules(pkg_dir: Path = PKG_DIR) -> dict[str, Path]:
    """``{dotted name: file}`` of every module of the package in ``pkg_dir``."""
    return {module_name(p, pkg_dir): p for p in sorted(pkg_dir.rglob("*.py"))}


def layer(name: str) -> str:
    parts = name.split(".")
    part = parts[1] if len(parts) > 1 else ""
    return LAYER_OF_PART[part]


def _is_package(name: str, modules: dict[str, Path]) -> bool:
    return name in modules and modules[name].name == "__init__.py"


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int]]:
    """Every module ``path`` imports, as ``(dotted name, line)``: package modules by
    their most specific module (``from a.b import c`` is ``a.b.c`` when that is a
    module, else ``a.b``), other imports by their full dotted name."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    here = name if _is_package(name, modules) else name.rpartition(".")[0]
    found: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                sub = f"{mod}.{a.name}"
                found.append((sub if sub in modules else mod, node.lineno))
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name)
                       and node.func.id in ("import_module", "__import__")))):
            found.append((node.args[0].value, node.lineno))
    return found


def _internal(target: str, modules: dict[str, Path]) -> str | None:
    """The package module ``target`` names (itself or its closest parent), else None."""
    if target != ROOT and not target.startswith(ROOT + "."):
        return None
    while target not in modules:
        target = target.rpartition(".")[0]
    return target


def import_graph(pkg_dir: Path = PKG_DIR) -> dict[str, dict[str, int]]:
    modules = package_modules(pkg_dir)
    graph: dict[str, dict[str, int]] = {m: {} for m in modules}
    for name, path in modules.items():
        for target, line in imports_of(name, path, modules):
            t = _internal(target, modules)
            if t is not None and t != name:
                graph[name].setdefault(t, line)
    return graph


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in graph:
        if v not in index:
            visit(v)
    return out


# ------------------------------------------------------------------- the rule table

def test_rule_table_covers_every_part_of_the_package():
    parts = {name.split(".")[1] if "." in name else "" for name in package_modules()}
    assert parts <= set(LAYER_OF_PART), f"add {sorted(parts - set(LAYER_OF_PART))} to the table"
    assert set(LAYER_OF_PART.values()) == set(MAY_IMPORT)


def test_the_parser_sees_imports_inside_functions_and_type_checking(tmp_path):
    """The checks below can fail: a module with hidden imports is read in full."""
    modules = package_modules()
    fake = tmp_path / "m.py"
    fake.write_text(textwrap.dedent("""
        from typing import TYPE_CHECKING
        if TYPE_CHECKING:
            from usdskin_wrinkles.pipeline.plan import MeshPlan
        def f():
            from pxr import Usd
            import importlib
            return importlib.import_module("usdskin_wrinkles.usd.schema")
        from usdskin_wrinkles.core import geometry, macro
    """))
    got = {t for t, _ in imports_of(f"{ROOT}.core.m", fake, modules)}
    assert {"usdskin_wrinkles.pipeline.plan", "pxr", "usdskin_wrinkles.usd.schema",
            "usdskin_wrinkles.core.geometry", "usdskin_wrinkles.core.macro"} <= got
    assert cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]


def test_no_import_cycle_between_modules():
    found = cycles(import_graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def layer_violations(graph: dict[str, dict[str, int]]) -> list[str]:
    bad = []
    for name, targets in graph.items():
        for t, line in targets.items():
            if layer(t) not in MAY_IMPORT[layer(name)]:
                bad.append(f"{name}:{line} ({layer(name)}) imports {t} ({layer(t)})")
    return bad


def test_the_layer_rule_flags_upward_imports():
    up = {f"{ROOT}.core.geometry": {f"{ROOT}.usd.schema": 3},
          f"{ROOT}.usd.schema": {f"{ROOT}.pipeline.plan": 4},
          f"{ROOT}": {f"{ROOT}.usd": 5},
          f"{ROOT}.core.raster": {f"{ROOT}": 6}}
    assert len(layer_violations(up)) == 4
    down = {f"{ROOT}.cli.main": {f"{ROOT}.pipeline.process": 1, f"{ROOT}": 2},
            f"{ROOT}.pipeline.plan": {f"{ROOT}.usd.curves": 1, f"{ROOT}.core.raster": 2},
            f"{ROOT}.usd.curves": {f"{ROOT}.core.macro": 1},
            f"{ROOT}": {f"{ROOT}.core.errors": 1}}
    assert layer_violations(down) == []


def test_imports_point_down_the_layers_only():
    bad = layer_violations(import_graph())
    assert not bad, "imports that point up a layer:\n" + "\n".join(bad)


def test_no_pxr_under_core_or_in_the_top_level_package():
    modules = package_modules()
    bad = []
    for name, path in modules.items():
        banned = FORBIDDEN_EXTERNAL.get(layer(name), set())
        for target, line in imports_of(name, path, modules):
            if target.split(".")[0] in banned:
                bad.append(f"{name}:{line} imports {target}")
    assert not bad, "\n".join(bad)


# ------------------------------------------------------- pxr behind usd/ only

def _pxr_allowed(name: str) -> tuple[bool, str | None]:
    """Whether module ``name`` may import pxr, and the one function it may do it in."""
    for where, func in PXR_ALLOWED.items():
        if name == where and func is not None:
            return True, func
        if func is None and (name == where or name.startswith(where + ".")):
            return True, None
    return False, None


def _function_lines(path: Path, func: str) -> set[int]:
    """The lines of the module-level function ``func`` of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    return {ln for node in tree.body
            if isinstance(node, ast.FunctionDef) and node.name == func
            for ln in range(node.lineno, node.end_lineno + 1)}


def pxr_violations(pkg_dir: Path = PKG_DIR) -> list[str]:
    """Every pxr import of the package in ``pkg_dir`` outside :data:`PXR_ALLOWED`."""
    modules = package_modules(pkg_dir)
    bad = []
    for name, path in modules.items():
        ok, func = _pxr_allowed(name)
        lines = _function_lines(path, func) if func else set()
        for target, line in imports_of(name, path, modules):
            if target.split(".")[0] == "pxr" and not (ok and (func is None or line in lines)):
                bad.append(f"{name}:{line} imports {target}")
    return bad


def test_pxr_is_imported_only_behind_usd():
    bad = pxr_violations()
    assert not bad, ("pxr outside usd/, render/, tools/ and the CLI preload "
                     "(put the call behind a usd/ function):\n" + "\n".join(bad))


def texture_room_violations(pkg_dir: Path = PKG_DIR) -> list[str]:
    """Every ``usd/`` module a texture room reaches, with the chain of imports (parent
    packages count: importing ``a.b.c`` runs ``a/__init__`` and ``a/b/__init__``)."""
    graph = import_graph(pkg_dir)
    bad = []
    for room in TEXTURE_ROOMS:
        chain: dict[str, list[str]] = {room: [room]}
        todo = [room]
        while todo:
            m = todo.pop()
            nexts = list(graph.get(m, {}))
            parts = m.split(".")
            nexts += [".".join(parts[:k]) for k in range(1, len(parts))]
            for t in nexts:
                if t in graph and t not in chain:
                    chain[t] = chain[m] + [t]
                    todo.append(t)
        bad += [" -> ".join(path) for m, path in sorted(chain.items()) if layer(m) == "usd"]
    return bad


def test_the_texture_rooms_import_no_usd_module():
    bad = texture_room_violations()
    assert not bad, "texture rooms reaching usd/:\n" + "\n".join(bad)


def _copy_package(tmp_path: Path) -> Path:
    dst = tmp_path / "pkg" / ROOT
    shutil.copytree(PKG_DIR, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _plant(pkg: Path, rel: str, code: str) -> None:
    f = pkg / rel
    f.write_text(f.read_text(encoding="utf-8") + "\n\n" + textwrap.dedent(code),
                 encoding="utf-8")


def test_the_pxr_rule_fails_on_planted_violations(tmp_path):
    pkg = _copy_package(tmp_path)
    assert pxr_violations(pkg) == pxr_violations()  # the copy is read like the package
    _plant(pkg, "pipeline/compose.py", """
        def _planted():
            from pxr import Sdf
            return Sdf
    """)
    _plant(pkg, "cli/process_cmd.py", "import pxr.Usd\n")
    _plant(pkg, "cli/__init__.py", """
        def _not_the_preload():
            from pxr import Usd
            return Usd
    """)
    _plant(pkg, "core/geometry.py", "from pxr import Gf  # noqa\n")
    new = sorted(set(pxr_violations(pkg)) - set(pxr_violations()))
    assert sorted(v.split(":")[0] for v in new) == [
        f"{ROOT}.cli", f"{ROOT}.cli.process_cmd", f"{ROOT}.core.geometry",
        f"{ROOT}.pipeline.compose"], new
    # the preload itself stays allowed, and so does usd/
    _plant(pkg, "usd/curves.py", "from pxr import Vt\n")
    assert sorted(set(pxr_violations(pkg)) - set(pxr_violations())) == new


def test_the_texture_room_rule_fails_on_planted_violations(tmp_path):
    pkg = _copy_package(tmp_path)
    assert texture_room_violations(pkg) == []
    _plant(pkg, "pipeline/masks.py", """
        def _planted():
            from usdskin_wrinkles.usd.params import MeshParams
            return MeshParams
    """)
    bad = texture_room_violations(pkg)
    assert f"{ROOT}.pipeline.masks -> {ROOT}.usd.params" in bad
    # reached through another pipeline module (plan fits the curves through usd/)
    pkg = _copy_package(tmp_path / "second")
    _plant(pkg, "pipeline/frames.py", "from usdskin_wrinkles.pipeline import plan  # noqa\n")
    bad = texture_room_violations(pkg)
    assert any(b.startswith(f"{ROOT}.pipeline.frames -> {ROOT}.pipeline.plan -> ")
               and b.split(" -> ")[-1].startswith(f"{ROOT}.usd") for b in bad), bad


# ------------------------------------------------------------ core without pxr

_BLOCK_PXR = """
import importlib.abc, sys

class _NoPxr(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "pxr" or name.startswith("pxr."):
            raise ImportError(f"pxr is blocked in this test ({name})")
        return None

sys.meta_path.insert(0, _NoPxr())
"""

_USE_CORE = """
import importlib, pkgutil, sys, tempfile
from pathlib import Path

import numpy as np

try:
    import pxr  # noqa: F401
except ImportError:
    pass
else:
    raise SystemExit("the pxr blocker does not work")

import usdskin_wrinkles.core as core_pkg

names = sorted(m.name for m in pkgutil.walk_packages(core_pkg.__path__, "usdskin_wrinkles.core."))
for n in names:
    importlib.import_module(n)

from usdskin_wrinkles.core import (atomic, errors, geometry, imagefiles, macro, mechanics,
                                   micro, raster, shading, texspace)

# a 4x4 grid of unit squares, UV = xy / 4
n = 5
x = np.linspace(0.0, 4.0, n)
xx, yy = np.meshgrid(x, x)
pts = np.stack([xx.ravel(), yy.ravel(), 0.1 * np.sin(xx.ravel())], 1)
i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
v0 = (i * n + j).ravel()
tris = np.concatenate([np.stack([v0, v0 + 1, v0 + n + 1], 1),
                       np.stack([v0, v0 + n + 1, v0 + n], 1)])
uv = pts[:, :2] / 4.0
tri_uv = uv[tris]

b = geometry.barycentric(np.array([0.25, 0.25]), np.zeros(2), np.array([1.0, 0]),
                         np.array([0, 1.0]))
assert np.allclose(b, [0.5, 0.25, 0.25])
jac, ok = geometry.uv_jacobians(tri_uv, pts[tris])
assert ok.all() and jac.shape == (len(tris), 3, 2)
cp, face, bary, dist = geometry.closest_point_on_mesh(pts[:3] + [0, 0, 1.0], pts, tris)
assert np.all(dist > 0.5)
assert raster.triangle_id_image(uv * 16, tris, 16, 16).max() >= 0
assert raster.dilate(np.eye(4), np.eye(4, dtype=bool)).shape == (4, 4)

rasters = texspace.rasterize(tri_uv, 32)
assert list(rasters) == [1001] and rasters[1001].mask.all()
assert texspace.uv_islands(tri_uv, tris).max() == 0

poly = macro.sample_polyline(np.array([[4.0, 16.0], [28.0, 16.0]]), 1.0)
h = macro.macro_height((32, 32), [macro.MacroCurve(polyline_px=poly, half_width_px=4.0,
                                                   depth=0.1, heights=0.2)])
assert h.shape == (32, 32) and h.min() < 0 < h.max()
st, f, d = macro.project_to_surface(pts[:4], pts, tris, tri_uv)
assert np.allclose(st, uv[:4])
assert macro.planar_projection(pts).shape == (len(pts), 2)

params = micro.MicroParams(levels=2, cell_size=8.0, seed=1)
micro.params.check_micro_params(params, 32)
hm = micro.micro_height(32, params)
assert hm.shape == (32, 32) and hm.max() > 0

an = mechanics.StrainAnalyzer(pts, tris)
res = an.analyze(pts * [0.9, 1.0, 1.0])
assert res.principal.shape == (len(tris), 2) and np.all(res.principal[:, 1] < -0.05)
probe = mechanics.CurveProbe(np.array([[0.3, 0.5], [0.5, 0.5], [0.7, 0.5]]), pts, tris, tri_uv)
assert np.all(probe.stretch(pts * [1.0, 0.9, 1.0]) < 1.0)  # compressed across the curve
sim = mechanics.SkinSimulator(pts, tris, np.ones(len(pts)), [])
assert np.allclose(sim.solve([]).points, pts, atol=1e-6)

nrm = shading.height_to_normal(hm, 1.0)
assert nrm.shape == (32, 32, 3)
with tempfile.TemporaryDirectory() as tmp:
    imagefiles.write_height(Path(tmp) / "h.exr", hm)
    assert np.array_equal(imagefiles.read_image(Path(tmp) / "h.exr"), hm)
    with atomic.atomic_path(Path(tmp) / "a.txt") as t:
        Path(t).write_text("x")
assert str(errors.WrinkleError("bad", prim="/P", attr="a"))

used = sorted(m for m in sys.modules if m.startswith("usdskin_wrinkles"))
missing = sorted(set(names) - set(used))
assert not missing, missing
assert not any(m == "pxr" or m.startswith("pxr.") for m in sys.modules)
print("CORE-OK", len(names))
"""


@pytest.mark.subprocess
@pytest.mark.slow
def test_every_core_module_imports_and_works_without_pxr():
    names = [m for m in package_modules() if layer(m) == "core" and m != f"{ROOT}.core"]
    proc = subprocess.run([sys.executable, "-c", _BLOCK_PXR + _USE_CORE],
                          capture_output=True, text=True, timeout=300,
                          cwd=str(PKG_DIR.parent))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"CORE-OK {len(names)}" in proc.stdout


@pytest.mark.subprocess
def test_the_pxr_blocker_blocks():
    """The subprocess above would notice a blocker that lets pxr through."""
    proc = subprocess.run([sys.executable, "-c", _BLOCK_PXR + "import pxr.Usd"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "pxr is blocked" in proc.stderr


#: The core subpackages whose face is curated (a few names, the paper's API), not the
#: union of their submodules' ``__all__``.
CURATED_FACES = {
    f"{ROOT}.core.micro": {"MicroParams", "furrow_triangulations", "shape_function",
                           "micro_height", "write_micro_texture"},
}


@pytest.mark.parametrize("name", sorted(m for m in package_modules()
                                        if layer(m) == "core" and m.count(".") == 2
                                        and (PKG_DIR / "core" / m.split(".")[2]).is_dir()))
def test_core_subpackages_declare_and_re_export_their_names(name):
    """Every core subpackage's __init__ has an explicit __all__ whose names it holds,
    each one defined in (and exported by) one of its own submodules."""
    mod = __import__(name, fromlist=["__all__"])
    assert hasattr(mod, "__all__") and mod.__all__, name
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing, missing
    assert len(set(mod.__all__)) == len(mod.__all__), "a name is exported twice"
    # the names imported from the submodules are exactly __all__ (nothing stale)
    tree = ast.parse(Path(mod.__file__).read_text(encoding="utf-8"))
    imported = {a.name for node in tree.body if isinstance(node, ast.ImportFrom)
                and (node.module or "").startswith(name + ".") for a in node.names}
    assert imported == set(mod.__all__)
    subs = {n.module for n in tree.body if isinstance(n, ast.ImportFrom)
            and (n.module or "").startswith(name + ".")}
    owned = set().union(*(__import__(sub, fromlist=["__all__"]).__all__ for sub in subs))
    assert set(mod.__all__) <= owned, "a name no submodule exports as its own"
    if name in CURATED_FACES:
        assert set(mod.__all__) == CURATED_FACES[name]
    else:  # the whole face: every submodule's names
        for sub in subs:
            assert set(__import__(sub, fromlist=["__all__"]).__all__) <= set(mod.__all__), sub
