"""Reading and writing run files in the raw data contract (MCAP, one file per run).

One module serves everyone who touches MCAP: the demo generator, the importers,
the simulation's fingertip logs and the tests write through ``RunWriter``;
ingest reads through ``read_run``.  Reading never raises on bad content: every
problem becomes a ``Defect`` on the returned ``Recording`` so that ``validate``
can list them all.
"""
from __future__ import annotations

import functools
import itertools
import json
import math
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from . import mcap_integrity
from .errors import ERROR, NOTE, WARNING, Defect, printable
from .layout import RUN_NUMBER, RunFile, parse_run_filename
from .protoblocks import FILE_DESCRIPTOR_SET, BlockError, TopicDecoder, encode_block

SAMPLE_BLOCK = "fingergait.SampleBlock"
EVENT = "fingergait.Event"
WRENCH = "geometry_msgs/msg/WrenchStamped"
KNOWN_TOPICS = ("/force", "/emg", "/fsr", "/events")
REQUIRED_TOPICS = {"grasp": ("/force", "/emg"), "rotate": ("/fsr",)}
REQUIRED_METADATA = {
    "all": ("subject", "task", "condition", "run"),
    "grasp": ("object_mass_g", "grip_axis", "load_axis"),
    # object_diameter_mm only where an object is rotated (imported gait footswitches have none).
    "rotate": (),
}
FORCE_CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
# The units the analyses assume (raw-data.md): forces in N, moments in N*m, EMG a voltage (factor to mV).
FORCE_UNITS = {**{c: "N" for c in FORCE_CHANNELS[:3]}, **{c: "N*m" for c in FORCE_CHANNELS[3:]}}
NEWTON_METRE_SPELLINGS = ("N*m", "N·m", "Nm", "N.m", "N m")
EMG_TO_MILLIVOLT = {"V": 1e3, "mV": 1.0, "uV": 1e-3, "µV": 1e-3, "μV": 1e-3}
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
ENCODINGS = ("json", "protobuf")  # of sample blocks

_SAMPLE_BLOCK_SCHEMA = json.dumps({
    "title": SAMPLE_BLOCK, "type": "object",
    "required": ["t0", "rate_hz", "channels", "units", "data"],
    "properties": {
        "t0": {"type": "integer"}, "rate_hz": {"type": "number"},
        "channels": {"type": "array", "items": {"type": "string"}},
        "units": {"type": "array", "items": {"type": "string"}},
        "data": {"type": "array", "items": {"type": "array", "items": {"type": ["number", "null"]}}},
    },
}).encode()
_EVENT_SCHEMA = json.dumps({
    "title": EVENT, "type": "object", "required": ["t", "kind"],
    "properties": {"t": {"type": "integer"}, "kind": {"type": "string"}, "label": {"type": "string"}},
}).encode()
# ROS 2 message definition as rosbag2/mcap_ros2 write it: the type, then its dependencies.
_WRENCH_MSGDEF = """std_msgs/Header header
geometry_msgs/Wrench wrench
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Wrench
Vector3 force
Vector3 torque
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class Signal:
    """All samples of one topic, on a regular grid.

    ``data`` has shape (samples, channels); gaps and non-finite samples are NaN.
    ``start_s`` is the first sample's time on the run's clock (0 = first sample
    of the run's reference topic).  ``gaps`` lists (start_s, duration_s).
    """

    topic: str
    rate_hz: float
    channels: tuple[str, ...]
    units: tuple[str, ...]
    start_s: float
    data: np.ndarray
    gaps: tuple[tuple[float, float], ...] = ()

    @property
    def n_samples(self) -> int:
        return self.data.shape[0]

    @functools.cached_property
    def time(self) -> np.ndarray:
        """Sample times (s), computed once per signal (analyses ask for them per trial); read-only."""
        time = self.start_s + np.arange(self.n_samples) / self.rate_hz
        time.flags.writeable = False
        return time

    def channel(self, name: str) -> np.ndarray:
        return self.data[:, self.channels.index(name)]

    def unit(self, name: str) -> str:
        return self.units[self.channels.index(name)]


@dataclass(frozen=True)
class Event:
    t_s: float
    kind: str
    label: str = ""


@dataclass
class Recording:
    """One run as read from its MCAP file; ``defects`` says what was wrong with it."""

    path: Path
    subject: str
    task: str
    condition: str
    run: int
    metadata: dict[str, str]
    signals: dict[str, Signal] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    defects: list[Defect] = field(default_factory=list)
    ignored_topics: list[str] = field(default_factory=list)
    origin_ns: int = 0  # the file's own time (MCAP ns) of the run's time 0

    @property
    def errors(self) -> list[Defect]:
        """The defects of severity error: the run breaks the contract."""
        return [d for d in self.defects if d.severity == ERROR]

    def number(self, key: str) -> float:
        """A metadata value as a float (validated on read)."""
        return float(self.metadata[key])


# --------------------------------------------------------------------------- writing


class RunWriter:
    """Writes one run file; use as a context manager.

    Low level on purpose: tests use it to write defective files (gaps, overlaps,
    wrong types) exactly as a broken recorder would.
    """

    def __init__(self, path: str | Path, compression: str = "zstd", chunk_size: int = 1 << 20, chunked: bool = True,
                 encoding: str = "json"):
        if encoding not in ENCODINGS:
            raise ValueError(f"sample block encoding {encoding!r}: expected one of {ENCODINGS}")
        self.encoding = encoding
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.path, "wb")
        # The mcap writer leaves the data section's CRC out unless asked: without it, records
        # outside chunks (the 'recording' metadata) would have no check at all.
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=COMPRESSIONS[compression],
                              use_chunking=chunked, enable_data_crcs=True)
        self._writer.start(profile="", library="fingergait")
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if not self._stream.closed:
            self._writer.finish()
            self._stream.close()

    def _channel(self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, message_encoding: str) -> int:
        if topic not in self._channels:
            key = (schema_name, schema_encoding)
            if key not in self._schemas:
                self._schemas[key] = self._writer.register_schema(schema_name, schema_encoding, schema)
            self._channels[topic] = self._writer.register_channel(topic, message_encoding, self._schemas[key])
        return self._channels[topic]

    def metadata(self, values: dict[str, str], name: str = "recording") -> None:
        self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    def raw_message(self, topic: str, payload: bytes, log_time: int, schema_name: str = SAMPLE_BLOCK,
                    encoding: str = "json") -> None:
        """Write a message with arbitrary payload bytes (broken-file tests; copies of a file's messages)."""
        if encoding == "protobuf":
            channel = self._channel(topic, SAMPLE_BLOCK, "protobuf", FILE_DESCRIPTOR_SET, "protobuf")
        else:
            schema = _EVENT_SCHEMA if schema_name == EVENT else _SAMPLE_BLOCK_SCHEMA
            channel = self._channel(topic, schema_name, "jsonschema", schema, "json")
        self._writer.add_message(channel, log_time=log_time, publish_time=log_time, data=payload)

    def sample_block(self, topic: str, t0_ns: int, rate_hz: float, channels: Sequence[str],
                     units: Sequence[str], data: np.ndarray) -> None:
        """One block; ``data`` has shape (samples, channels); NaN/inf are written as null (json) or kept (protobuf)."""
        if self.encoding == "protobuf":
            self.raw_message(topic, encode_block(t0_ns, rate_hz, channels, units, data), int(t0_ns), encoding="protobuf")
            return
        # orjson writes numpy arrays ~10x faster than json.dumps, the same compact text, NaN/inf as null.
        columns = np.ascontiguousarray(np.asarray(data, dtype=np.float64).T)
        body = {"t0": int(t0_ns), "rate_hz": float(rate_hz), "channels": list(channels),
                "units": list(units), "data": columns}
        self.raw_message(topic, orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY), int(t0_ns))

    def samples(self, topic: str, t0_ns: int, rate_hz: float, channels: Sequence[str],
                units: Sequence[str], data: np.ndarray, block_s: float = 0.1) -> None:
        """A whole topic as consecutive blocks of ``block_s`` seconds."""
        data = np.asarray(data, dtype=float)
        per_block = max(1, int(round(block_s * rate_hz)))
        for start in range(0, data.shape[0], per_block):
            t0 = t0_ns + int(round(start * 1e9 / rate_hz))
            self.sample_block(topic, t0, rate_hz, channels, units, data[start:start + per_block])

    def wrench(self, topic: str, stamps_ns: Iterable[int], wrench: np.ndarray) -> None:
        """ROS 2 WrenchStamped messages, one per sample; ``wrench`` rows are Fx Fy Fz Tx Ty Tz."""
        from mcap_ros2._dynamic import serialize_dynamic

        channel = self._channel(topic, WRENCH, "ros2msg", _WRENCH_MSGDEF.encode(), "cdr")
        encode = serialize_dynamic(WRENCH, _WRENCH_MSGDEF)[WRENCH]
        for stamp, row in zip(stamps_ns, np.asarray(wrench, dtype=float)):
            stamp = int(stamp)
            message = {
                "header": {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000},
                           "frame_id": "ft_sensor"},
                "wrench": {"force": dict(zip("xyz", row[:3])), "torque": dict(zip("xyz", row[3:6]))},
            }
            self._writer.add_message(channel, log_time=stamp, publish_time=stamp, data=encode(message))

    def event(self, t_ns: int, kind: str, label: str = "", topic: str = "/events") -> None:
        payload = json.dumps({"t": int(t_ns), "kind": kind, "label": label}).encode()
        self.raw_message(topic, payload, int(t_ns), schema_name=EVENT)


