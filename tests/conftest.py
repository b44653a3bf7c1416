"""Shared fixtures: small valid runs and studies in the raw data contract, written with RunWriter.

Each fixture returns a function so a test can write as many runs as it needs,
and states exactly what it wrote (``WrittenRun``), so a test can check a reader
against the values that went in rather than against the reader itself.
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from pipeline.layout import run_path
from pipeline.rawio import FORCE_CHANNELS, RunWriter

T0_NS = 1_700_000_000_000_000_000
FSR_CHANNELS = ("thumb", "index", "middle", "ring")
EMG_CHANNELS = ("AbPB", "AdP")
FINGERGAIT = Path(sys.executable).parent / "fingergait"


@dataclass
class WrittenRun:
    """What a fixture wrote: per topic (t0_ns, rate_hz, channels, units, data); wrench stamps if ROS 2."""

    path: Path
    metadata: dict[str, str]
    topics: dict[str, tuple[int, float, tuple[str, ...], tuple[str, ...], np.ndarray]] = field(default_factory=dict)
    wrench_stamps_ns: np.ndarray | None = None


def _with_overrides(values: dict[str, str], overrides: dict | None) -> dict[str, str]:
    """``values`` with single keys replaced; an override of None drops the key."""
    values = dict(values)
    for key, value in (overrides or {}).items():
        if value is None:
            values.pop(key, None)
        else:
            values[key] = str(value)
    return values


def grasp_metadata(subject: str, condition: str, run: int, overrides: dict | None = None) -> dict[str, str]:
    return _with_overrides({"subject": subject, "task": "grasp", "condition": condition, "run": str(run),
                            "object_mass_g": "300", "grip_axis": "x", "load_axis": "z"}, overrides)


def rotate_metadata(subject: str, condition: str, run: int, overrides: dict | None = None) -> dict[str, str]:
    return _with_overrides({"subject": subject, "task": "rotate", "condition": condition, "run": str(run),
                            "object_diameter_mm": "65"}, overrides)


def _write_grasp_run(root: Path, subject: str = "A", condition: str = "rhythm", run: int = 1, *,
                     compression: str = "zstd", chunked: bool = True, force_encoding: str = "json",
                     duration_s: float = 1.0, force_rate_hz: float = 500.0, emg_rate_hz: float = 1000.0,
                     emg_delay_ns: int = 0, seed: int = 0, metadata: dict | None = None) -> WrittenRun:
    """A valid grasp run; ``force_encoding`` "ros2" writes /force as jittered WrenchStamped samples.

    ``metadata`` replaces single keys of the default record (a value of None drops the key).
    """
    rng = np.random.default_rng(seed)
    path = run_path(Path(root), subject, "grasp", condition, run)
    values = grasp_metadata(subject, condition, run, metadata)
    n_force, n_emg = int(duration_s * force_rate_hz), int(duration_s * emg_rate_hz)
    force = rng.normal(0.0, 2.0, size=(n_force, 6))
    emg = rng.normal(0.0, 0.05, size=(n_emg, 2))
    written = WrittenRun(path, values)
    with RunWriter(path, compression=compression, chunked=chunked, chunk_size=4096) as writer:
        writer.metadata(values)
        units = ("N",) * 3 + ("N*m",) * 3
        if force_encoding == "ros2":
            period_ns = 1e9 / force_rate_hz
            # Driver stamps jitter by up to a fifth of a period around the nominal grid.
            jitter = rng.uniform(-0.2, 0.2, size=n_force) * period_ns
            jitter[0] = 0.0
            stamps = (T0_NS + np.arange(n_force) * period_ns + jitter).astype(np.int64)
            writer.wrench("/force", stamps, force)
            written.wrench_stamps_ns = stamps
        else:
            writer.samples("/force", T0_NS, force_rate_hz, FORCE_CHANNELS, units, force)
        writer.samples("/emg", T0_NS + emg_delay_ns, emg_rate_hz, EMG_CHANNELS, ("mV", "mV"), emg)
        writer.event(T0_NS + 250_000_000, "bell", "lift")
    written.topics["/force"] = (T0_NS, force_rate_hz, FORCE_CHANNELS, units, force)
    written.topics["/emg"] = (T0_NS + emg_delay_ns, emg_rate_hz, EMG_CHANNELS, ("mV", "mV"), emg)
    return written


def _write_rotate_run(root: Path, subject: str = "A", condition: str = "d65", run: int = 1, *,
                      compression: str = "zstd", chunked: bool = True, duration_s: float = 2.0,
                      rate_hz: float = 50.0, seed: int = 0, metadata: dict | None = None) -> WrittenRun:
    """A valid rotate run: /fsr of the four fingers in V."""
    rng = np.random.default_rng(seed)
    path = run_path(Path(root), subject, "rotate", condition, run)
    values = rotate_metadata(subject, condition, run, metadata)
    fsr = np.abs(rng.normal(0.5, 0.3, size=(int(duration_s * rate_hz), 4)))
    with RunWriter(path, compression=compression, chunked=chunked, chunk_size=4096) as writer:
        writer.metadata(values)
        writer.samples("/fsr", T0_NS, rate_hz, FSR_CHANNELS, ("V",) * 4, fsr)
    return WrittenRun(path, values, {"/fsr": (T0_NS, rate_hz, FSR_CHANNELS, ("V",) * 4, fsr)})


def _make_study(root: Path, subjects=("A", "B"), tasks=("grasp", "rotate"), participants=None,
                name: str = "test study") -> Path:
    """A clean study: one grasp and/or one rotate run per subject; participants.tsv lists ``participants``
    (default: the subjects) and dataset_description.json has ``name``."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    for index, subject in enumerate(subjects):
        if "grasp" in tasks:
            _write_grasp_run(root, subject, seed=index)
        if "rotate" in tasks:
            _write_rotate_run(root, subject, seed=index)
    _write_study_files(root, subjects if participants is None else participants, name)
    return root


def _write_study_files(root: Path, participants, name: str = "test study") -> None:
    (root / "dataset_description.json").write_text(json.dumps({"Name": name, "License": "CC0-1.0"}))
    (root / "participants.tsv").write_text(
        "participant_id\tage\n" + "".join(f"sub-{label}\t30\n" for label in participants))


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """The installed ``fingergait`` command, as a user runs it."""
    return subprocess.run([str(FINGERGAIT), *map(str, args)], capture_output=True, text=True, timeout=timeout)


# The helpers are stateless functions, so session scope lets module-scoped fixtures use them too.
@pytest.fixture(scope="session")
def write_grasp_run():
    return _write_grasp_run


@pytest.fixture(scope="session")
def write_rotate_run():
    return _write_rotate_run


@pytest.fixture(scope="session")
def make_study():
    return _make_study


@pytest.fixture(scope="session")
def fingergait_cli():
    return run_cli
