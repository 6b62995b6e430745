"""Issue 24, cause 7: ``--jobs`` workers whose run was killed outright (``kill -9``)
stop and print nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from stages import patch


def _descendants(pid: int, depth: int = 99) -> set[int]:
    parent_of = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            parent_of[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, frontier = set(), {pid}
    for _ in range(depth):
        frontier = {p for p, pp in parent_of.items() if pp in frontier} - out
        if not frontier:
            break
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.subprocess
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_workers_of_a_killed_run_stop_and_stay_silent(tmp_path):
    src = patch(tmp_path / "in.usda", frames=60, res=256)
    err = tmp_path / "stderr.txt"
    with open(err, "wb") as f:
        run = subprocess.Popen([sys.executable, "-m", "usdskin_wrinkles", "process",
                                str(src), "-o", str(tmp_path / "out.usda"), "--jobs", "2"],
                               stdout=subprocess.DEVNULL, stderr=f)
    workers: set[int] = set()
    deadline = time.monotonic() + 120  # a bound, not a timing assertion
    while time.monotonic() < deadline and run.poll() is None:
        # the forkserver (a child of the run) and its workers (grandchildren)
        workers = _descendants(run.pid) - _descendants(run.pid, depth=1)
        if len(workers) >= 2:
            break
        time.sleep(0.2)
    if run.poll() is not None or len(workers) < 2:
        run.kill()
        pytest.skip("the run ended before its workers could be observed")
    time.sleep(1.0)  # the workers are baking
    size = err.stat().st_size
    os.kill(run.pid, signal.SIGKILL)
    run.wait()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "orphaned workers still running"
    time.sleep(0.5)
    assert err.read_bytes()[size:] == b"", err.read_text()[size:]
