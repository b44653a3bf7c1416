"""read_run on real MCAP files: both encodings, every compression, gaps, nulls, corrupt lengths.

References: the arrays handed to the writer (JSON blocks, float64 round-trips
exactly through ``repr``), and the mcap library's own reader with
mcap-ros2-support's CDR decoder for WrenchStamped (an implementation
independent of ours).
"""
from __future__ import annotations

import gc
import json
import struct
import tracemalloc
import weakref

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from pipeline.layout import run_path, scan_study
from pipeline.rawio import MIN_RATE_HZ, WRENCH, RunWriter, _WRENCH_MSGDEF, read_run
from pipeline.validate import iter_recordings

from conftest import FSR_CHANNELS, T0_NS, grasp_metadata, rotate_metadata

COMPRESSIONS = [("zstd", True), ("lz4", True), ("none", True), ("zstd", False)]


def findings(recording, severity="error"):
    return [str(d) for d in recording.defects if d.severity == severity]


@pytest.mark.parametrize("compression,chunked", COMPRESSIONS, ids=["zstd", "lz4", "none", "unchunked"])
def test_sample_blocks_read_back_exactly(tmp_path, write_grasp_run, compression, chunked):
    written = write_grasp_run(tmp_path, compression=compression, chunked=chunked, emg_delay_ns=3_000_000)
    recording = read_run(written.path)
    assert findings(recording) == [] and recording.defects == []
    assert (recording.subject, recording.task, recording.condition, recording.run) == ("A", "grasp", "rhythm", 1)
    assert recording.metadata == written.metadata
    for topic, (t0, rate, channels, units, data) in written.topics.items():
        signal = recording.signals[topic]
        assert signal.rate_hz == rate and signal.channels == channels and signal.units == units
        assert np.array_equal(signal.data, data)  # bit-exact: JSON carries repr(float)
        assert signal.start_s == (t0 - T0_NS) / 1e9  # t = 0 at the first /force sample
        assert signal.gaps == ()
    assert recording.signals["/emg"].time[0] == pytest.approx(0.003)
    assert [(e.t_s, e.kind, e.label) for e in recording.events] == [(0.25, "bell", "lift")]


@pytest.mark.parametrize("compression,chunked", COMPRESSIONS, ids=["zstd", "lz4", "none", "unchunked"])
def test_wrench_stamped_with_jitter_reads_back_exactly(tmp_path, write_grasp_run, compression, chunked):
    written = write_grasp_run(tmp_path, force_encoding="ros2", compression=compression, chunked=chunked)
    recording = read_run(written.path)
    assert recording.defects == []
    force = recording.signals["/force"]
    assert np.array_equal(force.data, written.topics["/force"][4])
    # Jitter of ±0.2 periods, uniform, over 500 samples: the least-squares rate is within 0.1 %.
    assert force.rate_hz == pytest.approx(500.0, rel=1e-3)
    stamps_s = (written.wrench_stamps_ns - T0_NS) / 1e9
    assert np.abs(force.time - stamps_s).max() < 0.25 / 500.0
    # Independent reference: the mcap library's reader with mcap-ros2-support's decoder.
    with open(written.path, "rb") as stream:
        reference = [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                      m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
                     for _, _, _, m in make_reader(stream, decoder_factories=[DecoderFactory()])
                     .iter_decoded_messages(topics=["/force"])]
    assert np.array_equal(force.data, np.array(reference))


def test_wrench_from_the_mcap_ros2_writer_with_frame_ids_of_several_lengths(tmp_path):
    """A driver's file written by mcap_ros2's own writer; frame_id lengths change the CDR offsets."""
    path = run_path(tmp_path, "A", "grasp", "free", 2)
    path.parent.mkdir(parents=True)
    rng = np.random.default_rng(3)
    rows = rng.normal(size=(40, 6))
    frames = ["", "a", "ft", "sensor_7", "a_much_longer_frame_name"]
    with open(path, "wb") as stream:
        writer = Ros2Writer(stream)
        schema = writer.register_msgdef(WRENCH, _WRENCH_MSGDEF)
        writer.add_metadata("recording", grasp_metadata("A", "free", 2))
        for i, row in enumerate(rows):
            stamp = T0_NS + i * 2_000_000
            writer.write_message("/force", schema, {
                "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": frames[i % 5]},
                "wrench": {"force": dict(zip("xyz", row[:3])), "torque": dict(zip("xyz", row[3:]))}},
                log_time=stamp, publish_time=stamp)
        writer.finish()
    recording = read_run(path)
    assert np.array_equal(recording.signals["/force"].data, rows)
    assert recording.signals["/force"].rate_hz == pytest.approx(500.0, rel=1e-9)
    # only /emg is missing: the force topic decoded completely
    assert findings(recording) == [f"{path}: /emg: missing required topic /emg for task 'grasp' (expected /force and /emg)"]


