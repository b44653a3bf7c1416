"""`fingergait run` against what can go wrong with its output folder (issue 20): a second run on
the same folder, a run killed with SIGKILL, a full disk, a read-only folder, a file where the
folder should be.  Each failure is one line naming the path, leaves no temporary file, and the
outputs of the previous complete run stay byte for byte as they were.

The full disk is a real 12 MB tmpfs and the read-only folder a real read-only bind mount (the
tests run as root, whom permissions do not stop); where mounting is not allowed they are
skipped, and an ENOSPC injected at fsync (where NFS and delayed-allocation file systems report
a full disk) always runs.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from small_study import TINY_PARAMS, tiny_run
from test_kill import _check_complete, _tables

LOCK = ".fingergait.lock"
# Settings that change the grasp tables and the report: a failed run with them must leave no trace.
CHANGED = {**TINY_PARAMS, "grasp": {"precontact_window_s": 0.3}, "report": {"title": "changed"}}


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    """The shared tiny study's folder (small_study.tiny_run: raw/, tiny.yaml and out/, the outputs
    of one complete run; read only, the tests copy out/) and the changed settings."""
    shared = tiny_run(tmp_path_factory)
    changed = tmp_path_factory.mktemp("changed") / "changed.yaml"
    changed.write_text(yaml.safe_dump(CHANGED))
    return shared / "raw", shared, changed


def _command(raw: Path, params: Path, out: Path) -> list[str]:
    # One job: the stages run in a fixed order, so the disk fills after the grasp stage's rewrite.
    return [sys.executable, "-m", "fingergait.cli", "run", str(raw), "--out", str(out), "--params", str(params),
            "--jobs", "1"]


def _files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def _copy_previous(previous, dest: Path) -> Path:
    _, root, _ = previous
    shutil.copytree(root / "out", dest)
    return dest


def _one_line_failure(result: subprocess.CompletedProcess, *pieces: str) -> str:
    """The run's last stderr line, after checking it is a one-line failure saying ``pieces``."""
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    line = result.stderr.splitlines()[-1]
    assert line.startswith("fingergait: ") and all(piece in line for piece in pieces), line
    return line


def _no_leftovers(out: Path) -> None:
    assert [p for p in out.rglob(".*tmp")] == []
    assert not (out / LOCK).exists() and not (out / ".fingergait-previous").exists()


@contextlib.contextmanager
def _mounted(*commands: list[str], target: Path):
    """Run the mount ``commands``; skip the test (with mount's reason) where mounting is not allowed."""
    for command in commands:
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode:
            subprocess.run(["umount", str(target)], capture_output=True)
            pytest.skip(f"cannot mount here ({' '.join(command)}: {done.stderr.strip()}); "
                        "the injected ENOSPC test runs instead")
    try:
        yield target
    finally:
        subprocess.run(["umount", str(target)], check=True)


# --------------------------------------------------------------------------- a second run, a killed run


def _wait_for_lock(out: Path, pid: int, process: subprocess.Popen) -> None:
    for _ in range(600):
        with contextlib.suppress(OSError):
            if (out / LOCK).read_text().strip() == str(pid):
                return
        assert process.poll() is None, "the run ended before it took the lock"
        time.sleep(0.05)
    raise AssertionError(f"run {pid} never took the lock")


