"""Issue 11, items 2 and 7: fault injection.

- a file-size limit (``RLIMIT_FSIZE``, as a full disk) while the layer is written: one
  line, no orphan data layer, no temporary file, the previous output byte-identical;
- SIGINT / SIGTERM at random moments (also with ``--jobs 2``): exit 128 + signal with
  one line,
  no temporary file left (the workers' included), never a partial output;
- ``kill -9``: the stale lock is taken over by the next run, which completes;
- two concurrent runs on one OUTPUT: one is refused naming the holder (or both
  finish one after the other); the output is complete;
- files are fsynced before they are renamed.

Random moments come from a seeded generator (``SKIN_WRINKLES_FUZZ_PROFILE=long`` runs
more of them).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from checks import assert_output_complete, temp_files
from stages import digest_tree, patch


def lock_path(out: Path) -> Path:
    """The lock file of OUTPUT (as ``pipeline._lock.lock_path``; spelled out so that this
    file also runs against code without the lock)."""
    return out.with_name(f".{out.name}.lock")

LONG = os.environ.get("SKIN_WRINKLES_FUZZ_PROFILE") == "long"
REPO = Path(__file__).resolve().parents[2]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _cmd(src, out, *extra) -> list[str]:
    return [sys.executable, "-m", "usdskin_wrinkles", "-q", "process", str(src), "-o",
            str(out), *map(str, extra)]


@pytest.fixture(scope="module")
def anim(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("anim")
    return patch(d / "in.usda", frames=12, res=128, n=9)


# ---- file-size limit while the layer is written ---------------------------------------

_LIMITED = r"""
import resource, sys
from usdskin_wrinkles.usd import output_layer
real = output_layer.OutputLayer.save
def save(self, *args, **kwargs):
    resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), resource.RLIM_INFINITY))
    return real(self, *args, **kwargs)
