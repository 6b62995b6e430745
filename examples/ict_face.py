"""A real face, no hand-tuning: ICT FaceKit blend shapes → discovered wrinkles → bake.

Builds a UsdSkel stage from the ICT FaceKit OBJs in ``$SKIN_WRINKLES_TEST_ASSETS``
(default ``../shared/assets``, not part of this repository): the neutral face
(``M_Face`` group, centimetres) as a skinned Mesh whose blend shapes
``browInnerUp_L`` and ``browInnerUp_R`` are animated together from 0 to 1. Then

1. ``discover`` finds the forehead wrinkle lines from the blend shapes (one pose with
   both targets at full weight) and writes them, with band sizes from the width of
   the compressed region, into a layer that sublayers the face;
2. ``process`` bakes that layer with the defaults only (no parameter is authored:
   every length resolves from its physical default through ``metersPerUnit``).

Without the assets it prints why and exits 0 (``make demo`` skips it).

Run: ``python examples/ict_face.py --out out/demo/ict_face``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

TARGETS = ("browInnerUp_L", "browInnerUp_R")
HERE = Path(__file__).resolve().parent


def assets_folder() -> Path | None:
    """The ICT_FaceKit folder, or None when the assets are missing."""
    env = os.environ.get("SKIN_WRINKLES_TEST_ASSETS")
    # ../shared/assets beside the repository (or beside the folder of worktrees)
    bases = [Path(env)] if env else [HERE.parent.parent / "shared" / "assets",
                                     HERE.parent.parent.parent / "shared" / "assets"]
    need = ["generic_neutral_mesh.obj"] + [f"{t}.obj" for t in TARGETS]
    for base in bases:
        ict = base / "ICT_FaceKit"
        if all((ict / n).is_file() for n in need):
            return ict
    return None


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                  np.ndarray, np.ndarray]:
    """A tiny OBJ reader: ``(v (V,3), vt (T,2), counts (P,), fv (N,), ft (N,),
    group (P,))`` with 0-based face-vertex and texture indices per corner and the
    ``g``/``usemtl`` name of every polygon."""
    v, vt, counts, fv, ft, groups = [], [], [], [], [], []
    g = ""
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                v.append(line.split()[1:4])
            elif line.startswith("vt "):
                vt.append(line.split()[1:3])
            elif line.startswith("f "):
                toks = line.split()[1:]
                counts.append(len(toks))
                for t in toks:
                    parts = t.split("/")
                    fv.append(parts[0])
                    ft.append(parts[1] if len(parts) > 1 and parts[1] else "0")
                groups.append(g)
            elif line.startswith(("g ", "usemtl ")) and len(line.split()) > 1:
                g = line.split(maxsplit=1)[1].strip()
    return (np.array(v, float), np.array(vt, float), np.array(counts),
            np.array(fv, int) - 1, np.array(ft, int) - 1, np.array(groups))


def build(out_dir: Path, ict: Path | None = None, group: str | None = "M_Face",
          targets: tuple[str, ...] = TARGETS, meters_per_unit: float = 0.01,
          scale: float = 1.0, others: tuple[str, ...] = (),
          material: bool = False) -> Path:
    """Write ``out_dir/face.usda``: the ICT face as a UsdSkel mesh with ``targets`` as
    blend shapes animated together (weights 0, 0.5, 1 at frames 0, 1, 2). ``scale``
    multiplies the centimetre coordinates (with ``meters_per_unit`` to author the same
    face in m or mm). SkinWrinklesAPI is applied with nothing authored. ``group=None``
    keeps the whole head (eyes, teeth...) as one mesh with one face GeomSubset per OBJ
    material (``Face``, ``EyeOcclusion``...), whose UVs overlap in tile 1001.

    ``others``: more OBJ groups (``M_ScleraLeft``...), each its own static Mesh
    ``/Head/<group without M_>`` beside the face, without SkinWrinklesAPI (not
    processed). ``material``: bind one skin UsdPreviewSurface ``/Head/Looks/Skin`` to
    the face and to every one of ``others`` (a material they share)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

    import usdskin_wrinkles.usd  # noqa: F401
    from usdskin_wrinkles.usd.schema import SkinWrinklesAPI

    ict = ict or assets_folder()
    if ict is None:
        raise FileNotFoundError("ICT FaceKit assets not found")
    out_dir.mkdir(parents=True, exist_ok=True)
    v, vt, counts, fv, ft, groups = read_obj(ict / "generic_neutral_mesh.obj")
    off = np.concatenate([[0], np.cumsum(counts)[:-1]])
    keep = np.flatnonzero(groups == group) if group else np.arange(len(counts))
    corner = np.concatenate([off[f] + np.arange(counts[f]) for f in keep])
    used = np.unique(fv[corner])
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    pts = v[used] * scale
    path = out_dir / "face.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", float(meters_per_unit))
    stage.SetMetadata("upAxis", "Y")
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)
    stage.SetTimeCodesPerSecond(24)
    root = UsdSkel.Root.Define(stage, "/Head")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Head/Skel")
    skel.CreateJointsAttr(["root"])
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1)])
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1)])
    anim = UsdSkel.Animation.Define(stage, "/Head/Skel/Anim")
    anim.CreateJointsAttr(["root"])
    anim.CreateTranslationsAttr([Gf.Vec3f(0)])
    anim.CreateRotationsAttr([Gf.Quatf(1)])
    anim.CreateScalesAttr([Gf.Vec3h(1, 1, 1)])
    anim.CreateBlendShapesAttr(list(targets))
    weights = anim.CreateBlendShapeWeightsAttr()
    for t, w in ((0, 0.0), (1, 0.5), (2, 1.0)):
        weights.Set(Vt.FloatArray([w] * len(targets)), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Head/Face")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts[keep].astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
        remap[fv[corner]].astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr("none")
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray.FromNumpy(vt.astype(np.float32)))
    st.SetIndices(Vt.IntArray.FromNumpy(ft[corner].astype(np.int32)))
    if not group:
        for g in np.unique(groups):
            UsdGeom.Subset.CreateGeomSubset(
                mesh, g[2:] if g.startswith("M_") else g, UsdGeom.Tokens.face,
                Vt.IntArray.FromNumpy(np.flatnonzero(groups[keep] == g).astype(np.int32)))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    shape_paths = []
    for name in targets:
        sv, *_ = read_obj(ict / f"{name}.obj")
        delta = (sv[used] - v[used]) * scale
        moved = np.flatnonzero(np.linalg.norm(delta, axis=1) > 0)
        shape = UsdSkel.BlendShape.Define(stage, f"/Head/Face/{name}")
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(delta[moved].astype(np.float32)))
        shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moved.astype(np.int32)))
        shape_paths.append(shape.GetPath())
    binding.CreateBlendShapesAttr(list(targets))
    binding.CreateBlendShapeTargetsRel().SetTargets(shape_paths)
    SkinWrinklesAPI.Apply(mesh.GetPrim())
    extra = [_static_mesh(stage, f"/Head/{g[2:] if g.startswith('M_') else g}",
                          v * scale, vt, counts, fv, ft, off, np.flatnonzero(groups == g))
             for g in others]
    if material:
        _bind_skin_material(stage, [mesh.GetPrim()] + extra)
    stage.GetRootLayer().Save()
    return path


