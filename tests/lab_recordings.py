"""A demo grasp run written out again in the formats labs record in, and how to compare imports with it.

The known content is a run of ``fingergait demo-data`` (subject A, rhythm, run 1: force at
500 Hz, EMG at 1 kHz, ten grasp-and-lift trials); each test writes it in one format with that
format's reference writer, imports it, and checks the values and the grasp analysis against it.
"""
from __future__ import annotations

import json
from pathlib import Path

import edfio
import numpy as np

from pipeline import demo_grasp, grasp, grasp_trials
from pipeline.rawio import FORCE_CHANNELS, Recording, read_run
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
    return grasp_trials.analyse_run(recording, params, grasp_trials.timelock_grid(params)).precontact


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


FORCE_RANGE = {"Fx": (-10, 10), "Fy": (-10, 10), "Fz": (-10, 10), "Tx": (-100, 100), "Ty": (-100, 100), "Tz": (-100, 100)}
EMG_RANGE_MV = (-2.5, 2.5)


def resolution(physical: tuple[float, float], digital: tuple[int, int]) -> float:
    return (physical[1] - physical[0]) / (digital[1] - digital[0])


def write_edf_plus(path, recording, bdf: bool = False, emg_unit: str = "mV"):
    """/force as Fx..Fz in N and Tx..Tz in N*mm; /emg in ``emg_unit``; two annotations (EDF+ only)."""
    signal_class, digital = (edfio.BdfSignal, (-8388608, 8388607)) if bdf else (edfio.EdfSignal, (-32768, 32767))
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    scale = {"mV": 1.0, "V": 1e-3, "uV": 1e3}[emg_unit]
    signals = [signal_class(force.channel(c) * (1e3 if c.startswith("T") else 1.0), force.rate_hz, label=c,
                            physical_dimension="Nmm" if c.startswith("T") else "N", physical_range=FORCE_RANGE[c],
                            digital_range=digital) for c in FORCE_CHANNELS]
    n_emg = int(force.n_samples * emg.rate_hz / force.rate_hz)  # EDF signals span the same records
    signals += [signal_class(emg.channel(m)[:n_emg] * scale, emg.rate_hz, label=m, physical_dimension=emg_unit,
                             physical_range=tuple(v * scale for v in EMG_RANGE_MV), digital_range=digital)
                for m in emg.channels]
    annotations = None if bdf else [edfio.EdfAnnotation(1.0, None, "bell"), edfio.EdfAnnotation(5.5, 0.25, "lift")]
    # edfio wants whole data records: the demo's 15496 force samples are 30.992 s, a 8 ms record divides it
    (edfio.Bdf if bdf else edfio.Edf)(signals, annotations=annotations, data_record_duration=0.008).write(path)
    resolutions = {c: resolution(FORCE_RANGE[c], digital) / (1e3 if c.startswith("T") else 1.0) for c in FORCE_CHANNELS}
    resolutions.update({m: resolution(EMG_RANGE_MV, digital) for m in emg.channels})
    return resolutions
