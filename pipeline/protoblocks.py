"""Protobuf sample blocks (raw data contract, "Sample blocks (protobuf)"): encode and decode.

The wire format is written and parsed here by hand rather than through generated classes:
the packed ``data`` field is one length-delimited run of little-endian float32, which
``np.frombuffer`` turns into an array without a per-value step (the protobuf runtime would
build a Python list of floats first).  ``FILE_DESCRIPTOR_SET`` is the schema MCAP carries,
built from the contract's .proto text with protobuf's own descriptor classes; the tests check
both directions against ``mcap-protobuf-support``.
"""
from __future__ import annotations

import struct
from typing import Sequence

import numpy as np

MESSAGE_NAME = "fingergait.SampleBlock"
PROTO_FILE = "fingergait/sample_block.proto"
_FIXED64 = struct.Struct("<Q")
_DOUBLE = struct.Struct("<d")
# (field number, wire type) -> tag byte, as the contract's message declares them
_T0, _RATE, _CHANNELS, _UNITS, _DATA = b"\x09", b"\x11", b"\x1a", b"\x22", b"\x2a"
_FLOAT32 = np.dtype("<f4")


def _file_descriptor_set() -> bytes:
    from google.protobuf import descriptor_pb2

    field = descriptor_pb2.FieldDescriptorProto
    proto = descriptor_pb2.FileDescriptorProto(name=PROTO_FILE, package="fingergait", syntax="proto3")
    message = proto.message_type.add(name="SampleBlock")
    for name, number, kind, label in (("t0", 1, field.TYPE_FIXED64, field.LABEL_OPTIONAL),
                                      ("rate_hz", 2, field.TYPE_DOUBLE, field.LABEL_OPTIONAL),
                                      ("channels", 3, field.TYPE_STRING, field.LABEL_REPEATED),
                                      ("units", 4, field.TYPE_STRING, field.LABEL_REPEATED),
                                      ("data", 5, field.TYPE_FLOAT, field.LABEL_REPEATED)):
        message.field.add(name=name, number=number, type=kind, label=label, json_name=name)
    return descriptor_pb2.FileDescriptorSet(file=[proto]).SerializeToString()


FILE_DESCRIPTOR_SET = _file_descriptor_set()


def _varint(value: int) -> bytes:
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _string(tag: bytes, text: str) -> bytes:
    raw = text.encode("utf-8")
    return tag + _varint(len(raw)) + raw


def encode_block(t0_ns: int, rate_hz: float, channels: Sequence[str], units: Sequence[str], data: np.ndarray) -> bytes:
    """One SampleBlock; ``data`` has shape (samples, channels) and is stored channel-major as float32."""
    packed = np.ascontiguousarray(np.asarray(data).T, dtype=_FLOAT32).tobytes()
    parts = [_T0, _FIXED64.pack(int(t0_ns)), _RATE, _DOUBLE.pack(float(rate_hz))]
    parts += [_string(_CHANNELS, c) for c in channels]
    parts += [_string(_UNITS, u) for u in units]
    if packed:  # proto3 writes nothing for an empty repeated field
        parts += [_DATA, _varint(len(packed)), packed]
    return b"".join(parts)


class BlockError(ValueError):
    """A payload that is not a SampleBlock on the wire; the message says where and why."""


