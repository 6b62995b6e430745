"""Pass 1 of the processor: strains and curve heights over frames (paper §3.2.1).

Streaming over frames (memory flat in the number of frames): deformed points →
strain analysis (``strain.StrainAnalyzer``, rosette formula with Green–Lagrange line
strains) → the strain primvars and guide points of the output layer; for each
expressive curve, the stretch λ across the wrinkle at every polyline sample →
bulge height of :func:`~usdskin_wrinkles.core.mechanics.bulge.bulge_height`
(``l_b² = l² + d²`` beyond the buckling threshold, ``l0 = bandSize``, softened
onset) with the curve's gain and cap.

:func:`strain_pass` writes nothing: it yields one :class:`FrameRecord` per visited
frame. :class:`CurveHeights` keeps the (small) per-curve heights of every frame and
gives a frame's final heights (optionally a centred moving average over frames) as
soon as the frames it depends on have been seen, and each frame's curve activations
(:func:`frame_activation`: that frame's drive over ``fullDrive``, nothing from other
frames), which travel with its heights to the bake (:meth:`CurveHeights.frame_curves`),
so that the processor can write each frame once and drop its per-face arrays.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.macro.fitted import CurveInfo, FittedCurve
from usdskin_wrinkles.core.mechanics.activation import across_strains, activation, curve_drive
from usdskin_wrinkles.core.mechanics.bulge import CurveProbe, bulge_height
from usdskin_wrinkles.usd.deform import to_parent_space
from usdskin_wrinkles.usd.params import MeshParams

log = logging.getLogger("usdskin_wrinkles.pipeline.strain_pass")

__all__ = ["MeshMechanics", "MeshFrame", "FrameRecord", "CurveHeights", "UVStrains",
           "strain_pass"]


@dataclass
class MeshMechanics:
    """What pass 1 needs of one mesh.

    Attributes:
        deformer: ``usd.deform.Deformer`` (rest pose and per-frame points).
        md: ``core.mesh.MeshData``.
        analyzer: ``core.mechanics.strain.StrainAnalyzer`` on the welded rest triangles.
        curves: the mesh's curves (texture space).
        probes: per curve, a ``core.mechanics.bulge.CurveProbe`` for expressive curves,
            else None.
        guides: per curve, a probe placing the polyline samples on the surface.
        big_tri: ``(P,)`` largest triangle of every USD polygon.
        uv_jac: ``(F, 3, 2)`` rest UV Jacobians when the mesh has dynamic micro
            structure (``micro:dynamic``: each frame then carries its texture-space
            strain tensors, :attr:`MeshFrame.uv_strain`), else None.
    """

    deformer: object
    md: object
    analyzer: object
    curves: list[CurveInfo]
    probes: list
    guides: list
    big_tri: np.ndarray
    uv_jac: np.ndarray | None = None

    @classmethod
    def build(cls, params: MeshParams, deformer, md, rest: np.ndarray,
              fitted: Sequence[FittedCurve],
              jacobians: tuple[np.ndarray, np.ndarray] | None = None,
              smooth_radius: float = 0.0) -> MeshMechanics:
        """Strain analyzer (``params.youngs_modulus``, ``poisson_ratio``: the checked
        ``skinWrinkles:youngsModulus``/``poissonRatio``) and curve probes of a mesh;
        warns about zero-area rest faces.

        ``jacobians``: the mesh's rest UV Jacobians ``(J (F, 3, 2), ok (F,))``
        (``plan.MeshSurface.jacobians``), shared by every probe (computed once here
        otherwise). ``smooth_radius`` (scene units, 0: off): spatial smoothing of the
        strain across the wrinkles (``CurveProbe.set_smoothing``, within each UV
        island)."""
        from usdskin_wrinkles.core.mechanics.strain import StrainAnalyzer

        # float32 working precision (the primvars are float anyway); the zero-area
        # warning is logged once, below, with the mesh path
        an = StrainAnalyzer(
            rest, md.weld[md.tris], dtype=np.float32,
            youngs_modulus=float(params.youngs_modulus),
            poisson_ratio=float(params.poisson_ratio),
            warn=False)
        if an.n_invalid:
            log.warning("%s: %d zero-area rest faces skipped", md.path, an.n_invalid)
        dynamic = bool(params.micro.dynamic) and md.uv is not None
        if jacobians is None and (fitted or dynamic):
            from usdskin_wrinkles.core.geometry import uv_jacobians

            jacobians = uv_jacobians(md.uv, rest[md.tris])
        nu = float(params.poisson_ratio)
        guides = [CurveProbe(c.info.uv, rest, md.tris, md.uv, faces=c.faces,
                             jacobians=jacobians, poisson=nu, weld=md.weld) for c in fitted]
        probes = [pr if c.info.kind == "expressive" else None
                  for pr, c in zip(guides, fitted, strict=True)]
        if smooth_radius > 0 and any(p is not None for p in probes):
            from usdskin_wrinkles.core.texspace import uv_islands

            islands = uv_islands(md.uv, md.tris)
            probes = [None if p is None else CurveProbe(p.uv, rest, md.tris, md.uv,
                                                        faces=p.faces, jacobians=jacobians,
                                                        poisson=nu, weld=md.weld)
                      for p in probes]
            for p in probes:
                if p is not None:
                    p.set_smoothing(rest, smooth_radius, islands)
        return cls(deformer=deformer, md=md, analyzer=an, curves=[c.info for c in fitted],
                   probes=probes, guides=guides, big_tri=md.largest_triangle(an.area),
                   uv_jac=jacobians[0] if dynamic else None)

    def uv_strain(self, pts: np.ndarray) -> np.ndarray | None:
        """``(F, 3)`` texture-space strain tensors of one frame
        (``core.micro.dynamic.face_strain_tensors``), or None without dynamic micro."""
        if self.uv_jac is None:
            return None
        from usdskin_wrinkles.core.geometry import uv_jacobians
        from usdskin_wrinkles.core.micro.dynamic import face_strain_tensors

        jac, _ = uv_jacobians(self.md.uv, pts[self.md.tris])
        return face_strain_tensors(self.uv_jac, jac)

    def guide_points(self, local_pts: np.ndarray, t: float | None) -> np.ndarray:
        """``(N, 3)`` guide points of the curves for mesh-local points ``(P, 3)``, in the
        guide curve's parent space."""
        gp = np.concatenate([g.positions(local_pts) for g in self.guides])
        return to_parent_space(self.deformer, gp, t)


