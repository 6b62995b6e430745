"""Per-frame results of farm chunks, so that the final merge reuses them (issue 15 item 3).

A chunk run (``write_layer=False``) writes, beside its textures, one record file
``TEXTURES/.usdskin-wrinkles.frames.<key>.<first>_<last>.npz``:

- ``key``: a hash of everything the per-frame results depend on (:func:`run_key`: the
  input's layer files by path, size and modification time, every mesh's checked schema
  parameters, resolution, format, smoothing window, package version);
- per visited frame (smoothing margins included) and mesh: the raw curve heights and
  strains (``strain_pass.MeshFrame``); per requested frame also the layer's fields
  (strain primvars, compression, guide points);
- the texture manifest: every texture file of the requested frames, relative to
  TEXTURES, with its size and SHA-256.

The final run over all frames with ``reuse_textures=True`` loads the records whose key
matches, replays their frames instead of measuring strain again
(:func:`replay_strain_pass`), and skips baking a frame only when every one of its
files matches its manifest entry (:func:`verified_frames`); a missing, truncated or
changed file is baked again and the log says so. Plain ``numpy.savez`` (no pickle).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.atomic import atomic_path

log = logging.getLogger("usdskin_wrinkles.pipeline.process")

__all__ = ["RECORD_GLOB", "run_key", "write_record", "load_records", "replay_strain_pass",
           "verified_frames", "file_digest", "ResumeRecorder", "discard_resume_records",
           "manifest_folders"]

RECORD_GLOB = ".usdskin-wrinkles.frames.*.npz"
#: the layer's fields (computed for requested frames with a layer or a record)
_FIELDS = ("strain", "strain_direction", "compression", "guides")
#: every optional array a MeshFrame may carry (uv_strain: requested frames of meshes
#: with dynamic micro structure)
_ARRAYS = (*_FIELDS, "uv_strain")


#: bumped whenever the bytes a given input bakes to change (records and manifests of an
#: earlier revision are then not reused): 2 = wrinkle maps on dynamic micro tiles;
#: 3 = absolute activations (masks and wrinkle-map blends per frame, issue 22)
BAKE_REVISION = 3


def _canonical(obj):
    """A JSON-able form of ``obj`` that is the same in every process: dataclasses by
    field, sets sorted, arrays by dtype, shape and values, floats by ``repr``. (``repr``
    of a frozenset follows the per-process string hash seed, so a key made from it
    never matched across processes: a farm chunk's records were never reused.)"""
    import dataclasses

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (set, frozenset)):
        return sorted((_canonical(v) for v in obj), key=repr)
    if isinstance(obj, dict):
        return sorted(([_canonical(k), _canonical(v)] for k, v in obj.items()), key=repr)
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [str(obj.dtype), list(obj.shape), obj.ravel().tolist()]
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    if isinstance(obj, (float, np.floating)):
        return repr(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return repr(obj)


#: ``{key: [[file, size, mtime ns], ...]}``: the files each key computed in this process
#: covers (:func:`run_key`), written into its records and compared with a record of
#: another key to say which file changed (issue 24)
_DEPS: dict[str, list[list]] = {}


def _fingerprint(path: str) -> list:
    try:
        st = os.stat(path)
    except OSError:
        return [path, None, None]
    return [path, st.st_size, st.st_mtime_ns]


def asset_fingerprints(stage, mesh_paths: Sequence[str]) -> list[list]:
    """``[[real path, size, mtime ns]]`` of every asset file the bake of ``mesh_paths``
    reads besides the layer stack: the resolved asset-valued attributes of the meshes
    (the curves' ``wrinkleMap`` images included; defaults and time samples), sorted."""
    from usdskin_wrinkles.usd.stages import asset_files

    files = asset_files(stage, mesh_paths)
    return [_fingerprint(f) for f in sorted(files)]


def run_key(stage, meshes: Sequence[tuple], options) -> str:
    """Hash of what a frame's strain results and textures depend on (besides the frame):
    every file the bake reads (the input's resolved layer stack and every asset file the
    meshes name, wrinkle maps included: path, size, mtime; issue 24), every mesh's
    ``(path, resolution, checked parameters)``, the options that change the bytes
    (``options``: a :class:`.options.ProcessOptions`, hashed canonically by its
    ``key_items``: every field declared with ``bytes``), the package version and
    :data:`BAKE_REVISION`."""
    from usdskin_wrinkles import __version__
    from usdskin_wrinkles.usd.stages import layer_fingerprints

    h = hashlib.sha256()
    parts: list = [__version__, BAKE_REVISION, options.key_items()]
    deps = [list(fp) for fp in layer_fingerprints(stage)]
    deps += asset_fingerprints(stage, [str(m[0]) for m in meshes])
    parts += deps
    for path, res, params in meshes:
        parts.append((str(path), int(res), _canonical(params)))
    h.update(json.dumps(parts, default=str).encode("utf-8"))
    key = h.hexdigest()[:24]
    _DEPS[key] = deps
    return key


def changed_files(recorded: Sequence, current: Sequence) -> list[str]:
    """The files of ``recorded`` (a record's ``deps``) whose size or mtime differ from
    ``current``'s (or that are gone)."""
    now = {d[0]: (d[1], d[2]) for d in current}
    return [d[0] for d in recorded if d[0] in now and now[d[0]] != (d[1], d[2])] + \
        [d[0] for d in recorded if d[0] not in now and d[1] is not None
         and not os.path.exists(d[0])]


def file_digest(path: Path) -> tuple[int, str]:
    """``(size, sha256 hex)`` of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return os.path.getsize(path), h.hexdigest()


def _label(t) -> str:
    return "static" if t is None else repr(float(t))


def write_record(tex_root: Path, key: str, records: Sequence, plans: Sequence,
                 times: Sequence, name: str | None = None,
                 manifest: dict | None = None) -> Path:
    """Write a chunk's record (``records``: its ``strain_pass.FrameRecord`` s in order;
    ``times``: the requested frames, baked; ``plans``: per mesh) atomically, as
    ``name`` in ``tex_root`` (default: named after the key and the chunk's frames).
    ``manifest``: the texture entries to record instead of hashing the files of
    ``times`` (a resume record's ``[size, mtime ns, inode]`` entries)."""
    tex_root = Path(tex_root)
    arrays: dict[str, np.ndarray] = {}
    frames = []
    for r in records:
        with_fields = all(mf.compression is not None or mf.guides is not None
                          for mf in r.meshes)
        fr = {"time": r.time, "kept": bool(r.kept), "fields": bool(r.kept and with_fields),
              "meshes": []}
        for mi, mf in enumerate(r.meshes):
            pre = f"{len(frames)}.{mi}"
            for ci, (hh, ss) in enumerate(zip(mf.curve_heights, mf.curve_strains,
                                              strict=True)):
                arrays[f"{pre}.h{ci}"] = np.asarray(hh)
                arrays[f"{pre}.s{ci}"] = np.asarray(ss)
            present = []
            for field in _ARRAYS:
                v = getattr(mf, field, None)
                if v is not None:
                    arrays[f"{pre}.{field}"] = np.asarray(v)
                    present.append(field)
            fr["meshes"].append({"curves": len(mf.curve_heights), "fields": present})
        frames.append(fr)
    if manifest is None:
        manifest = {}
        for t in times:
            files = [p for plan in plans for p in plan.texture_files(t)]
            manifest[_label(t)] = {os.path.relpath(p, tex_root): file_digest(p)
                                   for p in files}
    head = {"key": key, "frames": frames, "textures": manifest, "deps": _DEPS.get(key, [])}
    arrays["header"] = np.frombuffer(json.dumps(head).encode("utf-8"), np.uint8)
    kept = [r.time for r in records if r.kept] or [None]
    name = name or (f".usdskin-wrinkles.frames.{key[:12]}."
                    f"{_label(kept[0])}_{_label(kept[-1])}.npz")
    path = tex_root / name
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


#: a resume record of finished frames is written every this many frames (a run killed
#: outright loses at most this many frames' proof)
RESUME_STAT_BATCH = 16


class ResumeRecorder:
    """A layered run's record of its own work, so that a rerun after a failure resumes.

    With ``strain`` (Dask runs, whose strain pass is spread over the farm) the strain
    pass's records are written in batches of ``batch`` visited frames as they arrive
    (memory stays flat). As the bake finishes frames, :meth:`finished` notes their
    files (size, modification time, inode; written every :attr:`stat_batch` frames and
    at once when the run fails: no hashing), so even a run killed outright leaves most
    of its finished work provable. The same command with ``--reuse-textures`` then
    replays the recorded strain results (measuring the others again: under 1 % of the
    bake) and bakes only the frames no manifest proves (the merge of farm chunks,
    :func:`load_records`; these entries by size, mtime and inode, not SHA-256).
    After the layer commits, :func:`discard_resume_records` removes every resume record
    of this key.

    Files: ``TEXTURES/.usdskin-wrinkles.frames.<key>.resume.<run>.<part>.npz``.
    """

    def __init__(self, tex_root: Path, key: str, batch: int = 64,
                 strain: bool = True) -> None:
        import uuid

        self.tex_root, self.key, self.batch = Path(tex_root), key, int(batch)
        self.strain = bool(strain)
        #: finished frames noted per written record
        self.stat_batch = RESUME_STAT_BATCH
        self._stats: dict = {}
        #: frames noted by :meth:`finished` (written out or not)
        self.n_finished = 0
        self.run = uuid.uuid4().hex[:8]
        self._buf: list = []
        self.files: list[Path] = []

    def _name(self, part: str) -> str:
        return f".usdskin-wrinkles.frames.{self.key[:12]}.resume.{self.run}.{part}.npz"

    def append(self, rec) -> None:
        """Keep one visited frame's record (a ``strain_pass.FrameRecord``; nothing
        without ``strain``)."""
        if not self.strain:
            return
        self._buf.append(rec)
        if len(self._buf) >= self.batch:
            self.flush()

    def flush(self) -> None:
        """Write the frames kept so far (no manifest)."""
        if self._buf:
            self.files.append(write_record(self.tex_root, self.key, self._buf, [], [],
                                           name=self._name(f"{len(self.files):05d}")))
            self._buf = []

    def finished(self, plans: Sequence, t) -> None:
        """Frame ``t`` has all its textures written: note each file's size, modification
        time (ns) and inode, written out every :attr:`stat_batch` frames (so that a run
        killed outright still leaves most of its work provable)."""
        entry = {}
        try:
            for p in (p for plan in plans for p in plan.texture_files(t)):
                st = os.stat(p)
                entry[os.path.relpath(p, self.tex_root)] = [st.st_size, st.st_mtime_ns,
                                                             st.st_ino]
        except OSError:  # gone already: not provable, so baked again by a resume
            return
        self._stats[_label(t)] = entry
        self.n_finished += 1
        if len(self._stats) >= self.stat_batch:
            self.flush_finished()

    def flush_finished(self) -> Path | None:
        """Write the finished frames noted since the last flush (no hashing: instant)."""
        if not self._stats:
            return None
        path = write_record(self.tex_root, self.key, [], [], [],
                            name=self._name(f"done{len(self.files):05d}"),
                            manifest=self._stats)
        self.files.append(path)
        self._stats = {}
        return path

    def discard(self) -> int:
        """Remove this run's own records (a run that failed before its bake: those of
        an earlier run it was resuming are kept). Returns the number removed."""
        n = 0
        for p in self.files:
            try:
                p.unlink()
                n += 1
            except OSError:
                pass
        self.files, self._buf, self._stats = [], [], {}
        return n


def discard_resume_records(tex_root: Path, key: str) -> int:
    """Remove the resume records (:class:`ResumeRecorder`) of ``key`` in ``tex_root``:
    once a layer commits they are spent. Returns the number removed."""
    n = 0
    for p in Path(tex_root).glob(f".usdskin-wrinkles.frames.{key[:12]}.resume.*.npz"):
        try:
            p.unlink()
            n += 1
        except OSError:
            pass
    return n


def manifest_folders(tex_root: Path, key: str) -> set[Path]:
    """The folders (absolute) of every texture the records of ``key`` in ``tex_root``
    list (only their headers are read; an unreadable record is skipped)."""
    out: set[Path] = set()
    for path in Path(tex_root).glob(f".usdskin-wrinkles.frames.{key[:12]}.*.npz"):
        try:
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(bytes(z["header"]).decode("utf-8"))
            if head.get("key") != key:
                continue
            for entry in head.get("textures", {}).values():
                out |= {Path(os.path.abspath(Path(tex_root) / rel)).parent for rel in entry}
        except (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError,
                zipfile.BadZipFile):
            continue
    return out


class Recorded:
    """The frames that matching records provide.

    Attributes:
        frames: ``{time: tuple of MeshFrame}``, the richest record of each frame (with
            the layer's fields where a chunk requested that frame).
        with_fields: the times whose record has the layer's fields.
        textures: ``{time label: {relative path: (size, sha256)}}``.
        files: the record files read.
    """

    def __init__(self) -> None:
        self.frames: dict = {}
        self.with_fields: set = set()
        self.textures: dict = {}
        self.files: list[Path] = []

    def has(self, t, fields: bool) -> bool:
        return t in self.frames and (not fields or t in self.with_fields)


def load_records(tex_root: Path, key: str) -> Recorded:
    """Every record in ``tex_root`` whose key is ``key`` (others, and unreadable files,
    are ignored and logged)."""
    from usdskin_wrinkles.pipeline.strain_pass import MeshFrame

    out = Recorded()
    for path in sorted(Path(tex_root).glob(RECORD_GLOB)):
        try:
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(bytes(z["header"]).decode("utf-8"))
                if not isinstance(head, dict):
                    raise ValueError("no record header")
                if head.get("key") != key:
                    changed = changed_files(head.get("deps") or [], _DEPS.get(key, []))
                    if changed:  # the same inputs, but a file they read has changed
                        log.warning("%s: %s changed since this record was written; its "
                                    "frames are baked again", path.name,
                                    ", ".join(changed))
                    else:
                        log.info("%s: recorded for other inputs; not reused", path.name)
                    continue
                for fi, fr in enumerate(head["frames"]):
                    mfs = []
                    for mi, mh in enumerate(fr["meshes"]):
                        pre = f"{fi}.{mi}"
                        n = int(mh["curves"])
                        kw = {name: z[f"{pre}.{name}"] for name in mh["fields"]}
                        mfs.append(MeshFrame(
                            curve_heights=tuple(z[f"{pre}.h{ci}"] for ci in range(n)),
                            curve_strains=tuple(z[f"{pre}.s{ci}"] for ci in range(n)),
                            **kw))
                    t = fr["time"]
                    if t not in out.with_fields:  # the first with fields wins
                        out.frames[t] = tuple(mfs)
                        if fr["fields"]:
                            out.with_fields.add(t)
                out.textures.update(head["textures"])
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
            log.warning("%s: unreadable record (%s); not reused", path.name, exc)
            continue
        out.files.append(path)
    return out


def replay_strain_pass(strain_pass: Callable, mechs: Sequence, ptimes: Sequence,
                       kept: range, fields: bool, static: bool, recorded: Recorded,
                       step: Callable[[], None] | None = None) -> Iterator:
    """:func:`.strain_pass.strain_pass` over ``ptimes``, where recorded frames are replayed
    instead of measured; yields the same records in the same order."""
    # a requested frame is replayed only from a chunk that requested it too (its fields
    # and texture-space strains are recorded there)
    need = [fi for fi, t in enumerate(ptimes) if not recorded.has(t, fi in kept)]
    computed = iter(strain_pass(mechs, [ptimes[fi] for fi in need],
                                {j for j, fi in enumerate(need) if fi in kept},
                                fields=fields, static=static))
    if len(need) < len(ptimes):
        log.info("strain: %d of %d frames replayed from farm records",
                 len(ptimes) - len(need), len(ptimes))
    need_set = set(need)
    try:
        yield from _replayed(ptimes, kept, fields, static, recorded, need_set, computed,
                             step)
    finally:  # closed early (an interruption): stop the measuring pass too
        close = getattr(computed, "close", None)
        if close is not None:
            close()


def _replayed(ptimes: Sequence, kept: range, fields: bool, static: bool,
              recorded: Recorded, need_set: set, computed: Iterator, step) -> Iterator:
    from dataclasses import replace

    from usdskin_wrinkles.pipeline.strain_pass import FrameRecord

    for fi, t in enumerate(ptimes):
        if fi in need_set:
            rec = replace(next(computed), index=fi, kept=fi in kept)
        else:
            mfs = recorded.frames[t]
            if not (fields and fi in kept and not static):  # what a fresh pass holds
                mfs = tuple(replace(m, **dict.fromkeys(_FIELDS)) for m in mfs)
            if not (fi in kept and not static):
                mfs = tuple(replace(m, uv_strain=None) for m in mfs)
            rec = FrameRecord(index=fi, time=t, kept=fi in kept, meshes=mfs)
        if step:
            step()
        yield rec


def _entry_matches(path: Path, want: Sequence) -> bool:
    """A manifest entry proves ``path`` the same: ``[size, sha256]`` (farm chunks, and
    the hash is checked) or ``[size, mtime ns, inode]`` (a resume record of the run
    that wrote the file: unchanged since, as an atomic rename keeps all three)."""
    st = os.stat(path)
    if len(want) == 3:
        return [st.st_size, st.st_mtime_ns, st.st_ino] == [int(v) for v in want]
    return st.st_size == want[0] and file_digest(path) == tuple(want)


def verified_frames(tex_root: Path, recorded: Recorded, plans: Sequence,
                    times: Sequence) -> set:
    """The frames whose every texture file matches its manifest entry (size and
    SHA-256); a frame with a file missing or changed is logged and left to bake."""
    ok = set()
    for t in times:
        entry = recorded.textures.get(_label(t))
        if entry is None:
            continue
        files = [p for plan in plans for p in plan.texture_files(t)]
        bad = None
        for p in files:
            rel = os.path.relpath(p, tex_root)
            want = entry.get(rel)
            if want is None or not p.is_file() or not _entry_matches(p, want):
                bad = rel
                break
        if bad is None:
            ok.add(t)
        else:
            log.info("frame %s: %s does not match the farm manifest; baked again",
                     _label(t), bad)
    return ok
