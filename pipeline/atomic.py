"""Atomic output: every derived file appears complete or not at all.

A run killed at any moment must leave no half-written file, so each writer
writes to a temporary name in the target's folder (same file system, so the
rename is atomic) and renames it into place once flushed to disk.  A write the file
system refuses (a full disk, a read-only folder, a file where a folder should be) is an
``OutputError``: one line naming the path, the temporary removed, the previous file kept.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import IO, Iterator, Sequence

from .errors import Defect, InputError


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back.
    mask = os.umask(0)
    os.umask(mask)
    return mask


# mkstemp creates files readable by the owner only; outputs get the usual mode instead.
_FILE_MODE = 0o666 & ~_umask()


class OutputError(InputError):
    """An output the file system would not take; printed by the CLI as one line, like bad input."""

    def __reduce__(self):  # rebuilt from its defects when a worker process hands it back
        return OutputError, (self.defects,)


# Errors of the file system holding the outputs rather than of the program writing them.
_REFUSED_WRITES = frozenset((errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG,
                             errno.EIO, errno.ENOTDIR, errno.EEXIST, errno.EISDIR))


def cannot_write(path: Path, exc: OSError) -> OutputError:
    """The one-line error for ``path``, which the file system refused with ``exc``."""
    path = Path(path)
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        # a file stands where a folder on the way to ``path`` must be: name it
        blocking = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
        if blocking is not None:
            purpose = "for the outputs" if blocking == path else f"on the way to {path}"
            return OutputError(Defect(str(blocking), "", f"is a file: expected a folder (or nothing) here {purpose}"))
    return OutputError(Defect(str(path), "", f"cannot be written ({exc.strerror or exc}); "
                                             "any earlier version of it is left as it was"))


# The temporaries this process is writing. A command stopped at once (Ctrl-C or SIGTERM, see
# fingergait.cli) runs no except clause, so it removes these on its way out.
_WRITING: set[str] = set()


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary file beside ``path`` for a writer that opens the file itself: flushed to disk
    and renamed to ``path`` when the block ends, removed if it raises."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise cannot_write(path, exc) from None
    _WRITING.add(tmp)
    try:
        os.fchmod(fd, _FILE_MODE)
        os.close(fd)
        yield Path(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in _REFUSED_WRITES:
            raise cannot_write(path, exc) from None
        raise
    finally:
        _WRITING.discard(tmp)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs) -> Iterator[IO]:
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as handle:
        yield handle


def remove_own_temporaries() -> None:
    """Delete the temporaries this process is still writing (for a process about to end at once)."""
    for tmp in list(_WRITING):
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporary files a killed run left behind under ``folder`` (``.<name>.*tmp``)."""
    folder = Path(folder)
    stale = sorted(p for p in folder.rglob(".*tmp") if p.is_file()) if folder.is_dir() else []
    for path in stale:
        try:
            path.unlink()
        except OSError as exc:
            raise cannot_write(path, exc) from None
    return stale


# Under the output folder while a run replaces its outputs: hard links to the previous ones.
PREVIOUS = ".fingergait-previous"


@contextlib.contextmanager
def previous_outputs_kept(out: str | Path, folders: Sequence[str], stream=None) -> Iterator[None]:
    """While the block rewrites the files under ``out/<folder>``, keep hard links to the
    previous ones in ``out/.fingergait-previous``; if the block raises (a full disk, a failed
    stage), put the previous files back and remove those it added, so a run that fails half-way
    leaves the outputs of the last complete run as they were.  After a run killed on its way,
    the next call puts them back first (and says so on ``stream``)."""
    out = Path(out)
    keep, building = out / PREVIOUS, out / (PREVIOUS + ".tmp")
    try:
        if keep.is_dir():
            _put_back(out, keep, folders)
            print(f"fingergait: {out}: a run stopped before it completed; its outputs were replaced by the "
                  "previous complete run's", file=stream or sys.stderr, flush=True)
        shutil.rmtree(building, ignore_errors=True)  # killed while linking: nothing was rewritten yet
        for path in _files(out, folders):
            link = building / path.relative_to(out)
            link.parent.mkdir(parents=True, exist_ok=True)
            os.link(path, link, follow_symlinks=False)
        building.mkdir(exist_ok=True)
        os.replace(building, keep)
    except OSError as exc:
        raise cannot_write(Path(exc.filename or keep), exc) from None
    try:
        yield
    except BaseException:
        with contextlib.suppress(OSError):
            _put_back(out, keep, folders)
        raise
    shutil.rmtree(keep, ignore_errors=True)


def _files(out: Path, folders: Sequence[str]) -> list[Path]:
    return sorted(p for folder in folders if (out / folder).is_dir()
                  for p in (out / folder).rglob("*") if p.is_symlink() or p.is_file())


def _put_back(out: Path, keep: Path, folders: Sequence[str]) -> None:
    """Make the files under ``out/<folder>`` those kept in ``keep``; ``keep`` goes last, so a
    put-back that is itself killed is finished by the next one."""
    for path in _files(out, folders):
        if not os.path.lexists(keep / path.relative_to(out)):
            path.unlink()  # written by the run that did not complete
    for link in _files(keep, folders):
        target = out / link.relative_to(keep)
        if os.path.lexists(target) and os.lstat(target).st_ino == os.lstat(link).st_ino:
            continue  # not rewritten
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_name(f".{target.name}.previous.tmp")  # removed as stale if killed here
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        os.link(link, temporary, follow_symlinks=False)
        os.replace(temporary, target)
    shutil.rmtree(keep)


def write_text(path: str | Path, text: str) -> None:
    with atomic_open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(text)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def write_json(path: str | Path, obj) -> None:
    # sort_keys and a fixed float repr keep reruns byte-identical.
    write_text(path, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


def write_csv(path: str | Path, frame) -> None:
    """Write a pandas DataFrame with a fixed float format so reruns are byte-identical."""
    write_text(path, frame.to_csv(index=False, lineterminator="\n", float_format="%.10g"))


def write_folder(folder: str | Path, files: dict[str, bytes], pattern: str = "*.png") -> None:
    """Make ``folder``'s files matching ``pattern`` exactly ``files`` (name -> bytes): each written
    atomically, then the others removed — figures of subjects or pages an earlier run drew and
    this one did not would otherwise stay beside the new ones, and the report would show them."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)  # even empty: a declared DVC output folder must exist
    for name, data in files.items():
        write_bytes(folder / name, data)
    for stale in sorted(folder.glob(pattern)) if folder.is_dir() else ():
        if stale.name not in files:
            try:
                stale.unlink()
            except OSError as exc:
                raise cannot_write(stale, exc) from None
