"""A demo grasp run written out again in the formats labs record in, and how to compare imports with it.

The known content is a run of ``fingergait demo-data`` (subject A, rhythm, run 1: force at
500 Hz, EMG at 1 kHz, ten grasp-and-lift trials); each test writes it in one format with that
format's reference writer, imports it, and checks the values and the grasp analysis against it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline import demo_grasp, grasp
from pipeline.rawio import Recording, read_run
from pipeline.stage import StageContext

GRASP_METADATA = {"object_mass_g": "300", "grip_axis": "x", "load_axis": "z"}


def demo_grasp_run(root: Path) -> Recording:
    """The known content: one demo grasp run (no EMG lag, so /force and /emg start together)."""
    written = demo_grasp._write_run(Path(root), "A", "rhythm", 1, 300, 0)
    recording = read_run(Path(root) / written["file"])
    assert recording.defects == [] and recording.signals["/emg"].start_s == 0.0
    return recording


def grip_device_metadata(recording: Recording) -> dict[str, str]:
    return {key: recording.metadata[key] for key in GRASP_METADATA}


def write_sidecar(path: Path, body: dict) -> Path:
    path.write_text(json.dumps(body), encoding="utf-8")
    return path


def assert_within(actual: np.ndarray, expected: np.ndarray, resolution) -> None:
    """Every value within half a step of the file's resolution (per channel) of the known content."""
    assert actual.shape == expected.shape
    worst = np.max(np.abs(actual - expected), axis=0)
    assert np.all(worst <= np.asarray(resolution) / 2 * (1 + 1e-6) + 1e-12), (worst, resolution)


def grasp_results(recording: Recording) -> list[dict]:
    params = grasp.Params()
    return grasp.analyse_run(recording, params, grasp.timelock_grid(params)).precontact


def assert_same_grasp_analysis(imported: Recording, original: Recording, rtol: float = 1e-3) -> None:
    """The grasp stage's per-run analysis finds the same trials and pre-contact EMG in the import."""
    ours, theirs = grasp_results(imported), grasp_results(original)
    assert len(ours) == len(theirs) == 20
    for mine, known in zip(ours, theirs):
        assert (mine["trial"], mine["muscle"], mine["excluded"]) == (known["trial"], known["muscle"], known["excluded"])
        assert abs(mine["contact_onset_s"] - known["contact_onset_s"]) <= 0.002  # one force sample
        assert np.isclose(mine["precontact_mean"], known["precontact_mean"], rtol=rtol, atol=1e-4)


def run_grasp_stage(raw: Path, out: Path) -> Path:
    """The whole grasp stage over an imported study; returns its precontact.csv."""
    grasp.run(StageContext(raw=raw, out=out))
    return out / "derived" / "grasp" / "precontact.csv"
