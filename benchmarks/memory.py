"""Peak memory of `process` against the number of frames (DESIGN §9: flat in frames).

Builds an example (``--example forehead``, examples/forehead.py, by default; or
``--example micro_patch``, examples/micro_patch.py, whose mesh has
``skinWrinkles:micro:dynamic`` on, so every frame carries its per-triangle strain
tensors from the strain pass to the bake) with N frames for several N, each in its own
interpreter, then measures, in a fresh interpreter per N and ``--layer``, three parts
of the peak resident set size (Linux ``/proc/self/status``):

- **input stage**: the input opened with ``Usd.Stage.Open`` and every time sample of
  every attribute read once (the peak, and the resident size afterwards). USD holds the
  input layer whole: its time-sampled points stay resident (12 bytes per vertex and
  frame as ``float3``), and parsing a ``.usda`` text peaks at about three times that
  while the text and the parsed values are both held. This is the input's cost, the
  same for any tool that opens the stage.
- **our run**: ``process_stage`` on that open stage (the input layer is found open, not
  parsed again): its peak minus the resident size of the opened input (the peak is
  reset with ``/proc/self/clear_refs`` before the run). With ``--layer clips`` (value
  clips of 8 frames: each chunk's layer written when final, its samples dropped) this is
  the strain pass, the bake and the layer writing alone; the target is a ratio close to
  1 while the frame count grows (frames are streamed; the dynamic micro structure's
  strain tensors cross the strain -> bake barrier on disk, ``strain_pass.UVStrains``).
- **output samples**: with both ``one`` and ``clips`` given, "our run" under ``--layer
  one`` minus under ``clips``: the single output layer's time samples (strain
  primvars, compression, guides: per face and point of every frame), which USD holds
  until the layer is saved, so they grow with the frames on a dense mesh.

Measured (2-core VM, ``--example micro_patch --grid 301 --resolution 256``, 90,601
vertices; the input is ``.usda``), MiB and ratio to 12 frames:

==================================  ============  ============  ============
part                                12 frames     48 frames     192 frames
==================================  ============  ============  ============
whole peak, ``--layer one``         457 (1.00x)   620 (1.36x)   1253 (2.74x)
whole peak, ``--layer clips``       453 (1.00x)   495 (1.09x)   795 (1.76x)
input stage: peak (open + read)     212 (1.00x)   329 (1.55x)   795 (3.74x)
input stage: resident after         145 (1.00x)   182 (1.26x)   332 (2.29x)
our run, ``--layer clips``          308 (1.00x)   313 (1.02x)   316 (1.03x)
our run, ``--layer one``            312 (1.00x)   438 (1.40x)   921 (2.95x)
output samples (one - clips)        4             124           605 (3.5 MB/frame)
==================================  ============  ============  ============

So under ``--layer clips`` the whole peak is the input's ``.usda`` parse (the run
itself stays 8 MiB above its 12-frame figure: +3 %); tracemalloc snapshots of the
Python heap diffed between frames 20 and 80 of the strain pass and of the bake differ
by less than 25 KiB. The single layer's growth is its own time samples.

``--format usdc`` converts the input to a crate file first. Crate values are read
lazily from the mapped file, so the input stage does not grow; what the run touches of
it counts as resident but file-backed (``RssFile``: page cache the kernel can drop,
printed as "of which file-backed", with the libraries the run loads). Measured with 192
distinct frames (grid 301, a 210 MB crate file): the run's anonymous memory grew 12 MiB
over the strain pass, its file-backed pages 199 MiB, the size of the input's points.
micro_patch's own frames repeat every 12 (its squeeze is periodic) and crate stores
identical arrays once, so with ``--format usdc`` its whole peak is flat (grid 151,
128², clips: 291 MiB at 12 frames, 289 MiB at 96, 0.99x).

With ``--layer none`` the run is a farm chunk (``--no-layer``): its record keeps every
frame's fields (``pipeline/_records.py``, written once at the chunk's end, for the
merge), so it grows with the chunk's frames by design; farm chunks are bounded.

Run: ``python benchmarks/memory.py [--example micro_patch --grid 301] [--frames 12 48
192] [--resolution 512] [--jobs 1] [--layer one clips none] [--format usda|usdc]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

BUILD = r"""
import importlib.util, sys
from pathlib import Path
import usdskin_wrinkles.usd
spec = importlib.util.spec_from_file_location("example", sys.argv[1])
example = importlib.util.module_from_spec(spec); spec.loader.exec_module(example)
if int(sys.argv[4]):  # vertices per side of micro_patch's grid
    example.N = int(sys.argv[4])
path = example.build(Path(sys.argv[2]), frames=int(sys.argv[3]))
if sys.argv[5] == "usdc":  # the same stage as a crate file (values read lazily)
    from pxr import Sdf
    Sdf.Layer.FindOrOpen(str(path)).Export(str(path.with_suffix(".usdc")))
    path = path.with_suffix(".usdc")
print(path)
"""

CHILD = r"""
import sys
from pathlib import Path
import usdskin_wrinkles.usd
from pxr import Usd
from usdskin_wrinkles.pipeline.process import process_stage

