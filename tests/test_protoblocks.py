"""Protobuf sample blocks against the reference implementation, ``mcap-protobuf-support``
(Foxglove's decoder and writer, which build messages with the protobuf runtime from the
file's FileDescriptorSet), and the schema against the .proto text in docs/raw-data.md.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.writer import Writer as ProtobufWriter

from pipeline.layout import run_path
from pipeline.protoblocks import FILE_DESCRIPTOR_SET, MESSAGE_NAME, BlockError, decode_block, encode_block
from pipeline.rawio import RunWriter, read_run

from conftest import EMG_CHANNELS, FSR_CHANNELS, T0_NS, grasp_metadata, rotate_metadata

SPEC = Path(__file__).resolve().parents[1] / "docs" / "raw-data.md"
_PROTO_TYPES = {"fixed64": descriptor_pb2.FieldDescriptorProto.TYPE_FIXED64,
                "double": descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                "string": descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
                "float": descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT}


def sample_block_class():
    """The message class the protobuf runtime builds from our FileDescriptorSet."""
    pool = descriptor_pool.DescriptorPool()
    for proto in descriptor_pb2.FileDescriptorSet.FromString(FILE_DESCRIPTOR_SET).file:
        pool.Add(proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(MESSAGE_NAME))


def test_schema_is_the_contracts_proto_text():
    text = SPEC.read_text(encoding="utf-8")
    proto = re.search(r"```proto\n(.*?)```", text, re.S).group(1)
    declared = {name: (label.strip() == "repeated", _PROTO_TYPES[kind], int(number)) for label, kind, name, number in
                re.findall(r"^\s*(repeated )?(\w+) (\w+) = (\d+);", proto, re.M)}
    (message,) = descriptor_pb2.FileDescriptorSet.FromString(FILE_DESCRIPTOR_SET).file[0].message_type
    ours = {f.name: (f.label == f.LABEL_REPEATED, f.type, f.number) for f in message.field}
    assert re.search(r"package (\w+);", proto).group(1) + "." + message.name == MESSAGE_NAME
    assert ours == declared and len(declared) == 5


def _reference_decoded(path: Path) -> dict[str, list]:
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded: dict[str, list] = {}
        for _, channel, message, block in reader.iter_decoded_messages(topics=["/force", "/emg"], log_time_order=True):
            decoded.setdefault(channel.topic, []).append((message.log_time, block))
    return decoded


def test_our_files_decode_in_mcap_protobuf_support_to_the_same_values(tmp_path):
    rng = np.random.default_rng(3)
    emg = rng.normal(0, 0.2, size=(2000, 2))
    emg[17, 1] = np.nan  # a missing sample stays NaN in protobuf
    force = rng.normal(0, 5, size=(1000, 6))
    path = run_path(tmp_path, "A", "grasp", "rhythm", 1)
    with RunWriter(path, encoding="protobuf") as writer:
        writer.metadata(grasp_metadata("A", "rhythm", 1))
        writer.samples("/force", T0_NS, 1000.0, ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"), ("N",) * 3 + ("N*m",) * 3, force)
        writer.samples("/emg", T0_NS, 2000.0, EMG_CHANNELS, ("mV", "mV"), emg)
        writer.event(T0_NS + 5, "bell", "lift")
    reference = _reference_decoded(path)
    for topic, values, rate in (("/force", force, 1000.0), ("/emg", emg, 2000.0)):
        blocks = reference[topic]
        assert [b.t0 for _, b in blocks] == [t for t, _ in blocks]
        assert {b.rate_hz for _, b in blocks} == {rate}
        stacked = np.concatenate([np.array(b.data, dtype=np.float32).reshape(len(b.channels), -1).T
                                  for _, b in blocks])
        np.testing.assert_array_equal(stacked, values.astype(np.float32))
    recording = read_run(path)
    assert [d.problem for d in recording.defects] == [
        "1 non-finite sample values (null, NaN or inf), the first here: expected finite numbers"]
    for topic, values in (("/force", force), ("/emg", emg)):
        np.testing.assert_array_equal(recording.signals[topic].data, values.astype(np.float32).astype(float))
    assert recording.signals["/emg"].data.dtype == np.float64
    assert [e.kind for e in recording.events] == ["bell"]


def test_files_mcap_protobuf_support_writes_read_here(tmp_path):
    block_class = sample_block_class()
    rng = np.random.default_rng(4)
    fsr = rng.uniform(0, 3, size=(300, 4)).astype(np.float32)
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    path.parent.mkdir(parents=True)
    with open(path, "wb") as stream, ProtobufWriter(stream) as writer:
        writer.add_metadata("recording", rotate_metadata("A", "d65", 1))
        for start in range(0, 300, 50):
            t0 = T0_NS + start * 20_000_000
            block = block_class(t0=t0, rate_hz=50.0, channels=FSR_CHANNELS, units=["V"] * 4,
                                data=fsr[start:start + 50].T.ravel().tolist())
            writer.write_message("/fsr", block, log_time=t0, publish_time=t0)
    recording = read_run(path)
    assert recording.errors == []
    signal = recording.signals["/fsr"]
    assert signal.rate_hz == 50.0 and signal.channels == FSR_CHANNELS and signal.units == ("V",) * 4
    np.testing.assert_array_equal(signal.data, fsr.astype(float))


def test_runtime_serialization_decodes_like_ours():
    block_class = sample_block_class()
    data = np.arange(12, dtype=np.float32).reshape(4, 3)  # 4 samples of 3 channels
    ours = encode_block(7, 250.0, ["a", "b", "c"], ["V", "V", "mV"], data)
    parsed = block_class.FromString(ours)
    assert (parsed.t0, parsed.rate_hz, list(parsed.channels)) == (7, 250.0, ["a", "b", "c"])
    assert list(parsed.data) == data.T.ravel().tolist()
    # the runtime's own bytes (field order and packing are its choice) decode here the same way
    t0, rate, channels, units, array = decode_block(memoryview(parsed.SerializeToString()))
    assert (t0, rate, channels, units) == (7, 250.0, ["a", "b", "c"], ["V", "V", "mV"])
    np.testing.assert_array_equal(array, data)


def test_unpacked_floats_are_accepted_as_protobuf_parsers_must():
    # field 5 as three separate fixed32 values (wire type 5), which a proto2-era writer may emit
    payload = encode_block(0, 10.0, ["x"], ["V"], np.zeros((0, 1)))
    payload += b"".join(b"\x2d" + np.float32(v).tobytes() for v in (1.5, -2.0, 3.25))
    _, _, _, _, array = decode_block(memoryview(payload))
    np.testing.assert_array_equal(array[:, 0], [1.5, -2.0, 3.25])


@pytest.mark.parametrize("payload, problem", [
    (encode_block(0, 10.0, ["a", "b"], ["V", "V"], np.zeros((3, 2)))[:-5], "declares"),
    (encode_block(0, 10.0, ["a", "b"], ["V", "V"], np.zeros((3, 2))).replace(b"\x2a\x18", b"\x2a\x14"), "whole number"),
    (b"\x0a\x01", "wire type 2, expected 1"),
    (b"\x1a\x02\xff\xfe", "not UTF-8"),
    (b"\x33", "groups"),
])
def test_malformed_payloads_are_named(payload, problem):
    with pytest.raises(BlockError, match=problem):
        decode_block(memoryview(payload))


def test_bad_blocks_and_mixed_encodings_become_defects(tmp_path):
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    fsr = np.ones((100, 4))
    with RunWriter(path, encoding="protobuf") as protobuf, RunWriter(tmp_path / "json.mcap") as json_writer:
        protobuf.metadata(rotate_metadata("A", "d65", 1))
        protobuf.samples("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, fsr)
        bad_rate = encode_block(T0_NS + 2_000_000_000, 0.0, FSR_CHANNELS, ("V",) * 4, fsr[:5])
        protobuf._writer.add_message(protobuf._channels["/fsr"], log_time=T0_NS + 2_000_000_000,
                                     publish_time=0, data=bad_rate)
        protobuf.samples("/unknown", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, fsr)
        # the same topic again in JSON on a second channel
        protobuf._channels.pop("/fsr")
        protobuf.encoding = "json"
        protobuf.samples("/fsr", T0_NS + 2_100_000_000, 50.0, FSR_CHANNELS, ("V",) * 4, fsr[:5])
    problems = [d.problem for d in read_run(path).defects]
    assert any("rate_hz is 0.0" in p for p in problems)
    assert any("sample blocks in json after protobuf: expected one encoding per topic" in p for p in problems)
    assert read_run(path).signals["/fsr"].n_samples == 100


def test_demo_rotate_runs_in_protobuf_hold_the_json_values_as_float32(tmp_path):
    from pipeline import demo_rotate

    truth_json = demo_rotate.write(tmp_path / "json", seed=0)
    truth_protobuf = demo_rotate.write(tmp_path / "protobuf", seed=0, encoding="protobuf")
    assert truth_json == truth_protobuf
    runs = sorted((tmp_path / "json").rglob("*.mcap"))
    assert len(runs) == len(truth_json["subjects"])
    for path in runs:
        as_json, as_protobuf = read_run(path), read_run(tmp_path / "protobuf" / path.relative_to(tmp_path / "json"))
        assert as_protobuf.defects == [] and as_json.defects == []
        expected = as_json.signals["/fsr"].data.astype(np.float32).astype(float)
        np.testing.assert_array_equal(as_protobuf.signals["/fsr"].data, expected)


def test_simulated_contact_logs_in_protobuf(tmp_path):
    from sim.fingertip import Params
    from sim.physics_util import write_contact_log

    touch = np.abs(np.random.default_rng(6).normal(0, 1, (120, 4)))
    run_file = write_contact_log(tmp_path / "fsr.mcap", "S1", "sim", touch, 100.0, encoding="protobuf")
    recording = read_run(run_file.path, run_file)
    assert recording.errors == []
    np.testing.assert_array_equal(recording.signals["/fsr"].data, touch.astype(np.float32).astype(float))
    assert Params(log_encoding="protobuf").log_encoding == "protobuf"
    with pytest.raises(ValueError, match="log_encoding must be one of 'json', 'protobuf'"):
        Params(log_encoding="xml")
