"""`make demo`: the main job end to end on examples this repo generates.

1. An animated forehead patch (time-sampled points) whose skin is compressed across
   two expressive wrinkle curves: ``process`` bakes per-frame height/normal textures,
   primvars and curve heights into an output layer; Storm renders relaxed and
   compressed frames.
2. The same kind of forehead driven by a frontalis-like pair of muscles through the
   plane-stress simulator (``simulate``), then ``process`` on the simulated stage.
3. A static bake of a palm-like patch with three palm lines.
4. A flat patch squeezed, then stretched, with dynamic micro structure
   (``skinWrinkles:micro:dynamic``): Storm renders relaxed, squeezed and stretched.
5. A real face (the ICT FaceKit OBJs in ``../shared/assets``, when present): wrinkle
   curves discovered from its browInnerUp_L/R blend shapes, baked with the defaults.

Every stage, texture and preview path is printed at the end.

Run: ``python examples/demo.py --out out/demo``.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import time
from pathlib import Path

import usdskin_wrinkles.usd  # noqa: F401  (registers the schema plugin before pxr schemas)
from usdskin_wrinkles.cli import configure_logging
from usdskin_wrinkles.pipeline.process import process_stage

HERE = Path(__file__).resolve().parent


def _example(name: str):
    spec = importlib.util.spec_from_file_location(f"examples_{name}", HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def _render(stage: Path, out_dir: Path, times: list, prefix: str,
            frame_all: bool = False) -> list[Path]:
    """Previews as ``usdskin-wrinkles render`` makes them with its defaults: the
    key/fill/rim/dome rig, smooth shading, the camera on the wrinkled skin (or on the
    whole stage with ``frame_all``)."""
    from usdskin_wrinkles.cli.render_cmd import render
    from usdskin_wrinkles.render.storm import render_available

    ok, why = render_available()
    if not ok:
        print(f"  (previews skipped: {why})")
        return []
    return render(stage, out_dir, time=[t for t in times if t is not None] or None,
                  size=(512, 384), prefix=prefix, frame_all=frame_all)


def _report(title: str, summary, previews: list[Path], t0: float) -> None:
    print(f"\n== {title} ({time.perf_counter() - t0:.1f} s)")
    print(f"  output stage : {summary.output}")
    for layer in summary.layers:
        if layer != summary.output:
            print(f"  data layer   : {layer}")
    if summary.textures:
        folders = sorted({str(p.parent) for p in summary.textures})
        print(f"  textures     : {len(summary.textures)} files in {', '.join(folders)}")
    for (mesh, curve), h in sorted(summary.max_heights.items()):
        print(f"  curve {curve:<14s} on {mesh}: max bulge height {h:.4g}")
    for p in previews:
        print(f"  preview      : {p}")
    if summary.validation_errors:
        print("  validation errors:")
        for e in summary.validation_errors:
            print(f"    {e}")
    else:
        print("  UsdValidation: no errors")


def ict_face(out: Path, resolution: int) -> list[Path]:
    """4. The ICT FaceKit face (when the assets are there): curves discovered from its
    browInnerUp_L/R blend shapes, baked with the defaults only, rendered at rest and
    with both brows raised."""
    ex = _example("ict_face")
    if ex.assets_folder() is None:
        print("\n== real face (ICT FaceKit): skipped: the ICT FaceKit OBJs are not in "
              "$SKIN_WRINKLES_TEST_ASSETS/ICT_FaceKit (or ../shared/assets/ICT_FaceKit)")
        return []
    t0 = time.perf_counter()
    _face, _curves, disc, summary = ex.run(out / "ict_face", resolution, quiet=False)
    n = sum(len(c) for c in disc.curves.values())
    previews = _render(summary.output, out / "ict_face" / "preview", [0.0, 2.0], "ict")
    previews += _render(summary.output, out / "ict_face" / "preview", [2.0], "ict_whole",
                        frame_all=True)
    _report(f"real face (ICT FaceKit, {n} discovered curves, defaults only)", summary,
            previews, t0)
    return previews


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/demo", help="output folder")
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--docs-images", metavar="DIR",
                        help="also copy the Storm previews the README shows into DIR "
                        "(docs/images)")
    args = parser.parse_args(argv)
    configure_logging()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    def scene(name: str, title: str, prefix: str, animated: bool,
              frames_shown: list | None = None) -> list[Path]:
        """Build example ``name`` into ``out/name``, process it, render, report
        (``frames_shown``: the frames to render, else the first and the middle one)."""
        t0 = time.perf_counter()
        src = _example(name).build(out / name)
        result = out / name / f"{name}_wrinkles.usda"
        summary = process_stage(src, result, resolution=args.resolution, quiet=False)
        frames = [f for f in summary.frames if f is not None]
        pick = [frames[0], frames[len(frames) // 2]] if animated and frames else [None]
        if frames_shown is not None:
            pick = frames_shown
        previews = _render(result, out / name / "preview", pick, prefix)
        _report(title, summary, previews, t0)
        return previews

    shots = scene("forehead", "forehead (time-sampled points)", "forehead", True)
    scene("forehead_muscles", "forehead driven by muscles (simulate + process)",
          "muscles", True)
    palm = scene("palm", "palm lines (static bake)", "palm", False)
    mp = _example("micro_patch")
    micro = scene("micro_patch", "dynamic micro structure (squeezed, then stretched)",
                  "micro", True, [0.0, float(mp.SQUEEZED), float(mp.STRETCHED)])
    ict_face(out, args.resolution)
    docs = {"storm_forehead_relaxed.png": shots[0] if shots else None,
            "storm_forehead_compressed.png": shots[-1] if len(shots) > 1 else None,
            "storm_palm.png": palm[0] if palm else None,
            "storm_micro_relaxed.png": micro[0] if micro else None,
            "storm_micro_squeezed.png": micro[1] if len(micro) > 2 else None,
            "storm_micro_stretched.png": micro[2] if len(micro) > 2 else None}

    if args.docs_images:
        target = Path(args.docs_images)
        target.mkdir(parents=True, exist_ok=True)
        for name, src_png in docs.items():
            if src_png is not None:
                shutil.copyfile(src_png, target / name)
                print(f"  docs image   : {target / name}")

    print(f"\nAll demo outputs are under {out}")
    print("Open them in usdview with PXR_PLUGINPATH_NAME="
          f"{usdskin_wrinkles.plugin_path()} usdview {out / 'forehead' / 'forehead_wrinkles.usda'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