def status():
    d = {}
    for line in open("/proc/self/status"):
        if line.startswith(("VmRSS", "VmHWM", "RssFile")):
            key, val = line.split(":"); d[key] = int(val.split()[0])
    return d["VmRSS"], d["VmHWM"], d.get("RssFile", 0)

src, out = Path(sys.argv[1]), Path(sys.argv[2])
frames, res, jobs, layer = int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
stage = Usd.Stage.Open(str(src))  # the input stage: every time sample read once
for prim in stage.Traverse():
    for attr in prim.GetAttributes():
        for t in attr.GetTimeSamples():
            attr.Get(t)
resident, input_peak, file0 = status()
try:  # reset the peak (VmHWM) to the resident size: the run's own peak from here
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    reset = True
except OSError:
    reset = False
summary = process_stage(src, out / "o.usda", resolution=res, quiet=True, jobs=jobs,
                        write_layer=layer != "none", textures_dir=out / "tex",
                        clips=8 if layer == "clips" else None)
assert len(summary.frames) >= frames, summary.frames
_, run_peak, file1 = status()
print(input_peak, resident, run_peak if reset else -1, file1 - file0)
"""


def _python(code: str, *args) -> str:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p))
    proc = subprocess.run([sys.executable, "-c", code, *map(str, args)],
                          capture_output=True, text=True, check=True, env=env)
    return proc.stdout.strip().splitlines()[-1]


def measure(frames: int, resolution: int, example: str = "forehead", jobs: int = 1,
            grid: int = 0, layers: tuple[str, ...] = ("one",), fmt: str = "usda") -> dict:
    """KiB per part: ``{"input_peak", "resident", layer: run peak above resident}``
    (the input built in its own interpreter; each layer run in a fresh one)."""
    with tempfile.TemporaryDirectory() as tmp:
        src = _python(BUILD, REPO / "examples" / f"{example}.py", Path(tmp) / "in",
                      frames, grid, fmt)
        parts: dict = {}
        for layer in layers:
            with tempfile.TemporaryDirectory(dir=tmp) as out:
                input_peak, resident, run_peak, mapped = map(int, _python(
                    CHILD, src, out, frames, resolution, jobs, layer).split())
            parts.update(input_peak=input_peak, resident=resident)
            parts[layer] = None if run_peak < 0 else run_peak - resident
            parts[f"{layer}_peak"] = max(input_peak, run_peak)
            parts[f"{layer}_mapped"] = mapped
    return parts


def _row(label: str, kib: float | None, base: float | None) -> str:
    if kib is None:
        return f"    {label:34s}      n/a"
    ratio = f"{kib / base:5.2f}x" if base else "   - "
    return f"    {label:34s} {kib / 1024:8.1f} MiB   ratio {ratio}"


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
    parser.add_argument("--layer", choices=("one", "clips", "none"), nargs="+",
                        default=["one", "clips"],
                        help="one: the output layer (its time samples are held in memory "
                        "until it is saved: they grow with the frames); clips: value clips "
                        "of 8 frames; none: --no-layer, a farm chunk (its record keeps "
                        "its frames' fields until the chunk ends)")
    parser.add_argument("--format", choices=("usda", "usdc"), default="usda",
                        help="the input file: usdc reads each frame's values lazily from "
                        "the mapped file (its pages count as resident once touched)")
    args = parser.parse_args(argv)
    layers = tuple(dict.fromkeys(args.layer))
    print(f"process peak RSS vs frame count ({args.example} example, .{args.format}, "
          f"{args.resolution}², "
          f"--jobs {args.jobs}, layers: {', '.join(layers)}); ratios to "
          f"{args.frames[0]} frames")
    base: dict = {}
    for n in args.frames:
        parts = measure(n, args.resolution, args.example, args.jobs, args.grid, layers,
                        args.format)
        if "one" in parts and "clips" in parts and None not in (parts["one"],
                                                               parts["clips"]):
            parts["samples"] = parts["one"] - parts["clips"]
        base = base or parts
        print(f"  {n:5d} frames:")
        for layer in layers:
            print(_row(f"whole peak, --layer {layer}", parts[f"{layer}_peak"],
                       base[f"{layer}_peak"]))
        print(_row("input stage: peak (open + read)", parts["input_peak"],
                   base["input_peak"]))
        print(_row("input stage: resident after", parts["resident"], base["resident"]))
        for layer in layers:
            print(_row(f"our run above the input, {layer}", parts[layer], base[layer]))
            if args.format == "usdc":
                print(_row(f"  of which file-backed, {layer}",
                           parts[f"{layer}_mapped"], base[f"{layer}_mapped"]))
        if "samples" in parts:  # ~0 at few frames: a slope, not a ratio
            slope = ((parts["samples"] - base["samples"]) / 1024 / (n - args.frames[0])
                     if n != args.frames[0] else 0.0)
            print(f"    {'output samples (one - clips)':34s} "
                  f"{parts['samples'] / 1024:8.1f} MiB   {slope:+.2f} MiB/frame")
    print("  target: our run under --layer clips flat in the number of frames (ratio ~1)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
