"""Every CRC an MCAP file carries is checked and its summary is compared with what was read (issue 20).

Damage is made by hand on files the project writes: byte offsets come from an independent
walk of the records (``spans``) and the MCAP specification's record layouts, and CRCs are
recomputed with zlib where a test needs damage that only the summary can reveal (as in a
file from a writer that leaves the data-section CRC at 0, the mcap library's default).  The
mcap library's own stream reader (``validate_crcs=True``) is the second implementation that
confirms the CRCs the project writes.
"""
from __future__ import annotations

import json
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from pipeline.importers import csv_run, write_runs
from pipeline.rawio import read_run
from sim.physics_util import write_contact_log

from conftest import _write_grasp_run, _write_rotate_run
from small_study import demo_study
from mcap_bytes import (ATTACHMENT, CHUNK, CHUNK_INDEX, DATA_END, METADATA, STATISTICS, SUMMARY_OFFSET, footer_offset,
                        offsets, refresh_crcs)

def defects_of(tmp_path: Path, data: bytes, name: str = "sub-A_task-grasp_acq-rhythm_run-1.mcap"):
    path = tmp_path / "damaged" / "sub-A" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    recording = read_run(path)
    assert all(d.file == str(path) for d in recording.defects)
    return recording, [(d.where, d.problem, d.severity == "error") for d in recording.defects]


@pytest.fixture()
def grasp(tmp_path) -> bytes:
    """A project-written grasp run of several zstd chunks (4 KB each), with a /events bell."""
    return _write_grasp_run(tmp_path / "clean", duration_s=0.5).path.read_bytes()


# --------------------------------------------------------------------------- what the project writes


def _crc_check_by_mcap(path: Path) -> DataEnd:
    """Walk every record with the mcap library's stream reader, which raises on a wrong chunk or
    data-section CRC; return the data end record."""
    with open(path, "rb") as stream:
        records = list(StreamReader(stream, validate_crcs=True).records)
    return next(r for r in records if isinstance(r, DataEnd))


def test_files_the_project_writes_carry_crcs_statistics_and_a_chunk_index(tmp_path_factory, tmp_path):
    demo = demo_study(tmp_path_factory, 3)
    csv = tmp_path / "fsr.csv"
    t = np.arange(200) / 50
    csv.write_text("t,a\n" + "".join(f"{ti!r},{math.sin(ti)!r}\n" for ti in t.tolist()))
    (tmp_path / "fsr.json").write_text(json.dumps({
        "topic": "/fsr", "time_column": "t", "channels": {"a": "thumb"}, "units": "V",
        "metadata": {"subject": "P1", "task": "rotate", "condition": "d65", "run": 1, "object_diameter_mm": 65}}))
    [imported] = write_runs(tmp_path / "imported", [csv_run([csv])])
    simulated = write_contact_log(tmp_path / "sim" / "sub-S_task-rotate_acq-sim_run-1.mcap", "S", "sim",
                                  np.abs(np.sin(np.arange(500)[:, None] / 40 + np.arange(4))), 100.0).path
    files = [next(demo.glob("sub-*/*_task-grasp_*.mcap")), next(demo.glob("sub-*/*_task-rotate_*.mcap")),
             imported, simulated]
    for path in files:
        data = path.read_bytes()
        [end] = offsets(data, DATA_END)
        crc = struct.unpack_from("<I", data, end + 9)[0]
        assert crc != 0 and crc == zlib.crc32(data[:end]), path
        assert struct.unpack_from("<I", data, footer_offset(data) + 9 + 16)[0] != 0, path  # summary CRC
        assert _crc_check_by_mcap(path).data_section_crc == crc
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            messages = sum(1 for _ in reader.iter_messages())
        assert summary.statistics.message_count == messages > 0, path
        assert summary.chunk_indexes, path
        assert read_run(path).errors == [], path


# --------------------------------------------------------------------------- damage and what is said


def test_a_flipped_chunk_opcode_is_an_error_naming_the_chunk(tmp_path, grasp):
    last = offsets(grasp, CHUNK)[-1]
    damaged = bytearray(grasp)
    damaged[last] ^= 0x10  # chunk (0x06) becomes an unknown record (0x16), which readers skip
    _, defects = defects_of(tmp_path, bytes(damaged))
    assert (f"byte {last}", "record of unknown opcode 0x16 skipped", False) in defects
    assert any(where.startswith("bytes 0 to ") and "data section's CRC does not match" in problem and fatal
               for where, problem, fatal in defects), defects
    assert any(where == f"byte {last}" and "chunk index lists a chunk here" in problem and fatal
               for where, problem, fatal in defects), defects


