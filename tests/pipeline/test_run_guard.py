"""The run transaction alone (issue 20): :class:`pipeline.run_guard.RunGuard`.

Every kind of state a run holds (folders, the OUTPUT lock, claims, texture-folder
slots, resume records, staged value clips) is undone by ``__exit__`` when the run is
interrupted (an exception or ``KeyboardInterrupt``) at each of its steps, and kept once
it commits. No stage is read: the guard is driven as ``process_stage`` drives it, with
real files.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline._claims import CLAIM_GLOB, claimed_names
from usdskin_wrinkles.pipeline._lock import lock_path
from usdskin_wrinkles.pipeline._records import RECORD_GLOB, load_records
from usdskin_wrinkles.pipeline.run_guard import (
    SLOT_SUFFIX,
    RunGuard,
    both_slots,
    missing_dirs,
    slot,
)

KEY = "0123456789abcdef01234567"
STEPS = ("enter", "folder", "claim", "resume", "bake", "frame", "commit")


class _Plan:
    """What the resume records read of a plan: the texture files of a frame."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def texture_files(self, t) -> list[Path]:
        return [self.folder / f"height.{int(t):04d}.exr",
                self.folder / f"normal.{int(t):04d}.exr"]


class _Clips:
    """A ``usd.clips.ClipWriter``'s staging folder and its ``abandon``."""

    def __init__(self, staging: Path) -> None:
        self.staging = staging
        staging.mkdir(parents=True)

    def abandon(self) -> None:
        import shutil

        shutil.rmtree(self.staging)


class _Stop(Exception):
    pass


def _run(tmp_path: Path, stop_at: str | None, exc: type[BaseException] = _Stop,
         frames: int = 2, layer: bool = True) -> dict:
    """One run's life in the guard's steps, interrupted with ``exc`` just after the step
    ``stop_at`` (None: it commits). Returns what the test checks afterwards."""
    tex = tmp_path / "shot" / "textures"
    out = tmp_path / "shot" / "out" / "out.usda" if layer else None
    state: dict = {"tex": tex, "out": out, "guard": None}

    def step(name: str) -> None:
        if name == stop_at:
            raise exc(name)

    with pytest.raises(exc) if stop_at is not None else _nothing():
        guard = RunGuard(tex, out)
        state["guard"] = guard
        with guard as run:
            if out is not None:
                assert lock_path(out).is_file()  # held from enter on
            step("enter")
            folder = run.folder(tex / "Patch", set(), False, None)
            state["folder"] = folder
            step("folder")
            plan = _Plan(folder)
            names = [p.name for t in range(1, frames + 1) for p in plan.texture_files(t)]
            run.claim(folder, names)
            step("claim")
            run.resume_records(KEY, strain=False)
            run.abandon_on_failure(_Clips(tmp_path / "shot" / "staging"))
            step("resume")
            done = run.bake_started([plan])
            step("bake")
            for t in range(1, frames + 1):
                for p in plan.texture_files(t):
                    p.write_bytes(b"texels")
                if done is not None:
                    done(float(t))
                step("frame")
            if out is not None:
                out.write_text("#usda 1.0\n")  # the layer, saved
            run.commit([folder], set(plan.texture_files(1)))
            step("commit")
    return state


class _nothing:  # noqa: N801 - a null context manager
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def _resume_records(tex: Path) -> list[Path]:
    return sorted(tex.glob(RECORD_GLOB)) if tex.is_dir() else []


@pytest.mark.parametrize("exc", [_Stop, KeyboardInterrupt])
@pytest.mark.parametrize("stop_at", STEPS)
def test_an_interruption_at_each_step_undoes_the_run(tmp_path, stop_at, exc):
    state = _run(tmp_path, stop_at, exc)
    tex, out = state["tex"], state["out"]
    assert not lock_path(out).exists()  # released on every exit
    assert not (tmp_path / "shot" / "staging").exists()  # staged clips abandoned
    folder = tex / "Patch"
    wrote = folder.is_dir() and any(folder.glob("*.exr"))
    if not wrote:
        # nothing baked: every folder the run made is gone (they were all empty),
        # with its claims and resume records
        assert list(tmp_path.iterdir()) == []
        return
    # textures written: they, their folder and their claim are kept
    assert {p.name for p in folder.glob("*.exr")} <= claimed_names(folder)
    records = _resume_records(tex)
    if stop_at == "commit":  # interrupted after the commit: the records are spent
        assert records == []
        assert out.is_file()
    else:  # failed during the bake: the finished frames are recorded for a resume
        assert records, "the finished frames' resume record"
        rec = load_records(tex, KEY)
        n_done = 1 if stop_at == "frame" else 2
        assert len(rec.textures) == n_done


