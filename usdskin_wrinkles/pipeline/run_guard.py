"""One run's safety net (issue 11, issue 20): :class:`RunGuard`.

Everything a run of :func:`.process.process_stage` does to the filesystem besides the
textures and the layer it bakes is held here, and undone here when the run fails or is
interrupted (``__exit__`` on any exception, ``KeyboardInterrupt`` and
``core.errors.Interrupted`` included):

- the **folders** it creates (the texture folder, OUTPUT's folder, each mesh's
  texture folder): removed where still empty, innermost first;
- the **lock** on OUTPUT (:class:`.lock.OutputLock`): released on every exit;
- the **claims** (:mod:`.claims`) it creates: dropped when none of their files exists;
- the **texture-folder slot** of each mesh (:func:`slot`): a rerun writes into the
  folder the old layer does not name, so the old output stays complete until the new
  layer commits;
- the **resume records** (:class:`.records.ResumeRecorder`): a run that failed during
  its bake keeps the finished frames' record (and says how to resume); one that failed
  before its bake, or after its commit, leaves none;
- the **value-clip writer** (``usd.clips.ClipWriter``): its staged clips abandoned;
- the run's **temporaries** (:meth:`RunGuard.temporary`, e.g. the strain tensors
  spilled between the strain pass and the bake): closed on every exit.

Use::

    with RunGuard(textures, output) as run:       # folders made and probed, lock held
        folder = run.folder(tex_root / "Patch", previous, reuse, recorded)
        run.claim(folder, names)
        run.resume_records(key, strain=False)
        done = run.bake_started(plans)             # per finished frame: done(t)
        ...
        run.commit(stale_folders, keep)            # the layer is saved: nothing to undo
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from usdskin_wrinkles.core.errors import WrinkleError

log = logging.getLogger("usdskin_wrinkles.pipeline.process")

__all__ = ["RunGuard", "SLOT_SUFFIX", "slot", "missing_dirs", "remove_empty_dirs",
           "check_writable_dir"]

#: suffix of a mesh's second texture folder: a rerun writes into the folder the old
#: layer does not name, so the old output stays complete until the new layer commits
SLOT_SUFFIX = ".1"


def missing_dirs(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, outermost first."""
    out = []
    p = Path(folder)
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out[::-1]


def remove_empty_dirs(dirs: Iterable[Path]) -> None:
    """Remove ``dirs``, innermost first, where they are still empty (textures already
    written are never removed)."""
    for p in sorted(dirs, key=lambda q: len(q.parts), reverse=True):
        try:
            p.rmdir()
        except OSError:
            pass


