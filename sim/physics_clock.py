"""The simulations' physics steps, with their CPU time counted for the main job's benchmark.

``step(model, data, nstep)`` is ``mujoco.mj_step``.  Where the environment variable
FINGERGAIT_PHYSICS_CLOCK names a folder (bench/bench_main_job.py sets it for the run it times),
each call's thread CPU time is added up and written to ``<folder>/<pid>-<token>.txt`` whenever another
``FLUSH_S`` has accumulated and when the process ends (the run's at exit, a multiprocessing
worker's through multiprocessing's own exit finalizers: a forked worker skips ``atexit``): the bare
physics CPU of every step a run simulates, in every process, against which the run's whole CPU
time is set.  The calls are one control period each (5-24 ms of simulated time), so the clock's
own cost, two clock reads per call, is small beside the step.
"""
from __future__ import annotations

import atexit
import multiprocessing.util
import os
import threading
import time
import uuid
from pathlib import Path

import mujoco

FLUSH_S = 0.2
_FOLDER = os.environ.get("FINGERGAIT_PHYSICS_CLOCK")


class _Clock:
    """The process's count, over all its threads (a run steps several stages' simulations in threads)."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.folder, self.lock = folder, threading.Lock()
        self.reset()

    def reset(self) -> None:
        """A new count and file: the process's own (a forked child starts here; a token, since pids are reused)."""
        self.seconds, self.written = 0.0, 0.0
        self.path = self.folder / f"{os.getpid()}-{uuid.uuid4().hex[:8]}.txt"

    def __call__(self, model, data, nstep: int = 1) -> None:
        start = time.thread_time()
        mujoco.mj_step(model, data, nstep)
        elapsed = time.thread_time() - start
        with self.lock:
            self.seconds += elapsed
            due = self.seconds - self.written >= FLUSH_S
        if due:
            self.flush()

    def flush(self) -> None:
        with self.lock:
            if self.seconds > self.written:
                self.path.write_text(f"{self.seconds!r}\n")
                self.written = self.seconds


def _clocked_step(folder: Path):
    clock = _Clock(folder)
    atexit.register(clock.flush)
    os.register_at_fork(after_in_child=clock.reset)  # a forked child counts its own steps, in its own file
    multiprocessing.util.register_after_fork(
        clock, lambda clock: multiprocessing.util.Finalize(clock, clock.flush, exitpriority=0))
    return clock


step = _clocked_step(Path(_FOLDER)) if _FOLDER else mujoco.mj_step
