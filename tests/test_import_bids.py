"""``fingergait import bids-emg``: a BIDS-EMG dataset (BIDS 1.11 layout: sub-*/emg/*_emg.edf|bdf with
_channels.tsv, _events.tsv, _emg.json and participants.tsv) written from a known demo grasp run.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import InputError
from pipeline.import_bids import bids_runs
from pipeline.importers import RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

from conftest import run_cli
from lab_recordings import (assert_same_grasp_analysis, assert_within, demo_grasp_run, grip_device_metadata,
                            run_grasp_stage, write_edf_plus, write_sidecar)


def write_dataset(root, recording):
    """sub-01 (task grasp, EDF+) and sub-02 (task pinch, BDF), both acq-rhythm."""
    (root).mkdir(parents=True)
    (root / "dataset_description.json").write_text(json.dumps({"Name": "grip EMG", "BIDSVersion": "1.11.0"}))
    (root / "participants.tsv").write_text("participant_id\tage\thand\nsub-01\t34\tR\nsub-02\t29\tL\n")
    resolutions = {}
    for subject, task, suffix in (("01", "grasp", "edf"), ("02", "pinch", "bdf")):
        folder = root / f"sub-{subject}" / "emg"
        folder.mkdir(parents=True)
        stem = f"sub-{subject}_task-{task}_acq-rhythm_run-2"
        resolutions[subject] = write_edf_plus(folder / f"{stem}_emg.{suffix}", recording, bdf=suffix == "bdf")
        (folder / f"{stem}_emg.json").write_text(json.dumps({"TaskName": task, "SamplingFrequency": 1000,
                                                             "EMGReference": "bipolar"}))
        rows = [f"{m}\tEMG\tmV" for m in recording.signals["/emg"].channels]
        rows += [f"{c}\tMISC\t{'Nmm' if c.startswith('T') else 'N'}" for c in FORCE_CHANNELS]
        (folder / f"{stem}_channels.tsv").write_text("name\ttype\tunits\n" + "\n".join(rows) + "\n")
        (folder / f"{stem}_events.tsv").write_text("onset\tduration\ttrial_type\n1.128\tn/a\tcontact\n2.5\t0.5\tlift\n")
    return resolutions


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    return demo_grasp_run(tmp_path_factory.mktemp("demo"))


def test_a_bids_emg_dataset_becomes_a_study(tmp_path, original):
    resolutions = write_dataset(tmp_path / "bids", original)
    sidecar = write_sidecar(tmp_path / "force.json", {"topics": {"/force": {"channels": list(FORCE_CHANNELS)},
                                                                 "/emg": {"channels": ["AbPB", "AdP"]}}})
    runs = bids_runs(tmp_path / "bids", labels=RunLabels(metadata=grip_device_metadata(original)),
                     task_map={"pinch": "grasp"}, sidecar=sidecar)
    paths = write_runs(tmp_path / "study", runs)
    assert [p.name for p in paths] == ["sub-01_task-grasp_acq-rhythm_run-02.mcap", "sub-02_task-grasp_acq-rhythm_run-02.mcap"]
    assert validate_study(tmp_path / "study")[1] == []
    participants = pd.read_csv(tmp_path / "study" / "participants.tsv", sep="\t", dtype=str)
    assert participants.to_dict("records") == [{"participant_id": "sub-01", "age": "34", "hand": "R"},
                                               {"participant_id": "sub-02", "age": "29", "hand": "L"}]
    for path, subject in zip(paths, ("01", "02")):
        recording = read_run(path)
        assert recording.defects == [] and recording.metadata["source_format"] == ("edf+" if subject == "01" else "bdf")
        for topic in ("/force", "/emg"):
            mine = recording.signals[topic]
            assert_within(mine.data, original.signals[topic].data[:mine.n_samples],
                          [resolutions[subject][c] for c in mine.channels])
        # _events.tsv, not the EDF+ annotations
        assert [(e.t_s, e.kind, e.label) for e in recording.events] == [(1.128, "contact", ""), (2.5, "lift", "duration 0.5 s")]
        assert_same_grasp_analysis(recording, original)
    precontact = pd.read_csv(run_grasp_stage(tmp_path / "study", tmp_path / "out"), dtype={"subject": str})
    assert sorted(set(precontact["subject"])) == ["01", "02"] and len(precontact) == 40


def test_emg_channels_come_from_channels_tsv_and_unmapped_tasks_are_named(tmp_path, original):
    write_dataset(tmp_path / "bids", original)
    with pytest.raises(InputError) as refused:
        bids_runs(tmp_path / "bids", labels=RunLabels(metadata=grip_device_metadata(original)))
    [defect] = refused.value.defects
    assert defect.file.endswith("sub-02_task-pinch_acq-rhythm_run-2_emg.bdf")
    assert "BIDS task 'pinch'" in defect.problem and "--task-map pinch=grasp|rotate" in defect.problem
    [run] = bids_runs(tmp_path / "bids", labels=RunLabels(task="grasp", metadata=grip_device_metadata(original)))[:1]
    assert [(t.topic, t.channels) for t in run.topics] == [("/emg", ("AbPB", "AdP"))]  # the EMG rows of _channels.tsv


def test_cli_imports_the_dataset(tmp_path, original):
    write_dataset(tmp_path / "bids", original)
    sidecar = write_sidecar(tmp_path / "force.json", {"topics": {"/force": {"channels": list(FORCE_CHANNELS)},
                                                                 "/emg": {"channels": ["AbPB", "AdP"]}},
                                                      "metadata": grip_device_metadata(original)})
    result = run_cli("import", "bids-emg", str(tmp_path / "bids"), "--out", str(tmp_path / "study"),
                     "--task-map", "pinch=grasp", "--sidecar", str(sidecar), "--encoding", "protobuf")
    assert result.returncode == 0, result.stderr
    written = [line for line in result.stdout.splitlines() if not line.startswith(" ")]
    assert len(written) == 2 and all(line.endswith(".mcap") for line in written)  # each run's report starts with its file
    result = run_cli("import", "bids-emg", str(tmp_path / "bids"), "--out", str(tmp_path / "other"))
    assert result.returncode != 0 and "Traceback" not in result.stderr and "--task-map pinch" in result.stderr
    assert not (tmp_path / "other").exists()
    np.testing.assert_array_equal(read_run(tmp_path / "study" / "sub-01" / "sub-01_task-grasp_acq-rhythm_run-02.mcap")
                                  .signals["/emg"].channels, ["AbPB", "AdP"])
