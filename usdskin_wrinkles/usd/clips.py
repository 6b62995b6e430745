"""Value-clip output for long shots (issue 15 item 2): ``process --clips CHUNK``.

Instead of one data layer holding every time sample of the shot, each chunk of CHUNK
requested frames goes to its own small crate layer, ``<stem>.clips/clip.NNNN.usdc``,
written as soon as the chunk's frames are final (the data layer in memory then drops
them, so memory stays flat in the shot length). A chunk's layer also holds the first
frame of the next chunk, so that values between two frames interpolate across a chunk
boundary exactly as in one layer; its texture asset paths are relative to the clip
folder (asset paths resolve against the layer that holds them). Every time sample of a
frame, the curve activations and the activation view's colours included, is written
with its frame (each depends on that frame alone, issue 22), so a chunk's layer is
complete when it is flushed: no sample arrives after the frames. On save:

- ``<stem>.clips/topology.usdc``: every spec of the clips without time samples
  (``UsdUtils.StitchClipsTopology``);
- ``<stem>.clips/manifest.NN.usda``: the clip manifest of each root prim that has
  time samples (``Usd.ClipsAPI.GenerateClipManifestFromLayers``);
- ``<stem>.data.usdc`` (the data layer the root sublayers, as without clips): sublayers
  the topology and authors, on every root prim that has time samples, the
  ``clips`` metadata (``Usd.ClipsAPI``: assetPaths, primPath, active, times, manifest).

``UsdUtils.StitchClips`` itself is not used for the final assembly: it writes its
result, topology and manifest layers in place (not atomically, so an interrupted save
would break the previous output) and one manifest per result layer (so it can assemble
clips under one root prim only). The times/active it would author are the same
(``active = [(start_k, k)]``, ``times = [(start_k, start_k), (end_k, end_k)]``).

Chunk layers are written into ``<stem>.clips.partial/`` and swapped into
``<stem>.clips/`` just before the data and root layers are exported.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from pathlib import Path

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.usd.output_layer import OutputLayer, atomic_export, relpath

__all__ = ["ClipWriter", "clips_dir", "check_clips_output"]


def clips_dir(output: Path) -> Path:
    """The folder of an OUTPUT's clip layers: ``<stem>.clips`` beside it."""
    output = Path(output)
    return output.with_name(output.stem + ".clips")


def check_clips_output(output: Path, clips: int | None, textures: Path | None = None
                       ) -> None:
    """One-line refusals before any work: a chunk size <= 0, ``--clips`` with an OUTPUT
    that is not ``.usda``, mixing clip and single-layer outputs on one OUTPUT, and a
    texture folder inside the clip folders (replaced as a whole on every commit)."""
    output = Path(output)
    if textures is not None:
        tex = Path(os.path.abspath(textures))
        for folder in (clips_dir(output), clips_dir(output).with_name(
                clips_dir(output).name + ".partial")):
            folder = Path(os.path.abspath(folder))
            if tex == folder or folder in tex.parents:
                raise WrinkleError(f"--textures lies inside the clip folder {folder.name}/, "
                                   "which every commit replaces: choose another folder",
                                   attr=str(tex))
    if clips is not None:
        if isinstance(clips, bool) or not isinstance(clips, int) or clips <= 0:
            raise WrinkleError(f"--clips must be a number of frames >= 1, got {clips!r}",
                               attr="--clips")
        if output.suffix != ".usda":
            raise WrinkleError("--clips needs an OUTPUT ending in .usda (a small root layer "
                               "over the clips)", attr=str(output))
    has_clips = clips_dir(output).is_dir()
    if output.exists() and clips is not None and not has_clips:
        raise WrinkleError("OUTPUT exists as a single-layer output; --clips would mix the "
                           "two (remove it or write another OUTPUT)", attr=str(output))
    if output.exists() and clips is None and has_clips:
        raise WrinkleError(f"OUTPUT exists as a value-clip output ({clips_dir(output).name}/); "
                           "rerun it with --clips (or remove it)", attr=str(output))