def test_json_null_is_nan_and_counted(tmp_path):
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    data = np.arange(40, dtype=float).reshape(10, 4)
    data[2, 1] = np.nan
    data[7, 0] = np.inf  # the writer writes every non-finite value as null
    data[7, 3] = -np.inf
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        writer.samples("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, data, block_s=0.1)
    recording = read_run(path)
    fsr = recording.signals["/fsr"].data
    assert np.isnan(fsr[2, 1]) and np.isnan(fsr[7, 0]) and np.isnan(fsr[7, 3])
    finite = np.isfinite(data)
    assert np.array_equal(fsr[finite], data[finite])
    assert findings(recording, "warning") == [f"{path}: /fsr t=0.040000 s: 3 non-finite sample values (null, NaN or inf), "
                                "the first here: expected finite numbers"]


def test_gap_is_filled_with_nan_and_located(tmp_path):
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    data = np.ones((30, 4))
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        writer.sample_block("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, data[:10])
        # 5 samples (0.1 s) dropped: the next block starts at sample 15
        writer.sample_block("/fsr", T0_NS + 300_000_000, 50.0, FSR_CHANNELS, ("V",) * 4, data[10:30])
    recording = read_run(path)
    fsr = recording.signals["/fsr"]
    assert fsr.n_samples == 35
    assert np.isnan(fsr.data[10:15]).all() and not np.isnan(fsr.data[:10]).any() and not np.isnan(fsr.data[15:]).any()
    assert fsr.gaps == ((0.2, 0.1),)
    # gaps are reported as gaps, not also as non-finite samples
    assert findings(recording) == []
    assert findings(recording, "warning") == [f"{path}: /fsr t=0.200000 s: gap of 5 samples (0.1000 s) before the block "
                                              "at t=0.300000 s: expected blocks to follow each other within half a sample period"]


def test_block_half_a_period_off_the_grid_is_no_gap(tmp_path):
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        writer.sample_block("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, np.ones((10, 4)))
        # 0.4 of a 20 ms period late: within the contract's tolerance
        writer.sample_block("/fsr", T0_NS + 200_000_000 + 8_000_000, 50.0, FSR_CHANNELS, ("V",) * 4, np.ones((10, 4)))
    recording = read_run(path)
    assert recording.defects == [] and recording.signals["/fsr"].n_samples == 20


def test_recordings_are_held_one_at_a_time(tmp_path, make_study):
    study = scan_study(make_study(tmp_path, subjects=("A", "B", "C"), tasks=("rotate",)))
    recordings = iter_recordings(study)
    first = next(recordings)
    first_data = weakref.ref(first.signals["/fsr"].data)
    del first
    second = next(recordings)
    gc.collect()
    assert first_data() is None, "iter_recordings kept the previous run alive"
    assert second.subject == "B"


def test_reading_a_run_allocates_about_its_decoded_size(tmp_path, write_grasp_run):
    written = write_grasp_run(tmp_path, duration_s=20.0, emg_rate_hz=2000.0)
    decoded_bytes = sum(data.nbytes for *_, data in written.topics.values())
    file_bytes = written.path.stat().st_size
    tracemalloc.start()
    recording = read_run(written.path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert recording.defects == []
    # the file's bytes, one decompressed chunk, the blocks and the grid: a small multiple, not a copy per message
    assert peak < 3 * decoded_bytes + 2 * file_bytes + (8 << 20), (peak, decoded_bytes, file_bytes)


def _patched(data: bytes, offset: int, fmt: str, value: int) -> bytes:
    return data[:offset] + struct.pack(fmt, value) + data[offset + struct.calcsize(fmt):]


def _first_record(data: bytes, opcode: int) -> int:
    pos = 8
    while data[pos] != opcode:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return pos


@pytest.mark.parametrize("corruption,expected", [
    ("record length", "chunk record declares 4611686018427387904 bytes but only"),
    ("uncompressed size", "declares 1099511627776 uncompressed bytes; at most 268435456 expected"),
    ("records length", "corrupt chunk record (a field of 1152921504606846976 bytes runs past the end of the record)"),
    ("schema name length", "corrupt schema record (a field of 2147483648 bytes runs past the end of the record)"),
])
def test_corrupt_length_fields_allocate_nothing_large(tmp_path, write_rotate_run, corruption, expected):
    """A bit flip in a length field must give a defect, not a multi-GB allocation or a MemoryError."""
    path = write_rotate_run(tmp_path, compression="none").path
    data = path.read_bytes()
    chunk = _first_record(data, 0x06)
    if corruption == "record length":
        data = _patched(data, chunk + 1, "<Q", 1 << 62)
    elif corruption == "uncompressed size":
        data = _patched(data, chunk + 9 + 16, "<Q", 1 << 40)
    elif corruption == "records length":
        compression_length = struct.unpack_from("<I", data, chunk + 9 + 28)[0]
        data = _patched(data, chunk + 9 + 32 + compression_length, "<Q", 1 << 60)
    else:
        data = _patched(data, _first_record(data, 0x03) + 9 + 2, "<I", 1 << 31)
    path.write_bytes(data)
    tracemalloc.start()
    recording = read_run(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 32 << 20
    messages = [str(d) for d in recording.defects]
    assert any(expected in m and m.startswith(str(path)) for m in messages), messages


def test_json_block_defects_name_topic_time_and_expectation(tmp_path):
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    good = {"t0": T0_NS, "rate_hz": 50.0, "channels": list(FSR_CHANNELS), "units": ["V"] * 4,
            "data": [[0.1, 0.2]] * 4}
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        writer.raw_message("/fsr", json.dumps(good).encode(), T0_NS)
        writer.raw_message("/fsr", json.dumps({**good, "t0": T0_NS + 40_000_000, "data": [[0.1, True]] * 4}).encode(),
                           T0_NS + 40_000_000)
        writer.raw_message("/fsr", b'{"t0": 1.5}', T0_NS + 80_000_000)
    recording = read_run(path)
    assert [str(d) for d in recording.defects] == [
        f"{path}: /fsr t=0.040000 s: samples must be numbers or null",
        f"{path}: /fsr: 2 messages refused in all (the first is listed above)"]
    assert recording.signals["/fsr"].n_samples == 2


@pytest.mark.parametrize("rate, refused", [(1e-300, True), (MIN_RATE_HZ * 0.999, True), (MIN_RATE_HZ, False),
                                           (1e7, False), (1e7 * 1.001, True)])
def test_a_rate_outside_the_nanosecond_grid_is_refused_in_one_line(tmp_path, rate, refused):
    # The fuzz case of 2026-12-25: two blocks at one t0 and 1e-300 Hz put the overlap's time at
    # infinity, an internal error; a period beyond 2**63 ns cannot place a second sample.
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    block = {"t0": T0_NS, "rate_hz": rate, "channels": list(FSR_CHANNELS), "units": ["V"] * 4, "data": [[0.5, 0.25]] * 4}
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        for index in range(2):
            writer.raw_message("/fsr", json.dumps(block).encode(), T0_NS + index * 40_000_000)
    problems = [d.problem for d in read_run(path).defects]
    assert not any("internal error" in p for p in problems)
    assert any(p.startswith(f"rate_hz is {rate!r}: expected a number of Hz from 1.1e-10") for p in problems) == refused
    if not refused:  # the second block overlaps the first: reported, with its time
        assert any("block overlaps the previous one by 2 samples" in p for p in problems)


def test_one_corrupt_wrench_payload_is_counted_and_the_rest_decoded(tmp_path):
    path = run_path(tmp_path, "A", "grasp", "free", 1)
    path.parent.mkdir(parents=True)
    encode = serialize_dynamic(WRENCH, _WRENCH_MSGDEF)[WRENCH]
    rows = np.random.default_rng(5).normal(size=(20, 6))
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        channel = writer.register_channel("/force", "cdr", writer.register_schema(WRENCH, "ros2msg", _WRENCH_MSGDEF.encode()))
        writer.add_metadata("recording", grasp_metadata("A", "free", 1))
        writer.add_message(channel, log_time=T0_NS, publish_time=T0_NS, data=b"\x00\x01\x00\x00garbage")
        for i, row in enumerate(rows, start=1):
            stamp = T0_NS + i * 2_000_000
            payload = encode({"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "ft"},
                              "wrench": {"force": dict(zip("xyz", row[:3])), "torque": dict(zip("xyz", row[3:]))}})
            writer.add_message(channel, log_time=stamp, publish_time=stamp, data=payload)
        writer.finish()
    recording = read_run(path)
    assert np.array_equal(recording.signals["/force"].data, rows)
    assert findings(recording)[0] == (f"{path}: /force: 1 WrenchStamped payloads do not decode as CDR {WRENCH} "
                                   "(expected the layout of the topic's other messages, with nanosec < 1e9)")
