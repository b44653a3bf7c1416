"""``fingergait import c3d`` (ezc3d) against a second reader, the ``c3d`` package, on files the
``c3d`` package writes with known integer content, OFFSET, SCALE and GEN_SCALE: with a force
platform (a demo grasp run) and without one (FSR channels mapped by option).

The known value of a channel is (stored - OFFSET) x SCALE x GEN_SCALE (c3d.org user guide).
"""
from __future__ import annotations

import warnings

import c3d
import ezc3d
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
              force_platform: bool = False, events=(), platform: dict | None = None) -> np.ndarray:
    """Write analog ``channels`` {label: (values, unit, scale, offset)} as int16 codes; return the known content.

    ``force_platform``: a TYPE 2 platform on the first six channels; ``platform``: FORCE_PLATFORM
    arrays (TYPE, CHANNEL, ORIGIN, CORNERS, CAL_MATRIX), each (values indexed as the C3D
    parameter's dimensions, dtype), stored in the format's column-major order.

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
    if platform:
        plates = writer.add_group(writer.numeric_key_next, "FORCE_PLATFORM", "force platforms")
        plates.add("USED", "platforms", 2, "<h", 1)
        for name, (value, dtype) in platform.items():
            value = np.asarray(value, dtype=dtype)  # the c3d package writes the bytes in numpy's order
            plates.add_array(name, name.lower(), value.ravel(order="F").reshape(value.shape))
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


def test_unsigned_integer_words_of_32768_and_over_read_as_the_standard_says(tmp_path):
    """parameterOverflow.c3d's structure (ANALOG:FORMAT UNSIGNED, OFFSET -32768 meaning 32768) with the
    data stored as integers, which none of the vendored real files is (theirs are floats): words of
    32768 and over, read by ezc3d as negative int16, are 65536 x SCALE x GEN_SCALE too low there and
    the importer adds it back.  The c3d package writes and reads unsigned words as the standard says."""
    ramp = np.linspace(-1.0, 1.0, 200)
    writer = c3d.Writer(point_rate=POINT_RATE_HZ, analog_rate=1000.0, point_scale=0.1)
    writer.set_analog_labels(["thumb", "index"])
    writer.set_analog_scales(np.array([1e-3, 2e-3]))
    writer.set_analog_offsets(np.array([-32768, -32768]))
    writer.set_analog_general_scale(1.0)
    writer.analog_group.add_str("FORMAT", "format", "UNSIGNED", 8)
    writer.analog_group.add_str("UNITS", "units", "V   V   ", 4, 2)
    for frame in range(20):
        writer.add_frames((np.zeros((0, 5)), np.array([ramp, -ramp])[:, frame * 10:(frame + 1) * 10]))
    source = tmp_path / "unsigned.c3d"
    with warnings.catch_warnings(), open(source, "wb") as stream:
        warnings.simplefilter("ignore")
        writer.write(stream)
    second = reference_analogs(source)
    assert np.abs(ezc3d.c3d(str(source))["data"]["analogs"][0] - second).max() > 60  # ezc3d: 65536 steps low
    recording = read_run(write_runs(tmp_path / "study", [c3d_run(
        source, CsvOptions(topic="/fsr"), RunLabels(subject="B", task="rotate", condition="d65",
                                                    metadata={"object_diameter_mm": "65"}))])[0])
    np.testing.assert_allclose(recording.signals["/fsr"].data.T, second, rtol=0, atol=1e-9)
    assert second[0].min() < -0.99 and second[0].max() > 0.99  # words below and above 32768 both


# Corners in the quadrants c3d.org orders them, so that the platform's axes are the lab's
# (ezc3d's ForcePlatforms module turns its results into the lab's axes by the corners).
CORNERS = (np.array([[200, 300, 0], [-200, 300, 0], [-200, -300, 0], [200, -300, 0]]).T[..., None], np.float32)


def column(values) -> np.ndarray:
    """One platform's entry of a (values, platforms) parameter."""
    return np.asarray(values)[:, None]


def ezc3d_platform(path) -> tuple[np.ndarray, np.ndarray]:
    """The second implementation: ezc3d's ForcePlatforms module, (force, moment) as (3, samples),
    moments about the working surface's centre ORIGIN away from the platform's origin, in N*mm."""
    import ezc3d

    plate = ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"][0]
    return plate["force"], plate["moment"]


