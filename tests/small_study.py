"""Small studies cut from the demo, stage settings small enough for end-to-end tests, and what
those tests share across a test session.

The end-to-end tests (run, kill, output folder, no GL, dvc, scale-out) exercise the same study
shapes and the same tiny settings; the demo studies, one complete tiny run and the reproduced
DVC repository are built once per session (``session_folder``) and read by every xdist worker."""
from __future__ import annotations

import fcntl
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest
import yaml

from pipeline.demo import write_demo_study

# Every simulation and fit stage cut to seconds; the analysis stages keep their defaults.
TINY_PARAMS = {
    "cpg": {"population": 8, "generations": 3, "initial_samples": 32, "check_starts": 2, "figure_cycles": 1},
    "fingertip": {"duration_s": 6.0, "filmstrip_frames": 2, "figure_window_s": [2.0, 6.0]},
    "disturbance": {"start_s": 3.0, "end_s": 4.0, "duration_s": 6.0, "before_window_s": 2.0,
                    "figure_window_s": [1.0, 6.0], "phase_map_onsets": 2},
    "size_sweep": {"rotate_diameters_mm": [50.0], "lift_diameters_mm": [50.0], "duration_s": 23.0,
                   "settle_cycles": 0},
    "robot_hand": {"duration_s": 3.0, "filmstrip_frames": 2},
}


def session_folder(tmp_path_factory, name: str, build: Callable[[Path], None]) -> Path:
    """The folder ``build`` fills, built once per test session and shared by every xdist worker
    (under a lock: the first worker builds it, the others wait and read it).  Read it only.  A
    build that failed fails every later caller at once, with its message, instead of running again."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if base.name.startswith("popen-gw") else base  # the session's, not the worker's
    folder, done, failed = (root / f"shared-{name}{suffix}" for suffix in ("", ".done", ".failed"))
    with open(root / f"shared-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if failed.exists():
            pytest.fail(f"building the shared {name} failed earlier in this session:\n{failed.read_text()}")
        if not done.exists():
            try:
                build(folder)
            except BaseException as error:
                failed.write_text(f"{type(error).__name__}: {error}"[-3000:])
                raise
            done.touch()
    return folder


def demo_study(tmp_path_factory, seed: int) -> Path:
    """The demo study of ``seed`` (``fingergait demo-data``), written once per test session."""
    return session_folder(tmp_path_factory, f"demo-{seed}", lambda folder: write_demo_study(folder, seed=seed))


def cut_study(dest: Path, demo: Path, rotate_subjects=("A", "B"), grasp_subjects=("A",),
              grasp_runs: str = "*") -> Path:
    """A study at ``dest`` with the ``demo`` study's rotate runs of ``rotate_subjects`` and the grasp
    runs (file-name glob ``grasp_runs``, e.g. ``*run-01*``) of ``grasp_subjects``."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(demo / "dataset_description.json", dest)
    subjects = sorted(set(rotate_subjects) | set(grasp_subjects))
    (dest / "participants.tsv").write_text("participant_id\n" + "".join(f"sub-{s}\n" for s in subjects))
    for subject in subjects:
        folder = dest / f"sub-{subject}"
        folder.mkdir()
        files = []
        if subject in rotate_subjects:
            files += (demo / f"sub-{subject}").glob("*_task-rotate_*.mcap")
        if subject in grasp_subjects:
            files += (demo / f"sub-{subject}").glob(f"*_task-grasp_{grasp_runs}.mcap")
        for run in sorted(files):
            shutil.copy(run, folder)
    return dest


def tiny_run(tmp_path_factory) -> Path:
    """One complete ``fingergait run --jobs 1`` of the one-subject study (A: the rotate run and the
    first grasp run of each condition) with TINY_PARAMS, shared by the end-to-end tests: the folder
    holds ``raw/``, ``tiny.yaml``, ``out/``, the run's ``stderr.txt`` and ``seconds.txt`` (its wall time)."""
    def build(folder: Path) -> None:
        cut_study(folder / "raw", demo_study(tmp_path_factory, 1), rotate_subjects=("A",), grasp_runs="*run-01")
        (folder / "tiny.yaml").write_text(yaml.safe_dump(TINY_PARAMS))
        command = [sys.executable, "-m", "fingergait.cli", "run", str(folder / "raw"), "--out", str(folder / "out"),
                   "--params", str(folder / "tiny.yaml"), "--jobs", "1"]
        # Twice, the second timed: the first fills numba's and matplotlib's caches (a fresh clone has
        # none), as every run the tests time against this one finds them.
        for _ in range(2):
            started = time.perf_counter()
            result = subprocess.run(command, capture_output=True, text=True)
            assert result.returncode == 0, result.stderr[-3000:]
        (folder / "seconds.txt").write_text(f"{time.perf_counter() - started:.3f}\n")
        (folder / "stderr.txt").write_text(result.stderr)
    return session_folder(tmp_path_factory, "tiny-run", build)