@dataclass(frozen=True)
class MeshFrame:
    """One mesh at one visited frame (what the strain pass computed).

    Attributes:
        curve_heights: per curve, ``(M_c,)`` float32 bulge heights (scene units) before
            any temporal smoothing (static curves: their static height).
        curve_strains: per curve, ``(M_c,)`` float32 across-wrinkle engineering strain
            ``λ − 1`` (0 for static curves).
        strain: ``(P, 2)`` principal strains per polygon, or None (not computed).
        strain_direction: ``(P, 3)`` direction of the first principal strain, or None.
        compression: ``(V,)`` per-point compression ``max(−ε₂, 0)``, or None.
        guides: ``(N, 3)`` guide-curve points in the guide's parent space, or None.
        uv_strain: ``(F, 3)`` float32 texture-space strain tensors per triangle
            (dynamic micro structure, every kept frame), or None.
    """

    curve_heights: tuple[np.ndarray, ...]
    curve_strains: tuple[np.ndarray, ...]
    strain: np.ndarray | None = None
    strain_direction: np.ndarray | None = None
    compression: np.ndarray | None = None
    guides: np.ndarray | None = None
    uv_strain: np.ndarray | None = None


@dataclass(frozen=True)
class FrameRecord:
    """One visited frame of every mesh.

    Attributes:
        index: position in the visited frames (``ptimes``).
        time: the time code (None for a static bake).
        kept: a requested frame (False for a smoothing margin frame).
        meshes: per mesh, its :class:`MeshFrame`.
    """

    index: int
    time: float | None
    kept: bool
    meshes: tuple[MeshFrame, ...]


