"""MCAP files taken apart by the specification's byte layout, independently of the reader under
test: where each record is, and CRCs recomputed after a test damaged something on purpose."""
from __future__ import annotations

import struct
import zlib

CHUNK, MESSAGE, METADATA, ATTACHMENT, CHUNK_INDEX, STATISTICS, SUMMARY_OFFSET, DATA_END = 6, 5, 12, 9, 8, 11, 14, 15
FOOTER_SIZE = 9 + 20  # opcode, length, summary start, summary offset start, summary CRC


def record_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each top-level record after the magic; stops at a length that overruns the data."""
    spans, pos = [], 8
    while pos + 9 <= len(data):
        end = pos + 9 + struct.unpack_from("<Q", data, pos + 1)[0]
        if end > len(data):
            break
        spans.append((pos, end))
        pos = end
    return spans


def offsets(data: bytes, opcode: int) -> list[int]:
    return [start for start, _ in record_spans(data) if data[start] == opcode]


def footer_offset(data: bytes) -> int:
    return len(data) - 8 - FOOTER_SIZE


def refresh_crcs(data: bytes, data_end: int, data_section: bool = True) -> bytes:
    """``data`` with the data-section CRC in the data end record at ``data_end`` recomputed (or
    set to 0, absent, if not ``data_section``) and the summary CRC recomputed."""
    data = bytearray(data)
    struct.pack_into("<I", data, data_end + 9, zlib.crc32(data[:data_end]) if data_section else 0)
    footer = footer_offset(data)
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0] or footer
    struct.pack_into("<I", data, footer + 25, zlib.crc32(data[summary_start:footer + 25]))
    return bytes(data)
