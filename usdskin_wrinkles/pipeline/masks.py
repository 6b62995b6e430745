"""Engine wrinkle masks and curve activations (issue 14, item 4).

Game engines blend artist wrinkle maps with animated masks: per texel and per
expression, ``mask × activation`` says how much of that expression's wrinkle map
shows. The processor gives them both:

- **activation** ``a_c(t)`` in [0, 1] per curve ``c``: the mean drive under the curve
  at frame ``t`` over its reference drive ``fullDrive``, clamped
  (:mod:`usdskin_wrinkles.core.mechanics.activation`,
  :func:`.strain_pass.frame_activation`): a function of that frame's pose only, so
  every shot, chunk, clip and merge gives one pose one activation. 0 at rest, 1 at
  the reference pose (``discover``: the full-weight target); 1 for a static curve.
  Authored as the time-sampled ``skinWrinkles:curve:<name>:activation``, the
  unclamped ratio as ``skinWrinkles:curve:<name>:activationRaw``.
- **mask textures** (``--masks``), one RGBA image per frame and group of four
  curves (``mask.<frame>.<ext>`` for curves 0–3 in R, G, B, A, ``mask1…`` for 4–7):
  channel ``k`` = the band weight of curve ``4g + k`` × its activation, where the
  band weight is ``(1 + cos(π v)) / 2`` of the across-band coordinate ``v`` of eq. 4
  (1 on the line, 0 at the band's edge, ``bandSize`` away), so it is 0 outside the
  band and at rest.

numpy only (texture workers import it without pxr).
"""

from __future__ import annotations

import numpy as np

__all__ = ["tile_masks", "band_weight"]


def band_weight(v: np.ndarray) -> np.ndarray:
    """Mask weight ``(1 + cos(π |v|)) / 2`` (float32) of the across coordinate ``v`` in
    [-1, 1]: 1 on the curve, 0 at the band's edges."""
    a = np.minimum(np.abs(np.asarray(v, np.float32)), np.float32(1.0))
    return np.float32(0.5) * (np.float32(1.0) + np.cos(np.float32(np.pi) * a))


def tile_masks(tp, activation) -> list[np.ndarray]:
    """The RGBA masks ``(H, W, 4)`` float32 of one tile and frame, one per group of
    four curves.

    Args:
        tp: a :class:`.compose.TilePlan` (its band geometries and their curves).
        activation: ``(C,)`` the frame's activation of every curve of the plan, in
            [0, 1].
    """
    act = np.asarray(activation, np.float64)
    n_curves = len(act)
    groups = (n_curves + 3) // 4
    flat = [np.zeros((tp.res * tp.res, 4), np.float32) for _ in range(groups)]
    for geom, ci in zip(tp.bands.geometries, tp.band_curves, strict=True):
        if not geom.index.size:
            continue
        g, k = divmod(ci, 4)
        col = flat[g][:, k]
        val = band_weight(geom.v) * np.float32(act[ci])
        # several runs of one curve may touch: the larger weight wins (like the bulge)
        np.maximum.at(col, geom.index, val)
        flat[g][:, k] = col
    return [np.clip(f, 0.0, 1.0).reshape(tp.res, tp.res, 4) for f in flat]