def test_a_committed_run_keeps_its_state_and_removes_the_stale(tmp_path):
    state = _run(tmp_path, None)
    tex, out, folder = state["tex"], state["out"], state["folder"]
    assert out.is_file() and not lock_path(out).exists()
    # commit kept frame 1's files (what the new layer names) and removed frame 2's,
    # which this OUTPUT claimed: stale
    assert sorted(p.name for p in folder.glob("*.exr")) == ["height.0001.exr",
                                                             "normal.0001.exr"]
    assert _resume_records(tex) == []  # spent on commit
    # the claims are the committed run's (the folder is kept)
    assert list(folder.glob(CLAIM_GLOB))
    assert not state["guard"].claims or all(p.exists() for p in state["guard"].claims)


def test_folders_that_existed_are_never_removed(tmp_path):
    tex = tmp_path / "textures"
    (tex / "Patch").mkdir(parents=True)
    with pytest.raises(_Stop), RunGuard(tex, None) as run:
        run.folder(tex / "Patch")
        run.folder(tex / "Other")
        raise _Stop
    assert (tex / "Patch").is_dir()  # there before the run
    assert not (tex / "Other").exists()  # made by the run, empty


def test_a_claim_that_existed_is_not_dropped(tmp_path):
    tex = tmp_path / "textures"
    folder = tex / "Patch"
    folder.mkdir(parents=True)
    with RunGuard(tex, None) as run:
        first = run.claim(folder, ["height.0001.exr"])
    assert first.is_file()
    with pytest.raises(_Stop), RunGuard(tex, None) as run:
        again = run.claim(folder, ["height.0001.exr"])
        raise _Stop
    assert again == first and first.is_file()  # not this run's: kept
    assert run.claims == []


def test_a_second_run_on_the_same_output_is_refused_and_leaves_the_first(tmp_path):
    out = tmp_path / "out" / "out.usda"
    with RunGuard(tmp_path / "tex", out):
        with pytest.raises(WrinkleError, match="lock"):
            with RunGuard(tmp_path / "tex2", out):
                pass  # pragma: no cover - refused on enter
        assert lock_path(out).is_file()  # the first run's lock is untouched
        assert not (tmp_path / "tex2").exists()  # the refused run made no folder
    assert not lock_path(out).exists()


