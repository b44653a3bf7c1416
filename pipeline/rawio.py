"""Reading and writing run files in the raw data contract (MCAP, one file per run).

One module serves everyone who touches MCAP: the demo generator, the importers,
the simulation's fingertip logs and the tests write through ``RunWriter``;
ingest reads through ``read_run``.  Reading never raises on bad content: every
problem becomes a ``Defect`` on the returned ``Recording`` so that ``validate``
can list them all.
"""
from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from .errors import Defect
from .layout import RunFile, parse_run_filename

SAMPLE_BLOCK = "fingergait.SampleBlock"
EVENT = "fingergait.Event"
WRENCH = "geometry_msgs/msg/WrenchStamped"
KNOWN_TOPICS = ("/force", "/emg", "/fsr", "/events")
REQUIRED_TOPICS = {"grasp": ("/force", "/emg"), "rotate": ("/fsr",)}
REQUIRED_METADATA = {
    "all": ("subject", "task", "condition", "run"),
    "grasp": ("object_mass_g", "grip_axis", "load_axis"),
    "rotate": ("object_diameter_mm",),
}
FORCE_CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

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

    @property
    def time(self) -> np.ndarray:
        return self.start_s + np.arange(self.n_samples) / self.rate_hz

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

    @property
    def fatal_defects(self) -> list[Defect]:
        return [d for d in self.defects if d.fatal]

    def number(self, key: str) -> float:
        """A metadata value as a float (validated on read)."""
        return float(self.metadata[key])


# --------------------------------------------------------------------------- writing


class RunWriter:
    """Writes one run file; use as a context manager.

    Low level on purpose: tests use it to write defective files (gaps, overlaps,
    wrong types) exactly as a broken recorder would.
    """

    def __init__(self, path: str | Path, compression: str = "zstd", chunk_size: int = 1 << 20):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        self._writer.start(profile="", library="fingergait")
        self._schemas: dict[str, int] = {}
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
            if schema_name not in self._schemas:
                self._schemas[schema_name] = self._writer.register_schema(schema_name, schema_encoding, schema)
            self._channels[topic] = self._writer.register_channel(topic, message_encoding, self._schemas[schema_name])
        return self._channels[topic]

    def metadata(self, values: dict[str, str], name: str = "recording") -> None:
        self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    def raw_message(self, topic: str, payload: bytes, log_time: int, schema_name: str = SAMPLE_BLOCK) -> None:
        """Write a JSON message with arbitrary payload bytes (for broken-file tests)."""
        schema = _EVENT_SCHEMA if schema_name == EVENT else _SAMPLE_BLOCK_SCHEMA
        channel = self._channel(topic, schema_name, "jsonschema", schema, "json")
        self._writer.add_message(channel, log_time=log_time, publish_time=log_time, data=payload)

    def sample_block(self, topic: str, t0_ns: int, rate_hz: float, channels: Sequence[str],
                     units: Sequence[str], data: np.ndarray) -> None:
        """One block; ``data`` has shape (samples, channels); NaN/inf are written as null."""
        data = np.asarray(data, dtype=float)
        columns = []
        for column in data.T:
            values = column.tolist()
            if not np.isfinite(column).all():
                values = [v if math.isfinite(v) else None for v in values]
            columns.append(values)
        body = {"t0": int(t0_ns), "rate_hz": float(rate_hz), "channels": list(channels),
                "units": list(units), "data": columns}
        self.raw_message(topic, json.dumps(body, separators=(",", ":"), allow_nan=False).encode(), int(t0_ns))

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


@dataclass
class _Blocks:
    """Sample blocks of one topic as they arrive, before they are put on a grid."""

    rate_hz: float | None = None
    channels: tuple[str, ...] | None = None
    units: tuple[str, ...] | None = None
    starts: list[int] = field(default_factory=list)
    arrays: list[np.ndarray] = field(default_factory=list)


def _seconds(ns: int) -> str:
    return f"t={ns / 1e9:.6f} s"


