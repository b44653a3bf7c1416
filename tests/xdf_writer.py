"""A small XDF 1.0 writer after the published specification (github.com/sccn/xdf, wiki
"Specifications"): the magic ``XDF:``, then chunks of [NumLengthBytes: 1, 4 or 8][Length, that many
bytes, little endian, counting the tag and content][Tag: uint16][Content].  Tags: 1 FileHeader
(XML), 2 StreamHeader (StreamId uint32 + XML), 3 Samples (StreamId, a variable-length sample
count, then per sample a TimeStampBytes byte of 0 or 8, the double stamp, and the values:
little-endian numbers, or a variable-length length and bytes per string), 4 ClockOffset
(StreamId, CollectionTime double in the stream's clock, OffsetValue double to the recorder's
clock), 5 Boundary (16 bytes), 6 StreamFooter (StreamId + XML).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from xml.sax.saxutils import escape

import numpy as np

BOUNDARY_UUID = bytes.fromhex("43A5467314DF4D0E959AD6FB4F3A8E3D")
_FORMATS = {"float32": "<f4", "double64": "<f8", "int32": "<i4", "int16": "<i2"}


def _varlen(value: int) -> bytes:
    if value < 256:
        return b"\x01" + struct.pack("<B", value)
    if value < 2 ** 32:
        return b"\x04" + struct.pack("<I", value)
    return b"\x08" + struct.pack("<Q", value)


def chunk(tag: int, content: bytes) -> bytes:
    return _varlen(len(content) + 2) + struct.pack("<H", tag) + content


@dataclass
class Stream:
    stream_id: int
    name: str
    kind: str
    rate_hz: float          # 0 for irregular (marker) streams
    channel_format: str     # float32, double64, int32, int16 or string
    labels: list[str]
    units: list[str]
    stamps: np.ndarray      # in the stream's own clock
    values: list | np.ndarray   # (samples, channels), or a list of strings for a marker stream
    offsets: list[tuple[float, float]] = field(default_factory=list)  # (collection time, offset value)
    can_drop_samples: bool = False  # desc/synchronization/can_drop_samples (video, HMDs): pyxdf does not dejitter it

    def header(self) -> bytes:
        channels = "".join(f"<channel><label>{escape(l)}</label><unit>{escape(u)}</unit><type>{escape(self.kind)}</type></channel>"
                           for l, u in zip(self.labels, self.units))
        synchronization = ("<synchronization><can_drop_samples>true</can_drop_samples></synchronization>"
                           if self.can_drop_samples else "")
        xml = (f'<?xml version="1.0"?><info><name>{escape(self.name)}</name><type>{escape(self.kind)}</type>'
               f"<channel_count>{len(self.labels)}</channel_count><nominal_srate>{self.rate_hz:g}</nominal_srate>"
               f"<channel_format>{self.channel_format}</channel_format><source_id>{self.name}-1</source_id>"
               f"<version>1.1</version><created_at>{self.stamps[0] - 1:.6f}</created_at>"
               f"<uid>{self.stream_id:08d}</uid><desc><channels>{channels}</channels>{synchronization}</desc></info>")
        return chunk(2, struct.pack("<I", self.stream_id) + xml.encode())

    def samples(self, start: int, stop: int) -> bytes:
        body = [struct.pack("<I", self.stream_id), _varlen(stop - start)]
        for i in range(start, stop):
            body.append(b"\x08" + struct.pack("<d", self.stamps[i]))
            if self.channel_format == "string":
                text = self.values[i].encode()
                body.append(_varlen(len(text)) + text)
            else:
                body.append(np.asarray(self.values[i], dtype=_FORMATS[self.channel_format]).tobytes())
        return chunk(3, b"".join(body))

    def footer(self) -> bytes:
        offsets = "".join(f"<offset><time>{t:.6f}</time><value>{v:.9f}</value></offset>" for t, v in self.offsets)
        xml = (f'<?xml version="1.0"?><info><first_timestamp>{self.stamps[0]:.9f}</first_timestamp>'
               f"<last_timestamp>{self.stamps[-1]:.9f}</last_timestamp><sample_count>{len(self.stamps)}</sample_count>"
               f"<clock_offsets>{offsets}</clock_offsets></info>")
        return chunk(6, struct.pack("<I", self.stream_id) + xml.encode())


def write_xdf(path, streams: list[Stream], samples_per_chunk: int = 250) -> None:
    """Headers, then the streams' samples interleaved chunk by chunk with their clock offsets, then footers."""
    parts = [b"XDF:", chunk(1, b'<?xml version="1.0"?><info><version>1.0</version></info>')]
    parts += [s.header() for s in streams]
    positions = {s.stream_id: 0 for s in streams}
    offset_index = {s.stream_id: 0 for s in streams}
    while any(positions[s.stream_id] < len(s.stamps) for s in streams):
        for stream in streams:
            start = positions[stream.stream_id]
            if start >= len(stream.stamps):
                continue
            stop = min(start + samples_per_chunk, len(stream.stamps))
            parts.append(stream.samples(start, stop))
            positions[stream.stream_id] = stop
            # clock offsets measured up to the newest sample written
            while (offset_index[stream.stream_id] < len(stream.offsets)
                   and stream.offsets[offset_index[stream.stream_id]][0] <= stream.stamps[stop - 1]):
                t, v = stream.offsets[offset_index[stream.stream_id]]
                parts.append(chunk(4, struct.pack("<Idd", stream.stream_id, t, v)))
                offset_index[stream.stream_id] += 1
        parts.append(chunk(5, BOUNDARY_UUID))
    for stream in streams:
        for t, v in stream.offsets[offset_index[stream.stream_id]:]:
            parts.append(chunk(4, struct.pack("<Idd", stream.stream_id, t, v)))
    parts += [s.footer() for s in streams]
    with open(path, "wb") as out:
        out.write(b"".join(parts))