# --------------------------------------------------------------------------- reading
#
# The MCAP container is parsed here rather than through mcap.reader: a corrupt
# length field must never make the reader allocate what the file does not hold
# (every length is checked against the bytes that are really there, chunks are
# decompressed with a bounded output), every record's byte offset is known for
# the defect message, and the per-message work is a few struct unpacks.  What the
# file's CRCs and summary say is then checked against what was read (mcap_integrity).

MAGIC = b"\x89MCAP0\r\n"
# Writers cut chunks of a few MB; a chunk declaring more than this is corrupt.
MAX_CHUNK_BYTES = 256 << 20
# Sample rates a block may declare: a period below 2**63 ns (the contract's times are int64
# nanoseconds, so a slower rate cannot place a second sample) and 10 MHz at most.
MIN_RATE_HZ, MAX_RATE_HZ = 1e9 / 2 ** 63, 1e7
RATE_RANGE = f"a number of Hz from {MIN_RATE_HZ:.2g} (a period below 2**63 ns) to {MAX_RATE_HZ:,.0f}"


def valid_rate(rate) -> bool:
    """A number of Hz in [MIN_RATE_HZ, MAX_RATE_HZ] (not a bool, not NaN)."""
    return type(rate) in (int, float) and MIN_RATE_HZ <= rate <= MAX_RATE_HZ


# A topic's sample grid may hold gaps, but not vastly more slots than samples
# received: a corrupt timestamp would otherwise ask for gigabytes of NaN.
_GRID_SLACK_VALUES = 1 << 24
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA = 1, 2, 3, 4, 5, 6, 12
_OP_ATTACHMENT, _OP_DATA_END = 9, 15
_SUMMARY_OPCODES = frozenset((mcap_integrity.OP_CHUNK_INDEX, mcap_integrity.OP_ATTACHMENT_INDEX,
                              mcap_integrity.OP_STATISTICS, mcap_integrity.OP_METADATA_INDEX))
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")
_OPCODE_NAMES = {1: "header", 2: "footer", 3: "schema", 4: "channel", 5: "message", 6: "chunk", 7: "message index",
                 8: "chunk index", 9: "attachment", 10: "attachment index", 11: "statistics", 12: "metadata",
                 13: "metadata index", 14: "summary offset", 15: "data end"}
_SAMPLE_TYPES = frozenset((int, float, type(None)))


class _CorruptRecord(ValueError):
    """A record whose fields run past its end or are not what the MCAP spec says."""


