"""Record replay around any backend (issue 15): a farm merge, or a failed run resumed
with ``--reuse-textures``, replays the recorded strain results instead of measuring
them, and reuses the textures whose manifest entry matches (size and SHA-256, or a
resume record's size, mtime and inode, under a key that hashes every input); every
other frame is measured and baked by the wrapped backend (issue 11: reuse only what is
provably the same)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

log = logging.getLogger("usdskin_wrinkles.pipeline.process")

__all__ = ["Replay"]


class Replay:
    """``inner`` with the frames of ``recorded`` (a ``records.Recorded`` loaded from
    ``tex_root``) replayed and reused.

    Attributes:
        reused: the frames whose textures the last :meth:`bake` reused.
    """

    def __init__(self, inner, recorded, tex_root: Path) -> None:
        self.inner, self.recorded, self.tex_root = inner, recorded, Path(tex_root)
        self.name = f"replay({inner.name})"
        self.records_strain = inner.records_strain
        self.reused: list = []

    def check(self, read_paths: Sequence[Path], write_dirs: Sequence[Path]) -> None:
        self.inner.check(read_paths, write_dirs)

    def strain_pass(self, mechs: Sequence, ptimes: Sequence, kept, fields: bool = True,
                    static: bool = False, step: Callable[[], None] | None = None
                    ) -> Iterator:
        """The recorded frames replayed, the others measured by ``inner``
        (``records.replay_strain_pass``): the same records in the same order."""
        if not self.recorded.frames:
            return self.inner.strain_pass(mechs, ptimes, kept, fields=fields,
                                          static=static, step=step)
        from usdskin_wrinkles.pipeline._records import replay_strain_pass

        return replay_strain_pass(self.inner.strain_pass, mechs, ptimes, kept, fields,
                                  static, self.recorded, step=step)

    def bake(self, plans: Sequence, times: Sequence, heights: Sequence,
             strains: Sequence | None = None, skip_existing: bool = False,
             step: Callable[[], None] | None = None,
             finished: Callable[[object], None] | None = None) -> None:
        """Frames whose files match their manifest entry are reused (``finished``
        called for them first); ``inner`` bakes the rest."""
        if not self.recorded.textures:
            self.inner.bake(plans, times, heights, strains, skip_existing, step, finished)
            return
        from usdskin_wrinkles.pipeline._records import verified_frames

        ok = verified_frames(self.tex_root, self.recorded, plans, times)
        listed = {fi for fi, t in enumerate(times)
                  if (repr(float(t)) if t is not None else "static")
                  in self.recorded.textures}
        unlisted = [fi for fi in range(len(times)) if fi not in listed]
        if unlisted:
            log.info("bake: %d frame(s) no manifest names are baked again", len(unlisted))
        todo = sorted([fi for fi in listed if times[fi] not in ok] + unlisted)
        self.reused = [t for t in times if t in ok]
        if finished is not None:
            for t in self.reused:
                finished(t)
        if todo:
            picked = (strains.subset(todo) if hasattr(strains, "subset")
                      else [strains[fi] for fi in todo]) if strains is not None else None
            self.inner.bake(plans, [times[fi] for fi in todo], [heights[fi] for fi in todo],
                            picked, skip_existing, step, finished)
        log.info("bake: %d of %d frames reused (manifest matches)", len(ok), len(times))

    def close(self) -> None:
        self.inner.close()
