"""Farm scaling (issue 15 item 4): one shot baked with 1, 2, … Dask workers on a
LocalCluster and with ``--jobs``, speed-ups as ratios to one worker in the same run,
and the cost of a merge over recorded farm chunks as a ratio to a full run.

The shot is the forehead example (one mesh, three expressive curves) with FRAMES
animated frames at RES² (default 200 frames at 2048²; ``--quick``: 24 frames at 512²).
Every configuration bakes the same frames into its own folder; every output is checked
byte-identical to the ``--jobs 1`` one (``tools.compare_outputs``).

- ``jobs N``: ``process_stage(jobs=N)`` (the fork-server pool of pipeline/_workers.py);
- ``dask N``: ``process_stage(scheduler=ADDRESS)`` on a LocalCluster of N worker
  processes (one thread each, with the worker memory settings of docs/farm.md) started
  before the timed run (farm workers are up before a job is submitted), so the figure
  is the run, not the cluster start;
- ``merge``: two ``--no-layer`` chunks (untimed), then the final ``--reuse-textures``
  run that writes the layer (timed), against the full ``--jobs 1`` run.

Also printed: the run's own split (plan, strain pass, bake, layer) of ``--jobs 1`` and
of the widest Dask run (whose strain pass runs as frame-chunk tasks on the workers).

Run: ``.venv/bin/python benchmarks/scaling.py [--quick] [--frames N] [--res N]
[--workers 1,2,4]`` (needs ``pip install 'usdskin-wrinkles[dask]'``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "examples"))
from _timing import timed as _timed  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="24 frames at 512²")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--res", type=int, default=None)
    ap.add_argument("--workers", default=None,
                    help="comma-separated worker counts (default 1,2,… up to the cores)")
    args = ap.parse_args(argv)
    frames = args.frames or (24 if args.quick else 200)
    res = args.res or (512 if args.quick else 2048)
    cores = len(os.sched_getaffinity(0))
    counts = ([int(x) for x in args.workers.split(",")] if args.workers
              else sorted({1, *[n for n in (2, 4, 8, 16, 32, 64) if n <= cores]}))

    try:
        import distributed
    except ImportError:
        print("scaling: skipped (needs pip install 'usdskin-wrinkles[dask]')")
        return 0
    import forehead

    import usdskin_wrinkles.usd  # noqa: F401
    from usdskin_wrinkles.pipeline.process import process_stage
    from usdskin_wrinkles.tools.compare_outputs import compare_dirs

    root = Path(tempfile.mkdtemp(prefix="scaling."))
    try:
        src = forehead.build(root / "in", frames=frames - 1, resolution=res)
        print(f"shot: {frames} frames at {res}², 1 mesh, 3 curves; {cores} usable cores "
              f"(os.sched_getaffinity); {os.cpu_count()} CPUs")

        def run(name: str, **kw) -> float:
            out = root / name
            out.mkdir()
            secs, summary = _timed(lambda: process_stage(
                src, out / "out.usda", resolution=res, validate=False, **kw))
            run.summaries[name] = summary
            return secs

        run.summaries = {}
        results: dict[str, float] = {}
        for n in counts:
            results[f"jobs {n}"] = run(f"jobs{n}", jobs=n)
        from usdskin_wrinkles.pipeline._dask_backend import worker_environment

        for n in counts:
            # the worker settings docs/farm.md recommends (what local:N uses)
            with worker_environment(), \
                    distributed.LocalCluster(n_workers=n, threads_per_worker=1,
                                             processes=True, dashboard_address=None) as lc, \
                    distributed.Client(lc) as c:
                c.wait_for_workers(n)
                results[f"dask {n}"] = run(f"dask{n}", scheduler=lc.scheduler_address)
        # merge: two recorded chunks, then the final run
        merge = root / "merge"
        merge.mkdir()
        tex = merge / "out_textures"
        half = frames // 2
        for fr in (f"0:{half - 1}", f"{half}:{frames - 1}"):
            process_stage(src, None, textures_dir=tex, frames=fr, resolution=res,
                          write_layer=False, validate=False)
        results["merge"], _ = _timed(lambda: process_stage(
            src, merge / "out.usda", resolution=res, reuse_textures=True, validate=False))

        for name in [f"jobs{n}" for n in counts[1:]] + [f"dask{n}" for n in counts]:
            cmp = compare_dirs(root / "jobs1", root / name, ignore=["*/.usdskin-wrinkles.*"])
            assert cmp.ok, (name, cmp.differences[:3])
        cmp = compare_dirs(root / "jobs1", merge, ignore=["*/.usdskin-wrinkles.*"])
        assert cmp.ok, ("merge", cmp.differences[:3])

        t = run.summaries["jobs1"].timings
        print(f"--jobs 1 split: plan {t['plan']:.2f} s, strain pass {t['strain']:.2f} s "
              f"({1000 * t['strain'] / frames:.1f} ms/frame), bake {t['bake']:.2f} s "
              f"({1000 * t['bake'] / frames:.1f} ms/frame), layer {t['layer']:.2f} s; "
              f"strain/bake = {t['strain'] / t['bake']:.3f}")
        print(f"{'config':<10} {'seconds':>9} {'speed-up vs 1 worker':>22}")
        for kind in ("jobs", "dask"):
            base = results[f"{kind} 1"]
            for n in counts:
                s = results[f"{kind} {n}"]
                print(f"{kind + ' ' + str(n):<10} {s:9.2f} {base / s:22.2f}")
        full = results["jobs 1"]
        print(f"merge over 2 recorded chunks: {results['merge']:.2f} s = "
              f"{results['merge'] / full:.3f} × the full --jobs 1 run")
        d = run.summaries[f"dask{counts[-1]}"].timings
        print(f"dask {counts[-1]} split: plan {d['plan']:.2f} s, strain pass (tasks) "
              f"{d['strain']:.2f} s, bake {d['bake']:.2f} s, layer {d['layer']:.2f} s")
        print("every output byte-identical to --jobs 1 (compare_outputs)")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
