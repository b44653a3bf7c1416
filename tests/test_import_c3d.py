"""``fingergait import c3d`` (ezc3d) against a second reader, the ``c3d`` package, on files the
``c3d`` package writes with known integer content, OFFSET, SCALE and GEN_SCALE: with a force
platform (a demo grasp run) and without one (FSR channels mapped by option).

The known value of a channel is (stored - OFFSET) x SCALE x GEN_SCALE (c3d.org user guide).
"""
from __future__ import annotations

import warnings

import c3d
import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.import_c3d import c3d_run
from pipeline.importers import CsvOptions, RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

from lab_recordings import assert_same_grasp_analysis, demo_grasp_run, grip_device_metadata, run_grasp_stage

POINT_RATE_HZ = 100.0


def write_c3d(path, channels: dict[str, tuple[np.ndarray, str, float, int]], rate_hz: float, gen_scale: float = 0.5,
              force_platform: bool = False, events=()) -> np.ndarray:
    """Write analog ``channels`` {label: (values, unit, scale, offset)} as int16 codes; return the known content.

    The c3d package stores trunc(value / (scale x gen) + offset), so each value is written a quarter
    step away from its code towards larger magnitude: the stored integer is exactly the code.
    """
    labels = list(channels)
    scales = np.array([channels[c][2] for c in labels])
    offsets = np.array([channels[c][3] for c in labels])
    values = np.array([channels[c][0] for c in labels])
    codes = np.rint(values / (scales * gen_scale)[:, None]) + offsets[:, None]
    assert np.abs(codes).max() < 32000
    known = (codes - offsets[:, None]) * (scales * gen_scale)[:, None]
    written = (codes + np.where(codes < 0, -0.25, 0.25) - offsets[:, None]) * (scales * gen_scale)[:, None]
    writer = c3d.Writer(point_rate=POINT_RATE_HZ, analog_rate=rate_hz, point_scale=0.1)
    writer.set_analog_labels(labels)
    writer.set_analog_scales(scales)
    writer.set_analog_offsets(offsets)
    writer.set_analog_general_scale(gen_scale)
    writer.analog_group.add_str("UNITS", "units", "".join(channels[c][1].ljust(4) for c in labels), 4, len(labels))
    if force_platform:
        plates = writer.add_group(writer.numeric_key_next, "FORCE_PLATFORM", "force platforms")
        plates.add("USED", "platforms", 2, "<h", 1)
        plates.add_array("TYPE", "type", np.array([2], dtype=np.int16))
        plates.add_array("CHANNEL", "channels", np.array([[labels.index(c) + 1 for c in labels[:6]]], dtype=np.int16))
    if events:
        group = writer.add_group(writer.numeric_key_next, "EVENT", "events")
        group.add("USED", "events", 2, "<h", len(events))
        group.add_array("TIMES", "minutes, seconds", np.array([[t // 60, t % 60] for t, _, _ in events], dtype=np.float32))
        for name, column in (("LABELS", 1), ("CONTEXTS", 2)):
            width = max(len(event[column]) for event in events)
            group.add_str(name, name.lower(), "".join(event[column].ljust(width) for event in events), width, len(events))
    per_frame = int(rate_hz / POINT_RATE_HZ)
    for frame in range(values.shape[1] // per_frame):
        writer.add_frames((np.zeros((0, 5)), written[:, frame * per_frame:(frame + 1) * per_frame]))
    with warnings.catch_warnings(), open(path, "wb") as stream:
        warnings.simplefilter("ignore")  # "no point data": analog-only files are what this test wants
        writer.write(stream)
    return known[:, :values.shape[1] // per_frame * per_frame]


def reference_analogs(path) -> np.ndarray:
    """The second reader: the c3d package's scaled analog frames, (channels, samples)."""
    with warnings.catch_warnings(), open(path, "rb") as stream:
        warnings.simplefilter("ignore")
        return np.concatenate([analog for _, _, analog in c3d.Reader(stream).read_frames()], axis=1)


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    return demo_grasp_run(tmp_path_factory.mktemp("demo"))


def grip_channels(recording):
    """Force held to the 1 kHz EMG rate (C3D has one analog rate), torques in N*mm, EMG in V."""
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    n = 2 * force.n_samples
    channels = {}
    for i, (name, label) in enumerate(zip(FORCE_CHANNELS, ("Fx1", "Fy1", "Fz1", "Mx1", "My1", "Mz1"))):
        torque = name.startswith("T")
        channels[label] = (np.repeat(force.data[:, i], 2) * (1e3 if torque else 1.0), "Nmm" if torque else "N",
                           0.02 if torque else 0.002, (-7, 3, 0, 12, -1, 0)[i])
    for j, muscle in enumerate(emg.channels):
        channels[muscle] = (emg.data[:n, j] * 1e-3, "V", 2e-7, (2048, -4)[j])
    return channels


def test_force_platform_and_emg_match_the_second_reader_and_the_known_content(tmp_path, original):
    source = tmp_path / "sub-A_task-grasp_acq-rhythm_run-01.c3d"
    known = write_c3d(source, grip_channels(original), 1000.0, force_platform=True,
                      events=[(1.5, "bell", "Right"), (62.25, "Foot Strike", "Left")])
    reference = reference_analogs(source)
    for channel, (theirs, expected) in enumerate(zip(reference, known)):  # float32 codes times float32 scales
        np.testing.assert_allclose(theirs, expected, rtol=0, atol=1e-6 * np.abs(expected).max(), err_msg=str(channel))
    before = source.read_bytes()
    imported = c3d_run(source, labels=RunLabels(metadata=grip_device_metadata(original)))
    [path] = write_runs(tmp_path / "study", [imported])
    assert source.read_bytes() == before
    recording = read_run(path)
    assert recording.defects == [] and validate_study(tmp_path / "study")[1] == []
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    assert (force.rate_hz, force.channels, force.units) == (1000.0, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3)
    assert (emg.channels, emg.units) == (original.signals["/emg"].channels, ("mV", "mV"))
    # the same values as the second reader, converted to the contract's units (float32 storage in the file)
    factors = np.array([1, 1, 1, 1e-3, 1e-3, 1e-3, 1e3, 1e3])
    ours = np.column_stack([force.data, emg.data]).T
    np.testing.assert_allclose(ours, reference * factors[:, None], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ours, known * factors[:, None], rtol=1e-6, atol=1e-9)
    assert [(e.t_s, e.kind, e.label) for e in recording.events] == [(1.5, "bell", "Right"), (62.25, "Foot Strike", "Left")]
    assert_same_grasp_analysis(recording, original, rtol=2e-3)
    assert run_grasp_stage(tmp_path / "study", tmp_path / "out").is_file()


def test_without_a_force_platform_channels_map_by_option(tmp_path):
    rng = np.random.default_rng(5)
    fsr = {finger: (np.abs(rng.normal(1.0, 0.4, 400)), "V", 0.001, offset)
           for finger, offset in zip(("thumb", "index", "middle", "ring"), (0, 5, -5, 100))}
    source = tmp_path / "fsr.c3d"
    known = write_c3d(source, fsr, 200.0)
    imported = c3d_run(source, CsvOptions(topic="/fsr"),
                       RunLabels(subject="B", task="rotate", condition="d65", metadata={"object_diameter_mm": "65"}))
    [path] = write_runs(tmp_path / "study", [imported])
    recording = read_run(path)
    assert recording.defects == []
    signal = recording.signals["/fsr"]
    assert signal.rate_hz == 200.0 and signal.units == ("V",) * 4
    np.testing.assert_allclose(signal.data.T, reference_analogs(source), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(signal.data.T, known, rtol=1e-6, atol=1e-9)
    # without a mapping the volt channels are taken for EMG, and a grasp run without /force is refused
    grasp = RunLabels(subject="B", task="grasp", condition="x",
                      metadata={"object_mass_g": "1", "grip_axis": "x", "load_axis": "z"})
    with pytest.raises(InputError, match="missing required topic /force"):
        write_runs(tmp_path / "other", [c3d_run(source, labels=grasp)])
    assert not (tmp_path / "other").exists()
