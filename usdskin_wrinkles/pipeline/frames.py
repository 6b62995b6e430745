"""Frame selection and texture file names (docs/processor.md, "Frames", "Output layout").

- :func:`parse_frame_list`: ``--frames`` in every accepted form (``A:B[:STEP]`` and the
  render-farm syntax ``1001-1050``, ``1-100x2``, ``1,5,9``, ``1-10,20``) → time codes;
- :func:`parse_frames`: ``--frames A:B[:STEP]`` → ``(A, B, STEP)``;
- :func:`frame_times`: the frames to bake (the stage's animated range by default,
  ``[None]`` for a static bake);
- :func:`pass1_times`: the frames pass 1 visits (half a smoothing window beyond the
  requested range, so farm chunks smooth exactly like one run);
- :func:`frame_label`, :func:`texture_name`: ``height.0012.exr``, ``height.0012.<UDIM>.exr``.
"""

from __future__ import annotations

import math
import re

import numpy as np

from usdskin_wrinkles.core.errors import UsageError, WrinkleError

__all__ = ["parse_frames", "parse_frame_list", "frame_label", "texture_name", "frame_times",
           "pass1_times", "MAX_FRAMES"]

#: more frames than this in one run is refused as absurd (a day at 24 fps is 2 073 600)
MAX_FRAMES = 1_000_000
_INT = r"-?\d+"
_FARM_ITEM = re.compile(rf"({_INT})(?:-({_INT})(?:x(\d+))?)?")
_FRAMES_FORMS = "expected A:B[:STEP], N, A-B, A-BxSTEP or a comma list of those"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_frame_list(spec: str | None) -> list[float] | None:
    """Every frame of a ``--frames`` value, as sorted unique time codes.

    Accepted (whitespace around items is ignored):

    - ``A:B[:STEP]``: inclusive, numbers (``0:1:0.25``), STEP > 0 (default 1), A <= B;
    - render-farm frame lists of integers: ``1001`` (one frame), ``1001-1050``
      (inclusive), ``1-100x2`` (every 2nd: 1, 3, ..., 99), and comma lists of those
      (``1,5,9``, ``1-10,20``). A negative frame is written with its sign
      (``-5--1``, ``-10-10x5``).

    ``None``, ``""`` and ``"all"`` mean the default range and return ``None``.

    Raises:
        UsageError: one line naming the value, the bad item and the accepted forms.
    """
    if spec is None or str(spec).strip().lower() in ("", "all"):
        return None
    text = str(spec).strip()
    if ":" in text or _is_number(text):
        a, b, step = parse_frames(text)
        n = int(math.floor((b - a) / step + 1e-9)) + 1
        if n > MAX_FRAMES:
            raise UsageError(f"--frames {spec!r}: {n} frames in one run is more than "
                             f"{MAX_FRAMES}: split the range into farm chunks")
        return [float(a + i * step) for i in range(n)]
    frames: set[int] = set()
    for item in text.split(","):
        item = item.strip()
        m = _FARM_ITEM.fullmatch(item)
        if not m:
            raise UsageError(f"--frames {spec!r}: bad item {item!r} ({_FRAMES_FORMS})")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        step = int(m.group(3)) if m.group(3) is not None else 1
        if b < a:
            raise UsageError(f"--frames {spec!r}: item {item!r} ends before it starts")
        if step < 1:
            raise UsageError(f"--frames {spec!r}: item {item!r} needs a step >= 1")
        if (b - a) // step + 1 + len(frames) > MAX_FRAMES:
            raise UsageError(f"--frames {spec!r}: more frames in one run than {MAX_FRAMES}: "
                             "split the range into farm chunks")
        frames.update(range(a, b + 1, step))
    return [float(f) for f in sorted(frames)]