def _read_varint(payload, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= len(payload):
            raise BlockError(f"byte {pos}: the message ends inside a varint")
        byte = payload[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7
        if shift >= 64:
            raise BlockError(f"byte {pos}: a varint longer than 10 bytes")


_EXPECTED_WIRE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 2}


Block = tuple[int, float, list[str], list[str], np.ndarray]


def decode_block(payload: memoryview) -> Block:
    """(t0, rate_hz, channels, units, data as (samples, channels) float32) of one message.

    Raises BlockError when the bytes are not a SampleBlock (wrong wire types, truncated
    fields, invalid UTF-8, a data length that is no multiple of the channels).  ``data``
    is a view into ``payload`` when the floats arrive in one packed field, as writers emit them.
    """
    return _parse(payload)[0]


def _parse(payload: memoryview) -> tuple[Block, int | None]:
    """The block, and where its packed data field's tag starts when the message is in the
    canonical layout (t0 first, then the other fields, then one packed data field), else None."""
    end = len(payload)
    data_tag = None
    canonical = end >= 9 and payload[0] == 0x09
    pos, t0, rate = 0, 0, 0.0
    channels: list[str] = []
    units: list[str] = []
    pieces: list[np.ndarray] = []
    while pos < end:
        tag_at = pos
        key, pos = _read_varint(payload, pos)
        number, wire = key >> 3, key & 7
        if number == 5:
            canonical = canonical and data_tag is None and wire == 2
            data_tag = tag_at if data_tag is None else data_tag
        elif number == 1 and tag_at or data_tag is not None:
            canonical = False
        expected = _EXPECTED_WIRE.get(number)
        if number == 5 and wire == 5:  # an unpacked float: parsers must accept it
            expected = 5
        if expected is not None and wire != expected:
            raise BlockError(f"byte {pos}: field {number} has wire type {wire}, expected {expected}")
        if wire == 0:
            _, pos = _read_varint(payload, pos)
        elif wire in (1, 5):
            size = 8 if wire == 1 else 4
            if pos + size > end:
                raise BlockError(f"byte {pos}: field {number} runs past the end of the message")
            if number == 1:
                t0 = _FIXED64.unpack_from(payload, pos)[0]
            elif number == 2:
                rate = _DOUBLE.unpack_from(payload, pos)[0]
            elif number == 5:
                pieces.append(np.frombuffer(payload, _FLOAT32, 1, pos))
            pos += size
        elif wire == 2:
            length, pos = _read_varint(payload, pos)
            if length > end - pos:
                raise BlockError(f"byte {pos}: field {number} declares {length} bytes, {end - pos} follow")
            if number in (3, 4):
                try:
                    (channels if number == 3 else units).append(str(payload[pos:pos + length], "utf-8"))
                except UnicodeDecodeError:
                    raise BlockError(f"byte {pos}: field {number} is not UTF-8 text") from None
            elif number == 5:
                if length % 4:
                    raise BlockError(f"byte {pos}: packed data of {length} bytes is not whole float32 values")
                pieces.append(np.frombuffer(payload, _FLOAT32, length // 4, pos))
            pos += length
        else:
            raise BlockError(f"byte {pos}: wire type {wire} (groups or unknown) is not in a SampleBlock")
    values = pieces[0] if len(pieces) == 1 else np.concatenate(pieces) if pieces else np.zeros(0, _FLOAT32)
    if not channels:
        raise BlockError("no channels: expected one channel name per column of data")
    if values.size % len(channels):
        raise BlockError(f"{values.size} data values for {len(channels)} channels: expected a whole number "
                         "of samples per channel")
    block = (t0, rate, channels, units, values.reshape(len(channels), -1).T)
    return block, data_tag if canonical and data_tag is not None else None


class TopicDecoder:
    """Collects one topic's payloads as the container is read; ``decode`` then turns them into blocks.

    A topic's blocks repeat their rate, channels and units byte for byte, and all but the last
    have one length.  Payloads of one length whose header bytes equal the first canonical block's
    are decoded together with numpy, t0 and data read as columns of one byte matrix; the rest
    one by one through the full parse (about 50 us a block in Python, against well under 1 us).
    """

    def __init__(self):
        self.payloads: list[memoryview] = []
        self.log_times: list[int] = []

    def add(self, payload: memoryview, log_time: int) -> None:
        self.payloads.append(payload)
        self.log_times.append(log_time)

    def decode(self) -> list[Block | BlockError]:
        """Every payload's block, or why it is not one, in arrival order."""
        payloads = self.payloads
        results: list[Block | BlockError | None] = [None] * len(payloads)
        for first, payload in enumerate(payloads):
            try:
                block, data_tag = _parse(payload)
            except BlockError as exc:
                results[first] = exc
                continue
            results[first] = block
            if data_tag is not None:
                self._decode_alike(bytes(payload[9:data_tag + 1]), block, results)
                break
        for i, result in enumerate(results):
            if result is None:
                try:
                    results[i] = _parse(payloads[i])[0]
                except BlockError as exc:
                    results[i] = exc
        return results

    def _decode_alike(self, header: bytes, block: Block, results: list) -> None:
        """Fill ``results`` for every undecoded payload laid out like ``block`` (``header`` = its bytes
        from rate_hz to the data field's tag)."""
        _, rate, channels, units, _ = block
        data_at = 9 + len(header)
        by_length: dict[int, list[int]] = {}
        for i, payload in enumerate(self.payloads):
            if results[i] is None:
                by_length.setdefault(len(payload), []).append(i)
        for length, indices in by_length.items():
            # the data field's length prefix for a payload of this length
            for size in range(1, 11):
                data_bytes = length - data_at - size
                if data_bytes >= 0 and len(_varint(data_bytes)) == size:
                    break
            else:
                continue
            if data_bytes % (4 * len(channels)):
                continue
            prefix = np.frombuffer(header + _varint(data_bytes), np.uint8)
            start = data_at + size
            raw = np.frombuffer(b"".join([self.payloads[i] for i in indices]), np.uint8).reshape(len(indices), length)
            alike = (raw[:, 0] == 0x09) & (raw[:, 9:start] == prefix).all(axis=1)
            t0s = np.ascontiguousarray(raw[:, 1:9]).view("<u8").ravel().tolist()
            values = np.ascontiguousarray(raw[:, start:]).view(_FLOAT32).reshape(len(indices), len(channels), -1)
            for j in np.flatnonzero(alike).tolist():
                results[indices[j]] = (t0s[j], rate, channels, units, values[j].T)
