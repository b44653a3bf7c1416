"""One writer per output folder: a second ``fingergait run`` (or ``stage``) on the same folder
is refused at once, naming the folder and the process that holds it, instead of interleaving
its outputs with the first one's.

The lock is ``flock`` on ``<folder>/.fingergait.lock``, which holds the holder's pid.  The
kernel releases a flock when its process dies, so a run killed with SIGKILL leaves a file
but no lock: the next run takes it over and says so.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import sys
import time
from pathlib import Path
from typing import Iterator

from .atomic import OutputError, cannot_write
from .errors import Defect

LOCK_NAME = ".fingergait.lock"


def _holder(path: Path) -> str:
    """The pid written in the lock file, read a few times (the holder writes it just after locking)."""
    for _ in range(20):
        with contextlib.suppress(OSError):
            text = path.read_text(encoding="ascii", errors="replace").strip()
            if text:
                return text
        time.sleep(0.01)
    return "unknown"


def _refused(path: Path, exc: OSError) -> OutputError:
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        return cannot_write(path.parent, exc)
    return OutputError(Defect(str(path.parent), "", f"output folder cannot be written ({exc.strerror or exc}): "
                                                    "nothing in it was changed"))


def _open_locked(path: Path) -> tuple[int, str]:
    """The lock file's descriptor, locked by this process, and the pid it held before ('' if none)."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise _refused(path, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(Defect(str(path.parent), "", f"another fingergait process (pid {_holder(path)}) is "
                                                          "writing this output folder: wait for it to end, or "
                                                          "choose another --out")) from None
        # The holder before us removes the file as it lets go; if it did so after we opened it,
        # we hold a lock on a file no one else will open: start again on the new one.
        with contextlib.suppress(FileNotFoundError):
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                return fd, os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        os.close(fd)


@contextlib.contextmanager
def hold(folder: str | Path, stream=None) -> Iterator[None]:
    """Hold ``folder`` (made if missing) for this process while the block runs; an
    ``OutputError`` if another live process holds it or the folder cannot be written."""
    folder = Path(folder)
    path = folder / LOCK_NAME
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _refused(path, exc) from None
    fd, previous = _open_locked(path)
    try:
        if previous:
            print(f"fingergait: {path}: lock of process {previous} left by a run that was killed; taken over",
                  file=stream or sys.stderr, flush=True)
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            raise _refused(path, exc) from None
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)
