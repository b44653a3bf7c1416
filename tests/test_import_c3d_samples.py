"""``fingergait import c3d`` on C3D files other labs' software wrote (BTK's samples, tests/data/btk-c3d-samples).

The references are ezc3d (the importer's own reader, whose values it corrects where ezc3d departs
from the standard) and the ``c3d`` package, a second, independent reader that follows c3d.org's
rule for ANALOG:FORMAT UNSIGNED (words and OFFSET unsigned).  Each test names the file and the
writer's habit it exercises (SOURCE.md lists them).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import c3d
import ezc3d
import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.import_c3d import c3d_run
from pipeline.importers import CsvOptions, RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run

from conftest import run_cli

SAMPLES = Path(__file__).parent / "data" / "btk-c3d-samples"
GRASP = RunLabels(subject="A", task="grasp", condition="lab",
                  metadata={"object_mass_g": "300", "grip_axis": "x", "load_axis": "z"})
ROTATE = RunLabels(subject="A", task="rotate", condition="lab", metadata={"object_diameter_mm": "60"})


def ezc3d_analogs(name: str) -> tuple[np.ndarray, dict]:
    reader = ezc3d.c3d(str(SAMPLES / name))
    return reader["data"]["analogs"][0], reader["parameters"]


def c3d_package_analogs(name: str) -> np.ndarray:
    with warnings.catch_warnings(), open(SAMPLES / name, "rb") as stream:
        warnings.simplefilter("ignore")
        return np.concatenate([analog for _, _, analog in c3d.Reader(stream).read_frames()], axis=1)


def plate_axes(corners: np.ndarray) -> np.ndarray:
    """The platform's axes in the lab as ezc3d computes them (src/modules/ForcePlatforms.cpp,
    computePfReferenceFrame): x from corner 2 to 1, y from corner 4 to 1, z = x cross y; ezc3d's
    forces and moments are these axes times the platform's own, which the importer keeps."""
    x, y = corners[:, 0] - corners[:, 1], corners[:, 0] - corners[:, 3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    return np.column_stack([v / np.linalg.norm(v) for v in (x, y, z)])


def topic(run, name):
    [found] = [t for t in run.topics if t.topic == name]
    return found


def test_unsigned_format_with_offset_minus_32768_reads_as_both_readers_do(tmp_path):
    """parameterOverflow.c3d: FORMAT UNSIGNED, every OFFSET -32768, i.e. 32768 unsigned; ezc3d's |OFFSET| is
    then right, and the former 'negative OFFSET' correction shifted every channel by 2 x 32768 x SCALE."""
    ours, params = ezc3d_analogs("parameterOverflow.c3d")
    assert params["ANALOG"]["FORMAT"]["value"] == ["UNSIGNED"] and set(params["ANALOG"]["OFFSET"]["value"]) == {-32768}
    second = c3d_package_analogs("parameterOverflow.c3d")
    np.testing.assert_allclose(ours, second, rtol=1e-12, atol=1e-9)  # the two readers agree on this file
    [path] = write_runs(tmp_path / "study", [c3d_run(SAMPLES / "parameterOverflow.c3d", labels=GRASP)])
    recording = read_run(path)
    assert recording.defects == []
    force = recording.signals["/force"]
    assert force.channels == FORCE_CHANNELS and force.units == ("N",) * 3 + ("N*m",) * 3
    np.testing.assert_allclose(force.data.T, second[:6] * np.array([1, 1, 1, 1e-3, 1e-3, 1e-3])[:, None], rtol=1e-12)
    # a plate at rest under a foot's first contact, not the -2930 N the wrong offset made of it
    assert abs(force.channel("Fz")[0] - second[2, 0]) < 1e-9 and abs(second[2, 0]) < 5


def test_unsigned_offsets_are_read_as_the_standard_says_where_ezc3d_takes_their_magnitude():
    """shd01.c3d: FORMAT UNSIGNED with OFFSETs -32752, 32767, -32701, ... ezc3d subtracts |OFFSET| (32752);
    the standard and the c3d package subtract the unsigned value (-32752 + 65536 = 32784)."""
    theirs, params = ezc3d_analogs("shd01.c3d")
    second = c3d_package_analogs("shd01.c3d")
    run = c3d_run(SAMPLES / "shd01.c3d", CsvOptions(topic="/fsr", channels=("Fx", "Fy", "Fz", "Mx", "My", "Mz")),
                  ROTATE)
    ours = topic(run, "/fsr").data.T
    np.testing.assert_allclose(ours, second, rtol=1e-12, atol=1e-9)
    offsets = np.array(params["ANALOG"]["OFFSET"]["value"][:6])
    scales = np.array(params["ANALOG"]["SCALE"]["value"][:6])
    expected_gap = np.where(offsets < 0, np.abs(offsets) - (offsets + 65536), 0) * scales
    np.testing.assert_allclose((ours - theirs).mean(axis=1), expected_gap, rtol=1e-9, atol=1e-9)
    assert np.count_nonzero(expected_gap) == 3  # ch 1, 3, 4 have negative offsets: there ezc3d is off by 32 steps
    assert any("platform 2 is ignored" in note for note in run.notes)  # CHANNEL names channels 8..13 of 6


def test_one_dimensional_event_times_pair_each_event_with_its_own_minutes_and_seconds():
    """FunctionalWalk.c3d: EVENT:TIMES declared 22 long (11 events), minutes and seconds interleaved."""
    _, params = ezc3d_analogs("FunctionalWalk.c3d")
    flat = np.asarray(params["EVENT"]["TIMES"]["value"], dtype=float)
    assert flat.shape == (22,)
    run = c3d_run(SAMPLES / "FunctionalWalk.c3d", CsvOptions(topic="/fsr", channels=("LeftFootSwitch",)), ROTATE)
    [fsr] = run.topics
    start_s, end_s = fsr.t0_ns / 1e9, fsr.t0_ns / 1e9 + fsr.data.shape[0] / fsr.grid.rate_hz
    labels = [label.strip() for label in params["EVENT"]["LABELS"]["value"]]
    contexts = [context.strip() for context in params["EVENT"]["CONTEXTS"]["value"]]
    expected = sorted((int(round((60 * flat[2 * i] + flat[2 * i + 1]) * 1e9)), labels[i], contexts[i]) for i in range(11))
    assert run.events == expected and len(run.events) == 11
    assert all(start_s <= t / 1e9 <= end_s for t, _, _ in run.events)  # every stride event inside the 3.65 s trial
    assert [kind for _, kind, _ in run.events].count("Foot Strike") == 6


def test_a_platform_in_volts_is_refused_until_calibrated_and_footswitches_are_not_emg():
    """FunctionalWalk.c3d: three type-2 platforms whose channels are in V, 16 EMG channels and two footswitches."""
    with pytest.raises(InputError) as refused:
        c3d_run(SAMPLES / "FunctionalWalk.c3d", labels=GRASP)
    message = str(refused.value)
    assert len(message.splitlines()) == 1 and "FunctionalWalk.c3d" in message
    assert "Fx in V" in message and "--calibration Fx=FACTOR" in message
    factors = ("Fx=500", "Fy=500", "Fz=1000", "Tx=80", "Ty=80", "Tz=40")
    run = c3d_run(SAMPLES / "FunctionalWalk.c3d", CsvOptions(calibration=factors), GRASP, platform_number=2)
    analogs, _ = ezc3d_analogs("FunctionalWalk.c3d")
    np.testing.assert_allclose(topic(run, "/force").data.T, analogs[6:12] * np.array([500, 500, 1000, 80, 80, 40])[:, None],
                               rtol=1e-12)
    assert run.metadata["source_force_platform"] == "2" and "Fz=1000" in run.metadata["source_calibration"]
    assert topic(run, "/emg").channels == tuple(f"EMG{i}" for i in range(1, 17))
    why = dict(run.left_out)
    assert "names no muscle" in why["LeftFootSwitch"] and "names no muscle" in why["RightFootSwitch"]
    assert "--platform 1" in why["PF1Fz"] and "--platform 3" in why["PF3Mz"] and "PF2Fz" not in why


def test_padded_labels_and_c3d_org_unit_spellings():
    """Eb015pi.c3d (c3d.org sample01): 32 LABELS for 16 channels, forces in 'nt', moments in 'ntmm'."""
    analogs, params = ezc3d_analogs("Eb015pi.c3d")
    assert len(params["ANALOG"]["LABELS"]["value"]) == 32 and analogs.shape[0] == 16
    run = c3d_run(SAMPLES / "Eb015pi.c3d", labels=GRASP)
    force = topic(run, "/force")
    assert force.sources == ("FX1", "FY1", "FZ1", "MX1", "MY1", "MZ1") and force.units == ("N",) * 3 + ("N*m",) * 3
    np.testing.assert_allclose(force.data.T, analogs[:6] * np.array([1, 1, 1, 1e-3, 1e-3, 1e-3])[:, None], rtol=1e-12)
    np.testing.assert_allclose(force.data.T, c3d_package_analogs("Eb015pi.c3d")[:6]
                               * np.array([1, 1, 1, 1e-3, 1e-3, 1e-3])[:, None], rtol=1e-6)
    assert [t.topic for t in run.topics] == ["/force"]  # the accelerometers in d.u. are not EMG
    assert "not a voltage" in dict(run.left_out)["CH7"]
    assert any("32 entries for 16 channels" in note for note in run.notes)
    assert "ANALOG:UNITS 'nt' read as N" in run.notes


def test_a_platform_channel_column_padded_with_zeros_and_unlabelled_channels():
    """MotionMonitorC3D.c3d (c3d.org sample24): a type-4 platform's CHANNEL has 8 rows, the last two 0;
    channels 9-16 have no label.  The wrench is ezc3d's own force-platform module's."""
    reader = ezc3d.c3d(str(SAMPLES / "MotionMonitorC3D.c3d"), extract_forceplat_data=True)
    plate = reader["data"]["platform"][0]
    assert list(np.asarray(reader["parameters"]["FORCE_PLATFORM"]["CHANNEL"]["value"]).ravel()[-2:]) == [0, 0]
    run = c3d_run(SAMPLES / "MotionMonitorC3D.c3d", labels=GRASP)
    force = topic(run, "/force")
    axes = plate_axes(plate["corners"])
    assert not np.allclose(axes, np.eye(3), atol=1e-2)  # a platform turned in the lab: the test sees the frames apart
    np.testing.assert_allclose(force.data[:, :3].T, axes.T @ plate["force"], rtol=1e-6, atol=1e-5)
    assert plate["unit_moment"] == "Nm" and not np.any(plate["origin"])  # ezc3d's moments are then the origin's
    np.testing.assert_allclose(force.data[:, 3:].T, axes.T @ plate["moment"], rtol=1e-6, atol=1e-5)
    assert "analog 9" in dict(run.left_out) and any("named 'analog N'" in note for note in run.notes)


def test_a_kistler_platform_in_newtons_without_sensor_offsets_gives_forces_only():
    """FP1.C3D (c3d.org sample15): a Kistler type-3 platform in 'Newtons', ORIGIN zero, POINT:UNITS 'mete'."""
    reader = ezc3d.c3d(str(SAMPLES / "FP1.C3D"), extract_forceplat_data=True)
    assert list(reader["parameters"]["POINT"]["UNITS"]["value"]) == ["mete"]
    run = c3d_run(SAMPLES / "FP1.C3D", labels=GRASP)
    plate = reader["data"]["platform"][0]
    force = topic(run, "/force")
    np.testing.assert_allclose(force.data.T, plate_axes(plate["corners"]).T @ plate["force"], rtol=1e-6, atol=1e-5)
    assert "ANALOG:UNITS 'Newtons' read as N" in run.notes
    # its ORIGIN is (0, 0, 0): without the sensors' offsets a, b the moments are unknown, not zero
    assert force.channels == ("Fx", "Fy", "Fz") and not np.any(plate["origin"])
    assert any("the moments cannot be computed, Tx, Ty, Tz are left out" in note for note in run.notes)


def test_the_dry_run_prints_the_import_report_and_writes_nothing(tmp_path):
    done = run_cli("import", "c3d", SAMPLES / "parameterOverflow.c3d", "--out", tmp_path / "study", "--task", "grasp",
                   "--subject", "A", "--condition", "lab", "--meta", "object_mass_g=300", "--meta", "grip_axis=x",
                   "--meta", "load_axis=z", "--dry-run")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].endswith("sub-A_task-grasp_acq-lab_run-01.mcap") and lines[1] == "  from parameterOverflow.c3d (c3d)"
    assert lines[2].startswith("  /force: 6 channels at 100 Hz, 1.01 s from 0 s: Fx<-PF1Fx [N]")
    assert "  left out 'PF2Fz': force platform 2 (give --platform 2 to import it as /force)" in lines
    assert lines[-1] == "dry run: nothing written (1 run file planned)" and not (tmp_path / "study").exists()