class _Fields:
    """Sequential reader of one record's fields, bounded by the record's own length."""

    def __init__(self, body: memoryview):
        self.body, self.pos = body, 0

    def take(self, size: int) -> memoryview:
        if size > len(self.body) - self.pos:
            raise _CorruptRecord(f"a field of {size} bytes runs past the end of the record")
        piece = self.body[self.pos:self.pos + size]
        self.pos += size
        return piece

    def uint(self, size: int) -> int:
        return int.from_bytes(self.take(size), "little")

    def string(self) -> str:
        return str(self.take(self.uint(4)), "utf-8")

    def blob(self, length_size: int = 4) -> memoryview:
        return self.take(self.uint(length_size))

    def string_map(self) -> dict[str, str]:
        entries = _Fields(self.blob())
        values = {}
        while entries.pos < len(entries.body):
            key = entries.string()
            values[key] = entries.string()
        return values


def _records(data: memoryview, start: int):
    """(offset, opcode, body) of each record from ``start``; stops at a length that overruns the data."""
    pos, end = start, len(data)
    while pos < end:
        if end - pos < _RECORD.size:
            raise _CorruptRecord(f"byte {pos}: {end - pos} stray bytes where a record header (9 bytes) was expected")
        opcode, length = _RECORD.unpack_from(data, pos)
        body_start = pos + _RECORD.size
        if length > end - body_start:
            name = _OPCODE_NAMES.get(opcode, f"opcode 0x{opcode:02x}")
            raise _CorruptRecord(f"byte {pos}: {name} record declares {length} bytes but only "
                                 f"{end - body_start} follow")
        yield pos, opcode, data[body_start:body_start + length]
        pos = body_start + length


def _decompress(compression: str, data: memoryview, size: int) -> bytes:
    """A chunk's records, never producing (or allocating) more than the declared ``size`` + 1 bytes."""
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        try:
            # stream_reader ignores the frame's own content-size field, which may be corrupt too.
            reader = zstandard.ZstdDecompressor().stream_reader(bytes(data), read_across_frames=True)
            pieces, total = [], 0
            while total <= size:
                piece = reader.read(min(size + 1 - total, 1 << 22))
                if not piece:
                    break
                pieces.append(piece)
                total += len(piece)
        except zstandard.ZstdError as exc:
            raise _CorruptRecord(f"does not decompress as zstd: {str(exc)[:80]}") from None
        return b"".join(pieces)
    if compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=size + 1)
        except RuntimeError as exc:  # lz4 reports every frame error as RuntimeError
            raise _CorruptRecord(f"does not decompress as lz4: {str(exc)[:80]}") from None
    raise _CorruptRecord(f"unknown chunk compression {compression!r}: expected zstd, lz4 or none")


@dataclass
class _Blocks:
    """Sample blocks of one topic as they arrive, before they are put on a grid."""

    rate_hz: float
    channels: tuple[str, ...]
    units: tuple[str, ...]
    channel_list: list[str]  # as JSON gives them, for a cheap comparison with each block's
    unit_list: list[str]
    starts: list[int] = field(default_factory=list)
    arrays: list[np.ndarray] = field(default_factory=list)


def _same_header(body, blocks: _Blocks) -> bool:
    """Whether a block repeats the (already checked) header of its topic's first block."""
    return (type(body) is dict and type(body.get("t0")) is int and body["t0"] >= 0
            and type(body.get("rate_hz")) in (int, float) and body["rate_hz"] == blocks.rate_hz
            and body.get("channels") == blocks.channel_list and body.get("units") == blocks.unit_list)


def _header_problem(body) -> str | None:
    """What is wrong with a SampleBlock's fields other than ``data``, if anything."""
    if type(body) is not dict:
        return ("message is not valid JSON (expected a SampleBlock object)" if body is None
                else f"message is a JSON {type(body).__name__}: expected a SampleBlock object")
    t0, rate, channels, units = (body.get(k) for k in ("t0", "rate_hz", "channels", "units"))
    if type(t0) is not int or t0 < 0:
        return f"t0 is {printable(repr(t0), 40)}: expected a non-negative integer of nanoseconds"
    if not valid_rate(rate):
        return f"rate_hz is {printable(repr(rate), 40)}: expected {RATE_RANGE}"
    if (type(channels) is not list or not channels or not all(type(c) is str for c in channels)
            or type(units) is not list or len(units) != len(channels) or not all(type(u) is str for u in units)):
        return "channels and units must be non-empty lists of strings of the same length"
    return None


@dataclass
class _Wrenches:
    """WrenchStamped payloads of one topic, packed by payload length for one vectorised decode."""

    schema: object
    by_length: dict[int, bytearray] = field(default_factory=dict)

    def add(self, payload: memoryview, log_time: int) -> None:
        packed = self.by_length.get(len(payload))
        if packed is None:
            packed = self.by_length[len(payload)] = bytearray()
        packed += payload


@dataclass(frozen=True)
class _Channel:
    topic: str
    message_encoding: str
    schema_name: str
    schema: object


def _where(offset: int, inner_offset: int | None) -> str:
    return f"byte {offset}" if inner_offset is None else f"byte {offset} (chunk) + {inner_offset}"


def _seconds(ns: int, origin_ns: int) -> str:
    """A time in a defect line: seconds from the run's first sample, as every derived time."""
    return f"t={(ns - origin_ns) / 1e9:.6f} s"


def _spells_boolean(payload: bytes) -> bool:
    """Whether the JSON text contains ``true`` or ``false`` anywhere (single-byte finds are fast)."""
    for letter, word in ((b"t", b"true"), (b"f", b"false")):
        at = payload.find(letter)
        while at != -1:
            if payload.startswith(word, at):
                return True
            at = payload.find(letter, at + 1)
    return False


def _block_array(data: list, payload: bytes) -> np.ndarray | None:
    """A block's ``data`` (one list per channel) as a (samples, channels) float array; None if not numbers/null."""
    try:
        array = np.array(data)
    except (ValueError, TypeError, OverflowError):
        return None
    if array.ndim != 2:
        return None
    # numpy quietly turns JSON true/false into 1.0/0.0 next to numbers, so a payload
    # that spells them anywhere gets the exact (slower) per-value type check.
    if array.dtype.kind == "O" or _spells_boolean(payload):
        types = set()
        for column in data:
            types.update(map(type, column))
        if not types <= _SAMPLE_TYPES:
            return None
        return np.array(data, dtype=float).T  # None (JSON null) becomes NaN
    if array.dtype.kind not in "fiu":
        return None
    return array.astype(float, copy=False).T