class _Reader:
    def __init__(self, path: Path, run: RunFile | None):
        self.path = path
        self.file = str(path)
        self.run = run
        self.defects: list[Defect] = []
        self.metadata: dict[str, str] | None = None
        self.blocks: dict[str, _Blocks] = {}
        self.wrenches: dict[str, tuple[list[int], list[list[float]]]] = {}
        self.events: list[tuple[int, str, str]] = []
        self.ignored: set[str] = set()
        self.bad_messages: dict[str, int] = {}

    def defect(self, where: str, problem: str, fatal: bool = True) -> None:
        self.defects.append(Defect(self.file, where, problem, fatal))

    # -- messages

    def sample_block(self, topic: str, payload: bytes, log_time: int) -> None:
        where = f"{topic} {_seconds(log_time)}"
        try:
            body = json.loads(payload)
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            self.bad_message(where, "message is not valid JSON")
            return
        if not isinstance(body, dict):
            self.bad_message(where, "expected a JSON object SampleBlock")
            return
        t0, rate, channels, units, data = (body.get(k) for k in ("t0", "rate_hz", "channels", "units", "data"))
        if not isinstance(t0, int) or isinstance(t0, bool) or t0 < 0:
            self.bad_message(where, f"t0 is {t0!r}: expected a non-negative integer of nanoseconds")
            return
        if not isinstance(rate, (int, float)) or isinstance(rate, bool) or not math.isfinite(rate) or not 0 < rate <= 1e7:
            self.bad_message(where, f"rate_hz is {rate!r}: expected a positive number of Hz")
            return
        if (not isinstance(channels, list) or not channels or not all(isinstance(c, str) for c in channels)
                or not isinstance(units, list) or len(units) != len(channels)
                or not all(isinstance(u, str) for u in units)):
            self.bad_message(where, "channels and units must be lists of strings of the same length")
            return
        if not isinstance(data, list) or len(data) != len(channels):
            self.bad_message(where, f"data must hold one list per channel ({len(channels)})")
            return
        if not all(isinstance(col, list) for col in data) or len({len(col) for col in data}) != 1:
            self.bad_message(where, "all channels of a block must have the same number of samples")
            return
        try:
            # None (JSON null) becomes NaN; strings, bools and nested lists are refused.
            if any(isinstance(v, (bool, str, list, dict)) for col in data for v in col):
                raise TypeError
            array = np.array(data, dtype=float).T
        except (TypeError, ValueError, OverflowError):
            self.bad_message(where, "samples must be numbers or null")
            return
        blocks = self.blocks.setdefault(topic, _Blocks())
        if blocks.rate_hz is None:
            blocks.rate_hz, blocks.channels, blocks.units = float(rate), tuple(channels), tuple(units)
        elif float(rate) != blocks.rate_hz:
            self.defect(where, f"rate_hz changes within the topic ({blocks.rate_hz:g} Hz, then {rate:g} Hz)")
            return
        elif tuple(channels) != blocks.channels or tuple(units) != blocks.units:
            self.defect(where, f"channels or units change within the topic (expected {list(blocks.channels)} in {list(blocks.units)})")
            return
        blocks.starts.append(t0)
        blocks.arrays.append(array)

    def bad_message(self, where: str, problem: str) -> None:
        # A corrupt recorder repeats itself; name the first bad message and count the rest.
        topic = where.split(" ")[0]
        self.bad_messages[topic] = self.bad_messages.get(topic, 0) + 1
        if self.bad_messages[topic] == 1:
            self.defect(where, problem)

    def wrench(self, topic: str, decoded, log_time: int) -> None:
        try:
            stamp = int(decoded.header.stamp.sec) * 1_000_000_000 + int(decoded.header.stamp.nanosec)
            force, torque = decoded.wrench.force, decoded.wrench.torque
            row = [float(force.x), float(force.y), float(force.z), float(torque.x), float(torque.y), float(torque.z)]
        except (AttributeError, TypeError, ValueError):
            self.bad_message(f"{topic} {_seconds(log_time)}", "WrenchStamped message lacks header.stamp or wrench")
            return
        stamps, rows = self.wrenches.setdefault(topic, ([], []))
        stamps.append(stamp)
        rows.append(row)

    def event(self, payload: bytes, log_time: int) -> None:
        try:
            body = json.loads(payload)
            t, kind, label = body["t"], body["kind"], body.get("label", "")
            if not isinstance(t, int) or not isinstance(kind, str) or not isinstance(label, str):
                raise TypeError
        except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, RecursionError):
            self.bad_message(f"/events {_seconds(log_time)}", 'expected {"t": <int ns>, "kind": <str>, "label": <str>}')
            return
        self.events.append((t, kind, label))

    # -- whole file

    def read(self) -> None:
        from mcap_ros2.decoder import DecoderFactory

        ros2 = DecoderFactory()
        try:
            with open(self.path, "rb") as stream:
                reader = make_reader(stream)
                reader.get_header()  # raises on a file that is not MCAP
                for record in reader.iter_metadata():
                    if record.name == "recording":
                        if self.metadata is not None:
                            self.defect("metadata", "more than one 'recording' metadata record")
                        self.metadata = dict(record.metadata)
                stream.seek(0)
                reader = make_reader(stream)
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    self.message(schema, channel, message, ros2)
        except (McapError, EOFError, ValueError, KeyError, struct.error, OSError, RuntimeError, MemoryError,
                OverflowError, UnicodeDecodeError, IndexError, TypeError, AssertionError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.defect("", f"not a readable MCAP file ({reason[:120]})")

    def message(self, schema, channel, message, ros2) -> None:
        topic = channel.topic
        if topic not in KNOWN_TOPICS:
            self.ignored.add(topic)
            return
        name = schema.name if schema is not None else ""
        if topic == "/events":
            if name != EVENT or channel.message_encoding != "json":
                self.bad_message(topic, f"expected schema {EVENT} in json")
                return
            self.event(message.data, message.log_time)
        elif name == SAMPLE_BLOCK and channel.message_encoding == "json":
            self.sample_block(topic, message.data, message.log_time)
        elif topic == "/force" and name == WRENCH and channel.message_encoding == "cdr":
            try:
                decoded = ros2.decoder_for(channel.message_encoding, schema)(message.data)
            except Exception:  # the CDR decoder raises anything on corrupt bytes
                self.bad_message(f"{topic} {_seconds(message.log_time)}", "CDR payload does not decode as WrenchStamped")
                return
            self.wrench(topic, decoded, message.log_time)
        else:
            self.bad_message(topic, f"unexpected schema {name!r} in {channel.message_encoding!r}: expected "
                                    f"{SAMPLE_BLOCK} in json" + (f" or {WRENCH} in cdr" if topic == "/force" else ""))


def _grid_blocks(reader: _Reader, topic: str, blocks: _Blocks) -> tuple[int, "Signal"]:
    """Place blocks on one sample grid; report gaps and overlaps; fill gaps with NaN."""
    order = np.argsort(blocks.starts, kind="stable")
    starts = [blocks.starts[i] for i in order]
    arrays = [blocks.arrays[i] for i in order]
    rate = blocks.rate_hz
    t_first = starts[0]
    offsets = [int(round((t - t_first) * rate / 1e9)) for t in starts]
    total = max(o + a.shape[0] for o, a in zip(offsets, arrays))
    data = np.full((total, len(blocks.channels)), np.nan)
    filled = np.zeros(total, dtype=bool)
    expected = 0
    gaps = []
    for t0, offset, array in zip(starts, offsets, arrays):
        if offset > expected:
            missing = offset - expected
            gaps.append((expected / rate, missing / rate))
            reader.defect(f"{topic} {_seconds(t_first + int(expected * 1e9 / rate))}",
                          f"gap of {missing} samples ({missing / rate:.4f} s) before the block at {_seconds(t0)}")
        elif offset < expected:
            reader.defect(f"{topic} {_seconds(t0)}",
                          f"block overlaps the previous one by {expected - offset} samples")
        fresh = ~filled[offset:offset + array.shape[0]]
        data[offset:offset + array.shape[0]][fresh] = array[fresh]
        filled[offset:offset + array.shape[0]] = True
        expected = max(expected, offset + array.shape[0])
    signal = Signal(topic, rate, blocks.channels, blocks.units, 0.0, data, tuple(gaps))
    return t_first, signal


def _grid_wrenches(reader: _Reader, topic: str, stamps: list[int], rows: list[list[float]]) -> tuple[int, "Signal"]:
    order = np.argsort(stamps, kind="stable")
    stamps_arr = np.asarray(stamps, dtype=np.int64)[order]
    values = np.asarray(rows, dtype=float)[order]
    if len(stamps_arr) < 2:
        reader.defect(topic, "fewer than 2 WrenchStamped samples: cannot infer the sampling rate")
        return int(stamps_arr[0]), Signal(topic, 1.0, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, 0.0, values)
    steps = np.diff(stamps_arr)
    period = float(np.median(steps[steps > 0])) if (steps > 0).any() else 1e6
    # Stamps jitter: step from sample to sample in whole periods (a step of < half a
    # period is an overlap), so jitter never accumulates into a drift.
    step_slots = np.rint(steps / period).astype(np.int64)
    slots = np.concatenate([[0], np.cumsum(step_slots)])
    duplicate = np.concatenate([[False], step_slots == 0])
    if slots[-1] > 0:
        period = float(np.polyfit(slots[~duplicate], stamps_arr[~duplicate] - stamps_arr[0], 1)[0])
    total = int(slots[-1]) + 1
    data = np.full((total, 6), np.nan)
    if duplicate.any():
        first = int(np.flatnonzero(duplicate)[0])
        reader.defect(f"{topic} {_seconds(int(stamps_arr[first]))}",
                      f"{int(duplicate.sum())} WrenchStamped samples overlap earlier ones (same stamp slot)")
    data[slots[~duplicate]] = values[~duplicate]
    gaps = []
    jumps = np.flatnonzero(step_slots > 1)
    for j in jumps:
        missing = int(slots[j + 1] - slots[j] - 1)
        gaps.append(((slots[j] + 1) * period / 1e9, missing * period / 1e9))
        reader.defect(f"{topic} {_seconds(int(stamps_arr[j]))}", f"gap of {missing} samples ({missing * period / 1e9:.4f} s)")
    return int(stamps_arr[0]), Signal(topic, 1e9 / period, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, 0.0, data, tuple(gaps))


def _check_metadata(reader: _Reader, run: RunFile | None) -> dict[str, str]:
    metadata = reader.metadata
    if metadata is None:
        reader.defect("metadata", "no 'recording' metadata record")
        return {}
    for key in REQUIRED_METADATA["all"]:
        if key not in metadata:
            reader.defect("metadata", f"missing required key {key!r}")
    task = metadata.get("task", run.task if run else "")
    for key in REQUIRED_METADATA.get(task, ()):
        if key not in metadata:
            reader.defect("metadata", f"missing required key {key!r} for task {task!r}")
    if run is not None:
        for key, expected in (("subject", run.subject), ("task", run.task), ("condition", run.condition)):
            if key in metadata and metadata[key] != expected:
                reader.defect("metadata", f"{key} is {metadata[key]!r} but the file name says {expected!r}")
        if "run" in metadata:
            if not metadata["run"].strip().isdigit():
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


def read_run(path: str | Path, run: RunFile | None = None) -> Recording:
    """Read one run file into a Recording; problems are listed in ``defects``, never raised."""
    path = Path(path)
    if run is None:
        run, _ = parse_run_filename(path)
    reader = _Reader(path, run)
    reader.read()
    metadata = _check_metadata(reader, run)
    task = run.task if run else metadata.get("task", "")
    starts: dict[str, int] = {}
    signals: dict[str, Signal] = {}
    for topic, blocks in reader.blocks.items():
        if blocks.starts:
            starts[topic], signals[topic] = _grid_blocks(reader, topic, blocks)
    for topic, (stamps, rows) in reader.wrenches.items():
        if topic in signals:
            reader.defect(topic, "recorded both as SampleBlock and as WrenchStamped")
            continue
        starts[topic], signals[topic] = _grid_wrenches(reader, topic, stamps, rows)
    for topic in REQUIRED_TOPICS.get(task, ()):
        if topic not in signals and topic not in reader.bad_messages:
            reader.defect(topic, f"missing required topic {topic} for task {task!r}")
    if "/force" in signals:
        missing = [c for c in FORCE_CHANNELS[:3] if c not in signals["/force"].channels]
        if missing:
            reader.defect("/force", f"missing channels {missing}: expected {list(FORCE_CHANNELS)}")
    reference = "/force" if task == "grasp" else "/fsr"
    origin = starts.get(reference, min(starts.values(), default=0))
    for topic, signal in list(signals.items()):
        shift = (starts[topic] - origin) / 1e9
        gaps = tuple((s + shift, d) for s, d in signal.gaps)
        signals[topic] = Signal(signal.topic, signal.rate_hz, signal.channels, signal.units, shift, signal.data, gaps)
        bad = int((~np.isfinite(signal.data)).sum()) - sum(int(round(d * signal.rate_hz)) * signal.data.shape[1] for _, d in signal.gaps)
        if bad > 0:
            reader.defect(topic, f"{bad} non-finite sample values (null, NaN or inf)")
    for topic in sorted(reader.ignored):
        reader.defect(topic, "unknown topic, ignored", fatal=False)
    events = sorted((Event((t - origin) / 1e9, kind, label) for t, kind, label in reader.events), key=lambda e: e.t_s)
    return Recording(
        path=path,
        subject=run.subject if run else metadata.get("subject", ""),
        task=task,
        condition=run.condition if run else metadata.get("condition", ""),
        run=run.run if run else int(metadata["run"]) if metadata.get("run", "").isdigit() else 0,
        metadata=metadata,
        signals=signals,
        events=events,
        defects=reader.defects,
        ignored_topics=sorted(reader.ignored),
    )