def check_writable_dir(folder: Path, what: str = "texture directory") -> None:
    """Create ``folder`` (and its parents) and probe it with a temporary file; one
    line when it is not writable."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise WrinkleError(f"{what} is not writable ({exc.strerror})",
                           attr=str(folder)) from None


def slot(folder: Path, previous: set[Path], reuse: bool,
         recorded: set[Path] | None = None) -> Path:
    """The texture folder of a mesh for this run: ``folder``, or ``folder.1`` when the
    existing OUTPUT names ``folder`` (and not ``folder.1``). With ``reuse`` (a farm
    merge, or a failed run resumed) the folder the records' manifests name (``recorded``):
    ``folder.1`` where a failed rerun wrote beside a complete output, else ``folder``,
    where farm chunks write."""
    other = folder.with_name(folder.name + SLOT_SUFFIX)
    if reuse:
        return other if (recorded and other in recorded and folder not in recorded
                         and other not in previous) else folder
    if folder not in previous:
        return folder
    return other if other not in previous else folder


def both_slots(folders: Iterable[Path]) -> set[Path]:
    """Both slots (``X`` and ``X.1``) of every mesh texture folder in ``folders``."""
    out: set[Path] = set()
    for f in folders:
        base = Path(f)
        if base.name.endswith(SLOT_SUFFIX):
            base = base.with_name(base.name[:-len(SLOT_SUFFIX)])
        out |= {base, base.with_name(base.name + SLOT_SUFFIX)}
    return out


class RunGuard:
    """The transaction of one run (the module docstring).

    Args:
        textures: the run's texture folder (created and probed on enter).
        output: the OUTPUT layer this run commits (created folder probed, locked);
            None for a run without a layer (a farm chunk).
    """

    def __init__(self, textures: Path, output: Path | None = None) -> None:
        from usdskin_wrinkles.pipeline._lock import OutputLock

        self.textures = Path(textures)
        self.output = Path(output) if output is not None else None
        #: the folders this run creates, outermost first
        self.made_dirs: list[Path] = missing_dirs(self.textures)
        if self.output is not None:
            self._note_dirs(self.output.parent)
        #: the claim files this run created
        self.claims: list[Path] = []
        self.lock = OutputLock(self.output) if self.output is not None else None
        self.resume = None  # records.ResumeRecorder
        self.clip_writer = None
        self._temporaries: list = []
        #: folders whose new files a failure removes (:meth:`watch`)
        self._watched: list[tuple[Path, set[Path], bool]] = []
        self._watched_bytes: dict[Path, bytes] = {}
        #: files that existed before the run wrote (never removed by a rollback)
        self.existing: set[Path] = set()
        self._discard: list[Path] = []
        self.baking = False
        self.committed = False

    def _note_dirs(self, folder: Path) -> None:
        self.made_dirs += [p for p in missing_dirs(folder) if p not in self.made_dirs]

    # ------------------------------------------------------------------ the steps

    def __enter__(self) -> RunGuard:
        try:
            check_writable_dir(self.textures)
            if self.output is not None:
                check_writable_dir(self.output.parent, what="output folder")
                self.lock.acquire()  # one line naming the holder when another run writes
        except BaseException:
            self.__exit__(*_exc_info())
            raise
        return self

    def folder(self, folder: Path, previous: set[Path] | None = None, reuse: bool = False,
               recorded: set[Path] | None = None) -> Path:
        """The :func:`slot` of a mesh's texture ``folder``, created (and removed on a
        failure while empty)."""
        path = slot(Path(folder), previous or set(), reuse, recorded)
        self._note_dirs(path)
        path.mkdir(parents=True, exist_ok=True)
        return path

    def claim(self, folder: Path, names: Sequence[str]) -> Path:
        """Claim the file ``names`` in ``folder`` as this OUTPUT's (:func:`.claims.claim`);
        a claim this run created is dropped on a failure when none of its files exists."""
        from usdskin_wrinkles.pipeline._claims import claim

        path, created = claim(Path(folder), list(names),
                              str(self.output) if self.output is not None else None)
        if created:
            self.claims.append(path)
        return path

    def claim_beside(self, paths: Sequence[Path]) -> Path:
        """Claim ``paths`` (beside OUTPUT, one folder: the layers, clip and view
        folders) as this OUTPUT's before any is written (issue 24: ownership is proved
        by this claim, never by a layer's comment); dropped on a failure while none of
        them exists."""
        paths = [Path(p) for p in paths]
        return self.claim(paths[0].parent, [p.name for p in paths])

    def watch(self, folder: Path) -> None:
        """Files this run may create under ``folder`` (e.g. ``<stem>_views/``): on a
        failure or an interrupt every file that was not there on entry is removed, and
        the folders the run created with them (issue 24: no new files); a file that was
        there and was rewritten gets its old bytes back."""
        folder = Path(folder)
        existed = folder.is_dir()
        before = {p for p in folder.rglob("*") if not p.is_dir()} if existed else set()
        self._watched.append((folder, before, existed))
        # the bytes of what is there (small images): a failure puts back what it rewrote
        self._watched_bytes.update({p: p.read_bytes() for p in before
                                    if p.is_file() and not p.is_symlink()})

    def discard_on_failure(self, files: Sequence[Path]) -> None:
        """The bake is done and the commit comes next: a failure from here on (a refused
        verdict, a failed save) removes the ``files`` this run created (not those in
        :attr:`existing`) and keeps no resume record: the run leaves no new file."""
        self.baking = False
        self._discard = [Path(f) for f in files if Path(f) not in self.existing]

    def resume_records(self, key: str, strain: bool = False):
        """This run's :class:`.records.ResumeRecorder` under ``key`` (``strain``: it also
        records the strain pass, as a Dask run does)."""
        from usdskin_wrinkles.pipeline._records import ResumeRecorder

        self.resume = ResumeRecorder(self.textures, key, strain=strain)
        return self.resume

    def temporary(self, obj):
        """``obj`` (with a ``close()``: e.g. ``strain_pass.UVStrains``'s spill folder) is
        closed on every exit, success or failure; returns ``obj``."""
        self._temporaries.append(obj)
        return obj

    def abandon_on_failure(self, clip_writer) -> None:
        """A ``usd.clips.ClipWriter`` whose staged clips a failure abandons (None: none)."""
        self.clip_writer = clip_writer

    def bake_started(self, plans: Sequence) -> Callable | None:
        """The bake starts: from now on a failure keeps the finished frames' resume
        record. Returns the callback the bake calls with each finished frame's time
        (None without resume records)."""
        self.baking = True
        if self.resume is None:
            return None
        resume, plans = self.resume, list(plans)

        def finished(t) -> None:
            resume.finished(plans, t)
        return finished

    def commit(self, stale_folders: Iterable[Path] = (), keep: set[Path] | None = None
               ) -> None:
        """The layer is saved: nothing is undone from here on. Remove the textures this
        OUTPUT's earlier runs wrote (its claims in ``stale_folders``) that ``keep`` does
        not name, then this key's resume records (spent)."""
        from usdskin_wrinkles.pipeline._claims import remove_stale
        from usdskin_wrinkles.pipeline._records import discard_resume_records

        self.committed = True
        if self.output is not None:
            n = remove_stale(sorted(set(stale_folders)), str(self.output), set(keep or ()))
            if n:
                log.info("removed %d stale texture(s) of the previous run", n)
        if self.resume is not None:
            discard_resume_records(self.textures, self.resume.key)

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if self._temporaries:  # closed on every exit
                self.rollback(*(t.close for t in self._temporaries))
            if exc_type is not None:
                self.rollback(self._rollback_records, self._rollback_clips,
                              self._rollback_watched, self._rollback_claims)
        finally:
            if self.lock is not None:
                self.lock.release()
        if exc_type is not None:  # last, once the lock file is gone from OUTPUT's folder
            self.rollback(self._rollback_dirs)
        return False

    # ------------------------------------------------------------------ the rollback

    def rollback(self, *steps: Callable[[], None]) -> None:
        """Undo what the run did (``steps``; default every one: its records, staged
        clips, claims and folders). Every step runs whatever the others raise (a
        second Ctrl-C included); their failures are logged, never raised, so the run's
        own error is the one that propagates."""
        for step in steps or (self._rollback_records, self._rollback_clips,
                              self._rollback_watched, self._rollback_claims,
                              self._rollback_dirs):
            try:
                step()
            except BaseException as exc:  # noqa: BLE001 - every step runs
                log.warning("cleanup after the failure: %s", type(exc).__name__
                            if not str(exc) else exc)

    def _rollback_records(self) -> None:
        from usdskin_wrinkles.pipeline._records import discard_resume_records

        if self.resume is None:
            return
        if self.committed:  # interrupted after the commit: spent
            discard_resume_records(self.textures, self.resume.key)
        else:
            keep_for_resume(self.resume, self.baking)

    def _rollback_clips(self) -> None:
        if self.clip_writer is not None:  # the staged chunks (the saved clips stay)
            self.clip_writer.abandon()

    def _rollback_watched(self) -> None:
        if self.committed:
            return
        for f in self._discard:
            f.unlink(missing_ok=True)
        for folder, before, existed in self._watched:
            if not folder.is_dir():
                continue
            dirs = []
            for p in sorted(folder.rglob("*"), key=lambda q: len(q.parts), reverse=True):
                if p.is_dir() and not p.is_symlink():
                    dirs.append(p)
                elif p not in before:
                    p.unlink(missing_ok=True)
                elif p in self._watched_bytes and p.read_bytes() != self._watched_bytes[p]:
                    from usdskin_wrinkles.core.atomic import atomic_path

                    with atomic_path(p) as tmp:
                        Path(tmp).write_bytes(self._watched_bytes[p])
            remove_empty_dirs(dirs if existed else [*dirs, folder])

    def _rollback_claims(self) -> None:
        from usdskin_wrinkles.pipeline._claims import drop_unused_claim

        for cpath in self.claims:  # a run that wrote no texture leaves no claim
            drop_unused_claim(cpath)

    def _rollback_dirs(self) -> None:
        remove_empty_dirs(self.made_dirs)


def _exc_info():
    import sys

    return sys.exc_info()


def keep_for_resume(resume, baking: bool) -> None:
    """A run failed or was interrupted: once its bake had started and finished a frame,
    record the finished frames' textures (beside a Dask run's strain records) and say
    how to resume; before that (bad input found by the strain pass, or nothing baked),
    remove its records."""
    if not baking or not resume.n_finished:
        resume.discard()
        return
    try:
        resume.flush_finished()  # the frames noted since the last batch (no hashing)
    except BaseException as exc:  # noqa: BLE001 - a best effort: the run already failed
        # (a second Ctrl-C lands here too: the cleanup after it still runs and the
        # first failure is the one re-raised; the write is atomic)
        log.warning("resume record not written (%s)", type(exc).__name__
                    if not str(exc) else exc)
        return
    log.warning("%d frame(s) finished; the same command with --reuse-textures resumes "
                "(%sbakes only the rest)", resume.n_finished,
                "replays the strain pass, " if resume.strain else "")