def _mesh_frame(m: MeshMechanics, pts: np.ndarray, t: float | None, fields: bool,
                static: bool, kept: bool = True) -> MeshFrame:
    """Curve heights and strains of one mesh at one frame; with ``fields`` also the
    strain primvars and guide points (animated) or the rest guides (static); a kept
    frame of an animated bake also carries its texture-space strain (dynamic micro)."""
    uvs = m.uv_strain(pts) if kept and not static else None
    heights, strains = [], []
    for c, probe in zip(m.curves, m.probes, strict=True):
        if probe is None:
            heights.append(np.asarray(c.static_heights, np.float32))
            strains.append(np.zeros(len(c.uv), np.float32))
            continue
        lam = probe.wrinkle_stretch(pts)  # 1 − wrinkling strain across the curve
        strains.append(across_strains(lam))  # the activation's drive reads these
        heights.append(bulge_height(lam, c.band_size, c.gain, c.threshold,
                                    c.bulge_height, c.softening).astype(np.float32))
    if not fields:
        return MeshFrame(tuple(heights), tuple(strains), uv_strain=uvs)
    if static:  # no time samples: guides on the rest surface
        guides = m.guide_points(m.deformer.rest_points(), None) if m.curves else None
        return MeshFrame(tuple(heights), tuple(strains), guides=guides)
    md, an = m.md, m.analyzer
    res_ = an.analyze(pts, tensor=False, state=False)  # principal + direction
    comp = an.vertex_average(np.clip(-res_.principal[:, 1], 0.0, None))
    return MeshFrame(
        tuple(heights), tuple(strains),
        strain=md.tri_to_face(res_.principal, an.area),
        strain_direction=res_.direction[m.big_tri],
        compression=np.clip(np.asarray(comp, np.float64)[md.weld], 0.0, None),
        guides=m.guide_points(pts, t) if m.curves else None, uv_strain=uvs)