def test_a_second_run_on_one_folder_is_refused_and_a_killed_runs_lock_does_not_block(previous, tmp_path):
    raw, root, _ = previous
    shared, other = _copy_previous(previous, tmp_path / "shared"), _copy_previous(previous, tmp_path / "other")
    # A run killed with SIGKILL (it and its workers) while it holds the folder: its lock file stays.
    killed = subprocess.Popen(_command(raw, root / "tiny.yaml", shared), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    _wait_for_lock(shared, killed.pid, killed)
    os.killpg(killed.pid, signal.SIGKILL)
    killed.wait()
    assert (shared / LOCK).read_text().strip() == str(killed.pid)
    # The next run takes the stale lock over; while it holds it, a writer of another folder (a stage,
    # which takes the same lock) goes ahead, and a third run on the same folder is refused at once.
    first = subprocess.Popen(_command(raw, root / "tiny.yaml", shared), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_lock(shared, first.pid, first)
        beside = subprocess.run([sys.executable, "-m", "fingergait.cli", "stage", "validate", "--raw", str(raw),
                                 "--out", str(other), "--params", str(root / "tiny.yaml")],
                                capture_output=True, text=True)
        assert beside.returncode == 0, beside.stderr[-2000:]
        second = subprocess.run(_command(raw, root / "tiny.yaml", shared), capture_output=True, text=True)
        assert first.poll() is None, "the first run ended before the others were tried: nothing was shown"
        line = _one_line_failure(second)
        assert line == (f"fingergait: {shared}: another fingergait process (pid {first.pid}) is writing this "
                        "output folder: wait for it to end, or choose another --out")
        _, first_err = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, first_err[-2000:]
    assert f"{shared / LOCK}: lock of process {killed.pid} left by a run that was killed; taken over" in first_err
    for out in (shared, other):
        _check_complete(out)
        _no_leftovers(out)
    assert _tables(shared) == _tables(other) == _tables(root / "out")


# --------------------------------------------------------------------------- the file system refuses


def test_an_output_path_that_is_a_file_is_one_line(previous, tmp_path):
    raw, root, _ = previous
    blocking = tmp_path / "results"
    blocking.write_text("not a folder")
    for out in (blocking, blocking / "run1"):
        result = subprocess.run(_command(raw, root / "tiny.yaml", out), capture_output=True, text=True)
        purpose = "for the outputs" if out == blocking else f"on the way to {out}"
        assert _one_line_failure(result) == (f"fingergait: {blocking}: is a file: expected a folder (or nothing) "
                                             f"here {purpose}")
    assert blocking.read_text() == "not a folder"


def test_a_read_only_output_folder_is_one_line_and_changes_nothing(previous, tmp_path):
    raw, root, changed = previous
    out = _copy_previous(previous, tmp_path / "ro")
    before = _files(out)
    with _mounted(["mount", "--bind", str(out), str(out)], ["mount", "-o", "remount,bind,ro", str(out)], target=out):
        result = subprocess.run(_command(raw, changed, out), capture_output=True, text=True)
    assert _one_line_failure(result) == (f"fingergait: {out}: output folder cannot be written (Read-only file "
                                         "system): nothing in it was changed")
    assert _files(out) == before


def _fill(folder: Path, leave_bytes: int) -> None:
    """Fill ``folder``'s file system to within ``leave_bytes``."""
    free = shutil.disk_usage(folder).free
    with open(folder / "filler", "wb") as filler:
        filler.write(b"\0" * max(0, free - leave_bytes))


def test_a_full_disk_mid_run_is_one_line_and_the_previous_outputs_stay(previous, tmp_path):
    """The disk fills in the middle of the run (after the grasp stage rewrote its tables with the
    changed window): the previous complete run's files come back, byte for byte."""
    raw, root, changed = previous
    disk = tmp_path / "disk"
    disk.mkdir()
    with _mounted(["mount", "-t", "tmpfs", "-o", "size=12m", "tmpfs", str(disk)], target=disk):
        out = _copy_previous(previous, disk / "out")
        before = _files(out)
        _fill(disk, 256 << 10)
        result = subprocess.run(_command(raw, changed, out), capture_output=True, text=True)
        assert "fingergait: stage grasp done" in result.stderr  # its outputs were replaced, then put back
        line = _one_line_failure(result, "cannot be written (No space left on device)")
        assert line.startswith(f"fingergait: {out}/")
        assert _files(out) == before
        _no_leftovers(out)


_ENOSPC_AT_FSYNC = """
import errno, os, sys
real_fsync, calls = os.fsync, [0]
def fsync(fd):
    calls[0] += 1
    if calls[0] > int(sys.argv[1]):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return real_fsync(fd)
os.fsync = fsync
from fingergait.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_an_enospc_mid_run_is_one_line_and_the_previous_outputs_stay(previous, tmp_path):
    """The same with the ENOSPC injected at the 30th output's fsync (always runs: no mount needed)."""
    raw, root, changed = previous
    out = _copy_previous(previous, tmp_path / "out")
    before = _files(out)
    command = [sys.executable, "-c", _ENOSPC_AT_FSYNC, "30"] + _command(raw, changed, out)[3:]
    result = subprocess.run(command, capture_output=True, text=True)
    assert "fingergait: stage grasp done" in result.stderr
    line = _one_line_failure(result, "cannot be written (No space left on device)")
    assert line.startswith(f"fingergait: {out}/")
    assert _files(out) == before
    _no_leftovers(out)