def test_a_kistler_type_3_platform_matches_ezc3d_force_platform_module(tmp_path):
    rng = np.random.default_rng(3)
    names = ("Fx12", "Fx34", "Fy14", "Fy23", "Fz1", "Fz2", "Fz3", "Fz4")
    sensors = {name: (rng.normal(0 if i < 4 else 50, 5, 300), "N", 0.01, 0) for i, name in enumerate(names)}
    sensors["EMG1"] = (rng.normal(0, 1e-4, 300), "V", 1e-7, 0)
    origin = np.array([120.0, 200.0, -45.0])  # a, b, az0 in mm (POINT:UNITS)
    source = tmp_path / "kistler.c3d"
    known = write_c3d(source, sensors, 1000.0, platform={"TYPE": ([3], np.int16), "CORNERS": CORNERS,
                                                         "CHANNEL": (column(range(1, 9)), np.int16),
                                                         "ORIGIN": (column(origin), np.float32)})
    labels = RunLabels(subject="K", task="grasp", condition="c",
                       metadata={"object_mass_g": "300", "grip_axis": "x", "load_axis": "z"})
    [path] = write_runs(tmp_path / "study", [c3d_run(source, labels=labels)])
    recording = read_run(path)
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    assert force.channels == FORCE_CHANNELS and emg.channels == ("EMG1",)
    theirs_force, theirs_moment = ezc3d_platform(source)
    # ezc3d moves Kistler's moments to the surface: M + F x (0, 0, az0); the importer keeps the origin's
    theirs_moment = theirs_moment - np.cross(theirs_force.T, [0, 0, origin[2]]).T
    np.testing.assert_allclose(force.data[:, :3].T, theirs_force, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(force.data[:, 3:].T, theirs_moment * 1e-3, rtol=1e-5, atol=1e-5)
    # and by hand from the known sensor forces: Fz the four sensors' sum, Mx = b (fz1 + fz2 - fz3 - fz4)
    np.testing.assert_allclose(force.data[:, 2], known[4:8].sum(axis=0), rtol=1e-5)
    np.testing.assert_allclose(force.data[:, 3], 0.2 * (known[4] + known[5] - known[6] - known[7]), rtol=1e-5, atol=1e-6)


def test_a_type_4_platform_applies_its_calibration_matrix_as_ezc3d_does(tmp_path):
    rng = np.random.default_rng(4)
    volts = {f"ch{i}": (rng.normal(0, 0.5, 300), "V", 4e-4, 0) for i in range(6)}
    calibration = np.diag([500.0, 500.0, 1000.0, 80.0, 80.0, 40.0]) + rng.normal(0, 5, (6, 6))  # N/V, N*mm/V
    origin = np.array([0.5, -0.3, -40.0])
    source = tmp_path / "amti.c3d"
    known = write_c3d(source, volts, 1000.0, platform={"TYPE": ([4], np.int16), "CORNERS": CORNERS,
                                                       "CHANNEL": (column(range(1, 7)), np.int16),
                                                       "ORIGIN": (column(origin), np.float32),
                                                       "CAL_MATRIX": (calibration[..., None], np.float32)})
    imported = c3d_run(source, CsvOptions(topic="/force", channels=tuple(f"platform 1 {c}={c}" for c in FORCE_CHANNELS)),
                       RunLabels(subject="C", task="grasp", condition="c",
                                 metadata={"object_mass_g": "300", "grip_axis": "x", "load_axis": "z"}))
    [topic] = imported.topics
    theirs_force, theirs_moment = ezc3d_platform(source)
    theirs_moment = theirs_moment - np.cross(theirs_force.T, origin).T  # ezc3d's surface moments, back to the origin
    np.testing.assert_allclose(topic.data[:, :3].T, theirs_force, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(topic.data[:, 3:].T, theirs_moment * 1e-3, rtol=1e-4, atol=1e-5)
    # and by hand: Fx is the matrix's first row (CAL_MATRIX(1, :, 1)) times the six known voltages
    np.testing.assert_allclose(topic.data[:, 0], calibration[0].astype(np.float32) @ known, rtol=1e-4, atol=1e-3)


def test_a_type_1_platform_gives_moments_about_the_origin_computed_by_hand(tmp_path):
    n = 200
    channels = {"Fx": (np.full(n, 1.0), "N", 0.001, 0), "Fy": (np.full(n, 2.0), "N", 0.001, 0),
                "Fz": (np.full(n, 10.0), "N", 0.001, 0), "Px": (np.full(n, 30.0), "mm", 0.01, 0),
                "Py": (np.full(n, -20.0), "mm", 0.01, 0), "Tz": (np.full(n, 50.0), "Nmm", 0.01, 0)}
    source = tmp_path / "type1.c3d"
    write_c3d(source, channels, 1000.0, platform={"TYPE": ([1], np.int16), "CHANNEL": (column(range(1, 7)), np.int16),
                                                  "ORIGIN": (column([0.0, 0.0, -40.0]), np.float32)})
    imported = c3d_run(source, labels=RunLabels(subject="D", task="grasp", condition="c",
                                                metadata={"object_mass_g": "300", "grip_axis": "x", "load_axis": "z"}))
    [topic] = [t for t in imported.topics if t.topic == "/force"]
    # r = (30, -20, -40) mm, F = (1, 2, 10) N, Tz = 50 N*mm: r x F + Tz =
    # (-20*10 - (-40)*2, -40*1 - 30*10, 30*2 - (-20)*1 + 50) = (-120, -340, 130) N*mm
    np.testing.assert_allclose(topic.data, np.tile([1.0, 2.0, 10.0, -0.120, -0.340, 0.130], (n, 1)), atol=1e-4)
    assert [t.topic for t in imported.topics] == ["/force"]  # Px, Py and Tz are not taken for EMG


@pytest.mark.parametrize("kind, extra, problem", [
    (5, {}, "type [5]: expected type 1, 2, 3 or 4"),
    (4, {}, "platform 1 (type 4): CAL_MATRIX of shape [0]"),
    (1, {}, "platform 1 (type 1): force channels in ['V']: expected N"),
    (3, {"ORIGIN": (column([120.0, 200.0, -45.0]), np.float32)}, "force channels in ['V']: expected N"),
])
def test_a_platform_without_a_defined_conversion_is_refused_naming_file_and_platform(tmp_path, kind, extra, problem):
    volts = {f"ch{i}": (np.zeros(100), "V", 1e-4, 0) for i in range(8)}
    source = tmp_path / "plate.c3d"
    write_c3d(source, volts, 1000.0, platform={"TYPE": ([kind], np.int16),
                                               "CHANNEL": (column(range(1, 9 if kind == 3 else 7)), np.int16), **extra})
    with pytest.raises(InputError) as refused:
        c3d_run(source)
    message = str(refused.value)
    assert len(message.splitlines()) == 1 and "plate.c3d" in message and problem in message, message