output_layer.OutputLayer.save = save
from usdskin_wrinkles.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("limit", [0, 600])
@pytest.mark.subprocess
@pytest.mark.slow
def test_file_size_limit_while_the_layer_is_written(tmp_path, limit):
    src = patch(tmp_path / "in.usda", frames=4)
    out = tmp_path / "out.usda"
    ok = subprocess.run(_cmd(src, out), env=_env(), capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    before = digest_tree(tmp_path)
    r = subprocess.run([sys.executable, "-c", _LIMITED, str(limit), "-q", "process", str(src),
                        "-o", str(out), "--resolution", "32"], env=_env(),
                       capture_output=True, text=True)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert "cannot write the layer" in lines[0] or "could not write the layer" in lines[0]
    after = digest_tree(tmp_path)
    # the layers are byte-identical (no orphan data layer, no half layer)
    for name in ("out.usda", "out.data.usdc"):
        assert after[name] == before[name]
    assert not temp_files(tmp_path)
    assert_output_complete(out)


@pytest.mark.subprocess
@pytest.mark.slow
def test_file_size_limit_on_a_first_run_leaves_no_layer(tmp_path):
    src = patch(tmp_path / "in.usda", frames=4)
    out = tmp_path / "out.usda"
    r = subprocess.run([sys.executable, "-c", _LIMITED, "600", "-q", "process", str(src),
                        "-o", str(out)], env=_env(), capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists() and not (tmp_path / "out.data.usdc").exists()
    assert not temp_files(tmp_path) and not lock_path(out).exists()


# ---- signals at random moments ---------------------------------------------------------


def _interrupt(src: Path, out: Path, delay: float, sig: int, *extra) -> subprocess.Popen:
    p = subprocess.Popen(_cmd(src, out, *extra), env=_env(), stderr=subprocess.PIPE,
                         text=True)
    time.sleep(delay)
    if p.poll() is None:
        p.send_signal(sig)
    p.wait(120)
    return p


def _marked_children(parent_pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == parent_pid:
                out.append(int(d.name))
    return out


N_SIGNALS = 12 if LONG else 3


@pytest.mark.parametrize("jobs", [1, 2])
@pytest.mark.subprocess
@pytest.mark.slow
def test_signals_at_random_moments_leave_nothing_partial(tmp_path, anim, jobs):
    rng = random.Random(1100 + jobs)
    for k in range(N_SIGNALS):
        run = tmp_path / f"r{k}"
        run.mkdir()
        out = run / "out.usda"
        sig = rng.choice([signal.SIGINT, signal.SIGTERM])
        delay = rng.uniform(0.25, 4.0)
        p = _interrupt(anim, out, delay, sig, "--jobs", jobs)
        err = p.stderr.read().strip().splitlines()
        if p.returncode == 0:
            assert_output_complete(out)
        elif p.returncode == -sig:
            # only possible before main() installed its handlers (interpreter start-up,
            # tens of ms; a loaded machine makes it longer): nothing may exist yet
            assert not any(run.iterdir()), (delay, sig, err)
        else:
            assert p.returncode == 128 + sig, (delay, sig, err)
            assert err == ["usdskin-wrinkles: interrupted"], (delay, sig, err)
            if out.exists():  # interrupted after the commit (during validation)
                assert_output_complete(out)
            else:  # no orphan data layer
                assert not (run / "out.data.usdc").exists()
        assert not temp_files(run), (delay, sig, temp_files(run))
        assert not lock_path(out).exists()


@pytest.mark.subprocess
@pytest.mark.slow
def test_signal_on_a_rerun_keeps_the_previous_output_complete(tmp_path, anim):
    out = tmp_path / "out.usda"
    first = subprocess.run(_cmd(anim, out), env=_env(), capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    rng = random.Random(11)
    for _ in range(N_SIGNALS):
        p = _interrupt(anim, out, rng.uniform(0.4, 4.0), signal.SIGTERM, "--smooth", "3")
        # interrupted before the commit: the old layers; after it (during validation or
        # the stale-texture sweep) or not at all: the new ones. Either way complete.
        assert p.returncode in (0, 1, 130, 143, -signal.SIGTERM), p.stderr.read()
        assert_output_complete(out)
        assert not temp_files(tmp_path)


# ---- kill -9 and concurrent runs -----------------------------------------------------------


@pytest.mark.subprocess
@pytest.mark.slow
def test_kill_9_leaves_a_stale_lock_that_the_next_run_takes_over(tmp_path, anim):
    out = tmp_path / "out.usda"
    p = subprocess.Popen(_cmd(anim, out), env=_env(), stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not lock_path(out).exists() and p.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    if p.poll() is None:
        p.kill()
    p.wait(60)
    if p.returncode == -signal.SIGKILL:
        assert lock_path(out).exists()  # nobody could remove it
    r = subprocess.run(_cmd(anim, out), env=_env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert not lock_path(out).exists()
    assert_output_complete(out)


@pytest.mark.subprocess
@pytest.mark.slow
def test_concurrent_runs_on_one_output(tmp_path, anim):
    out = tmp_path / "out.usda"
    ps = [subprocess.Popen(_cmd(anim, out), env=_env(), stderr=subprocess.PIPE, text=True)
          for _ in range(2)]
    results = [(p.wait(120), p.stderr.read().strip().splitlines()) for p in ps]
    codes = sorted(rc for rc, _ in results)
    assert codes in ([0, 0], [0, 1]), results
    for rc, err in results:
        if rc == 1:
            assert len(err) == 1 and "another run is writing this OUTPUT" in err[0], err
            assert "pid " in err[0]
    assert_output_complete(out)
    assert not temp_files(tmp_path) and not lock_path(out).exists()


# ---- fsync before rename ----------------------------------------------------------------


def test_files_are_fsynced_before_rename(tmp_path, monkeypatch):
    from usdskin_wrinkles.core import atomic
    from usdskin_wrinkles.pipeline.process import process_stage

    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        return real_fsync(fd)

    def replace(a, b):
        events.append(("replace", os.fspath(a)))
        return real_replace(a, b)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    src = patch(tmp_path / "in.usda", frames=2)
    process_stage(src, tmp_path / "out.usda")
    replaced = [p for e, p in events if e == "replace"]
    assert len(replaced) >= 2 + 2 * 2  # two layers, two textures per frame
    for k, (e, p) in enumerate(events):
        if e == "replace":
            assert ("fsync", p) in events[:k], p  # the temporary file was synced first
    assert atomic.fsync_file is not None
