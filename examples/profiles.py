"""The output profiles a refactor must keep byte-identical (issue 20): the demo's
example stages and the farm profiles, each processed into its own folder under OUT.

``python examples/profiles.py OUT [--resolution N] [--frames A:B]``, then
``python -m usdskin_wrinkles.tools.compare_outputs BEFORE AFTER`` on two such folders
(one made before a change, one after). No previews are rendered: what is compared is
what ``process`` writes.

Profiles (each a folder of OUT):

- ``demo/<example>/``: forehead, forehead_muscles, palm and micro_patch as
  ``make demo`` builds them, processed with the defaults (``--jobs 1``), plus the
  forehead with ``--masks --material both --displacement height --format png``;
- ``farm/jobs2/``: the forehead with ``--jobs 2``;
- ``farm/dask2/``: the forehead on a Dask ``local:2`` cluster (skipped without the
  ``dask`` extra);
- ``farm/merge/``: the forehead as two ``--no-layer`` chunks and a
  ``--reuse-textures`` merge that writes the layer;
- ``farm/clips/``: the forehead written as value clips of 8 frames.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

EXAMPLES = ("forehead", "forehead_muscles", "palm", "micro_patch")


def _build(name: str, folder: Path) -> Path:
    """Build example ``name`` into ``folder`` (its stage path)."""
    folder.mkdir(parents=True, exist_ok=True)
    return importlib.import_module(name).build(folder)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--resolution", type=int, default=256)
    args = ap.parse_args(argv)
    import usdskin_wrinkles.usd  # noqa: F401  (registers the schema first)
    from usdskin_wrinkles.pipeline.process import process_stage

    out = Path(args.out).resolve()
    if out.exists():
        shutil.rmtree(out)
    res = args.resolution
    for name in EXAMPLES:
        src = _build(name, out / "demo" / name)
        process_stage(src, out / "demo" / name / f"{name}_wrinkles.usda", resolution=res)
        print(f"profiles: demo/{name}")
    src = _build("forehead", out / "demo" / "forehead_png")
    process_stage(src, out / "demo" / "forehead_png" / "forehead_wrinkles.usda",
                  resolution=res, masks=True, material="both", displacement="height",
                  fmt="png")
    print("profiles: demo/forehead_png")

    src = _build("forehead", out / "farm" / "jobs2")
    process_stage(src, out / "farm" / "jobs2" / "out.usda", resolution=res, jobs=2)
    print("profiles: farm/jobs2")
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("profiles: farm/dask2 skipped (no dask extra)")
    else:
        src = _build("forehead", out / "farm" / "dask2")
        process_stage(src, out / "farm" / "dask2" / "out.usda", resolution=res,
                      scheduler="local:2")
        print("profiles: farm/dask2")
    src = _build("forehead", out / "farm" / "merge")
    tex = out / "farm" / "merge" / "out_textures"
    for fr in ("0:11", "12:24"):
        process_stage(src, None, textures_dir=tex, frames=fr, resolution=res,
                      write_layer=False, validate=False)
    process_stage(src, out / "farm" / "merge" / "out.usda", resolution=res,
                  reuse_textures=True)
    print("profiles: farm/merge")
    src = _build("forehead", out / "farm" / "clips")
    process_stage(src, out / "farm" / "clips" / "out.usda", resolution=res, clips=8)
    print("profiles: farm/clips")
    print(f"profiles: all under {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
