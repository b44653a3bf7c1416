"""Fuzzing ingest and validation: mutated MCAP files, hostile JSON blocks, broken study folders.

Every input must give a Recording (or a Study) whose problems are Defects, one
printable line each, naming the file: never an exception, never the reader's
"internal error" fallback, never a hang (each case runs under an alarm), and
never a large allocation (the address space is capped while fuzzing, so a
multi-GB request fails loudly as an internal error instead of passing unseen).

The project writes every CRC (chunk, data section, summary), so any change to a file's bytes
must come out as an error; mutations aimed at the summary, the footer and the metadata record
(opcode bytes, CRC fields, counts) then also run with the CRCs recomputed, so that the
comparison of the summary with the data is what has to find them.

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
from mcap_bytes import (CHUNK, DATA_END, FOOTER_SIZE, MESSAGE, METADATA, STATISTICS, footer_offset, record_spans,
                        refresh_crcs)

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


def mutate(data: bytes, rng: random.Random) -> bytes:
    spans = record_spans(data)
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


# Statistics fields the reader compares with the data: (offset in the record's body, size).
# The schema and channel counts (at 8 and 10) are not compared (writers count unused channels).
_COMPARED_STATISTICS = [(0, 8), (14, 4), (18, 4), (22, 4), (26, 8), (34, 8)]


def mutate_aimed(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """One mutation aimed at an opcode byte, the summary, the data end and footer records, the
    metadata record or a Statistics count, with the CRCs recomputed half of the time (never for
    the records holding them); and whether the reader must call the result an error."""
    spans = record_spans(data)
    [end] = [start for start, _ in spans if data[start] == DATA_END]
    footer = footer_offset(data)
    kind = rng.choice(["opcode", "summary", "footer", "metadata", "count"])
    mutable = bytearray(data)
    if kind == "opcode":  # one bit of any record's opcode
        start, _ = rng.choice(spans)
        opcode = mutable[start]
        mutable[start] ^= 1 << rng.randrange(8)
        found_by_summary = opcode in (CHUNK, MESSAGE, METADATA)  # their loss shows in Statistics and the indexes
    elif kind == "count":  # a compared Statistics field set to another value
        [statistics] = [start + 9 for start, _ in spans if data[start] == STATISTICS]
        counts = struct.unpack_from("<I", data, statistics + 42)[0] // 10  # (u16 channel, u64 count) pairs
        at, size = rng.choice(_COMPARED_STATISTICS + [(46 + 10 * i + 2, 8) for i in range(counts)])
        at += statistics
        old = int.from_bytes(mutable[at:at + size], "little")
        new = rng.choice([old + 1, old - 1 if old else 1, rng.getrandbits(size * 8)])
        mutable[at:at + size] = (new if new != old else old ^ 1).to_bytes(size, "little")
        found_by_summary = True
    else:  # one bit of the summary, the data end or footer record, or the metadata record
        lo, hi = {"summary": (end + 13, footer),
                  "footer": rng.choice([(end, end + 13), (footer, footer + FOOTER_SIZE)]),
                  "metadata": next((s, e) for s, e in spans if data[s] == METADATA)}[kind]
        mutable[rng.randrange(lo, hi)] ^= 1 << rng.randrange(8)
        if kind == "footer":
            return bytes(mutable), True
        found_by_summary = False  # a changed value or name can still be valid
    if rng.random() < 0.5:
        return bytes(mutable), True  # every byte is under a CRC, or frames the records that are
    return refresh_crcs(bytes(mutable), end), found_by_summary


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
        base = data = rng.choice(bases)
        if case % 3 == 0:
            data, must_fail = mutate_aimed(data, rng)
        else:
            for _ in range(rng.choice([1, 1, 1, 2, 3])):
                data = mutate(data, rng)
            must_fail = True
        path.write_bytes(data)
        try:
            recording = check_recording(path)
            if case % 10 == 0:
                check_study(study)
            # a changed byte is an error (with the CRCs standing, or where only the summary can tell)
            assert recording.fatal_defects or data == base or not must_fail, recording.defects
        except BaseException as exc:
            raise AssertionError(f"case {case} (seed {seed}): {type(exc).__name__}: {exc}") from exc
        outcomes["defective" if recording.fatal_defects else "clean"] += 1
    assert outcomes["defective"] > cases * 0.9, outcomes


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
