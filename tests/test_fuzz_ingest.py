"""Fuzzing ingest and validation: mutated MCAP files, hostile JSON blocks, broken study folders.

Every input must give a Recording (or a Study) whose problems are Defects, one
printable line each, naming the file: never an exception, never the reader's
"internal error" fallback, never a hang (each case runs under an alarm), and
never a large allocation (the address space is capped while fuzzing, so a
multi-GB request fails loudly as an internal error instead of passing unseen).

The default run feeds 2000+ inputs in well under a minute; ``-m slow`` runs ten times more.
"""
from __future__ import annotations

import contextlib
import json
import random
import resource
import signal
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.errors import Defect
from pipeline.layout import run_path
from pipeline.rawio import RunWriter, read_run
from pipeline.validate import validate_study

from conftest import FSR_CHANNELS, T0_NS, _write_grasp_run, _write_rotate_run, _write_study_files, rotate_metadata

SECONDS_PER_CASE = 10
ADDRESS_SPACE_HEADROOM = 1 << 30  # a fuzz case may map at most 1 GiB more than the process already has


@contextlib.contextmanager
def bounded(seconds: float = SECONDS_PER_CASE):
    """Fail a case that takes longer than ``seconds`` (a hang) instead of blocking the test run."""
    def expire(signum, frame):
        raise TimeoutError(f"case took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module", autouse=True)
