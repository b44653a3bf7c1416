"""Keep freed memory in the process for the next run's arrays (glibc's malloc only).

A stage reads, filters and frees arrays of a few MB, run after run.  Above glibc's mmap
threshold each such array is mapped fresh and unmapped on free, and heap tops above the trim
threshold go back to the kernel, so every run faults its pages in again: on the bench's
protobuf study (288 runs) that was about 180 000 page faults and a third of the grasp stage's
CPU time.  The largest mmap threshold ``mallopt`` takes (32 MiB on 64-bit) and a trim threshold
above it keep such blocks in the heap, where the next run reuses them.  What is kept is memory the
process already held; holes between kept blocks could still grow the heap, so the peak RSS is
measured (``peak_rss_growth_1x_to_4x``; unchanged on the bench's study).
Other C libraries (macOS, musl) keep their own policy: the call does nothing there.
"""
from __future__ import annotations

import ctypes
import platform

# mallopt's parameter numbers (glibc's malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's DEFAULT_MMAP_THRESHOLD_MAX on 64-bit systems
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Set both thresholds in this process (and so in the workers it forks later); True if glibc took them."""
    if platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    # mallopt returns 1 on success and 0 for a value it refuses.
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