def test_a_lost_chunk_without_a_data_section_crc_is_found_by_the_summary(tmp_path, grasp):
    """As in a file from a writer without data-section CRCs: only Statistics and the ChunkIndex tell."""
    first = offsets(grasp, CHUNK)[0]
    probe = tmp_path / "probe.mcap"
    probe.write_bytes(grasp)
    with open(probe, "rb") as stream:  # what the first chunk holds, by the mcap library
        summary = make_reader(stream).get_summary()
    with open(probe, "rb") as stream:
        chunk = next(r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk))
    index = next(i for i in summary.chunk_indexes if i.chunk_start_offset == first)
    lost: dict[int, int] = {}
    for record in breakup_chunk(chunk):
        if isinstance(record, Message):
            lost[record.channel_id] = lost.get(record.channel_id, 0) + 1
    assert lost
    damaged = bytearray(grasp)
    damaged[first] ^= 0x01  # chunk (0x06) becomes 0x07, a message index record, which is skipped
    damaged = refresh_crcs(bytes(damaged), offsets(grasp, DATA_END)[0], data_section=False)
    _, defects = defects_of(tmp_path, damaged)
    errors = [(where, problem) for where, problem, fatal in defects if fatal]
    start, end = index.message_start_time / 1e9, index.message_end_time / 1e9
    assert (f"byte {first}", f"the summary's chunk index lists a chunk here (messages t={start:.6f} s to "
                             f"t={end:.6f} s) but none was read: its messages are lost") in errors
    for channel, count in lost.items():
        expected = summary.statistics.channel_message_counts[channel]
        assert (summary.channels[channel].topic,
                f"{expected - count} messages read but the summary's statistics count {expected}") in errors


def test_a_flipped_byte_in_the_metadata_record_is_an_error(tmp_path, grasp):
    [metadata] = offsets(grasp, METADATA)
    at = grasp.index(b"300", metadata)
    damaged = grasp[:at] + b"200" + grasp[at + 3:]  # object_mass_g "300" read as "200"
    recording, defects = defects_of(tmp_path, damaged)
    assert recording.metadata["object_mass_g"] == "200"
    [(where, problem, fatal)] = [d for d in defects if "data section's CRC" in d[1]]
    assert fatal and where == f"bytes 0 to {offsets(grasp, DATA_END)[0]}"


def test_a_damaged_metadata_name_disagrees_with_the_metadata_index(tmp_path, grasp):
    [metadata] = offsets(grasp, METADATA)
    at = grasp.index(b"recording", metadata)
    damaged = refresh_crcs(grasp[:at] + b"recordinf" + grasp[at + 9:], offsets(grasp, DATA_END)[0],
                           data_section=False)
    _, defects = defects_of(tmp_path, damaged)
    assert (f"byte {metadata}", "metadata record named 'recordinf' but the summary's metadata index says 'recording'",
            True) in defects


def _statistics_body(data: bytes) -> int:
    [statistics] = offsets(data, STATISTICS)
    return statistics + 9


def test_statistics_that_disagree_with_the_data_are_errors_per_channel_and_time(tmp_path, grasp):
    body = _statistics_body(grasp)
    damaged = bytearray(grasp)
    # channel message counts: (u16 channel id, u64 count) pairs after the fixed fields and a u32 length
    channel, count = struct.unpack_from("<HQ", damaged, body + 42 + 4)
    struct.pack_into("<Q", damaged, body + 42 + 4 + 2, count + 1)
    end_time = struct.unpack_from("<Q", damaged, body + 34)[0]
    struct.pack_into("<Q", damaged, body + 34, end_time + 5_000_000_000)  # message_end_time
    _, defects = defects_of(tmp_path, refresh_crcs(bytes(damaged), offsets(grasp, DATA_END)[0]))
    with open(tmp_path / "damaged" / "sub-A" / "sub-A_task-grasp_acq-rhythm_run-1.mcap", "rb") as stream:
        topic = make_reader(stream).get_summary().channels[channel].topic
    assert (topic, f"{count} messages read but the summary's statistics count {count + 1}", True) in defects
    start = struct.unpack_from("<Q", grasp, body + 26)[0] / 1e9
    assert ("messages", f"messages span t={start:.6f} s to t={end_time / 1e9:.6f} s but the summary's statistics "
                        f"say t={start:.6f} s to t={end_time / 1e9 + 5:.6f} s", True) in defects


