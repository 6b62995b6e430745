"""Peak memory of `process` against the number of frames (DESIGN §9: flat in frames).

Builds an example (``--example forehead``, examples/forehead.py, by default; or
``--example micro_patch``, examples/micro_patch.py, whose mesh has
``skinWrinkles:micro:dynamic`` on, so every frame carries its per-triangle strain
tensors from the strain pass to the bake) with N frames for several N, runs
``process_stage`` on each in a fresh interpreter, and prints the child's peak resident
set size (``ru_maxrss``) and its ratio to the smallest N. The target is a ratio close
to 1 while the frame count grows: frames are streamed, and the dynamic micro
structure's strain tensors cross the strain -> bake barrier on disk
(``strain_pass.UVStrains``). On ``--example micro_patch --grid 301 --layer clips`` the
peak still grows with the frames (about 2 MB a frame besides the tensors, source not
yet found), less than before the spill.

Run: ``python benchmarks/memory.py [--example micro_patch --grid 301] [--frames 12 48
192] [--resolution 512] [--jobs 1] [--layer one|clips|none]``. The output layer's time
samples (strain primvars, guides: per face and point of every frame) are held by USD
until the layer is saved, so ``--layer one`` grows with the frames on a dense mesh;
``--layer none`` measures the strain pass and the bake alone.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

CHILD = r"""
import importlib.util, resource, sys
from pathlib import Path
import usdskin_wrinkles.usd
from usdskin_wrinkles.pipeline.process import process_stage
spec = importlib.util.spec_from_file_location("example", sys.argv[1])
example = importlib.util.module_from_spec(spec); spec.loader.exec_module(example)
out = Path(sys.argv[2]); frames = int(sys.argv[3]); res = int(sys.argv[4])
jobs = int(sys.argv[5])
if int(sys.argv[6]):  # vertices per side of micro_patch's grid
    example.N = int(sys.argv[6])
layer = sys.argv[7]
src = example.build(out, frames=frames)
summary = process_stage(src, out / "o.usda", resolution=res, quiet=True, jobs=jobs,
                        write_layer=layer != "none", textures_dir=out / "tex",
                        clips=8 if layer == "clips" else None)
assert len(summary.frames) >= frames, summary.frames
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def peak_rss_kib(frames: int, resolution: int, example: str = "forehead",
                 jobs: int = 1, grid: int = 0, layer: str = "one") -> int:
    """The peak RSS (KiB) of one ``process_stage`` run in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, str(REPO / "examples" / f"{example}.py"), tmp,
             str(frames), str(resolution), str(jobs), str(grid), layer],
            capture_output=True, text=True, check=True)
    return int(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[12, 48, 192])
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--example", choices=("forehead", "micro_patch"),
                        default="forehead",
                        help="micro_patch: skinWrinkles:micro:dynamic on")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--grid", type=int, default=0,
                        help="micro_patch: vertices per side of its grid (default: the "
                        "example's); a denser grid makes every frame's strain tensors "
                        "(12 bytes per triangle) weigh")
    parser.add_argument("--layer", choices=("one", "clips", "none"), default="one",
                        help="one: the output layer (its time samples are held in memory "
                        "until it is saved: they grow with the frames); clips: value clips "
                        "of 8 frames; none: --no-layer, the textures only (the strain "
                        "pass and the bake alone)")
    args = parser.parse_args(argv)
    base = None
    print(f"process peak RSS vs frame count ({args.example} example, {args.resolution}², "
          f"--jobs {args.jobs}, layer: {args.layer})")
    for n in args.frames:
        kib = peak_rss_kib(n, args.resolution, args.example, args.jobs, args.grid,
                           args.layer)
        base = base or kib
        print(f"  {n:5d} frames: peak RSS {kib / 1024:8.1f} MiB   ratio {kib / base:5.2f}x")
    print("  target: flat in the number of frames (ratio ~1)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