class ClipWriter:
    """Split an :class:`OutputLayer`'s time samples into chunk layers as frames finish.

    Args:
        layer: the output layer (split: ``.usda`` root + data layer).
        times: the requested frames, ascending.
        chunk: frames per clip (>= 1).
    """

    def __init__(self, layer: OutputLayer, times: list[float], chunk: int) -> None:
        if not layer.split:
            raise WrinkleError("--clips needs an OUTPUT ending in .usda",
                               attr=str(layer.output_path))
        self.layer = layer
        self.times = [float(t) for t in times]
        self.chunk = int(chunk)
        self.final = clips_dir(layer.output_path)
        self.staging = self.final.with_name(self.final.name + ".partial")
        self.spans: list[tuple[float, float]] = []  # (first, last sample) per clip
        self.files: list[Path] = []
        self._next = 0  # index into times of the next frame expected
        if self.staging.exists():  # an interrupted run's leftovers (ours by the name)
            shutil.rmtree(self.staging)
        self.staging.mkdir(parents=True)

    def _starts_chunk(self, i: int) -> bool:
        return i > 0 and i % self.chunk == 0

    def frame_done(self, t: float) -> None:
        """Frame ``t`` (every mesh) was written to the data layer (frames in order)."""
        i = self._next
        if i >= len(self.times) or self.times[i] != float(t):
            raise ValueError(f"frame {t} written out of order")
        self._next += 1
        if self._starts_chunk(i):  # the previous chunk, with this frame as its end
            first = self.times[i - self.chunk]
            self._flush(first, self.times[i], keep_from=self.times[i])

    def _flush(self, first: float, last: float, keep_from: float | None) -> None:
        from pxr import Sdf

        data = self.layer.data
        clip = Sdf.Layer.CreateAnonymous(".usdc")
        clip.TransferContent(data)
        clip.startTimeCode, clip.endTimeCode = first, last
        clip.timeCodesPerSecond = data.timeCodesPerSecond
        clip.framesPerSecond = data.framesPerSecond
        self._reanchor(clip)
        path = self.staging / f"clip.{len(self.files):04d}.usdc"
        atomic_export(clip, path)
        self.files.append(path)
        self.spans.append((first, last))
        if keep_from is None:
            return
        with Sdf.ChangeBlock():  # drop the chunk's samples, keep the shared boundary
            for attr_path in set(self.layer._sample_specs.values()):
                p = Sdf.Path(attr_path)
                for t in data.ListTimeSamplesForPath(p):
                    if t < keep_from:
                        data.EraseTimeSample(p, t)

    def _reanchor(self, clip) -> None:
        """Asset paths (texture files) are relative to the layer holding them: rewrite the
        samples written relative to OUTPUT's folder relative to the clip folder."""
        from pxr import Sdf

        out_dir = self.layer.out_dir
        for attr_path in set(self.layer._sample_specs.values()):
            p = Sdf.Path(attr_path)
            for t in clip.ListTimeSamplesForPath(p):
                v = clip.QueryTimeSample(p, t)
                if isinstance(v, Sdf.AssetPath) and v.path.startswith("."):
                    clip.SetTimeSample(p, t, Sdf.AssetPath(
                        relpath(out_dir / v.path, self.final)))
            # the rest frame's default (OutputLayer._put) reaches the topology layer
            spec = clip.GetAttributeAtPath(p)
            v = spec.default if spec is not None and spec.HasDefaultValue() else None
            if isinstance(v, Sdf.AssetPath) and v.path.startswith("."):
                spec.default = Sdf.AssetPath(relpath(out_dir / v.path, self.final))

    def save(self, verdict=None) -> list[Path]:
        """Write the last clip, swap the clips in, then the data and root layers.
        ``verdict(pairs)`` (``(layer, destination)`` of the data and root layers) runs
        before the layers are written; when it raises (or anything else fails before
        the layers are in place) the new clip folder goes and the old one comes back
        (issue 24: verdict first, then commit)."""
        if self._next != len(self.times):  # pragma: no cover - the processor writes all
            raise RuntimeError("clip output saved before every frame was written")
        if not self.files or self.spans[-1][1] != self.times[-1]:
            start = len(self.files) * self.chunk
            self._flush(self.times[start], self.times[-1], keep_from=None)
        # swap the chunk folder in (the old one kept aside until the layers are written)
        old = self.final.with_name(self.final.name + ".old")
        if old.exists():
            shutil.rmtree(old)
        had = self.final.exists()
        if had:
            os.replace(self.final, old)
        os.replace(self.staging, self.final)
        try:
            written = self._write_layers(verdict)
        except BaseException:
            with contextlib.suppress(OSError):
                shutil.rmtree(self.final)
            if had:
                with contextlib.suppress(OSError):
                    os.replace(old, self.final)
            raise
        with contextlib.suppress(OSError):
            shutil.rmtree(old)
        return written

    def _write_layers(self, verdict) -> list[Path]:
        """The topology, manifests, data and root layers over the swapped-in clips."""
        from pxr import Gf, Sdf, Usd, UsdUtils, Vt

        from usdskin_wrinkles.usd.output_layer import export_together

        layer = self.layer
        files = [self.final / p.name for p in self.files]
        # StitchClipsTopology saves the layer itself: a new file under a temporary name,
        # renamed into place (the chunk folder is new, nobody reads it yet)
        topo_path = self.final / "topology.usdc"
        tmp = self.final / f".topology.{uuid.uuid4().hex}.usdc"
        topo = Sdf.Layer.CreateNew(str(tmp))
        try:
            if not topo or not UsdUtils.StitchClipsTopology(topo, [str(p) for p in files]):
                raise WrinkleError("USD could not stitch the clip topology",
                                   attr=str(self.final))
            del topo
            os.replace(tmp, topo_path)
        finally:
            with contextlib.suppress(OSError):
                tmp.unlink()
        roots = sorted({Sdf.Path(p).GetPrefixes()[0] for p in layer._sample_specs.values()})
        clip_layers = [Sdf.Layer.OpenAsAnonymous(str(p)) for p in files]  # not cached
        manifests = []
        for k, root in enumerate(roots):
            manifest = Usd.ClipsAPI.GenerateClipManifestFromLayers(clip_layers, root)
            manifest.comment = f"Written by usdskin-wrinkles process: clip manifest of {root}"
            manifests.append(self.final / f"manifest.{k:02d}.usda")
            atomic_export(manifest, manifests[-1])
        del clip_layers

        data = Sdf.Layer.CreateAnonymous(".usdc")
        data.comment = "Written by usdskin-wrinkles process: value clips of the time samples"
        data.timeCodesPerSecond = layer.data.timeCodesPerSecond
        data.framesPerSecond = layer.data.framesPerSecond
        data.startTimeCode, data.endTimeCode = self.times[0], self.times[-1]
        data.subLayerPaths = [relpath(topo_path, layer.out_dir)]
        # the metadata Usd.ClipsAPI authors, written through Sdf (a stage on the unsaved
        # layer could not resolve the relative clip paths yet)
        active = Vt.Vec2dArray([Gf.Vec2d(first, k) for k, (first, _) in enumerate(self.spans)])
        ctimes = Vt.Vec2dArray([Gf.Vec2d(tt, tt) for first, last in self.spans
                                for tt in (first, last)])
        assets = Sdf.AssetPathArray([relpath(p, layer.out_dir) for p in files])
        for root, man_path in zip(roots, manifests, strict=True):
            spec = Sdf.CreatePrimInLayer(data, root)
            spec.specifier = Sdf.SpecifierOver
            spec.SetInfo("clips", {"default": {  # UsdClipsAPIInfoKeys, set "default"
                "assetPaths": assets, "primPath": str(root), "active": active,
                "times": ctimes,
                "manifestAssetPath": Sdf.AssetPath(relpath(man_path, layer.out_dir))}})
        written = [*files, topo_path, *manifests]
        final = Sdf.Layer.CreateAnonymous(".usda")
        final.TransferContent(layer.root)
        final.subLayerPaths = ["./" + layer.data_path.name,
                               relpath(layer.input_path, layer.out_dir)]
        pairs = [(data, layer.data_path), (final, layer.output_path)]
        if verdict is not None:
            verdict(pairs)
        export_together(pairs)  # both or neither
        written += [layer.data_path, layer.output_path]
        return written

    def abandon(self) -> None:
        """A failed run: remove the staged chunk layers (the previous output stays)."""
        with contextlib.suppress(OSError):
            shutil.rmtree(self.staging)
