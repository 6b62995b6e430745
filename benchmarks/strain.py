"""Strain analysis per frame on a 200k-triangle mesh, as a ratio to one
``np.take(points, faces, axis=0)`` of the same mesh (issue #5, DESIGN §9: ≤ 4).

Run: ``.venv/bin/python benchmarks/strain.py``. Prints absolute milliseconds
(best of several repeats) and the ratio, for float32 and float64 points.
"""

from __future__ import annotations

import time

import numpy as np

from usdskin_wrinkles.strain import StrainAnalyzer


def grid(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """A gently curved ``n × m`` quad grid split into ``2·(n−1)·(m−1)`` triangles."""
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, m), indexing="ij")
    pts = np.stack([u.ravel(), v.ravel(), 0.1 * np.sin(3 * u.ravel()) * v.ravel()], 1)
    idx = np.arange(n * m).reshape(n, m)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, faces


def best(fn, repeats: int = 15) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rest, faces = grid(317, 317)  # 2·316² = 199,712 triangles
    rng = np.random.default_rng(1)
    deformed = rest * [0.9, 1.05, 1.0] + 0.001 * rng.standard_normal(rest.shape)
    print(f"strain benchmark: {len(faces)} triangles, {len(rest)} points")
    for dtype in (np.float32, np.float64):
        pts = np.ascontiguousarray(deformed, dtype=dtype)
        an = StrainAnalyzer(rest, faces, dtype=dtype)
        t_take = best(lambda pts=pts: np.take(pts, faces, axis=0))
        t_full = best(lambda an=an, pts=pts: an.analyze(pts))
        t_nodir = best(lambda an=an, pts=pts: an.analyze(pts, direction=False))
        prev = an.analyze(pts)
        t_reuse = best(lambda an=an, pts=pts, prev=prev: an.analyze(pts, out=prev))
        name = np.dtype(dtype).name
        print(f"  {name}: np.take {t_take * 1e3:7.2f} ms | analyze (tensor, principal, "
              f"state, deformed direction) {t_full * 1e3:7.2f} ms = {t_full / t_take:4.2f}x"
              f" | reusing out= {t_reuse * 1e3:7.2f} ms = {t_reuse / t_take:4.2f}x"
              f" | without direction {t_nodir * 1e3:7.2f} ms = {t_nodir / t_take:4.2f}x"
              f"  (target <= 4x)")


if __name__ == "__main__":
    main()