def _static_mesh(stage, path: str, v: np.ndarray, vt: np.ndarray, counts: np.ndarray,
                 fv: np.ndarray, ft: np.ndarray, off: np.ndarray, keep: np.ndarray):
    """A plain Mesh of the OBJ polygons ``keep`` (faceVarying ``st``); its prim."""
    from pxr import Sdf, UsdGeom, Vt

    if len(keep) == 0:
        raise ValueError(f"no polygon in the OBJ group for {path}")
    corner = np.concatenate([off[f] + np.arange(counts[f]) for f in keep])
    used, local = np.unique(fv[corner], return_inverse=True)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v[used].astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts[keep].astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(local.astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr("none")
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray.FromNumpy(vt.astype(np.float32)))
    st.SetIndices(Vt.IntArray.FromNumpy(ft[corner].astype(np.int32)))
    return mesh.GetPrim()


def _bind_skin_material(stage, prims) -> None:
    """One UsdPreviewSurface (skin albedo) at ``/Head/Looks/Skin``, bound to ``prims``."""
    from pxr import Sdf, UsdShade

    mat = UsdShade.Material.Define(stage, "/Head/Looks/Skin")
    surf = UsdShade.Shader.Define(stage, "/Head/Looks/Skin/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.78, 0.57, 0.47))
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.7)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    for prim in prims:
        UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)


def run(out_dir: Path, resolution: int = 512, quiet: bool = True):
    """Build, discover (both targets as one pose), process; returns
    ``(face stage, discovered layer, DiscoverSummary, ProcessSummary)``."""
    from usdskin_wrinkles.pipeline.discover import discover_stage
    from usdskin_wrinkles.pipeline.process import process_stage

    face = build(out_dir)
    curves = out_dir / "face_discovered.usda"
    disc = discover_stage(face, curves, targets=[list(TARGETS)])
    summary = process_stage(curves, out_dir / "face_wrinkles.usda", resolution=resolution,
                            quiet=quiet)
    return face, curves, disc, summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/demo/ict_face")
    parser.add_argument("--resolution", type=int, default=512)
    args = parser.parse_args(argv)
    if assets_folder() is None:
        print("ict_face: skipped: the ICT FaceKit OBJs (generic_neutral_mesh, "
              f"{', '.join(TARGETS)}) are not in $SKIN_WRINKLES_TEST_ASSETS/ICT_FaceKit "
              "(or ../shared/assets/ICT_FaceKit)")
        return 0
    face, curves, disc, summary = run(Path(args.out).resolve(), args.resolution)
    for mesh, cs in disc.curves.items():
        print(f"{mesh}: {len(cs)} discovered curve(s): "
              + ", ".join(f"{n} (band {b:.3g} cm)" for n, b, _ in cs))
    print(f"output stage: {summary.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
