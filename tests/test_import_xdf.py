"""``fingergait import xdf``: XDF files written by the published chunk format (tests/xdf_writer.py)
with EMG on one device clock and force and markers on another, each recorded with jitter and
ClockOffset chunks.  Reference: the known true times; after pyxdf's synchronisation and
dejittering the topics must start together and the markers fall on their samples, within a sample.
"""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.import_xdf import xdf_run
from pipeline.importers import RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

from conftest import run_cli
from lab_recordings import assert_same_grasp_analysis, demo_grasp_run, grip_device_metadata, run_grasp_stage
from xdf_writer import Stream, write_xdf

TRUE_START_S = 5000.0          # the recorder's clock at the first sample of both devices
EMG_CLOCK_AHEAD_S = 250.0      # device A's clock reads true + 250 s
FORCE_CLOCK_BEHIND_S = 37.5    # device B's clock reads true - 37.5 s
MARKS = [(1.128, "contact"), (2.914, "release")]  # true seconds from the start


def _clock_offsets(stamps: np.ndarray, offset: float, rng) -> list[tuple[float, float]]:
    """One ClockOffset every 5 s of the device clock, measured with 50 us noise."""
    times = np.arange(stamps[0], stamps[-1] + 5.0, 5.0)
    return [(float(t), float(offset + rng.normal(0, 5e-5))) for t in times]


def write_recording(path, recording, emg_rate_declared: float | None = None, seed: int = 0):
    rng = np.random.default_rng(seed)
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    true_force = TRUE_START_S + np.arange(force.n_samples) / force.rate_hz
    true_emg = TRUE_START_S + np.arange(emg.n_samples) / emg.rate_hz
    jitter = lambda n: rng.normal(0, 2e-4, n)  # noqa: E731 - 0.2 ms network jitter per stamp
    emg_stamps = true_emg + EMG_CLOCK_AHEAD_S + jitter(emg.n_samples)
    force_stamps = true_force - FORCE_CLOCK_BEHIND_S + jitter(force.n_samples)
    marker_stamps = np.array([TRUE_START_S + t for t, _ in MARKS]) - FORCE_CLOCK_BEHIND_S
    streams = [
        Stream(1, "Delsys EMG", "EMG", emg_rate_declared or emg.rate_hz, "float32", list(emg.channels), ["mV", "mV"],
               emg_stamps, emg.data, _clock_offsets(emg_stamps, -EMG_CLOCK_AHEAD_S, rng)),
        Stream(2, "ATI Nano17", "Force", force.rate_hz, "double64", list(FORCE_CHANNELS), ["N"] * 3 + ["N*m"] * 3,
               force_stamps, force.data, _clock_offsets(force_stamps, FORCE_CLOCK_BEHIND_S, rng)),
        Stream(3, "Operator", "Markers", 0.0, "string", ["mark"], ["n/a"], marker_stamps, [m for _, m in MARKS],
               _clock_offsets(force_stamps, FORCE_CLOCK_BEHIND_S, rng)),
    ]
    write_xdf(path, streams)


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    return demo_grasp_run(tmp_path_factory.mktemp("demo"))


def test_two_clocks_are_synchronised_within_a_sample(tmp_path, original):
    source = tmp_path / "sub-A_task-grasp_acq-rhythm_run-01.xdf"
    write_recording(source, original)
    before = source.read_bytes()
    imported = xdf_run(source, labels=RunLabels(metadata=grip_device_metadata(original)))
    [path] = write_runs(tmp_path / "study", [imported])
    assert source.read_bytes() == before
    recording = read_run(path)
    assert recording.defects == [] and validate_study(tmp_path / "study")[1] == []
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    # both devices started at the same true time: after synchronisation, within one EMG sample
    assert abs(emg.start_s - force.start_s) < 1 / emg.rate_hz
    assert (force.rate_hz, emg.rate_hz) == (original.signals["/force"].rate_hz, original.signals["/emg"].rate_hz)
    np.testing.assert_array_equal(emg.data, original.signals["/emg"].data.astype(np.float32).astype(float))
    np.testing.assert_array_equal(force.data, original.signals["/force"].data)  # double64 stream
    assert [e.kind for e in recording.events] == [m for _, m in MARKS]
    for event, (t, _) in zip(recording.events, MARKS):
        assert abs(event.t_s - t) < 1 / force.rate_hz
    assert_same_grasp_analysis(recording, original)
    assert run_grasp_stage(tmp_path / "study", tmp_path / "out").is_file()


def test_without_synchronisation_the_clocks_would_be_far_apart(tmp_path, original):
    """The offsets are real: pyxdf unsynchronised puts the streams 287.5 s apart."""
    import pyxdf

    source = tmp_path / "rec.xdf"
    write_recording(source, original)
    streams, _ = pyxdf.load_xdf(str(source), synchronize_clocks=False, dejitter_timestamps=False)
    first = {s["info"]["name"][0]: s["time_stamps"][0] for s in streams}
    assert first["Delsys EMG"] - first["ATI Nano17"] == pytest.approx(EMG_CLOCK_AHEAD_S + FORCE_CLOCK_BEHIND_S, abs=1e-2)


def test_a_nominal_rate_the_stamps_do_not_keep_is_refused_naming_the_stream(tmp_path, original):
    source = tmp_path / "rec.xdf"
    write_recording(source, original, emg_rate_declared=1001.0)
    with pytest.raises(InputError, match=r"stream 'Delsys EMG'.*off the nominal 1001 Hz grid \(effective rate (999\.99\d|1000) Hz"):
        xdf_run(source, labels=RunLabels(subject="A", task="grasp", condition="rhythm",
                                         metadata=grip_device_metadata(original)))


def test_cli_maps_streams_by_name(tmp_path, original):
    source = tmp_path / "rec.xdf"
    write_recording(source, original)
    result = run_cli("import", "xdf", str(source), "--out", str(tmp_path / "study"), "--task", "rotate",
                     "--subject", "C", "--condition", "d65", "--meta", "object_diameter_mm=65",
                     "--stream", "Delsys EMG=/fsr", "--encoding", "protobuf")
    assert result.returncode == 0, result.stderr
    recording = read_run(result.stdout.splitlines()[0])
    assert recording.defects == [] and sorted(recording.signals) == ["/force", "/fsr"]  # by name, and by type
    assert recording.signals["/fsr"].channels == original.signals["/emg"].channels
    np.testing.assert_array_equal(recording.signals["/fsr"].data, original.signals["/emg"].data.astype(np.float32))
    result = run_cli("import", "xdf", str(source), "--out", str(tmp_path / "other"), "--stream", "EMG=/nowhere")
    assert result.returncode != 0 and "--stream" in result.stderr and "Traceback" not in result.stderr
