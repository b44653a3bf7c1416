"""``fingergait import edf``: EDF+ and BDF files written by ``edfio`` from a known demo grasp run.

Reference: the known content itself; an EDF/BDF value may differ from it by half a step of
the signal's resolution ((physical max - min) / (digital max - min)), nothing more.
"""
from __future__ import annotations

import pandas as pd
import pytest

from pipeline.errors import InputError
from pipeline.import_edf import edf_run
from pipeline.importers import CsvOptions, RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

from conftest import run_cli
from lab_recordings import (assert_same_grasp_analysis, assert_within, demo_grasp_run, grip_device_metadata,
                            run_grasp_stage, write_edf_plus, write_sidecar)

def force_sidecar(tmp_path, recording):
    return write_sidecar(tmp_path / "mapping.json", {
        "topics": {"/force": {"channels": list(FORCE_CHANNELS)}, "/emg": {"channels": list(recording.signals["/emg"].channels)}},
        "metadata": grip_device_metadata(recording)})


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    return demo_grasp_run(tmp_path_factory.mktemp("demo"))


def test_edf_plus_with_emg_force_and_annotations_imports_within_resolution(tmp_path, original):
    source = tmp_path / "sub-A_task-grasp_acq-rhythm_run-01_emg.edf"
    resolutions = write_edf_plus(source, original)
    before = source.read_bytes()
    imported = edf_run(source, sidecar=force_sidecar(tmp_path, original))
    [path] = write_runs(tmp_path / "study", [imported])
    assert source.read_bytes() == before  # inputs are never modified
    recording = read_run(path)
    assert recording.defects == []
    assert (recording.subject, recording.task, recording.condition, recording.run) == ("A", "grasp", "rhythm", 1)
    for topic in ("/force", "/emg"):
        mine, known = recording.signals[topic], original.signals[topic]
        assert (mine.rate_hz, mine.channels) == (known.rate_hz, known.channels)
        assert_within(mine.data, known.data[:mine.n_samples], [resolutions[c] for c in mine.channels])
    assert recording.signals["/force"].units == ("N",) * 3 + ("N*m",) * 3  # N*mm converted
    assert [(e.t_s, e.kind, e.label) for e in recording.events] == [(1.0, "bell", ""), (5.5, "lift", "duration 0.25 s")]
    assert recording.metadata["source_format"] == "edf+"
    assert validate_study(tmp_path / "study")[1] == []
    assert_same_grasp_analysis(recording, original)
    precontact = pd.read_csv(run_grasp_stage(tmp_path / "study", tmp_path / "out"))
    assert len(precontact) == 20 and set(precontact["subject"]) == {"A"}


def test_bdf_with_emg_in_volts_imports_as_millivolts(tmp_path, original):
    source = tmp_path / "grip.bdf"
    resolutions = write_edf_plus(source, original, bdf=True, emg_unit="V")
    labels = RunLabels(subject="A", task="grasp", condition="rhythm", run=1)
    imported = edf_run(source, labels=labels, sidecar=force_sidecar(tmp_path, original))
    [path] = write_runs(tmp_path / "study", [imported], encoding="protobuf")
    recording = read_run(path)
    assert recording.defects == [] and recording.metadata["source_format"] == "bdf"
    emg = recording.signals["/emg"]
    assert emg.units == ("mV", "mV")
    # float32 (protobuf) adds its own rounding: 2^-24 of the value
    assert_within(emg.data, original.signals["/emg"].data[:emg.n_samples], [resolutions[m] + 2 * 2.5 * 2 ** -24 for m in emg.channels])
    assert_same_grasp_analysis(recording, original)


def test_signals_of_one_topic_at_two_rates_are_refused_naming_the_signal(tmp_path, original):
    source = tmp_path / "mixed.edf"
    write_edf_plus(source, original)
    sidecar = write_sidecar(tmp_path / "mixed.json", {"topics": {"/emg": {"channels": ["AbPB", "Fx"], "units": "mV"}},
                                                         "metadata": grip_device_metadata(original)})
    with pytest.raises(InputError, match=r"signal 'Fx'.*500 Hz but 'AbPB' at 1000 Hz"):
        edf_run(source, labels=RunLabels(subject="A", task="grasp", condition="rhythm"), sidecar=sidecar)


def test_a_grasp_run_without_force_is_refused_and_nothing_is_written(tmp_path, original):
    source = tmp_path / "sub-A_task-grasp_acq-rhythm_run-01_emg.edf"
    write_edf_plus(source, original)
    labels = RunLabels(metadata=grip_device_metadata(original))
    by_default = edf_run(source, CsvOptions(), labels)
    assert [(t.topic, t.channels) for t in by_default.topics] == [("/force", FORCE_CHANNELS),
                                                                    ("/emg", ("AbPB", "AdP"))]  # N, Nmm are not EMG
    imported = edf_run(source, CsvOptions(topic="/emg", channels=("AbPB", "AdP")), labels)
    with pytest.raises(InputError, match="missing required topic /force"):
        write_runs(tmp_path / "study", [imported])
    assert not list((tmp_path / "study").rglob("*.mcap")) and not (tmp_path / "study" / "participants.tsv").exists()


def test_cli_imports_an_edf_file_with_channel_options(tmp_path, original):
    source = tmp_path / "rec.edf"
    write_edf_plus(source, original)
    result = run_cli("import", "edf", str(source), "--out", str(tmp_path / "study"), "--task", "rotate",
                     "--subject", "B", "--condition", "d65", "--topic", "/fsr", "--channel", "Fx=thumb",
                     "--channel", "Fy=index", "--meta", "object_diameter_mm=65", "--encoding", "protobuf")
    assert result.returncode == 0, result.stderr
    recording = read_run(result.stdout.splitlines()[0])
    assert recording.defects == [] and recording.signals["/fsr"].channels == ("thumb", "index")
    assert recording.signals["/fsr"].units == ("N", "N")
    broken = tmp_path / "broken.edf"
    broken.write_bytes(source.read_bytes()[:300])
    result = run_cli("import", "edf", str(broken), "--out", str(tmp_path / "other"), "--task", "rotate")
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert str(broken) in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "other").exists()
