"""``fingergait import bids-emg``: a BIDS-EMG dataset (BIDS 1.11 layout: sub-*/emg/*_emg.edf|bdf with
_channels.tsv, _events.tsv, _emg.json and participants.tsv) written from a known demo grasp run, and
the real BEP042 examples of bids-standard/bids-examples (tests/data/bids-examples-emg, see its SOURCE.md):
their units that disagree with the EDF, their inherited events and sidecars, their two recording-
entities of one task, their dataset_description.json.  Values are compared with edfio's own reading.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path, PurePosixPath

import edfio
import numpy as np
import pandas as pd
import pytest

from pipeline.errors import InputError
from pipeline.import_bids import bids_runs, inherited, read_events, source_entry
from pipeline.importers import CsvOptions, RunLabels, planned_targets, write_runs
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


EXAMPLES = Path(__file__).parent / "data" / "bids-examples-emg"
UNITS = EXAMPLES / "emg_ConcurrentIndependentUnits"  # two recording- devices of one task; V in the tables, uV in the EDFs
TWO_GRIDS = EXAMPLES / "emg_TwoHDsEMG"  # its _emg.json's SamplingFrequency only in the top-level task-isometric_emg.json
MULTIMODAL = EXAMPLES / "emg_Multimodal"  # _events.tsv one level above emg/; an EDF no reader can parse
BIPOLAR, GRIDS = (UNITS / "sub-01" / "emg" / f"sub-01_task-jumping_recording-{r}_emg.edf"
                  for r in ("bipolar", "highDensity"))
JUMPING = RunLabels(condition="jump")  # the examples have no acq-: the condition is ours to give


def jumping_runs(root=UNITS, **options):
    return bids_runs(root, labels=JUMPING, task_map={"jumping": "rotate", "isometric": "rotate"}, **options)


def files_of(root):
    return [p for p in root.rglob("*") if p.is_file()]


def test_inheritance_finds_the_applicable_files_top_level_first():
    # the real trees
    for recording in (BIPOLAR, GRIDS):
        assert inherited(recording, files_of(UNITS), "events.tsv") == [recording.parent / "sub-01_task-jumping_events.tsv"]
        assert inherited(recording, files_of(UNITS), "channels.tsv") == [
            recording.with_name(recording.name.replace("_emg.edf", "_channels.tsv"))]
    isometric = TWO_GRIDS / "sub-01" / "emg" / "sub-01_task-isometric_emg.edf"  # its EDF is not vendored: a name suffices
    assert inherited(isometric, files_of(TWO_GRIDS), "emg.json") == [TWO_GRIDS / "task-isometric_emg.json",
                                                                      isometric.with_suffix(".json")]
    pullstand = MULTIMODAL / "sub-01" / "emg" / "sub-01_task-pullstand_emg.edf"
    assert inherited(pullstand, files_of(MULTIMODAL), "events.tsv") == [
        MULTIMODAL / "sub-01" / "sub-01_task-pullstand_events.tsv"]
    # the rules on names alone: fewer entities at the same level or above apply; another value or an extra entity does not
    names = [PurePosixPath(p) for p in (
        "task-x_events.tsv", "sub-01/sub-01_task-x_events.tsv", "sub-01/emg/sub-01_task-x_run-2_events.tsv",
        "sub-01/emg/sub-01_task-y_events.tsv", "sub-02/emg/sub-02_task-x_events.tsv", "sub-01/emg/sub-01_task-x_emg.json",
        "sub-01/emg/sub-01_task-x_recording-a_events.tsv")]
    data = PurePosixPath("sub-01/emg/sub-01_task-x_run-1_recording-a_emg.edf")
    assert inherited(data, names, "events.tsv") == [names[0], names[1], names[6]]
    assert inherited(PurePosixPath("sub-02/emg/sub-02_task-x_emg.edf"), names, "events.tsv") == [names[0], names[4]]
    with pytest.raises(InputError) as ambiguous:
        inherited(data, names + [PurePosixPath("sub-01/emg/sub-01_run-1_events.tsv")], "events.tsv")
    assert "sub-01_run-1_events.tsv and sub-01_task-x_recording-a_events.tsv both apply" in str(ambiguous.value.defects[0])


def test_units_of_channels_tsv_that_disagree_with_the_edf_are_refused_naming_both_files():
    with pytest.raises(InputError) as refused:
        jumping_runs(recording_as="run")
    assert [str(d) for d in refused.value.defects] == [
        f"{UNITS}/sub-01/emg/sub-01_task-jumping_recording-bipolar_channels.tsv: EMG1 units: V, but "
        "sub-01_task-jumping_recording-bipolar_emg.edf's header says uV: give --units-from channels (the values are in V) "
        "or --units-from edf (they are in uV)",
        f"{UNITS}/sub-01/emg/sub-01_task-jumping_recording-highDensity_channels.tsv: EMG1 units: V, but "
        "sub-01_task-jumping_recording-highDensity_emg.edf's header says uV (and 127 more channels): give --units-from "
        "channels (the values are in V) or --units-from edf (they are in uV)"]


@pytest.mark.parametrize("units_from, unit, scale", [("edf", "uV", 1.0), ("channels", "mV", 1e3)])  # V is written as mV
def test_units_from_takes_one_side_and_the_values_are_edfios_to_the_bit(units_from, unit, scale):
    runs = jumping_runs(recording_as="run", units_from=units_from)
    for run, path in zip(runs, (BIPOLAR, GRIDS)):
        [emg] = run.topics
        signals = edfio.read_edf(path).signals
        assert emg.channels == tuple(s.label for s in signals) and set(emg.units) == {unit} and emg.grid.rate_hz == 2000
        np.testing.assert_array_equal(emg.data, np.column_stack([s.data for s in signals]) * scale)
        taken = "V" if units_from == "channels" else "uV"
        assert [n for n in run.notes if n.startswith("units:")] == [
            f"units: {path.name.replace('_emg.edf', '_channels.tsv')} says V, the EDF header uV for EMG1"
            f"{' (and 127 more channels)' if path == GRIDS else ''}: took {taken} (--units-from {units_from})"]


def test_a_unit_only_channels_tsv_gives_is_taken_and_agreeing_spellings_are_one(tmp_path):
    root = tmp_path / "units"
    shutil.copytree(UNITS, root)
    table = root / "sub-01" / "emg" / "sub-01_task-jumping_recording-highDensity_channels.tsv"
    table.write_text(table.read_text().replace("\tEMG\tV\t", "\tEMG\tµV\t"))  # the EDF's uV, spelled with a micro sign
    header = bytearray(BIPOLAR.read_bytes())
    assert header[352:360] == b"uV      "  # one signal: its physical dimension follows its label (16) and transducer (80)
    header[352:360] = b" " * 8
    (root / "sub-01" / "emg" / BIPOLAR.name).write_bytes(header)
    bipolar, grids = jumping_runs(root, recording_as="run")  # no --units-from needed: nothing disagrees
    assert bipolar.topics[0].units == ("mV",) and [n for n in bipolar.notes if n.startswith("units")] == [
        "units of EMG1 from sub-01_task-jumping_recording-bipolar_channels.tsv (the EDF header gives none)"]
    np.testing.assert_array_equal(bipolar.topics[0].data[:, 0], edfio.read_edf(BIPOLAR).signals[0].data * 1e3)
    assert set(grids.topics[0].units) == {"uV"} and not [n for n in grids.notes if n.startswith("units")]


def test_a_task_level_events_tsv_applies_to_every_recording_below_it():
    expected = read_events(UNITS / "sub-01" / "emg" / "sub-01_task-jumping_events.tsv")
    assert len(expected) == 15 and expected[:3] == [(500_000_000, "jump_start", "duration 0.1 s"),
                                                    (800_000_000, "jump_peak", "duration 0.2 s"),
                                                    (1_200_000_000, "jump_land", "duration 0.3 s")]
    for run in jumping_runs(recording_as="condition", units_from="edf"):
        assert run.events == expected
        assert "events from sub-01/emg/sub-01_task-jumping_events.tsv; 15 of 15 at or after the recording's end (0.5 s)" \
            in run.notes


def test_events_keep_the_value_beside_the_trial_type():
    events = read_events(MULTIMODAL / "sub-01" / "sub-01_task-pullstand_events.tsv")
    assert len(events) == 150 and events[0] == (16_097_250_000, "stimulus", "pull_right, duration 1.0000000000 s")
    assert sorted({label.split(",")[0] for _, _, label in events}) == ["pull_left", "pull_right"]


def test_two_recordings_of_one_task_are_refused_until_recording_as_says_what_they_are(tmp_path):
    with pytest.raises(InputError) as refused:
        jumping_runs(units_from="edf")
    assert [str(d) for d in refused.value.defects] == [
        f"{GRIDS}: recording: recording-highDensity and recording-bipolar (sub-01_task-jumping_recording-bipolar_emg.edf) "
        "of one task and run would be one run file: give --recording-as run (numbered runs) or --recording-as condition "
        "(the recording label as condition)"]
    as_runs = jumping_runs(units_from="edf", recording_as="run")
    assert [(r.sources[0], r.condition, r.run) for r in as_runs] == [(BIPOLAR, "jump", 1), (GRIDS, "jump", 2)]
    assert "recording-highDensity -> run 2 (--recording-as run)" in as_runs[1].notes
    as_conditions = bids_runs(UNITS, task_map={"jumping": "rotate"}, units_from="edf", recording_as="condition")
    assert [(r.condition, r.run) for r in as_conditions] == [("bipolar", 1), ("highDensity", 1)]
    assert len(planned_targets(tmp_path, as_runs)) == len(planned_targets(tmp_path, as_conditions)) == 2


def test_recording_as_numbers_by_run_then_label_and_joins_the_acq_label(tmp_path):
    """The real files renamed, all acq-hop: run-1 and run-2 of the bipolar device, run-1 of the grids, and the
    bipolar one once more as run-1 without recording- (a dataset's older file), first with its own sidecars."""
    folder = tmp_path / "jumps" / "sub-01" / "emg"
    shutil.copytree(UNITS, tmp_path / "jumps")
    for device, stem in (("bipolar", "run-2_recording-bipolar"), ("bipolar", "run-1_recording-bipolar"),
                         ("highDensity", "run-1_recording-highDensity"), ("bipolar", "run-1")):
        for suffix in ("emg.edf", "channels.tsv", "emg.json"):
            shutil.copy(UNITS / "sub-01" / "emg" / f"sub-01_task-jumping_recording-{device}_{suffix}",
                        folder / f"sub-01_task-jumping_acq-hop_{stem}_{suffix}")
    for old in folder.glob("sub-01_task-jumping_recording-*"):
        old.unlink()
    with pytest.raises(InputError) as ambiguous:  # its _channels.tsv applies to the recording- files of run 1 too
        bids_runs(tmp_path / "jumps", task_map={"jumping": "rotate"}, units_from="edf", recording_as="run")
    assert [d.problem.split(" both apply")[0] for d in ambiguous.value.defects] == [
        f"sub-01_task-jumping_acq-hop_run-1_channels.tsv and "
        f"sub-01_task-jumping_acq-hop_run-1_recording-{device}_channels.tsv"
        for device in ("bipolar", "highDensity")]
    for suffix in ("channels.tsv", "emg.json"):
        (folder / f"sub-01_task-jumping_acq-hop_run-1_{suffix}").unlink()
    as_runs = bids_runs(tmp_path / "jumps", task_map={"jumping": "rotate"}, units_from="edf", recording_as="run")
    assert [(r.sources[0].name.split("_acq-hop_")[1], r.condition, r.run) for r in as_runs] == [
        ("run-1_emg.edf", "hop", 1), ("run-1_recording-bipolar_emg.edf", "hop", 2),
        ("run-1_recording-highDensity_emg.edf", "hop", 3), ("run-2_recording-bipolar_emg.edf", "hop", 4)]
    assert "no recording- entity -> run 1 (--recording-as run)" in as_runs[0].notes
    as_conditions = bids_runs(tmp_path / "jumps", task_map={"jumping": "rotate"}, units_from="edf",
                              recording_as="condition")
    assert [(r.condition, r.run) for r in as_conditions] == [("hop", 1), ("hopBipolar", 1), ("hopHighDensity", 1),
                                                             ("hopBipolar", 2)]
    assert all(len(r.events) == 15 for r in as_runs + as_conditions)  # the task-level events still apply


def test_an_inherited_emg_json_sampling_frequency_is_checked_against_the_edf(tmp_path):
    root = tmp_path / "grids"
    shutil.copytree(TWO_GRIDS, root)
    shutil.copy(GRIDS, root / "sub-01" / "emg" / "sub-01_task-isometric_emg.edf")  # the same header layout (SOURCE.md)
    [run] = jumping_runs(root, units_from="edf")  # 2000 Hz from task-isometric_emg.json, as the EDF
    assert run.topics[0].grid.rate_hz == 2000 and len(run.topics[0].channels) == 128
    top = root / "task-isometric_emg.json"
    top.write_text(top.read_text().replace('"SamplingFrequency":2000', '"SamplingFrequency":1000'))
    with pytest.raises(InputError) as refused:
        jumping_runs(root, units_from="edf")
    assert [str(d) for d in refused.value.defects] == [
        f"{top}: SamplingFrequency: 1000 Hz, but sub-01_task-isometric_emg.edf samples 'EMG1' at 2000 Hz: "
        "one of the two files is wrong"]


def test_the_dataset_description_becomes_the_runs_source_entry():
    assert [r.source_description for r in jumping_runs(recording_as="run", units_from="edf")] == 2 * [{
        "Name": "EMG Concurrent Independent Units Example", "License": "BSD 3-Clause",
        "Authors": ["BEP042", "Contributors"]}]
    assert source_entry(MULTIMODAL) == {
        "Name": "EMG multimodal", "License": "CC0", "Authors": ["Steven Peterson", "Daniel Ferris"],
        "HowToAcknowledge": "Please cite the original study: Peterson SM & Ferris DP (2018). Differentiation in theta and "
                            "beta electrocortical activity between visual and physical perturbations to walking and "
                            "standing balance. eNeuro, 5(4): ENEURO.0207-18.2018."}


def test_an_edf_no_reader_can_parse_is_refused_naming_it():
    with pytest.raises(InputError) as refused:
        bids_runs(MULTIMODAL, labels=JUMPING, task_map={"pullstand": "rotate"}, units_from="edf")
    [defect] = refused.value.defects
    assert defect.file == str(MULTIMODAL / "sub-01" / "emg" / "sub-01_task-pullstand_emg.edf")
    assert defect.problem.startswith("not a readable EDF file")


def test_the_real_dataset_is_written_with_its_description_in_source_datasets(tmp_path):
    runs = bids_runs(UNITS, CsvOptions(topic="/fsr"), JUMPING, {"jumping": "rotate"}, units_from="edf", recording_as="run")
    write_runs(tmp_path / "study", runs)
    description = json.loads((tmp_path / "study" / "dataset_description.json").read_text())
    assert description.get("SourceDatasets") == [{"Name": "EMG Concurrent Independent Units Example",
                                                  "License": "BSD 3-Clause", "Authors": ["BEP042", "Contributors"]}]


def test_cli_imports_the_real_dataset_and_names_the_options_it_needs(tmp_path):
    common = ("import", "bids-emg", UNITS, "--task-map", "jumping=rotate", "--topic", "/fsr", "--condition", "jump")
    result = run_cli(*common, "--out", tmp_path / "refused")
    assert result.returncode == 2 and "Traceback" not in result.stderr and "--recording-as run" in result.stderr
    result = run_cli(*common, "--out", tmp_path / "study", "--recording-as", "run", "--units-from", "edf")
    assert result.returncode == 0, result.stderr
    assert [line for line in result.stdout.splitlines() if not line.startswith(" ")] == [
        str(tmp_path / "study" / "sub-01" / f"sub-01_task-rotate_acq-jump_run-0{n}.mcap") for n in (1, 2)]
    assert "  note: recording-bipolar -> run 1 (--recording-as run)" in result.stdout.splitlines()
    assert "  /events: 15 events (jump_land, jump_peak, jump_start)" in result.stdout.splitlines()
    for path, signals in zip(sorted((tmp_path / "study").rglob("*.mcap")), (1, 128)):
        recording = read_run(path)
        assert recording.defects == [] and len(recording.events) == 15
        assert recording.signals["/fsr"].units == ("uV",) * signals
