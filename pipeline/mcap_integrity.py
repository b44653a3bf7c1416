"""What an MCAP file says about itself (its CRCs and summary) against what was read from it.

``rawio``'s reader notes in a ``Seen`` where each chunk, metadata record and attachment
was, how many messages each channel had and their time range; ``check`` then verifies the
data-section and summary CRCs (0 means absent) and reconciles the summary's Statistics and
its chunk, metadata and attachment indexes with those notes.  Every difference is an error:
a chunk whose opcode byte is damaged is skipped like any unknown record (as the MCAP spec
says), and only the summary can tell that it was there.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Callable

OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA_INDEX = 8, 10, 11, 13
_FOOTER = struct.Struct("<QQI")
_STATISTICS = struct.Struct("<QHIIIIQQ")
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")  # message start and end time, chunk offset and length
_OFFSET_LENGTH = struct.Struct("<QQ")


def seconds(ns: int) -> str:
    return f"t={ns / 1e9:.6f} s"


@dataclass
class Seen:
    """What the reader found, for the comparison with the summary."""

    message_counts: dict[int, int] = field(default_factory=dict)  # channel id -> messages
    first_time: int = 1 << 64
    last_time: int = -1
    topics: dict[int, str] = field(default_factory=dict)  # channel id -> topic
    chunks: dict[int, tuple[int, int]] = field(default_factory=dict)  # offset -> its message start, end time
    metadata: dict[int, str] = field(default_factory=dict)  # offset -> name
    attachments: dict[int, str] = field(default_factory=dict)  # offset -> name
    unknown: dict[int, list] = field(default_factory=dict)  # opcode -> [where the first is, how many]
    data_end: tuple[int, int] | None = None  # its offset, the data section CRC it holds
    summary: list[tuple[int, int, memoryview]] = field(default_factory=list)  # (offset, opcode, body)

    def unknown_record(self, where: str, opcode: int) -> None:
        self.unknown.setdefault(opcode, [where, 0])[1] += 1


Report = Callable[[str, str], None]  # (where, problem) of an error


def _string(body: memoryview, pos: int) -> tuple[str, int]:
    (length,) = struct.unpack_from("<I", body, pos)
    if pos + 4 + length > len(body):
        raise ValueError("a string runs past the end of the record")
    return str(body[pos + 4:pos + 4 + length], "utf-8"), pos + 4 + length


def _parse(opcode: int, body: memoryview):
    """An index or statistics record's fields (struct.error, ValueError or UnicodeDecodeError if corrupt)."""
    if opcode == OP_CHUNK_INDEX:
        return _CHUNK_INDEX_HEAD.unpack_from(body)
    if opcode == OP_METADATA_INDEX:
        offset, _ = _OFFSET_LENGTH.unpack_from(body)
        return offset, _string(body, 16)[0]
    if opcode == OP_ATTACHMENT_INDEX:
        offset, _ = _OFFSET_LENGTH.unpack_from(body)
        return offset, _string(body, 40)[0]
    counts_start = _STATISTICS.size + 4
    (map_length,) = struct.unpack_from("<I", body, _STATISTICS.size)
    if counts_start + map_length > len(body) or map_length % 10:
        raise ValueError("its channel message counts run past the end of the record")
    counts = dict(struct.iter_unpack("<HQ", body[counts_start:counts_start + map_length]))
    return _STATISTICS.unpack_from(body) + (counts,)


def check(seen: Seen, data: memoryview, footer_offset: int, footer: memoryview, report: Report) -> None:
    """CRCs and summary of a file whose structure is intact up to its closing magic."""
    if len(footer) < _FOOTER.size:
        report(f"byte {footer_offset}", f"footer record of {len(footer)} bytes: expected {_FOOTER.size}")
        return
    summary_start, _, summary_crc = _FOOTER.unpack_from(footer)
    if seen.data_end is None:
        report(f"byte {footer_offset}", "no data end record before the summary: expected one (MCAP spec), "
                                        "so the data section's CRC cannot be checked")
    else:
        offset, crc = seen.data_end
        if crc and zlib.crc32(data[:offset]) != crc:
            report(f"bytes 0 to {offset}", "the data section's CRC does not match its data end record: a record "
                                           "in it is corrupt (records outside chunks, such as the 'recording' "
                                           "metadata, have no other check)")
    start = summary_start or footer_offset
    if start > footer_offset:
        report(f"byte {footer_offset}", f"footer says the summary starts at byte {summary_start}, after the footer")
        return
    if summary_crc and zlib.crc32(data[start:footer_offset + 9 + 16]) != summary_crc:
        report(f"byte {start}", "the summary's CRC does not match the footer's: the summary is corrupt "
                                "(so it was not compared with the data)")
        return
    _reconcile(seen, report)


