"""pipeline.allocator: freed run-sized arrays are reused, not faulted in anew (glibc only)."""
from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# Allocates and fills five 8 MB arrays (a run's channels), frees them, 40 times, and prints the
# page faults of the last 39 rounds; argv[1] "keep" sets the allocator first, "cli" runs a
# fingergait command first (a validate of a folder that is not there: refused at once).
_ROUNDS = """
import json, resource, sys
import numpy as np
from pipeline.allocator import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "keep" else None
if sys.argv[1] == "cli":
    from fingergait.cli import main
    main(["validate", "/no-such-study"])
def one_run():
    arrays = [np.ones(1_000_000) for _ in range(5)]
    return sum(a.sum() for a in arrays)
one_run()
start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(39):
    one_run()
print(json.dumps({"kept": kept, "faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start}))
"""


def _rounds(mode: str) -> dict:
    done = subprocess.run([sys.executable, "-c", _ROUNDS, mode], cwd=REPO, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])  # the command's own output comes first


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt's thresholds are glibc's")
def test_freed_arrays_are_reused_instead_of_faulted_in_again():
    default, kept = _rounds("default"), _rounds("keep")
    # A round is 5 x 1953 pages of 4 KiB.  glibc's default raises its mmap threshold past 8 MB after
    # the first free, but trims the heap top back to the kernel at a round's end, so each round
    # faults pages in again (here about 2 200 a round); with the thresholds set no round faults a page in.
    assert kept["kept"] is True
    assert kept["faults"] < 100
    assert default["faults"] > 39 * 1000


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt's thresholds are glibc's")
def test_every_fingergait_command_sets_the_allocator_first():
    assert _rounds("cli")["faults"] < 100