def frame_activation(mf: MeshFrame, full_drive: np.ndarray, expressive: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``(activation, raw)`` ``(C,)`` of one mesh at one frame
    (:mod:`usdskin_wrinkles.core.mechanics.activation`): each expressive curve's drive
    (:func:`~usdskin_wrinkles.core.mechanics.activation.curve_drive` of the frame's
    ``curve_strains``) over its ``fullDrive`` (``full_drive (C,)``); 1 for a static
    curve (always on). A function of this frame's deformation only."""
    drive = np.array([curve_drive(s) for s in mf.curve_strains], np.float64)
    act, raw = activation(drive, full_drive)
    ex = np.asarray(expressive, bool)
    return np.where(ex, act, 1.0), np.where(ex, raw, 1.0)


def strain_pass(meshes: Sequence[MeshMechanics], ptimes: Sequence, kept: range,
                fields: bool = True, static: bool = False,
                step: Callable[[], None] | None = None) -> Iterator[FrameRecord]:
    """Visit every frame of ``ptimes`` once, all meshes together; writes nothing.

    Args:
        meshes: per mesh, its :class:`MeshMechanics`.
        ptimes: frames visited (the requested ones plus any smoothing margin).
        kept: indices into ``ptimes`` of the requested frames.
        fields: also compute, for the kept frames, what the output layer needs besides
            the curves (strain primvars, guide points); False without a layer.
        static: a static bake (``ptimes == [None]``; guides on the rest surface).
        step: called once per visited frame (progress).

    Yields:
        One :class:`FrameRecord` per visited frame, in order.
    """
    frames = zip(*(m.deformer.frames(ptimes) for m in meshes), strict=True)
    for fi, per_mesh in enumerate(frames):
        t = ptimes[fi]
        is_kept = fi in kept
        rec = FrameRecord(index=fi, time=t, kept=is_kept, meshes=tuple(
            _mesh_frame(m, pts, t, fields and is_kept, static, is_kept)
            for m, (_, pts) in zip(meshes, per_mesh, strict=True)))
        if step:
            step()
        yield rec


class CurveHeights:
    """Per-curve heights of every visited frame, final as soon as they can be.

    Small (``frames × samples`` per curve), so every frame is held; temporal smoothing
    (a centred moving average of ``smooth`` frames over every visited frame, shrinking
    at the ends, as :func:`core.mechanics.bulge.smooth_over_frames`, bit for bit: the
    running prefix sums are the same additions) applies to the expressive curves of an
    animated bake.

    Args:
        curves: per mesh, its curves (:class:`core.macro.fitted.CurveInfo`).
        n_visited: number of visited frames.
        smooth: window in frames (0 or 1: off).
        static: a static bake (never smoothed).
    """

    def __init__(self, curves: Sequence[Sequence[CurveInfo]], n_visited: int, smooth: int,
                 static: bool) -> None:
        self.n = int(n_visited)
        self.window = int(smooth) if smooth and smooth > 1 and not static else 0
        self.half = self.window // 2
        self.seen = 0
        self.raw = [[np.zeros((self.n, len(c.uv)), np.float32) for c in cs] for cs in curves]
        self.smoothed = [[bool(self.window) and c.kind == "expressive" for c in cs]
                         for cs in curves]
        #: running sums (float64, a leading zero row) of the smoothed curves
        self._cs = [[np.zeros((self.n + 1, len(c.uv))) if sm else None
                     for c, sm in zip(cs, sms, strict=True)]
                    for cs, sms in zip(curves, self.smoothed, strict=True)]
        #: per mesh, ``(C,)`` reference drives and which curves are expressive
        self._full = [np.array([float(c.full_drive) for c in cs], np.float64) for cs in curves]
        self._expressive = [np.array([c.kind == "expressive" for c in cs], bool)
                            for cs in curves]
        #: per mesh, ``(n, C)`` unclamped activation of every visited frame
        self._raw = [np.zeros((self.n, len(cs))) for cs in curves]

    def add(self, rec: FrameRecord) -> None:
        """Store a frame's raw heights (frames in order)."""
        fi = rec.index
        if fi != self.seen:
            raise ValueError(f"frame {fi} added after {self.seen} frames")
        for mi, mf in enumerate(rec.meshes):
            self._raw[mi][fi] = frame_activation(mf, self._full[mi], self._expressive[mi])[1]
            for ci, h in enumerate(mf.curve_heights):
                self.raw[mi][ci][fi] = h
                cs = self._cs[mi][ci]
                if cs is not None:
                    cs[fi + 1] = cs[fi] + self.raw[mi][ci][fi].astype(np.float64)
        self.seen += 1

    def ready(self, fi: int) -> bool:
        """Whether frame ``fi``'s final heights are known (its window has been seen)."""
        return min(fi + self.half + 1, self.n) <= self.seen

    def final(self, mi: int, ci: int, fi: int) -> np.ndarray:
        """Final ``(M_c,)`` float32 heights of curve ``ci`` of mesh ``mi`` at frame ``fi``."""
        if not self.ready(fi):
            raise ValueError(f"frame {fi} is not final yet ({self.seen} frames seen)")
        cs = self._cs[mi][ci]
        if cs is None:
            return self.raw[mi][ci][fi]
        lo, hi = max(fi - self.half, 0), min(fi + self.half + 1, self.n)
        return ((cs[hi] - cs[lo]) / (hi - lo)).astype(np.float32)

    def frame(self, mi: int, fi: int) -> list[np.ndarray]:
        """Final heights of every curve of mesh ``mi`` at frame ``fi``."""
        return [self.final(mi, ci, fi) for ci in range(len(self.raw[mi]))]

    def activation(self, mi: int, fi: int) -> tuple[np.ndarray, np.ndarray]:
        """``(activation, raw)`` ``(C,)`` of mesh ``mi`` at frame ``fi``: that frame's
        own (:func:`frame_activation`; neither smoothing nor any other frame enters)."""
        if fi >= self.seen:
            raise ValueError(f"frame {fi} not seen yet ({self.seen} frames seen)")
        raw = self._raw[mi][fi].copy()
        return np.clip(raw, 0.0, 1.0), raw

    def frame_curves(self, mi: int, fi: int):
        """What the bake of frame ``fi`` needs of mesh ``mi``: its final heights with
        its activation (:class:`.compose.FrameCurves`)."""
        from usdskin_wrinkles.pipeline.compose import FrameCurves

        return FrameCurves(self.frame(mi, fi), self.activation(mi, fi)[0])

    def over(self, mi: int, ci: int, frames: range) -> np.ndarray:
        """Final heights ``(len(frames), M_c)`` float32 of one curve over ``frames``."""
        m = self.raw[mi][ci].shape[1]
        if not len(frames):
            return np.zeros((0, m), np.float32)
        return np.stack([self.final(mi, ci, fi) for fi in frames])


class UVStrains:
    """The texture-space strain tensors of the kept frames (dynamic micro structure):
    ``(F, 3)`` float32 per mesh and frame (12 bytes per triangle and frame), carried
    from the strain pass to the bake; nothing for meshes without ``micro:dynamic``.

    The tensors cross the strain -> bake barrier on disk, not in memory: each kept
    frame's arrays are written as they arrive (``np.save``, exact bytes) into a run
    temporary folder, and :meth:`frames` reads one frame at a time, so the memory stays
    flat in the number of frames (DESIGN: streaming) while the bake sees the very same
    arrays. :meth:`close` removes the folder (``RunGuard.temporary``: on every exit).
    """

    def __init__(self) -> None:
        self._dir: Path | None = None
        #: ``{frame index: which meshes have tensors}``
        self._by_frame: dict[int, tuple[bool, ...]] = {}

    def add(self, rec: FrameRecord) -> None:
        """Keep a kept frame's tensors (if any mesh has them)."""
        if not (rec.kept and any(mf.uv_strain is not None for mf in rec.meshes)):
            return
        if self._dir is None:
            import tempfile

            self._dir = Path(tempfile.mkdtemp(prefix="usdskin-wrinkles-uvstrain-"))
        for mi, mf in enumerate(rec.meshes):
            if mf.uv_strain is not None:
                np.save(self._dir / f"{rec.index}.{mi}.npy", np.asarray(mf.uv_strain),
                        allow_pickle=False)
        self._by_frame[rec.index] = tuple(mf.uv_strain is not None for mf in rec.meshes)

    def frame(self, fi: int, n_meshes: int) -> tuple:
        """Frame ``fi``'s tensors per mesh (None where a mesh has none)."""
        present = self._by_frame.get(fi)
        if present is None:
            return (None,) * n_meshes
        return tuple(np.load(self._dir / f"{fi}.{mi}.npy", allow_pickle=False) if has
                     else None for mi, has in enumerate(present))

    def frames(self, kept: range, n_meshes: int) -> Sequence[tuple] | None:
        """``[frame][mesh]`` tensors (or None) over ``kept``, read from disk one frame
        at a time; None when no mesh has any."""
        if not self._by_frame:
            return None
        return _LazyFrames(self, list(kept), n_meshes)

    def close(self) -> None:
        """Remove the temporary folder (the arrays are gone)."""
        if self._dir is not None:
            import shutil

            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
        self._by_frame = {}


class _LazyFrames(Sequence):
    """``[frame][mesh]`` strain tensors of :class:`UVStrains`, each frame read when
    indexed (a sequence: ``len``, indexing, slicing to a list of frames)."""

    def __init__(self, store: UVStrains, kept: list[int], n_meshes: int) -> None:
        self._store, self._kept, self._n = store, kept, n_meshes

    def __len__(self) -> int:
        return len(self._kept)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self._store.frame(self._kept[i], self._n)

    def subset(self, positions: Sequence[int]) -> _LazyFrames:
        """The frames at ``positions`` (still read when indexed)."""
        return _LazyFrames(self._store, [self._kept[p] for p in positions], self._n)