def capped_address_space():
    """Cap virtual memory near the current size, so a corrupt length that asks for gigabytes fails."""
    with open("/proc/self/status") as status:
        vm_kb = next(int(line.split()[1]) for line in status if line.startswith("VmSize:"))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (vm_kb * 1024 + ADDRESS_SPACE_HEADROOM, hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def check_recording(path: Path):
    with bounded():
        recording = read_run(path)
    for defect in recording.defects:
        assert isinstance(defect, Defect)
        assert defect.file == str(path)
        line = str(defect)
        assert line.isprintable() and "\n" not in line, line
        assert "internal error" not in line, line
    return recording


# --------------------------------------------------------------------------- mutated MCAP files


def _base_files(root: Path) -> list[bytes]:
    """Small valid runs covering both encodings, every compression, chunked and not, events and metadata."""
    files = [
        _write_grasp_run(root / "a", duration_s=0.2, compression="none", chunked=False).path,
        _write_grasp_run(root / "b", duration_s=0.2, force_encoding="ros2", chunked=False).path,
        _write_grasp_run(root / "c", duration_s=0.2, force_encoding="ros2", compression="lz4").path,
        _write_grasp_run(root / "d", duration_s=0.2, compression="zstd").path,
        _write_rotate_run(root / "e", duration_s=1.0, compression="none").path,
        _write_rotate_run(root / "f", duration_s=1.0, chunked=False).path,
    ]
    return [path.read_bytes() for path in files]


def _record_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each top-level record, walked independently of the reader under test."""
    spans, pos = [], 8
    while pos + 9 <= len(data):
        length = struct.unpack_from("<Q", data, pos + 1)[0]
        end = pos + 9 + length
        if end > len(data):
            break
        spans.append((pos, end))
        pos = end
    return spans


def mutate(data: bytes, rng: random.Random) -> bytes:
    spans = _record_spans(data)
    kind = rng.choice(["truncate", "flip", "overwrite", "insert"]
                      + (["swap", "drop", "duplicate", "length"] if len(spans) >= 2 else []))
    if not data:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 16)))
    if kind == "truncate":
        return data[:rng.randrange(len(data))]
    if kind == "flip":
        mutable = bytearray(data)
        for _ in range(rng.randint(1, 8)):
            at = rng.randrange(len(mutable))
            mutable[at] ^= 1 << rng.randrange(8)
        return bytes(mutable)
    if kind == "overwrite":
        at = rng.randrange(len(data))
        return data[:at] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 16))) + data[at + 16:]
    if kind == "insert":
        at = rng.randrange(len(data))
        return data[:at] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 64))) + data[at:]
    (a0, a1), (b0, b1) = sorted(rng.sample(spans, 2))
    if kind == "swap":  # reorder two records
        return data[:a0] + data[b0:b1] + data[a1:b0] + data[a0:a1] + data[b1:]
    if kind == "drop":
        return data[:a0] + data[a1:]
    if kind == "duplicate":
        return data[:b1] + data[a0:a1] + data[b1:]
    # a record's length field set to something implausible
    length = rng.choice([0, 1, a1 - a0 - 10, a1 - a0 + 1, 1 << 31, 1 << 40, (1 << 64) - 1, rng.getrandbits(64)])
    return data[:a0 + 1] + struct.pack("<Q", max(0, length)) + data[a0 + 9:]


def check_study(root: Path) -> list[dict]:
    """validate_study on ``root``: only well-formed defects; returns the index of readable runs."""
    with bounded():
        _, defects, index = validate_study(root)
    for defect in defects:
        line = str(defect)
        assert isinstance(defect, Defect) and line.isprintable() and "internal error" not in line, line
    return index


def run_mutations(tmp_path: Path, cases: int, seed: int) -> None:
    """``cases`` mutated files through read_run; every tenth also through validate_study."""
    rng = random.Random(seed)
    bases = _base_files(tmp_path / "bases")
    study = tmp_path / "study"
    path = run_path(study, "A", "grasp", "rhythm", 1)  # the name matches the grasp bases' metadata
    path.parent.mkdir(parents=True)
    _write_study_files(study, ["A"])
    outcomes = {"clean": 0, "defective": 0}
    for case in range(cases):
        data = rng.choice(bases)
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            data = mutate(data, rng)
        path.write_bytes(data)
        try:
            recording = check_recording(path)
            if case % 10 == 0:
                check_study(study)
        except BaseException as exc:
            raise AssertionError(f"case {case} (seed {seed}): {type(exc).__name__}: {exc}") from exc
        outcomes["defective" if recording.errors else "clean"] += 1
    # the mutations must really reach the reader's checks
    assert outcomes["defective"] > cases * 0.8, outcomes


def test_mutated_mcap_files_give_only_defects(tmp_path):
    run_mutations(tmp_path, cases=1500, seed=20240611)


@pytest.mark.slow
def test_mutated_mcap_files_give_only_defects_long(tmp_path):
    run_mutations(tmp_path, cases=20000, seed=7)


# --------------------------------------------------------------------------- hostile JSON sample blocks

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=5), children, max_size=4),
    max_leaves=30,
)
rates = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**66), 2**66),
                  st.sampled_from([0, -50.0, 1e-300, 1e7, 1e12, 1e308]), json_values)
sample_columns = st.lists(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.none(),
                                             st.integers(-(2**65), 2**65), st.booleans(), st.text(max_size=3)),
                                   max_size=6), max_size=6)


@st.composite
def sample_blocks(draw):
    """A SampleBlock with any field replaced, dropped, or of the wrong type or length."""
    block = {"t0": T0_NS, "rate_hz": 50.0, "channels": list(FSR_CHANNELS), "units": ["V"] * 4,
             "data": [[0.5, 0.25]] * 4}
    for key in draw(st.sets(st.sampled_from(sorted(block)))):
        block[key] = draw({
            "t0": st.one_of(st.integers(-(2**64), 2**80), json_values),
            "rate_hz": rates,
            "channels": st.one_of(st.lists(st.text(max_size=4), max_size=6), json_values),
            "units": st.one_of(st.lists(st.text(max_size=3), max_size=6), json_values),
            "data": st.one_of(sample_columns, json_values),
        }[key])
    for key in draw(st.sets(st.sampled_from(sorted(block)), max_size=2)):
        del block[key]
    return block


def _payload(block, style: str) -> bytes:
    if style == "deep":
        return b'{"t0": 1, "data": ' + b"[" * 5000 + b"]" * 5000 + b"}"
    text = json.dumps(block, allow_nan=True)  # NaN/Infinity tokens are not JSON: they must be refused
    if style == "cut":
        text = text[:len(text) // 2]
    return text.encode()


def check_sample_blocks(tmp_path: Path, blocks: list[dict], style: str) -> None:
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    with RunWriter(path, compression="none") as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        for index, block in enumerate(blocks):
            writer.raw_message("/fsr", _payload(block, style), T0_NS + index * 40_000_000)
    recording = check_recording(path)
    fsr = recording.signals.get("/fsr")
    if fsr is not None:
        assert fsr.data.dtype == np.float64 and fsr.data.ndim == 2
        assert fsr.data.shape[1] == len(fsr.channels) and fsr.rate_hz > 0


_BLOCK_CASES = dict(blocks=st.lists(sample_blocks(), min_size=1, max_size=3),
                    style=st.sampled_from(["plain", "plain", "plain", "cut", "deep"]))
_FUZZ_SETTINGS = dict(derandomize=True, deadline=None, database=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@settings(max_examples=500, **_FUZZ_SETTINGS)
@given(**_BLOCK_CASES)
def test_hostile_sample_blocks_give_only_defects(tmp_path, blocks, style):
    check_sample_blocks(tmp_path, blocks, style)


@pytest.mark.slow
@settings(max_examples=5000, **_FUZZ_SETTINGS)
@given(**_BLOCK_CASES)
def test_hostile_sample_blocks_give_only_defects_long(tmp_path, blocks, style):
    check_sample_blocks(tmp_path, blocks, style)


# --------------------------------------------------------------------------- broken study folders

hostile_text = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=40)
hostile_labels = st.one_of(hostile_text.filter(lambda s: "/" not in s and s not in ("", ".", "..") and "\x00" not in s),
                           st.sampled_from(["..", "A.B", "<b>", "A%2F", "A B", "\u00c5", "٣", "A\nB"]))


@settings(max_examples=150, **_FUZZ_SETTINGS)
@given(participants=hostile_text,
       description=st.one_of(hostile_text, st.binary(max_size=40),
                             st.sampled_from(["[" * 100_000, '{"Name": ' + "1" * 5000 + "}", '{"Name": null}'])),
       folder=hostile_labels, condition=hostile_labels, run=hostile_labels)
def test_broken_study_folders_give_only_defects(tmp_path_factory, participants, description, folder, condition, run):
    root = tmp_path_factory.mktemp("study")
    (root / "participants.tsv").write_text("participant_id\n" + participants, encoding="utf-8")
    (root / "dataset_description.json").write_bytes(
        description if isinstance(description, bytes) else description.encode())
    with contextlib.suppress(OSError):  # some names are not valid on this file system: nothing to test then
        run_file = root / f"sub-{folder}" / f"sub-{folder}_task-rotate_acq-{condition}_run-{run}.mcap"
        _write_rotate_run(root / "tmp", duration_s=0.2).path.rename(run_file.parent.mkdir() or run_file)
    index = check_study(root)
    # whatever the labels, no run outside the study folder is ever read
    assert all(Path(row["file"]).parts[0].startswith("sub-") and ".." not in Path(row["file"]).parts for row in index)