def _wrench_layout(raw: np.ndarray, byte_order: str) -> list[tuple[np.ndarray, int]]:
    """Split same-length CDR payloads by frame_id length: (row mask, offset of the six float64)."""
    n, length = raw.shape
    if length < 16:
        return []
    string_length = raw[:, 12:16].copy().view(byte_order + "u4").ravel()
    layouts = []
    for size in np.unique(string_length):
        # header.stamp (2 × 4 bytes) and the frame_id length prefix come first; the
        # string includes its NUL; the doubles are 8-aligned from the end of the 4-byte encapsulation header.
        offset = 4 + (12 + int(size) + 7) // 8 * 8
        if size < 1 or offset + 48 > length:
            continue
        rows = string_length == size
        rows &= raw[:, 16 + int(size) - 1] == 0
        layouts.append((rows, offset))
    return layouts


def _decode_wrenches(by_length: dict[int, bytearray]) -> tuple[np.ndarray, np.ndarray, int]:
    """Stamps (ns) and rows (Fx..Tz) of every decodable payload, and how many were not decodable."""
    stamps, rows, bad = [], [], 0
    for length, packed in by_length.items():
        raw = np.frombuffer(packed, dtype=np.uint8).reshape(-1, length)
        decoded = np.zeros(raw.shape[0], dtype=bool)
        for kind, byte_order in ((1, "<"), (0, ">")):  # CDR_LE, CDR_BE encapsulation
            of_kind = (raw[:, 0] == 0) & (raw[:, 1] == kind)
            if not of_kind.any():
                continue
            for rows_mask, offset in _wrench_layout(raw, byte_order):
                take = of_kind & rows_mask & ~decoded
                if not take.any():
                    continue
                part = raw[take]
                sec = part[:, 4:8].copy().view(byte_order + "i4").ravel().astype(np.int64)
                nanosec = part[:, 8:12].copy().view(byte_order + "u4").ravel().astype(np.int64)
                valid = nanosec < 1_000_000_000
                stamps.append((sec * 1_000_000_000 + nanosec)[valid])
                rows.append(part[:, offset:offset + 48].copy().view(byte_order + "f8").astype(float)[valid])
                decoded[np.flatnonzero(take)[valid]] = True
        bad += int((~decoded).sum())
    if not stamps:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6)), bad
    return np.concatenate(stamps), np.concatenate(rows), bad