def test_a_chunk_index_pointing_elsewhere_is_an_error(tmp_path, grasp):
    index = offsets(grasp, CHUNK_INDEX)[0] + 9
    damaged = bytearray(grasp)
    chunk = struct.unpack_from("<Q", damaged, index + 16)[0]  # chunk_start_offset
    struct.pack_into("<Q", damaged, index + 16, chunk + 1)
    _, defects = defects_of(tmp_path, refresh_crcs(bytes(damaged), offsets(grasp, DATA_END)[0]))
    errors = [(where, problem) for where, problem, fatal in defects if fatal]
    assert (f"byte {chunk}", "chunk is not in the summary's chunk index") in errors
    assert any(where == f"byte {chunk + 1}" and "lists a chunk here" in problem for where, problem in errors)


@pytest.mark.parametrize("field", ["summary", "summary CRC", "data end CRC", "chunk CRC"])
def test_every_crc_field_is_checked(tmp_path, grasp, field):
    damaged = bytearray(grasp)
    footer = footer_offset(grasp)
    [end] = offsets(grasp, DATA_END)
    first_chunk = offsets(grasp, CHUNK)[0]
    at, expected = {
        "summary": (_statistics_body(grasp) + 10, (f"byte {end + 13}", "the summary's CRC does not match")),
        "summary CRC": (footer + 9 + 16, (f"byte {end + 13}", "the summary's CRC does not match")),
        "data end CRC": (end + 9, (f"bytes 0 to {end}", "the data section's CRC does not match")),
        "chunk CRC": (first_chunk + 9 + 24, (f"byte {first_chunk}", "CRC of its records does not match")),
    }[field]
    damaged[at] ^= 0x04
    if field == "chunk CRC":  # the chunk's own check, not the data section's
        damaged = bytearray(refresh_crcs(bytes(damaged), offsets(grasp, DATA_END)[0], data_section=False))
    _, defects = defects_of(tmp_path, bytes(damaged))
    assert any(where == expected[0] and expected[1] in problem and fatal for where, problem, fatal in defects), defects


def test_a_damaged_attachment_is_an_error(tmp_path):
    path = _write_rotate_run(tmp_path / "clean").path
    from pipeline.rawio import RunWriter

    with RunWriter(path) as writer:  # the same run, with an attachment (a lab's protocol sheet, say)
        writer.metadata({"subject": "A", "task": "rotate", "condition": "d65", "run": "1", "object_diameter_mm": "65"})
        writer.samples("/fsr", 0, 50.0, ("thumb",), ("V",), np.ones((100, 1)))
        writer._writer.add_attachment(create_time=0, log_time=0, name="protocol.txt", media_type="text/plain",
                                      data=b"grip, lift, hold")
    data = path.read_bytes()
    [attachment] = offsets(data, ATTACHMENT)
    at = data.index(b"lift", attachment)
    damaged = refresh_crcs(data[:at] + b"LIFT" + data[at + 4:], offsets(data, DATA_END)[0], data_section=False)
    _, defects = defects_of(tmp_path, damaged, path.name)
    errors = [(where, problem) for where, problem, fatal in defects if fatal]
    assert errors == [(f"byte {attachment}", "attachment 'protocol.txt': its CRC does not match: it is corrupt")]


def test_an_unknown_record_is_a_note_with_its_offset(tmp_path):
    """A private record (opcode 0x80, which the spec reserves for them) before the data end: the
    offsets the summary and footer hold are moved past it and the CRCs recomputed, so the file is valid."""
    data = _write_rotate_run(tmp_path / "clean", chunked=False).path.read_bytes()
    [end] = offsets(data, DATA_END)
    private = struct.pack("<BQ", 0x80, 5) + b"hello"
    shift = len(private)
    moved = bytearray(data[:end] + private + data[end:])
    footer = footer_offset(moved)
    for field in (9, 17):  # the footer's summary start and summary offset start
        struct.pack_into("<Q", moved, footer + field, struct.unpack_from("<Q", moved, footer + field)[0] + shift)
    for offset in offsets(moved, SUMMARY_OFFSET):  # opcode u8, group start u64, group length u64
        struct.pack_into("<Q", moved, offset + 10, struct.unpack_from("<Q", moved, offset + 10)[0] + shift)
    moved = refresh_crcs(bytes(moved), end + shift)
    recording, defects = defects_of(tmp_path, moved, "sub-A_task-rotate_acq-d65_run-1.mcap")
    assert defects == [(f"byte {end}", "record of unknown opcode 0x80 skipped", False)]
    assert recording.signals["/fsr"].n_samples == 100
