"""The simulations' physics steps, with their CPU time counted for the main job's benchmark.

``step(model, data, nstep)`` is ``mujoco.mj_step``.  Where the environment variable
FINGERGAIT_PHYSICS_CLOCK names a folder (bench/bench_main_job.py sets it for the run it times),
each call's thread CPU time is added up and written to ``<folder>/<pid>.txt`` whenever another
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
import time
from pathlib import Path

import mujoco

FLUSH_S = 0.2
_FOLDER = os.environ.get("FINGERGAIT_PHYSICS_CLOCK")


class _Clock:
    def __init__(self, folder: Path):
        self.folder = folder
        self.reset()

    def reset(self) -> None:
        self.seconds, self.written = 0.0, 0.0

    def __call__(self, model, data, nstep: int = 1) -> None:
        start = time.thread_time()
        mujoco.mj_step(model, data, nstep)
        self.seconds += time.thread_time() - start
        if self.seconds - self.written >= FLUSH_S:
            self.flush()

    def flush(self) -> None:
        if self.seconds > self.written:
            (self.folder / f"{os.getpid()}.txt").write_text(f"{self.seconds!r}\n")
            self.written = self.seconds


def _clocked_step(folder: Path):
    clock = _Clock(folder)
    atexit.register(clock.flush)
    os.register_at_fork(after_in_child=clock.reset)  # a forked child counts its own steps, in its own file
    multiprocessing.util.register_after_fork(
        clock, lambda clock: multiprocessing.util.Finalize(clock, clock.flush, exitpriority=0))
    return clock


step = _clocked_step(Path(_FOLDER)) if _FOLDER else mujoco.mj_step