def test_an_unwritable_texture_folder_is_one_line_and_leaves_nothing(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(WrinkleError, match="texture directory is not writable"):
        with RunGuard(blocker / "textures", tmp_path / "o" / "out.usda"):
            pass  # pragma: no cover
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_a_run_without_a_layer_takes_no_lock(tmp_path):
    with RunGuard(tmp_path / "tex", None) as run:
        assert run.lock is None
        assert run.bake_started([]) is None  # no resume records: no callback
    assert [p.name for p in tmp_path.iterdir()] == ["tex"]


# ------------------------------------------------------------------ slots (closed form)


def test_slot_writes_beside_the_folder_the_old_layer_names(tmp_path):
    a = tmp_path / "Patch"
    b = a.with_name("Patch" + SLOT_SUFFIX)
    assert slot(a, set(), reuse=False) == a  # first run
    assert slot(a, {a}, reuse=False) == b  # the old layer names a: write b
    assert slot(a, {b}, reuse=False) == a  # and back
    assert slot(a, {a, b}, reuse=False) == a  # both named (foreign layer): a
    # a merge / resume writes where the records' manifests say
    assert slot(a, {a}, reuse=True, recorded={b}) == b
    assert slot(a, set(), reuse=True, recorded={a, b}) == a
    assert slot(a, {b}, reuse=True, recorded={b}) == a
    assert both_slots([a]) == both_slots([b]) == {a, b}


def test_missing_dirs_lists_outermost_first(tmp_path):
    deep = tmp_path / "a" / "b" / "c"
    assert missing_dirs(deep) == [tmp_path / "a", tmp_path / "a" / "b", deep]
    assert missing_dirs(tmp_path) == []


# ------------------------------------------------------------------ temporaries


@pytest.mark.parametrize("fail", [False, True])
def test_the_spilled_strain_tensors_are_exact_and_removed_on_every_exit(tmp_path, fail):
    """The strain -> bake barrier (strain_pass.UVStrains): each kept frame's tensors
    cross on disk, read back bit for bit one frame at a time, and the spill folder is
    gone after the run whether it commits or fails."""
    import numpy as np

    from usdskin_wrinkles.pipeline.strain_pass import FrameRecord, MeshFrame, UVStrains

    rng = np.random.default_rng(7)
    tensors = {i: rng.standard_normal((50, 3)).astype(np.float32) for i in range(6)}

    def rec(i, kept=True):
        return FrameRecord(index=i, time=float(i), kept=kept, meshes=(
            MeshFrame(curve_heights=(), curve_strains=(), uv_strain=tensors[i]),
            MeshFrame(curve_heights=(), curve_strains=())))

    store = None
    with pytest.raises(_Stop) if fail else _nothing(), RunGuard(tmp_path / "tex") as run:
        store = run.temporary(UVStrains())
        for i in range(6):
            store.add(rec(i, kept=i != 0))  # frame 0: a smoothing margin, not kept
        spill = store._dir
        assert spill is not None and len(list(spill.iterdir())) == 5
        # the store holds no array: only which meshes have tensors per frame
        assert all(isinstance(v, tuple) and all(isinstance(b, bool) for b in v)
                   for v in store._by_frame.values())
        frames = store.frames(range(1, 6), 2)
        assert len(frames) == 5
        for pos, fi in enumerate(range(1, 6)):
            a, b = frames[pos]
            assert b is None and a.dtype == np.float32
            assert a.tobytes() == tensors[fi].tobytes()
        sub = frames.subset([4, 0])
        assert [x[0].tobytes() for x in sub[:]] == [tensors[5].tobytes(),
                                                    tensors[1].tobytes()]
        if fail:
            raise _Stop
    assert not spill.exists()
    assert store.frames(range(1, 6), 2) is None  # closed: nothing left to read


# ---- issue 24: claims beside OUTPUT, watched folders, new files discarded ------------


def test_claim_beside_names_the_paths_for_this_output_and_goes_when_unused(tmp_path):
    from usdskin_wrinkles.pipeline._claims import claimants, refuse_unowned
    from usdskin_wrinkles.pipeline.run_guard import RunGuard as Guard

    out = tmp_path / "a.usda"
    beside = [out, tmp_path / "a.data.usdc", tmp_path / "a_views"]
    with pytest.raises(RuntimeError), Guard(tmp_path / "tex", out) as run:
        run.claim_beside(beside)
        assert all(claimants(p) == {str(out)} for p in beside)
        with pytest.raises(WrinkleError, match="another OUTPUT"):
            refuse_unowned(beside, str(tmp_path / "a.usdc"), False)
        raise RuntimeError("failed before writing")
    assert not list(tmp_path.glob(CLAIM_GLOB))  # nothing written: no claim left


def test_watch_removes_new_files_and_restores_rewritten_ones(tmp_path):
    from usdskin_wrinkles.pipeline.run_guard import RunGuard as Guard

    views = tmp_path / "a_views"
    (views / "Patch").mkdir(parents=True)
    (views / "Patch" / "bands.png").write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt), Guard(tmp_path / "tex", tmp_path / "a.usda") as run:
        run.watch(views)
        (views / "Patch" / "bands.png").write_bytes(b"new")
        (views / "Other").mkdir()
        (views / "Other" / "bands.png").write_bytes(b"new")
        raise KeyboardInterrupt
    assert (views / "Patch" / "bands.png").read_bytes() == b"old"
    assert not (views / "Other").exists()


def test_discard_on_failure_removes_only_files_the_run_created(tmp_path):
    from usdskin_wrinkles.pipeline.run_guard import RunGuard as Guard

    tex = tmp_path / "tex"
    with pytest.raises(WrinkleError), Guard(tex, tmp_path / "a.usda") as run:
        old, new = tex / "old.exr", tex / "new.exr"
        old.write_bytes(b"kept")
        run.existing.add(old)
        new.write_bytes(b"made")
        run.discard_on_failure([old, new])
        raise WrinkleError("the verdict")
    assert (tex / "old.exr").read_bytes() == b"kept" and not (tex / "new.exr").exists()
