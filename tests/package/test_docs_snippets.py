"""The docs run as written (issue 23, item 8): every fenced ``sh``/``bash``/``python``
block of README.md and docs/*.md runs, in a fresh folder, or is marked illustrative by
an HTML comment ``<!-- illustrative -->`` (optionally ``<!-- illustrative: why -->``) on
the line right before its fence.

Each runnable block gets a scratch folder holding ``face.usda`` (the asset the examples
name: a Mesh ``/Face``, 10 x 10 cm in the z = 1 plane, y up, with ``st`` UVs) and a
``usdskin-wrinkles`` command on ``PATH`` that runs this checkout. ``sh`` blocks run
under ``bash -eu -o pipefail``; ``python`` blocks under this interpreter.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import usdskin_wrinkles

REPO = Path(usdskin_wrinkles.__file__).resolve().parent.parent
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
LANGS = {"sh": "sh", "bash": "sh", "shell": "sh", "python": "python", "py": "python"}
_FENCE = re.compile(r"^```([A-Za-z]*)\s*$")
_MARK = re.compile(r"^<!--\s*illustrative\b.*-->\s*$")


@dataclass(frozen=True)
class Snippet:
    file: str
    line: int
    lang: str
    code: str
    illustrative: bool

    @property
    def id(self) -> str:
        return f"{self.file}:{self.line}"


def snippets(path: Path) -> list[Snippet]:
    """The fenced sh/python blocks of ``path`` (line = the opening fence's, 1-based)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out, k = [], 0
    while k < len(lines):
        m = _FENCE.match(lines[k])
        if not m:
            k += 1
            continue
        end = next((j for j in range(k + 1, len(lines)) if lines[j].startswith("```")),
                   len(lines))
        lang = LANGS.get(m.group(1).lower())
        if lang:
            marked = k > 0 and bool(_MARK.match(lines[k - 1]))
            out.append(Snippet(str(path.relative_to(REPO)), k + 1, lang,
                               "\n".join(lines[k + 1:end]) + "\n", marked))
        k = end + 1
    return out


ALL = [s for doc in DOCS for s in snippets(doc)]
RUNNABLE = [s for s in ALL if not s.illustrative]


def test_the_docs_have_snippets_and_marks_sit_on_a_fence():
    assert len(ALL) >= 10 and RUNNABLE, [s.id for s in ALL]
    for doc in DOCS:
        lines = doc.read_text(encoding="utf-8").splitlines()
        for k, line in enumerate(lines):
            if _MARK.match(line):  # a mark that marks nothing is a typo
                nxt = lines[k + 1] if k + 1 < len(lines) else ""
                assert _FENCE.match(nxt) and LANGS.get(_FENCE.match(nxt).group(1).lower()), \
                    f"{doc.relative_to(REPO)}:{k + 1}: illustrative mark not before a snippet"


def _face(path: Path) -> None:
    from pxr import Sdf, Usd, UsdGeom, Vt

    import usdskin_wrinkles.usd  # noqa: F401

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(24)
    mesh = UsdGeom.Mesh.Define(stage, "/Face")
    stage.SetDefaultPrim(mesh.GetPrim())
    n = 21
    pts, uvs = [], []
    for i in range(n):
        for j in range(n):
            s, t = j / (n - 1), i / (n - 1)
            pts.append((-5 + 10 * s, 5 + 10 * t, 1.0))
            uvs.append((s, t))
    quads = [(i * n + j, i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j)
             for i in range(n - 1) for j in range(n - 1)]
    mesh.CreatePointsAttr(Vt.Vec3fArray(pts))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(quads)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([v for q in quads for v in q]))
    mesh.CreateExtentAttr([(-5, 5, 1), (5, 15, 1)])
    mesh.CreateSubdivisionSchemeAttr("none")
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(Vt.Vec2fArray(uvs))
    stage.GetRootLayer().Save()


@pytest.fixture(scope="module")
def face_usda(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("docs_asset") / "face.usda"
    _face(path)
    return path


@pytest.mark.parametrize("snippet", RUNNABLE, ids=[s.id for s in RUNNABLE])
def test_snippet_runs_as_written(snippet, face_usda, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "face.usda").write_bytes(face_usda.read_bytes())
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    tool = bin_dir / "usdskin-wrinkles"
    tool.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m usdskin_wrinkles "$@"\n')
    tool.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
               PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    env.pop("PXR_PLUGINPATH_NAME", None)
    if snippet.lang == "sh":
        argv = ["bash", "-eu", "-o", "pipefail", "-c", snippet.code]
    else:
        argv = [sys.executable, "-c", snippet.code]
    proc = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, (
        f"{snippet.id} failed (mark it <!-- illustrative --> if it cannot run):\n"
        f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
