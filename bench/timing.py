"""Timing helpers shared by the benchmarks of bench/run.py.

The machine is shared (other engineers' jobs run beside ours), so each side of
a comparison is run in turn, alternating, and its best time kept; CPU time of
this process is kept beside wall time, since with other jobs on the cores wall
time also measures them.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Timing:
    wall_s: float
    cpu_s: float


def best_of(functions, repeats: int) -> list[Timing]:
    """Best wall and best CPU time of each function, running them in turn ``repeats`` times."""
    wall = [float("inf")] * len(functions)
    cpu = [float("inf")] * len(functions)
    for _ in range(repeats):
        for i, function in enumerate(functions):
            wall_start, cpu_start = time.perf_counter(), time.process_time()
            function()
            wall[i] = min(wall[i], time.perf_counter() - wall_start)
            cpu[i] = min(cpu[i], time.process_time() - cpu_start)
    return [Timing(w, c) for w, c in zip(wall, cpu)]


def load_note() -> str:
    """The 1-minute load average against the core count, for the printed table."""
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def timed(function):
    """(wall seconds, result) of one call."""
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result