def _reconcile(seen: Seen, report: Report) -> None:
    parsed: dict[int, list] = {OP_CHUNK_INDEX: [], OP_METADATA_INDEX: [], OP_ATTACHMENT_INDEX: [], OP_STATISTICS: []}
    for offset, opcode, body in seen.summary:
        try:
            parsed[opcode].append(_parse(opcode, body))
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            name = {OP_CHUNK_INDEX: "chunk index", OP_METADATA_INDEX: "metadata index",
                    OP_ATTACHMENT_INDEX: "attachment index", OP_STATISTICS: "statistics"}[opcode]
            report(f"byte {offset}", f"corrupt {name} record ({exc})")
    chunk_index = {entry[2]: entry[:2] for entry in parsed[OP_CHUNK_INDEX]}
    for offset in sorted(chunk_index.keys() - seen.chunks.keys()):
        start, end = chunk_index[offset]
        report(f"byte {offset}", f"the summary's chunk index lists a chunk here (messages {seconds(start)} to "
                                 f"{seconds(end)}) but none was read: its messages are lost")
    if chunk_index:
        for offset in sorted(seen.chunks.keys() - chunk_index.keys()):
            report(f"byte {offset}", "chunk is not in the summary's chunk index")
        for offset in sorted(seen.chunks.keys() & chunk_index.keys()):
            if seen.chunks[offset] != chunk_index[offset]:
                (start, end), (index_start, index_end) = seen.chunks[offset], chunk_index[offset]
                report(f"byte {offset}", f"chunk holds messages {seconds(start)} to {seconds(end)} but the "
                                         f"summary's chunk index says {seconds(index_start)} to {seconds(index_end)}")
    for kind, index, read in (("metadata", parsed[OP_METADATA_INDEX], seen.metadata),
                              ("attachment", parsed[OP_ATTACHMENT_INDEX], seen.attachments)):
        for offset, name in index:
            if offset not in read:
                report(f"byte {offset}", f"the summary's {kind} index lists a {kind} record {name!r} here "
                                         "but none was read")
            elif read[offset] != name:
                report(f"byte {offset}", f"{kind} record named {read[offset]!r} but the summary's {kind} "
                                         f"index says {name!r}")
    statistics = parsed[OP_STATISTICS]
    if len(statistics) > 1:
        report("summary", f"{len(statistics)} statistics records: expected at most one")
    if statistics:
        _check_statistics(seen, statistics[0], report)


def _check_statistics(seen: Seen, statistics: tuple, report: Report) -> None:
    # The schema and channel counts are left alone: writers count channels registered
    # without messages, which need not appear in the data section.
    messages, _, _, attachments, metadata, chunks, start, end, counts = statistics
    read = sum(seen.message_counts.values())
    for channel in sorted(counts.keys() | seen.message_counts.keys() if counts else ()):
        found, expected = seen.message_counts.get(channel, 0), counts.get(channel, 0)
        if found != expected:
            report(seen.topics.get(channel, f"channel id {channel}"),
                   f"{found} messages read but the summary's statistics count {expected}")
    for kind, found, expected in (("messages", read, messages), ("chunks", len(seen.chunks), chunks),
                                  ("metadata records", len(seen.metadata), metadata),
                                  ("attachments", len(seen.attachments), attachments)):
        if found != expected:
            report("summary", f"{found} {kind} read in all but the summary's statistics count {expected}")
    if read and messages and (seen.first_time, seen.last_time) != (start, end):
        report("messages", f"messages span {seconds(seen.first_time)} to {seconds(seen.last_time)} but the "
                           f"summary's statistics say {seconds(start)} to {seconds(end)}")