class _Reader:
    def __init__(self, path: Path, run: RunFile | None):
        self.path = path
        self.file = str(path)
        self.run = run
        self.defects: list[Defect] = []
        self.metadata: dict[str, str] | None = None
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.handlers: dict = {}  # channel id -> function(payload, log_time)
        self.blocks: dict[str, _Blocks] = {}
        self.wrenches: dict[str, _Wrenches] = {}
        self.encodings: dict[str, str] = {}  # topic -> message encoding of its sample blocks
        self.protobuf: dict[str, TopicDecoder] = {}  # payloads of protobuf topics, decoded after the container
        self.events: list[tuple[int, str, str]] = []
        self.ignored: set[str] = set()
        self.bad_messages: dict[str, int] = {}
        self.seen = mcap_integrity.Seen()

    def defect(self, where: str, problem: str, severity: str = ERROR) -> None:
        self.defects.append(Defect(self.file, where, problem, severity))

    def timed_defect(self, topic: str, at_ns: int, problem, severity: str = ERROR) -> None:
        """A defect at a time: its line is written once the run's time origin is known
        (``problem`` may be a function of that origin, for a text that quotes a second time)."""
        def line(origin_ns: int) -> Defect:
            text = problem(origin_ns) if callable(problem) else problem
            return Defect(self.file, f"{topic} {_seconds(at_ns, origin_ns)}", text, severity)
        self.defects.append(line)

    def place_times(self, origin_ns: int) -> None:
        self.defects = [d(origin_ns) if callable(d) else d for d in self.defects]

    def bad_message(self, topic: str, where: str, problem: str, at_ns: int | None = None) -> None:
        # A corrupt recorder repeats itself; name the first bad message and count the rest.
        self.bad_messages[topic] = self.bad_messages.get(topic, 0) + 1
        if self.bad_messages[topic] == 1:
            if at_ns is None:
                self.defect(where, problem)
            else:
                self.timed_defect(where, at_ns, problem)

    # -- container

    def read(self) -> None:
        try:
            data = memoryview(self.path.read_bytes())
        except OSError as exc:
            self.defect("", f"cannot be read ({exc.strerror or exc})")
            return
        if bytes(data[:8]) != MAGIC:
            self.defect("byte 0", f"not an MCAP file: expected the magic bytes {MAGIC!r}, found {bytes(data[:8])!r}")
            return
        footer = None
        try:
            for offset, opcode, body in _records(data, len(MAGIC)):
                if offset == len(MAGIC) and opcode != _OP_HEADER:
                    self.defect("byte 8", "expected the MCAP header record first")
                if opcode == _OP_FOOTER:
                    footer = offset, body
                    break
                self.top_record(offset, opcode, body)
        except _CorruptRecord as exc:
            self.defect("", f"truncated or corrupt MCAP file: {exc}")
            return
        finally:
            for opcode, (where, count) in sorted(self.seen.unknown.items()):
                self.defect(where, f"record of unknown opcode 0x{opcode:02x} skipped"
                                   + (f" ({count} such records)" if count > 1 else ""), NOTE)
        if footer is None:
            self.defect(f"byte {len(data)}", "truncated MCAP file: it ends before the footer record and closing magic")
            return
        footer_end = footer[0] + _RECORD.size + len(footer[1])
        if bytes(data[footer_end:]) != MAGIC:
            self.defect(f"byte {footer_end}", "truncated or corrupt MCAP file: expected the closing magic bytes after the footer")
        else:
            mcap_integrity.check(self.seen, data, *footer, self.defect)

    def top_record(self, offset: int, opcode: int, body: memoryview) -> None:
        try:
            if opcode == _OP_CHUNK:
                self.chunk(offset, body)
            elif opcode == _OP_METADATA:
                fields = _Fields(body)
                name, values = fields.string(), fields.string_map()
                self.seen.metadata[offset] = name
                if name == "recording":
                    if self.metadata is not None:
                        self.defect("metadata", "more than one 'recording' metadata record")
                    self.metadata = values
            elif opcode == _OP_ATTACHMENT:
                self.attachment(offset, body)
            elif opcode == _OP_DATA_END:
                self.seen.data_end = offset, _Fields(body).uint(4)
            elif opcode in _SUMMARY_OPCODES:
                self.seen.summary.append((offset, opcode, body))
            else:
                self.record(offset, opcode, body)
        except (_CorruptRecord, UnicodeDecodeError) as exc:
            name = _OPCODE_NAMES.get(opcode, f"opcode 0x{opcode:02x}")
            self.defect(f"byte {offset}", f"corrupt {name} record ({exc})")

    def attachment(self, offset: int, body: memoryview) -> None:
        fields = _Fields(body)
        fields.take(16)  # log and create time
        name = fields.string()
        fields.string()  # media type
        fields.blob(8)
        covered = fields.pos
        self.seen.attachments[offset] = name
        crc = fields.uint(4)
        if crc and zlib.crc32(body[:covered]) != crc:
            self.defect(f"byte {offset}", f"attachment {printable(name, 80)!r}: its CRC does not match: it is corrupt")

    def chunk(self, offset: int, body: memoryview) -> None:
        fields = _Fields(body)
        # the messages carry their own times; these are compared with the summary's chunk index
        self.seen.chunks[offset] = fields.uint(8), fields.uint(8)
        size, crc = fields.uint(8), fields.uint(4)
        compression = fields.string()
        compressed = fields.blob(8)
        if size > MAX_CHUNK_BYTES:
            raise _CorruptRecord(f"declares {size} uncompressed bytes; at most {MAX_CHUNK_BYTES} expected")
        records = _decompress(compression, compressed, size)
        if len(records) != size:
            raise _CorruptRecord(f"decompresses to {len(records)}{'+' if len(records) > size else ''} bytes, "
                                 f"its header says {size}")
        if crc and zlib.crc32(records) != crc:
            raise _CorruptRecord("CRC of its records does not match: the data is corrupt")
        for inner_offset, opcode, inner in _records(memoryview(records), 0):
            self.record(offset, opcode, inner, inner_offset)

    def record(self, offset: int, opcode: int, body: memoryview, inner_offset: int | None = None) -> None:
        """A schema, channel or message record (at top level, or at ``inner_offset`` in the chunk at ``offset``)."""
        if opcode == _OP_MESSAGE:
            if len(body) < _MESSAGE.size:
                raise _CorruptRecord("message record shorter than its fixed fields")
            channel_id, _, log_time, _ = _MESSAGE.unpack_from(body)
            seen = self.seen
            seen.message_counts[channel_id] = seen.message_counts.get(channel_id, 0) + 1
            if log_time < seen.first_time:
                seen.first_time = log_time
            if log_time > seen.last_time:
                seen.last_time = log_time
            handler = self.handlers.get(channel_id)
            if handler is None:
                self.bad_message("", _where(offset, inner_offset),
                                 f"message on channel id {channel_id}, which no channel record defines")
            else:
                handler(body[_MESSAGE.size:], log_time)
        elif opcode == _OP_SCHEMA:
            fields = _Fields(body)
            schema_id, name, encoding = fields.uint(2), fields.string(), fields.string()
            self.schemas.setdefault(schema_id, (name, encoding, bytes(fields.blob())))
        elif opcode == _OP_CHANNEL:
            fields = _Fields(body)
            channel_id, schema_id, topic, encoding = fields.uint(2), fields.uint(2), fields.string(), fields.string()
            name, _, _ = schema = self.schemas.get(schema_id, ("", "", b""))
            if schema_id and schema_id not in self.schemas:
                self.defect(_where(offset, inner_offset), f"channel {topic} refers to schema id {schema_id}, which no schema record defines")
            if channel_id not in self.handlers:
                self.handlers[channel_id] = self.handler(_Channel(topic, encoding, name, schema))
                self.seen.topics[channel_id] = topic
        elif opcode not in _OPCODE_NAMES:
            self.seen.unknown_record(_where(offset, inner_offset), opcode)

    # -- messages

    def handler(self, channel: _Channel):
        """What to do with each message of a channel, decided once when the channel is defined."""
        topic, name, encoding = channel.topic, channel.schema_name, channel.message_encoding
        if topic not in KNOWN_TOPICS:
            return lambda payload, log_time: self.ignored.add(topic)
        if topic == "/events":
            if name == EVENT and encoding == "json":
                return self.event
            expected = f"{EVENT} in json"
        elif name == SAMPLE_BLOCK and encoding in ("json", "protobuf"):
            if self.encodings.setdefault(topic, encoding) != encoding:
                self.defect(topic, f"sample blocks in {encoding} after {self.encodings[topic]}: "
                                   "expected one encoding per topic (the second channel is not read)")
                return lambda payload, log_time: None
            if encoding == "json":
                return functools.partial(self.sample_block, topic)
            return self.protobuf.setdefault(topic, TopicDecoder()).add
        elif topic == "/force" and name == WRENCH and encoding == "cdr":
            return self.wrenches.setdefault(topic, _Wrenches(channel.schema)).add
        else:
            expected = f"{SAMPLE_BLOCK} in json or protobuf" + (f" or {WRENCH} in cdr" if topic == "/force" else "")
        problem = f"schema {name!r} in {encoding!r}: expected {expected}"
        return lambda payload, log_time: self.bad_message(topic, topic, problem)

    def sample_block(self, topic: str, payload: memoryview, log_time: int) -> None:
        payload = bytes(payload)  # for the fast bytes.find in _spells_boolean
        try:
            body = orjson.loads(payload)
        except orjson.JSONDecodeError:
            body = None
        blocks = self.blocks.get(topic)
        if blocks is None or not _same_header(body, blocks):
            problem = _header_problem(body)
            if problem:
                self.bad_message(topic, topic, problem, log_time)
                return
        data = body.get("data")
        if type(data) is not list or len(data) != len(body["channels"]) or not all(type(c) is list for c in data):
            problem = f"data must hold one list of samples per channel ({len(body['channels'])})"
        elif len({len(column) for column in data}) != 1:
            problem = "all channels of a block must have the same number of samples"
        else:
            array = _block_array(data, payload)
            problem = "samples must be numbers or null" if array is None else None
        if problem:
            self.bad_message(topic, topic, problem, log_time)
            return
        self.add_block(topic, log_time, body["t0"], body["rate_hz"], body["channels"], body["units"], array)

    def protobuf_blocks(self, topic: str, decoder: TopicDecoder) -> None:
        """A topic's protobuf payloads, decoded together once the container is read."""
        for log_time, block in zip(decoder.log_times, decoder.decode()):
            if isinstance(block, BlockError):
                self.bad_message(topic, topic, f"not a protobuf SampleBlock ({block})", log_time)
                continue
            t0, rate, channels, units, array = block
            blocks = self.blocks.get(topic)
            if (blocks is not None and rate == blocks.rate_hz and channels == blocks.channel_list
                    and units == blocks.unit_list):
                blocks.starts.append(t0)  # the usual block: add_block's checks, passed already
                blocks.arrays.append(array)
                continue
            problem = _header_problem({"t0": t0, "rate_hz": rate, "channels": channels, "units": units})
            if problem:
                self.bad_message(topic, topic, problem, log_time)
                continue
            self.add_block(topic, log_time, t0, rate, channels, units, array)

    def add_block(self, topic: str, log_time: int, t0: int, rate: float, channels: list[str], units: list[str],
                  array: np.ndarray) -> None:
        """A decoded block whose header is valid: it must repeat its topic's rate, channels and units."""
        blocks = self.blocks.get(topic)
        if blocks is None:
            blocks = self.blocks[topic] = _Blocks(float(rate), tuple(channels), tuple(units), list(channels), list(units))
        elif rate != blocks.rate_hz:
            self.timed_defect(topic, log_time, f"rate_hz changes within the topic ({blocks.rate_hz:g} Hz, then {rate:g} Hz)")
            return
        elif channels != blocks.channel_list or units != blocks.unit_list:
            self.timed_defect(topic, log_time, f"channels or units change within the topic (expected {blocks.channel_list} "
                        f"in {blocks.unit_list}, found {channels} in {units})")
            return
        blocks.starts.append(t0)
        blocks.arrays.append(array)

    def event(self, payload: memoryview, log_time: int) -> None:
        try:
            body = orjson.loads(payload)
        except orjson.JSONDecodeError:
            body = None
        t, kind, label = (body.get(k, "" if k == "label" else None) for k in ("t", "kind", "label")) if isinstance(body, dict) else (None,) * 3
        if type(t) is not int or type(kind) is not str or type(label) is not str:
            self.bad_message("/events", "/events",
                             'expected {"t": <int ns>, "kind": <str>, "label": <str>}', log_time)
            return
        self.events.append((t, kind, label))

    def wrench_signal(self, topic: str, wrenches: _Wrenches) -> _Gridded | None:
        """Decode a topic's WrenchStamped payloads, checking our decoder against mcap_ros2's on one of them."""
        from mcap_ros2._dynamic import generate_dynamic

        name, _, schema = wrenches.schema
        # the first payload of the most common length: one corrupt message cannot condemn the topic
        length, packed = max(wrenches.by_length.items(), key=lambda item: len(item[1]) // item[0])
        sample = bytes(packed[:length])
        _, first, _ = _decode_wrenches({length: bytearray(sample)})
        try:
            reference = generate_dynamic(name, schema.decode())[name](sample)
            force, torque = reference.wrench.force, reference.wrench.torque
            expected = np.array([force.x, force.y, force.z, torque.x, torque.y, torque.z], dtype=float)
        except Exception:  # noqa: BLE001 - mcap_ros2 raises anything on a bad schema text or payload
            expected = None
        if expected is None or len(first) != 1 or not np.array_equal(first[0], expected, equal_nan=True):
            self.defect(topic, f"WrenchStamped payloads do not decode per the {WRENCH} definition "
                               "(CDR: header.stamp, header.frame_id, then wrench.force and wrench.torque as float64)")
            return None
        stamps, rows, bad = _decode_wrenches(wrenches.by_length)
        if bad:
            self.defect(topic, f"{bad} WrenchStamped payloads do not decode as CDR {WRENCH} "
                               "(expected the layout of the topic's other messages, with nanosec < 1e9)")
        return _grid_wrenches(self, topic, stamps, rows)


# (time of the first sample in ns, the signal on its grid, which grid rows hold a received sample)
_Gridded = tuple[int, Signal, np.ndarray]


def _grid_too_large(reader: _Reader, topic: str, slots: int, received: int, channels: int, rate: float) -> bool:
    if slots * channels <= 4 * received * channels + _GRID_SLACK_VALUES:
        return False
    reader.defect(topic, f"timestamps span {slots} samples ({slots / rate:.6g} s at {rate:g} Hz) but only {received} "
                         "were recorded: a timestamp is corrupt (topic not read)")
    return True


def _follow_each_other(starts: list[int], lengths: list[int], rate: float) -> bool:
    """Whether blocks, in arrival order, each start where the previous one ended (within half a
    sample period): the general path's offsets, ``round((t - t_first) * rate / 1e9)``, by the same
    float arithmetic on arrays (exact while the spans stay below 2**53 ns, about 104 days)."""
    try:
        times = np.array(starts, dtype=np.int64)
    except OverflowError:  # a corrupt t0 beyond int64: the general path reports it
        return False
    spans = times - times[0]
    if (np.diff(times) < 0).any() or spans[-1] >= 2 ** 53:
        return False
    ends = np.cumsum(lengths)
    return bool(np.array_equal(np.rint(spans * rate / 1e9), ends - lengths))


def _grid_blocks(reader: _Reader, topic: str, blocks: _Blocks) -> _Gridded | None:
    """Place blocks on one sample grid; report gaps and overlaps; fill gaps with NaN."""
    rate = blocks.rate_hz
    lengths = [a.shape[0] for a in blocks.arrays]
    if _follow_each_other(blocks.starts, lengths, rate):
        # the usual case, decided without a loop over the blocks (a run has hundreds per topic)
        signal = Signal(topic, rate, blocks.channels, blocks.units, 0.0, np.concatenate(blocks.arrays, dtype=float))
        return blocks.starts[0], signal, np.ones(sum(lengths), dtype=bool)
    order = np.argsort(blocks.starts, kind="stable")
    starts = [blocks.starts[i] for i in order]
    arrays = [blocks.arrays[i] for i in order]
    t_first = starts[0]
    # Blocks may start up to half a sample period off the grid: rounding absorbs that.
    offsets = [int(round((t - t_first) * rate / 1e9)) for t in starts]
    lengths = [a.shape[0] for a in arrays]
    total = max(o + n for o, n in zip(offsets, lengths))
    if _grid_too_large(reader, topic, total, sum(lengths), len(blocks.channels), rate):
        return None
    if offsets == list(itertools.accumulate(lengths[:-1], initial=0)):
        # blocks that follow each other once sorted (they arrived out of order)
        signal = Signal(topic, rate, blocks.channels, blocks.units, 0.0, np.concatenate(arrays, dtype=float))
        return t_first, signal, np.ones(total, dtype=bool)
    data = np.full((total, len(blocks.channels)), np.nan)
    filled = np.zeros(total, dtype=bool)
    expected = 0
    gaps = []
    for t0, offset, array in zip(starts, offsets, arrays):
        if offset > expected:
            missing = offset - expected
            gaps.append((expected / rate, missing / rate))
            reader.timed_defect(topic, t_first + int(expected * 1e9 / rate),
                                lambda origin, missing=missing, t0=t0: f"gap of {missing} samples ({missing / rate:.4f} s) "
                                f"before the block at {_seconds(t0, origin)}: expected blocks to follow each other "
                                "within half a sample period", WARNING)
        elif offset < expected:
            reader.timed_defect(topic, t0, lambda origin, overlap=expected - offset, at=t_first + int(expected * 1e9 / rate):
                                f"block overlaps the previous one by {overlap} samples ({overlap / rate:.4f} s): "
                                f"expected it to start at {_seconds(at, origin)}")
        fresh = ~filled[offset:offset + array.shape[0]]
        data[offset:offset + array.shape[0]][fresh] = array[fresh]
        filled[offset:offset + array.shape[0]] = True
        expected = max(expected, offset + array.shape[0])
    return t_first, Signal(topic, rate, blocks.channels, blocks.units, 0.0, data, tuple(gaps)), filled


def _grid_wrenches(reader: _Reader, topic: str, stamps: np.ndarray, values: np.ndarray) -> _Gridded | None:
    """Put per-sample stamps on a regular grid at the rate they imply; jitter is tolerated, gaps reported."""
    if len(stamps) < 2:
        reader.defect(topic, "fewer than 2 WrenchStamped samples: cannot infer the sampling rate")
        return None
    order = np.argsort(stamps, kind="stable")
    stamps, values = stamps[order], values[order]
    steps = np.diff(stamps)
    if not (steps > 0).any():
        reader.defect(topic, "all WrenchStamped samples have the same stamp: cannot infer the sampling rate")
        return None
    period = float(np.median(steps[steps > 0]))
    # Step from sample to sample in whole periods (a step of < half a period is an
    # overlap), so jitter never accumulates into a drift.
    step_slots = np.rint(steps / period).astype(np.int64)
    slots = np.concatenate([[0], np.cumsum(step_slots)])
    total = int(slots[-1]) + 1
    if _grid_too_large(reader, topic, total, len(stamps), 6, 1e9 / period):
        return None
    duplicate = np.concatenate([[False], step_slots == 0])
    period = float(np.polyfit(slots[~duplicate], (stamps[~duplicate] - stamps[0]).astype(float), 1)[0])
    if duplicate.any():
        first = int(np.flatnonzero(duplicate)[0])
        reader.timed_defect(topic, int(stamps[first]),
                            f"{int(duplicate.sum())} WrenchStamped samples overlap earlier ones (less than half a period apart)")
    data = np.full((total, 6), np.nan)
    data[slots[~duplicate]] = values[~duplicate]
    received = np.zeros(total, dtype=bool)
    received[slots[~duplicate]] = True
    gaps = []
    for j in np.flatnonzero(step_slots > 1):
        missing = int(step_slots[j] - 1)
        gaps.append(((slots[j] + 1) * period / 1e9, missing * period / 1e9))
        reader.timed_defect(topic, int(stamps[j]), lambda origin, missing=missing, at=int(stamps[j + 1]):
                            f"gap of {missing} samples ({missing * period / 1e9:.4f} s) before the sample at "
                            f"{_seconds(at, origin)}: expected one sample every {period / 1e6:.4g} ms", WARNING)
    signal = Signal(topic, 1e9 / period, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, 0.0, data, tuple(gaps))
    return int(stamps[0]), signal, received


def _check_metadata(reader: _Reader, run: RunFile | None) -> dict[str, str]:
    metadata = reader.metadata
    if metadata is None:
        reader.defect("metadata", "no 'recording' metadata record: expected one, with subject, task, condition and run")
        return {}
    for key in REQUIRED_METADATA["all"]:
        if key not in metadata:
            reader.defect("metadata", f"missing required key {key!r} in the 'recording' metadata record")
    task = metadata.get("task", run.task if run else "")
    for key in REQUIRED_METADATA.get(task, ()):
        if key not in metadata:
            reader.defect("metadata", f"missing required key {key!r} for task {task!r}")
    if run is not None:
        for key, expected in (("subject", run.subject), ("task", run.task), ("condition", run.condition)):
            if key in metadata and metadata[key] != expected:
                reader.defect("metadata", f"{key} is {metadata[key]!r} but the file name says {expected!r}")
        if "run" in metadata:
            if not RUN_NUMBER.fullmatch(metadata["run"]):
                reader.defect("metadata", f"run is {metadata['run']!r}: expected an integer")
            elif int(metadata["run"]) != run.run:
                reader.defect("metadata", f"run is {metadata['run']!r} but the file name says {run.run}")
    for key in ("object_mass_g", "object_diameter_mm", "fsr_threshold"):
        if key in metadata:
            try:
                value = float(metadata[key])
                if not math.isfinite(value) or (key != "fsr_threshold" and value <= 0):
                    raise ValueError
            except ValueError:
                reader.defect("metadata", f"{key} is {metadata[key]!r}: expected a positive number")
    for key in ("grip_axis", "load_axis"):
        if key in metadata and metadata[key] not in ("x", "y", "z"):
            reader.defect("metadata", f"{key} is {metadata[key]!r}: expected x, y or z")
    if metadata.get("grip_axis") and metadata.get("grip_axis") == metadata.get("load_axis"):
        reader.defect("metadata", "grip_axis and load_axis are the same axis")
    return metadata


def _check_force_units(reader: _Reader, signals: dict[str, Signal]) -> None:
    """A /force channel in a unit the analyses do not assume is an error: its numbers would be read wrong."""
    force = signals["/force"]
    wrong = [f"{c} in {u or 'no unit'}" for c, u in zip(force.channels, force.units) if c in FORCE_UNITS
             and u != FORCE_UNITS[c] and not (FORCE_UNITS[c] == "N*m" and u in NEWTON_METRE_SPELLINGS)]
    if wrong:
        reader.defect("/force", f"{', '.join(wrong)}: expected forces in N and moments in N*m, as the grasp analysis "
                                "assumes (fingergait import converts N*mm and takes --calibration for volts)")


def _check_emg_units(reader: _Reader, signals: dict[str, Signal]) -> None:
    emg = signals["/emg"]
    wrong = [f"{c} in {u or 'no unit'}" for c, u in zip(emg.channels, emg.units) if u not in EMG_TO_MILLIVOLT]
    if wrong:
        reader.defect("/emg", f"{', '.join(wrong)}: expected a voltage ({', '.join(EMG_TO_MILLIVOLT)}), "
                              "as the EMG analysis assumes")


def _read_run(path: Path, run: RunFile | None) -> Recording:
    reader = _Reader(path, run)
    reader.read()
    for topic, decoder in reader.protobuf.items():
        reader.protobuf_blocks(topic, decoder)
    metadata = _check_metadata(reader, run)
    task = run.task if run else metadata.get("task", "")
    gridded: dict[str, _Gridded | None] = {}
    for topic, blocks in reader.blocks.items():
        gridded[topic] = _grid_blocks(reader, topic, blocks)
    for topic, wrenches in reader.wrenches.items():
        if not wrenches.by_length:
            continue  # a channel without messages
        if topic in gridded:
            reader.defect(topic, "recorded both as SampleBlock and as WrenchStamped: expected one encoding per topic")
        else:
            gridded[topic] = reader.wrench_signal(topic, wrenches)
    starts = {topic: g[0] for topic, g in gridded.items() if g is not None}
    signals = {topic: g[1] for topic, g in gridded.items() if g is not None}
    for topic in REQUIRED_TOPICS.get(task, ()):
        if topic not in gridded and topic not in reader.bad_messages:  # else its defects are already listed
            reader.defect(topic, f"missing required topic {topic} for task {task!r} "
                                 f"(expected {' and '.join(REQUIRED_TOPICS[task])})")
    if "/force" in signals:
        missing = [c for c in FORCE_CHANNELS[:3] if c not in signals["/force"].channels]
        if missing:
            reader.defect("/force", f"missing channels {missing}: expected {list(FORCE_CHANNELS)}")
        _check_force_units(reader, signals)
    if "/emg" in signals:
        _check_emg_units(reader, signals)
    reference = "/force" if task == "grasp" else "/fsr"
    origin = starts.get(reference, min(starts.values(), default=0))
    for topic, signal in list(signals.items()):
        shift = (starts[topic] - origin) / 1e9
        gaps = tuple((s + shift, d) for s, d in signal.gaps)
        signals[topic] = Signal(signal.topic, signal.rate_hz, signal.channels, signal.units, shift, signal.data, gaps)
        nonfinite = ~np.isfinite(signal.data) & gridded[topic][2][:, None]  # gaps are reported as gaps
        bad = int(nonfinite.sum())
        if bad:
            first = int(np.argmax(nonfinite.any(axis=1)))
            reader.timed_defect(topic, starts[topic] + int(first * 1e9 / signal.rate_hz),
                                f"{bad} non-finite sample values (null, NaN or inf), the first here: expected finite numbers",
                                WARNING)
    for topic, count in sorted(reader.bad_messages.items()):
        if count > 1:
            reader.defect(topic or "messages", f"{count} messages refused in all (the first is listed above)")
    for topic in sorted(reader.ignored):
        reader.defect(topic, f"unknown topic, ignored (the contract's topics are {', '.join(KNOWN_TOPICS)})", NOTE)
    reader.place_times(origin)
    events = sorted((Event((t - origin) / 1e9, kind, label) for t, kind, label in reader.events), key=lambda e: e.t_s)
    metadata_run = metadata.get("run", "")
    return Recording(
        path=path,
        subject=run.subject if run else metadata.get("subject", ""),
        task=task,
        condition=run.condition if run else metadata.get("condition", ""),
        run=run.run if run else int(metadata_run) if RUN_NUMBER.fullmatch(metadata_run) else 0,
        metadata=metadata,
        signals=signals,
        events=events,
        defects=reader.defects,
        ignored_topics=sorted(reader.ignored),
        origin_ns=int(origin),
    )


def read_run(path: str | Path, run: RunFile | None = None) -> Recording:
    """Read one run file into a Recording; problems are listed in ``defects``, never raised."""
    path = Path(path)
    if run is None:
        run, _ = parse_run_filename(path)
    try:
        return _read_run(path, run)
    except Exception as exc:  # noqa: BLE001 - the fuzz tests keep this unreachable; users must never see a traceback
        return Recording(path, run.subject if run else "", run.task if run else "", run.condition if run else "",
                         run.run if run else 0, {},
                         defects=[Defect(str(path), "", f"internal error while reading this file "
                                                        f"({type(exc).__name__}: {exc}); please report it")])
