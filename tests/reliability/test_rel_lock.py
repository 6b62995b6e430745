"""Issue 11, item 2: a lock on OUTPUT.

A second run on the same OUTPUT is refused with one line naming the holder; a stale
lock (its pid dead on this host: ``kill -9``) is taken over; another host's lock is
never taken over. The lock file is removed when the run ends, also on failure.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest
from stages import patch

from usdskin_wrinkles.cli import main
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline._lock import OutputLock, lock_path, pid_alive


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _write_lock(out, pid, host=None, start=None):
    lock_path(out).write_text(json.dumps({"pid": pid, "host": host or socket.gethostname(),
                                          "start": start or time.time(), "argv": []}))


@pytest.mark.subprocess
def test_lock_is_exclusive_and_names_the_holder(tmp_path):
    out = tmp_path / "out.usda"
    with OutputLock(out):
        assert lock_path(out).is_file()
        sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
        try:
            # a live holder that is another process
            lock_path(out).unlink()
            _write_lock(out, sleeper.pid)
            with pytest.raises(WrinkleError, match=f"pid {sleeper.pid} on "
                               f"{socket.gethostname()}"):
                OutputLock(out).acquire()
        finally:
            sleeper.kill()
            sleeper.wait()
    assert pid_alive(os.getpid()) and not pid_alive(_dead_pid())


@pytest.mark.subprocess
def test_stale_lock_of_a_dead_pid_is_taken_over(tmp_path):
    out = tmp_path / "out.usda"
    _write_lock(out, _dead_pid())
    lock = OutputLock(out)
    lock.acquire()
    assert json.loads(lock_path(out).read_text())["pid"] == os.getpid()
    lock.release()
    assert not lock_path(out).exists()
    assert not list(tmp_path.iterdir())  # no temporary or aside file left


@pytest.mark.subprocess
def test_another_hosts_lock_is_never_taken_over(tmp_path):
    out = tmp_path / "out.usda"
    _write_lock(out, _dead_pid(), host="some-other-host.invalid")
    with pytest.raises(WrinkleError, match="some-other-host.invalid"):
        OutputLock(out).acquire()


def _run_against_a_live_lock(out, argv: list[str]) -> tuple[int, int]:
    """Run the CLI while OUTPUT's lock names a live process on this host: ``(exit status,
    that process's pid)``."""
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        _write_lock(out, sleeper.pid)
        return main(argv), sleeper.pid
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.subprocess
def test_process_refuses_a_locked_output_with_one_line(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    out = tmp_path / "out.usda"
    rc, pid = _run_against_a_live_lock(out, ["-q", "process", str(src), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert "another run is writing this OUTPUT" in err[0] and f"pid {pid}" in err[0]
    assert not out.exists()


@pytest.mark.subprocess
def test_process_takes_over_a_stale_lock_and_removes_its_own(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    out = tmp_path / "out.usda"
    _write_lock(out, _dead_pid())
    assert main(["-q", "process", str(src), "-o", str(out)]) == 0
    assert out.is_file() and not lock_path(out).exists()


def test_failed_run_releases_the_lock(tmp_path, capsys):
    src = patch(tmp_path / "in.usda")
    out = tmp_path / "out.usda"
    assert main(["-q", "process", str(src), "-o", str(out), "--frames", "5:6"]) == 1
    assert not lock_path(out).exists()


@pytest.mark.subprocess
def test_simulate_refuses_a_locked_output(tmp_path, capsys):
    from fixtures_stages import muscle_patch_stage

    src, _ = muscle_patch_stage(tmp_path / "in.usda", frames=2)
    out = tmp_path / "o.usdc"
    rc, _ = _run_against_a_live_lock(out, ["-q", "simulate", str(src), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "another run is writing this OUTPUT" in err[0]