def parse_frames(spec: str | None) -> tuple[float, float, float] | None:
    """Parse ``A:B[:STEP]`` (or ``A`` for one frame; ``None``/``"all"`` → default range)."""
    if spec is None or str(spec).strip().lower() in ("", "all"):
        return None
    parts = str(spec).split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise UsageError(f"--frames {spec!r}: {_FRAMES_FORMS}") from None
    if len(vals) == 1:
        vals = [vals[0], vals[0], 1.0]
    elif len(vals) == 2:
        vals.append(1.0)
    elif len(vals) != 3:
        raise UsageError(f"--frames {spec!r}: {_FRAMES_FORMS}")
    a, b, step = vals
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(step) and step > 0
            and b >= a):
        raise UsageError(f"--frames {spec!r}: A:B[:STEP] needs A <= B and STEP > 0")
    return a, b, step


def frame_label(t: float | None) -> str:
    """File label of a frame: ``0012`` for integers, ``0012.500`` otherwise, "" for static."""
    if t is None:
        return ""
    if float(t).is_integer():
        return f"{int(t):04d}"
    return f"{t:08.3f}"


def texture_name(kind: str, t: float | str | None, ext: str, udim: bool) -> str:
    """``height.0012.exr``, ``height.0012.<UDIM>.exr``; static: ``height.exr``. A string
    ``t`` is the label itself (``"<frame>"``: the pattern of every frame's file)."""
    parts = [kind]
    lab = t if isinstance(t, str) else frame_label(t)
    if lab:
        parts.append(lab)
    if udim:
        parts.append("<UDIM>")
    return ".".join(parts) + "." + ext


def frame_times(stage, deformers, frames_spec, prim_for_error: str) -> list:
    """Frames to bake: ``[None]`` for a static stage, else sorted time codes.

    ``frames_spec``: a ``--frames`` string (:func:`parse_frame_list`), ``(A, B, STEP)``,
    a list of time codes, or None for the stage's animated range.
    """
    animated = sorted({t for d in deformers for t in d.animated_times()})
    if isinstance(frames_spec, str | type(None)):
        listed = parse_frame_list(frames_spec)
        rng = None
    elif isinstance(frames_spec, tuple):
        listed, rng = None, frames_spec
    else:
        listed, rng = sorted({float(t) for t in frames_spec}), None
    if listed is not None:
        if not animated or listed[-1] < animated[0] - 1e-9 or listed[0] > animated[-1] + 1e-9:
            raise WrinkleError(f"no time samples in --frames {frames_spec!r}",
                               prim=prim_for_error, attr="points", frame=listed[0])
        return listed
    if rng is None:
        if not animated:
            return [None]
        a = stage.GetStartTimeCode() if stage.HasAuthoredTimeCodeRange() else animated[0]
        b = stage.GetEndTimeCode() if stage.HasAuthoredTimeCodeRange() else animated[-1]
        if b < a:
            a, b = animated[0], animated[-1]
        times = [t for t in animated if a <= t <= b] or animated
        ints = np.arange(math.ceil(times[0]), math.floor(times[-1]) + 1)
        # one frame per integer time code of the animated range (plus exact samples)
        return sorted(set(float(x) for x in ints) | set(times))
    a, b, step = rng
    if not animated or b < animated[0] - 1e-9 or a > animated[-1] + 1e-9:
        raise WrinkleError(f"no time samples in --frames {a:g}:{b:g}", prim=prim_for_error,
                           attr="points", frame=a)
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    return [float(a + i * step) for i in range(n)]


def pass1_times(times: list, deformers, smooth: int) -> tuple[list, int]:
    """Frames visited by pass 1 and the index of the first requested frame in them."""
    if not smooth or smooth <= 1 or times == [None]:
        return list(times), 0
    animated = sorted({t for d in deformers for t in d.animated_times()})
    lo, hi = animated[0], animated[-1]
    step = (times[1] - times[0]) if len(times) > 1 else 1.0
    half = smooth // 2
    before = [times[0] - k * step for k in range(half, 0, -1) if times[0] - k * step >= lo - 1e-9]
    after = [times[-1] + k * step for k in range(1, half + 1)
             if times[-1] + k * step <= hi + 1e-9]
    return before + list(times) + after, len(before)
