"""``fingergait import``: real PhysioNet files and CSV exports into the raw data contract.

References: the SOURCE.md descriptions of the shared data (sample counts, rates, first values,
header checksums), the files read independently (numpy 212 unpacker, ``wfdb``, ``np.loadtxt``,
``pandas.read_csv``), and the written CSVs themselves for round trips.
"""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import wfdb

from pipeline.errors import InputError
from pipeline.importers import (CsvOptions, RunLabels, csv_run, gaitpdb_run, read_table, sample_grid,
                                wfdb_run, write_runs)
from pipeline.layout import run_path
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"  # copies of ../shared/data (tests/data/*/SOURCE.md)
GAITNDD = DATA / "physionet-gaitndd"
GAITPDB = DATA / "physionet-gaitpdb"
ROTATE = RunLabels(metadata={"object_diameter_mm": "1"})


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def unpack_212(path: Path) -> np.ndarray:
    """Format 212 by hand: 2 samples of 12 bits in 3 bytes (one signal per file here)."""
    raw = np.frombuffer(path.read_bytes(), dtype=np.uint8).reshape(-1, 3).astype(np.int32)
    first = raw[:, 0] | ((raw[:, 1] & 0x0F) << 8)
    second = raw[:, 2] | ((raw[:, 1] & 0xF0) << 4)
    samples = np.column_stack([first, second]).ravel()
    return np.where(samples >= 2048, samples - 4096, samples)


def header_fields(record: str) -> list[list[str]]:
    return [line.split() for line in (GAITNDD / f"{record}.hea").read_text().splitlines()[1:]]


# --------------------------------------------------------------------------- gaitndd (WFDB)


@pytest.mark.parametrize("record, gain", [("control1", 3000.0), ("park1", 1000.0)])
def test_gaitndd_record_matches_source_and_independent_decoding(tmp_path, record, gain):
    before = {p.name: sha256(p) for p in GAITNDD.glob(f"{record}.*")}
    imported = wfdb_run(GAITNDD / f"{record}.hea", ROTATE)
    [path] = write_runs(tmp_path, [imported])
    recording = read_run(path)
    fsr = recording.signals["/fsr"]
    # SOURCE.md: 2 signals at 300 Hz, 90,000 samples, left-foot/right-foot, gain 3000 (control1) / 1000 (park1).
    assert fsr.rate_hz == 300.0 and fsr.n_samples == 90_000
    assert fsr.channels == ("left", "right") and fsr.units == ("a.u.", "a.u.")
    assert (recording.subject, recording.task, recording.condition, recording.run) == (record, "rotate", "walk", 1)
    assert recording.metadata["source_adc_gain"] == f"{gain:g},{gain:g}"
    for column, (suffix, fields) in enumerate(zip(("let", "rit"), header_fields(record))):
        adu = unpack_212(GAITNDD / f"{record}.{suffix}")
        first_value, checksum = int(fields[5]), int(fields[6])
        assert adu[0] == first_value and (adu.sum() + 32768) % 65536 - 32768 == checksum  # header's own checks
        np.testing.assert_array_equal(fsr.data[:, column], adu / gain)
    assert fsr.data[0, 0] == int(header_fields(record)[0][5]) / gain
    np.testing.assert_array_equal(fsr.data, wfdb.rdrecord(str(GAITNDD / record)).p_signal)
    # Two-level signal, high = stance: ~59-60 % of control1's samples above the 5-95 % midpoint.
    if record == "control1":
        left = fsr.channel("left")
        midpoint = np.mean(np.percentile(left, [5, 95]))
        assert 0.57 < np.mean(left > midpoint) < 0.62
    assert {p.name: sha256(p) for p in GAITNDD.glob(f"{record}.*")} == before


def test_gait_imports_extend_the_study_files(tmp_path):
    runs = [wfdb_run(GAITNDD / "control1.hea", ROTATE), wfdb_run(GAITNDD / "park1", ROTATE),
            gaitpdb_run(GAITPDB / "GaCo01_01.txt", ROTATE)]
    write_runs(tmp_path, runs[:2])
    write_runs(tmp_path, runs[2:])  # extends participants.tsv and dataset_description.json
    participants = pd.read_csv(tmp_path / "participants.tsv", sep="\t")
    assert participants.to_dict("list") == {"participant_id": ["sub-control1", "sub-park1", "sub-GaCo01"],
                                           "group": ["control", "park", "control"]}
    description = json.loads((tmp_path / "dataset_description.json").read_text())
    assert description["Name"] == tmp_path.name
    assert [s["URL"] for s in description["SourceDatasets"]] == [
        "https://physionet.org/content/gaitndd/1.0.0/", "https://physionet.org/content/gaitpdb/1.0.0/"]
    # The only error of the mixed study: gaitpdb runs have no channel 'left'.
    study, defects, index = validate_study(tmp_path, reference_channel="left")
    assert len(index) == 3
    errors = [str(d) for d in defects if d.severity == "error"]
    assert errors == [f"{tmp_path / 'sub-GaCo01' / 'sub-GaCo01_task-rotate_acq-walk_run-01.mcap'}: /fsr: "
                     "missing reference channel 'left' (channels: L1, L2, L3, L4, L5, L6, L7, L8, "
                     "R1, R2, R3, R4, R5, R6, R7, R8, Ltotal, Rtotal)"]


@pytest.mark.parametrize("channel, runs", [
    ("right", lambda: [wfdb_run(GAITNDD / "control1.hea", ROTATE), wfdb_run(GAITNDD / "park1.hea", ROTATE)]),
    ("R1", lambda: [gaitpdb_run(GAITPDB / f, ROTATE) for f in ("GaCo01_01.txt", "GaCo02_01.txt", "GaPt03_01.csv")]),
])
def test_imported_study_has_no_errors(tmp_path, channel, runs):
    write_runs(tmp_path, runs())
    study, defects, index = validate_study(tmp_path, reference_channel=channel)
    assert [d for d in defects if d.severity == "error"] == [] and len(index) == len(study.runs) >= 2


# --------------------------------------------------------------------------- gaitpdb


@pytest.mark.parametrize("name", ["GaCo01_01.txt", "GaCo02_01.txt", "GaPt03_01.csv"])
def test_gaitpdb_file_matches_source_and_independent_parse(tmp_path, name):
    [path] = write_runs(tmp_path, [gaitpdb_run(GAITPDB / name, ROTATE)])
    recording = read_run(path)
    fsr = recording.signals["/fsr"]
    # SOURCE.md: 100 Hz, 12119 rows, 19 columns: time, L1-L8, R1-R8 in N, total left, total right;
    # tests/data keeps the first 2000 rows of two of the files (their TRIMMED.md).
    rows = 12119 if name == "GaCo01_01.txt" else 2000
    assert fsr.rate_hz == 100.0 and fsr.n_samples == rows and fsr.gaps == ()
    assert fsr.channels == tuple(f"L{i}" for i in range(1, 9)) + tuple(f"R{i}" for i in range(1, 9)) + ("Ltotal", "Rtotal")
    assert set(fsr.units) == {"N"}
    reference = (pd.read_csv(GAITPDB / name).to_numpy() if name.endswith(".csv") else np.loadtxt(GAITPDB / name))
    np.testing.assert_array_equal(fsr.data, reference[:, 1:])
    # Each foot's total equals the sum of its 8 sensors (SOURCE.md), which pins the channel order.
    np.testing.assert_allclose(fsr.channel("Ltotal"), fsr.data[:, :8].sum(axis=1), atol=0.02)
    np.testing.assert_allclose(fsr.channel("Rtotal"), fsr.data[:, 8:16].sum(axis=1), atol=0.02)
    subject = name.split("_")[0]
    assert (recording.subject, recording.condition, recording.run) == (subject, "walk", 1)
    if name == "GaCo01_01.txt":
        # First row of the verified PhysioNet file.
        assert fsr.data[0, :3].tolist() == [199.1, 87.34, 91.08] and fsr.data[0, -2:].tolist() == [662.2, 748.0]
    if name == "GaPt03_01.csv":
        assert fsr.data[0, 0] == 71.72 and fsr.data[0, 8] == 0.0 and fsr.data[0, -2:].tolist() == [679.91, 0.0]


def test_gaitpdb_time_column_against_generic_csv_rate_inference(tmp_path):
    """The same file through the generic importer: the time column itself says 100.007 Hz."""
    imported = csv_run([GAITPDB / "GaCo01_01.txt"], options=CsvOptions(time_column="1"),
                       labels=RunLabels(subject="A", task="rotate", condition="walk", metadata={"object_diameter_mm": "1"}))
    [fsr] = imported.topics
    # 12118 steps over 121.1715 s (first/last time in the file) = 100.00701 Hz; the grid keeps
    # within 0.1 sample of that over the run with 6 significant digits.
    assert fsr.grid.rate_hz == 100.007
    assert abs(12118 / fsr.grid.rate_hz - 121.1715) < 0.1 / 100
    assert fsr.channels == tuple(str(i) for i in range(2, 20)) and fsr.units == ("a.u.",) * 18


def test_gaitpdb_walk_ten_is_the_dual_task(tmp_path):
    source = tmp_path / "in" / "GaPt07_10.txt"
    source.parent.mkdir()
    source.write_bytes((GAITPDB / "GaCo01_01.txt").read_bytes())
    imported = gaitpdb_run(source, ROTATE)
    assert (imported.subject, imported.condition, imported.run, imported.participant) == ("GaPt07", "dualtask", 10, {"group": "PD"})


# --------------------------------------------------------------------------- CSV


def write_fsr_csv(path: Path, rate_hz: float = 50.0, n: int = 400, jitter_s: float = 0.0, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = 12.5 + np.arange(n) / rate_hz + rng.uniform(-jitter_s, jitter_s, n)
    values = rng.normal(1.0, 0.3, (n, 4))
    lines = ["t,f_thumb,f_index,f_middle,f_ring"] + [",".join(repr(float(x)) for x in (ti, *row)) for ti, row in zip(t, values)]
    path.write_text("\n".join(lines) + "\n")
    return values


def test_csv_round_trip_is_exact(tmp_path):
    source = tmp_path / "fsr_log.csv"
    values = write_fsr_csv(source, jitter_s=0.004)  # jitter of 20 % of the period is tolerated
    digest = sha256(source)
    (tmp_path / "fsr_log.json").write_text(json.dumps({
        "topic": "/fsr", "time_column": "t",
        "channels": {"f_thumb": "thumb", "f_index": "index", "f_middle": "middle", "f_ring": "ring"},
        "units": "V", "metadata": {"subject": "P12", "task": "rotate", "condition": "d65", "run": 3,
                                   "object_diameter_mm": 65}}))
    [path] = write_runs(tmp_path / "study", [csv_run([source])])  # sidecar found next to the file
    assert path == run_path(tmp_path / "study", "P12", "rotate", "d65", 3)
    recording = read_run(path)
    fsr = recording.signals["/fsr"]
    assert recording.errors == []
    assert fsr.channels == ("thumb", "index", "middle", "ring") and fsr.units == ("V",) * 4
    assert abs(fsr.rate_hz - 50.0) < 0.05 and fsr.n_samples == 400
    np.testing.assert_array_equal(fsr.data, values)
    assert recording.metadata["object_diameter_mm"] == "65" and recording.metadata["source_files"] == "fsr_log.csv"
    assert sha256(source) == digest
    study, defects, _ = validate_study(tmp_path / "study", reference_channel="thumb")
    assert [d for d in defects if d.severity == "error"] == []
    # Same input, same bytes.
    [again] = write_runs(tmp_path / "again", [csv_run([source])])
    assert again.read_bytes() == path.read_bytes()


def test_force_and_emg_from_two_files_and_from_column_groups(tmp_path):
    rng = np.random.default_rng(7)
    force = rng.normal(0, 2, (1000, 6))
    emg = rng.normal(0, 0.05, (2000, 2))
    t_force = 3.0 + np.arange(1000) / 500
    t_emg = 3.001 + np.arange(2000) / 1000
    pd.DataFrame({"time_ms": t_force * 1000, **{f"ch{i}": force[:, i] for i in range(6)}}).to_csv(
        tmp_path / "force.tsv", sep="\t", index=False, float_format="%.17g")
    pd.DataFrame({"time_ms": t_emg * 1000, "apb": emg[:, 0], "adp": emg[:, 1]}).to_csv(
        tmp_path / "emg.csv", index=False, float_format="%.17g")
    force_map = dict(zip([f"ch{i}" for i in range(6)], ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]))
    (tmp_path / "force_side.json").write_text(json.dumps({
        "topic": "/force", "time_column": "time_ms", "time_unit": "ms", "channels": force_map,
        "metadata": {"object_mass_g": 300, "grip_axis": "y", "load_axis": "z"}}))
    (tmp_path / "emg_side.json").write_text(json.dumps({
        "topic": "/emg", "time_column": "time_ms", "time_unit": "ms",
        "channels": {"apb": "AbPB", "adp": "AdP"}, "units": "mV"}))
    labels = RunLabels(subject="A", task="grasp", condition="rhythm", run=1)
    imported = csv_run([tmp_path / "force.tsv", tmp_path / "emg.csv"],
                       [tmp_path / "force_side.json", tmp_path / "emg_side.json"], labels=labels)
    [path] = write_runs(tmp_path / "study", [imported])
    recording = read_run(path)
    assert recording.errors == []
    assert recording.signals["/force"].rate_hz == 500.0 and recording.signals["/emg"].rate_hz == 1000.0
    assert recording.signals["/force"].units == ("N",) * 3 + ("N*m",) * 3
    np.testing.assert_array_equal(recording.signals["/force"].data, force)
    np.testing.assert_array_equal(recording.signals["/emg"].data, emg)
    assert abs(recording.signals["/emg"].start_s - 0.001) < 1e-9  # the files' common clock is kept
    study, defects, _ = validate_study(tmp_path / "study")
    assert [d for d in defects if d.severity == "error"] == []

    # One file holding both, with column groups mapped to topics; a 1000 Hz DAQ for both.
    both = pd.DataFrame({"t": t_emg, **{f"ch{i}": np.repeat(force, 2, axis=0)[:, i] for i in range(6)},
                         "apb": emg[:, 0], "adp": emg[:, 1]})
    both.to_csv(tmp_path / "both.csv", index=False, float_format="%.17g")
    (tmp_path / "both.json").write_text(json.dumps({
        "topics": {"/force": {"channels": force_map}, "/emg": {"channels": {"apb": "AbPB", "adp": "AdP"}, "units": "uV"}},
        "metadata": {"object_mass_g": 600, "grip_axis": "x", "load_axis": "z"}}))
    [path] = write_runs(tmp_path / "study", [csv_run([tmp_path / "both.csv"], labels=RunLabels(
        subject="A", task="grasp", condition="free", run=2))])
    recording = read_run(path)
    assert recording.errors == [] and recording.signals["/emg"].units == ("uV", "uV")
    np.testing.assert_array_equal(recording.signals["/force"].data, np.repeat(force, 2, axis=0))


def test_gaps_refused_by_default_and_written_as_real_gaps_when_allowed(tmp_path):
    source = tmp_path / "sub-B_task-rotate_acq-d40_run-2.csv"
    values = write_fsr_csv(source, n=100)
    lines = source.read_text().splitlines()
    del lines[41:46]  # rows 40..44 (file lines 42..46) dropped: 5 samples missing
    source.write_text("\n".join(lines) + "\n")
    labels = RunLabels(metadata={"object_diameter_mm": "40"})
    with pytest.raises(InputError) as refused:
        csv_run([source], labels=labels)
    assert str(refused.value) == (f"{source}: line 42, column 't': gap of 5 samples (0.12 s step at 50 Hz): "
                                  "expected consecutive samples (pass --allow-gaps to write it as a gap)")
    imported = csv_run([source], options=CsvOptions(allow_gaps=True, rate_hz=50.0), labels=labels)
    assert (imported.subject, imported.condition, imported.run) == ("B", "d40", 2)  # BIDS entities in the name
    [path] = write_runs(tmp_path / "study", [imported], allow_gaps=True)
    fsr = read_run(path).signals["/fsr"]
    assert fsr.n_samples == 100 and fsr.gaps == ((0.8, 0.1),)
    assert np.isnan(fsr.data[40:45]).all()
    np.testing.assert_array_equal(fsr.data[:40], values[:40])
    np.testing.assert_array_equal(fsr.data[45:], values[45:])


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("edit, message", [
    (lambda lines: ["time," + lines[0].split(",", 1)[1]] + lines[1:],
     "{f}: header: no time column 't': the file has ['time', 'f_thumb', 'f_index', 'f_middle', 'f_ring']"),
    (lambda lines: lines[:5] + [lines[5].rsplit(",", 1)[0] + ",1.2.3"] + lines[6:],
     "{f}: line 6, column 5 ('f_ring'): '1.2.3' is not a number: expected a number (NaN for a missing sample)"),
    (lambda lines: lines[:8] + [lines[9], lines[8]] + lines[10:],
     "{f}: line 10, column 't': time 12.64 s does not follow 12.66 s (line 9): expected strictly increasing time"),
    (lambda lines: lines[:3] + [lines[3].rsplit(",", 1)[0]] + lines[4:],
     "{f}: line 4: 4 cells: expected 5 like the first line"),
])
def test_bad_csv_names_file_line_and_expectation(tmp_path, edit, message):
    source = tmp_path / "log.csv"
    write_fsr_csv(source, n=20)
    source.write_text("\n".join(edit(source.read_text().splitlines())) + "\n")
    labels = RunLabels(subject="A", task="rotate", condition="c", metadata={"object_diameter_mm": "5"})
    with pytest.raises(InputError) as refused:
        csv_run([source], options=CsvOptions(time_column="t"), labels=labels)
    assert str(refused.value) == message.format(f=source)


@pytest.mark.parametrize("labels, message", [
    (RunLabels(subject="../etc", task="rotate", condition="c"), "subject: '../etc' is not a label: expected letters and digits only (e.g. A, 07, P12)"),
    (RunLabels(subject="A", task="rotate", condition="d_65"), "condition: 'd_65' is not a label: expected letters and digits only (e.g. A, 07, P12)"),
    (RunLabels(subject="A", task="rotate"), "condition: no condition label: give --condition or metadata.condition in the sidecar"),
    (RunLabels(subject="A", condition="c"), "task: task is None: expected one of grasp, rotate (give --task)"),
    (RunLabels(subject="A", task="grasp", condition="c", metadata={"grip_axis": "x", "load_axis": "z"}),
     "object_mass_g: missing metadata 'object_mass_g', required for task 'grasp': "
     "give --meta object_mass_g=VALUE or put it in the sidecar's metadata"),
])
def test_bad_labels_are_refused(tmp_path, labels, message):
    source = tmp_path / "log.csv"
    write_fsr_csv(source, n=20)
    with pytest.raises(InputError) as refused:
        csv_run([source], labels=labels)
    assert str(refused.value) == f"{source}: {message}"


def test_file_name_labels_are_sanitized(tmp_path):
    source = tmp_path / "in" / "ctl_01.hea"
    source.parent.mkdir()
    for suffix in ("hea", "let", "rit"):
        data = (GAITNDD / f"control1.{suffix}").read_bytes()
        if suffix == "hea":
            data = data.replace(b"control1", b"ctl_01")
        (source.parent / f"ctl_01.{suffix}").write_bytes(data)
    assert wfdb_run(source, ROTATE).subject == "ctl01"


def test_refused_run_leaves_nothing_behind(tmp_path):
    source = tmp_path / "force.csv"
    pd.DataFrame({"t": np.arange(10) / 100, "Fx": 1.0, "Fy": 2.0, "Fz": 3.0}).to_csv(source, index=False)
    labels = RunLabels(subject="A", task="grasp", condition="free",
                       metadata={"object_mass_g": "300", "grip_axis": "y", "load_axis": "z"})
    imported = csv_run([source], options=CsvOptions(topic="/force"), labels=labels)
    with pytest.raises(InputError) as refused:  # the contract needs /emg for grasp: found on read-back
        write_runs(tmp_path / "study", [imported])
    target = run_path(tmp_path / "study", "A", "grasp", "free", 1)
    assert str(refused.value).startswith(f"{target}: /emg: missing required topic /emg")
    assert not (tmp_path / "study").exists()  # not even the folders it made for the run


def test_existing_run_needs_overwrite(tmp_path):
    imported = gaitpdb_run(GAITPDB / "GaCo02_01.txt", ROTATE)
    [path] = write_runs(tmp_path, [imported])
    with pytest.raises(InputError, match="exists already: pass --overwrite"):
        write_runs(tmp_path, [imported])
    assert write_runs(tmp_path, [imported], overwrite=True) == [path]
    assert (tmp_path / "participants.tsv").read_text() == "participant_id\tgroup\nsub-GaCo02\tcontrol\n"


def test_sample_grid_tolerates_jitter_and_rounds_the_rate():
    rng = np.random.default_rng(1)
    times = np.arange(5000) / 250 + rng.uniform(-0.0009, 0.0009, 5000)  # ±22 % of a period per stamp
    grid = sample_grid(times, np.arange(1, 5001), "x.csv", "t")
    assert grid.rate_hz == 250.0 and grid.slots.tolist() == list(range(5000))


def test_header_less_table_names_columns_by_number(tmp_path):
    table = read_table(GAITPDB / "GaCo02_01.txt")
    assert table.columns == tuple(str(i) for i in range(1, 20)) and table.values.shape == (2000, 19)  # TRIMMED.md
    assert table.lines[0] == 1 and table.lines[-1] == 2000


def test_options_that_would_mislabel_a_unit_are_refused(tmp_path):
    """A calibration of a channel already in N would scale newtons again; a bare --unit over a sidecar
    of two topics would give the force channels the EMG's unit: both refused, naming the option."""
    t = np.arange(400) / 1000
    columns = {f"ch{i}": np.full(400, 1.0 + i) for i in range(6)}
    pd.DataFrame({"t": t, **columns, "apb": np.zeros(400)}).to_csv(tmp_path / "both.csv", index=False)
    (tmp_path / "both.json").write_text(json.dumps({
        "topics": {"/force": {"channels": dict(zip(columns, FORCE_CHANNELS))}, "/emg": {"channels": {"apb": "AbPB"}}},
        "metadata": {"object_mass_g": 600, "grip_axis": "x", "load_axis": "z"}}))
    labels = RunLabels(subject="A", task="grasp", condition="free", run=1)
    with pytest.raises(InputError) as refused:
        csv_run([tmp_path / "both.csv"], options=CsvOptions(calibration=("Fz=100",)), labels=labels)
    assert str(refused.value) == ("command line: --calibration: Fz is in N already: a calibration converts a channel recorded in "
                                  "volts (or another unit) into N or N*m")
    with pytest.raises(InputError) as refused:
        csv_run([tmp_path / "both.csv"], options=CsvOptions(units=("mV",)), labels=labels)
    assert str(refused.value) == ("command line: --unit: 'mV' for every channel of /force, /emg: give --unit CHANNEL=UNIT for the "
                                  "channels it is meant for")
    imported = csv_run([tmp_path / "both.csv"], options=CsvOptions(units=("AbPB=mV",)), labels=labels)
    assert [t.units for t in imported.topics] == [("N",) * 3 + ("N*m",) * 3, ("mV",)]


# --------------------------------------------------------------------------- command line


def fingergait(*args, cwd=REPO):
    return subprocess.run([str(REPO / ".venv" / "bin" / "fingergait"), "import", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def test_cli_refuses_bad_input_in_one_line_without_traceback(tmp_path):
    """The installed console script (imports succeed through the same parser: test_docstring_examples_run)."""
    source = tmp_path / "log.csv"
    write_fsr_csv(source, n=20)
    done = fingergait("csv", source, "--out", tmp_path / "study", "--task", "rotate", "--subject", "A",
                      "--condition", "c", "--time-column", "missing", "--meta", "object_diameter_mm=5")
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == (f"fingergait: {source}: header: no time column 'missing': the file has "
                           "['t', 'f_thumb', 'f_index', 'f_middle', 'f_ring']\n")
    assert not (tmp_path / "study").exists()


def test_fast_table_parse_equals_the_checked_parse(tmp_path):
    source = tmp_path / "messy.tsv"
    source.write_bytes(b'\xef\xbb\xbftime\t"a b"\tc\r\n0.0\t1e-3\t-0\r\n\r\n  \r\n0.5\tNaN\t7\r\n1.0\t2.5\t0.1\r\n')
    fast, checked = read_table(source), read_table(source, fast=False)
    assert fast.columns == checked.columns == ("time", "a b", "c")
    assert fast.lines.tolist() == checked.lines.tolist() == [2, 5, 6]
    np.testing.assert_array_equal(fast.values, checked.values)
    np.testing.assert_array_equal(fast.values, [[0.0, 1e-3, 0.0], [0.5, np.nan, 7.0], [1.0, 2.5, 0.1]])
    for name in ("GaCo01_01.txt", "GaPt03_01.csv"):
        np.testing.assert_array_equal(read_table(GAITPDB / name).values, read_table(GAITPDB / name, fast=False).values)


def test_existing_study_files_are_extended_not_rewritten(tmp_path):
    description = tmp_path / "dataset_description.json"
    description.write_text('{"Name": "My lab", "Authors": ["Me"]}')
    (tmp_path / "participants.tsv").write_text("participant_id\tage\nsub-X\t31\n")
    source = tmp_path / "log.csv"
    write_fsr_csv(source, n=30)
    write_runs(tmp_path, [csv_run([source], labels=RunLabels(subject="X", task="rotate", condition="c",
                                                              metadata={"object_diameter_mm": "5"}))])
    assert description.read_text() == '{"Name": "My lab", "Authors": ["Me"]}'
    assert (tmp_path / "participants.tsv").read_text() == "participant_id\tage\nsub-X\t31\n"
    write_runs(tmp_path, [gaitpdb_run(GAITPDB / "GaCo02_01.txt", ROTATE)])
    assert json.loads(description.read_text()) == {"Name": "My lab", "Authors": ["Me"],
                                                   "SourceDatasets": [{"Name": "PhysioNet Gait in Parkinson's Disease 1.0.0",
                                                                       "URL": "https://physionet.org/content/gaitpdb/1.0.0/",
                                                                       "License": "ODC-By-1.0"}]}
    assert (tmp_path / "participants.tsv").read_text() == "participant_id\tage\tgroup\nsub-X\t31\tn/a\nsub-GaCo02\tn/a\tcontrol\n"
    with pytest.raises(InputError, match="2 sidecars for 1 files: give one per file, in order"):
        csv_run([source], [tmp_path / "a.json", tmp_path / "b.json"])


def test_irregular_times_are_refused():
    """gaitndd's stride table (control1.ts) has one row per stride: times are not a sampling grid."""
    stride_table = np.loadtxt(GAITNDD / "control1.ts")
    with pytest.raises(InputError, match=r"control1.ts: line \d+, column '1': time .* s off the regular .* Hz grid "
                                         r"fitted to the file: expected regularly sampled rows"):
        sample_grid(stride_table[:, 0], np.arange(1, len(stride_table) + 1), GAITNDD / "control1.ts", "1")


def test_output_that_is_not_a_folder_is_refused(tmp_path):
    (tmp_path / "study").write_text("not a folder")
    with pytest.raises(InputError, match="study: is not a folder: expected a study folder to create or extend"):
        write_runs(tmp_path / "study", [gaitpdb_run(GAITPDB / "GaCo02_01.txt", ROTATE)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]


def test_nan_cells_refused_by_default_and_written_as_nulls_when_allowed(tmp_path):
    source = tmp_path / "log.csv"
    values = write_fsr_csv(source, n=30)
    lines = source.read_text().splitlines()
    lines[7] = lines[7].rsplit(",", 1)[0] + ",NaN"  # sample 6 of f_ring
    source.write_text("\n".join(lines) + "\n")
    labels = RunLabels(subject="A", task="rotate", condition="c", metadata={"object_diameter_mm": "5"})
    with pytest.raises(InputError) as refused:
        csv_run([source], labels=labels)
    assert str(refused.value) == (f"{source}: line 8, column 'f_ring': nan sample: expected a finite number "
                                  "(pass --allow-gaps to write it as missing)")
    [path] = write_runs(tmp_path / "study", [csv_run([source], options=CsvOptions(allow_gaps=True), labels=labels)],
                        allow_gaps=True)
    fsr = read_run(path).signals["/fsr"]
    values[6, 3] = np.nan
    np.testing.assert_array_equal(fsr.data, values)


def test_manual_examples_run(tmp_path, monkeypatch):
    """The usage examples the README quotes, run as written (in-process: same parser, no startup cost)."""
    import shlex

    import pipeline.importers
    from fingergait.cli import main

    examples = pipeline.importers.MANUAL.split("Examples::")[1].replace("\\\n", " ")
    commands = [shlex.split(line.replace("tests/data", str(DATA)), comments=True) for line in examples.splitlines() if line.strip()]
    assert [c[:3] for c in commands] == [["fingergait", "import", "csv"]] * 2 + [
        ["fingergait", "import", "wfdb"], ["fingergait", "import", "gaitpdb"], ["fingergait", "validate", "gaitpdb"]]
    monkeypatch.chdir(tmp_path)
    Path("gaitpdb.yaml").write_text("contact: {reference_channel: R1}\n")
    fsr = write_fsr_csv(tmp_path / "fsr_log.csv")
    (tmp_path / "fsr_log.csv").write_text((tmp_path / "fsr_log.csv").read_text().replace("f_", ""))
    t = np.arange(500) / 500
    pd.DataFrame({"t": t, "Fx": 0.1, "Fy": t, "Fz": 2 * t, "Tx": 0.0, "Ty": 0.0, "Tz": 0.0}).to_csv("force.csv", index=False)
    pd.DataFrame({"t": np.arange(1000) / 1000, "AbPB": 0.01, "AdP": -0.01}).to_csv("emg.csv", index=False)
    Path("force.json").write_text(json.dumps({"topic": "/force", "metadata": {
        "subject": "A", "task": "grasp", "condition": "rhythm", "run": 1,
        "object_mass_g": 300, "grip_axis": "y", "load_axis": "z"}}))
    Path("emg.json").write_text(json.dumps({"topic": "/emg", "units": "mV"}))
    for command in commands:
        assert main(command[1:]) == 0, command
    study, defects, index = validate_study(tmp_path / "study", reference_channel="thumb")
    assert [d for d in defects if d.severity == "error"] == [] and len(index) == 2
    np.testing.assert_array_equal(read_run(run_path(tmp_path / "study", "A", "rotate", "d65", 1)).signals["/fsr"].data, fsr)
    for folder, channel, runs in (("gaitndd", "left", 2), ("gaitpdb", "R1", 2)):
        study, defects, index = validate_study(tmp_path / folder, reference_channel=channel)
        assert [d for d in defects if d.severity == "error"] == [] and len(index) == runs


def test_a_bad_cell_in_the_first_row_is_named_on_its_own_line(tmp_path):
    # No header: the first row starts with a number, so it is data, and its 'a' is the first defect.
    source = tmp_path / "labels.csv"
    source.write_text("0,a\n0.02,b\n0.04,1\n")
    with pytest.raises(InputError) as refused:
        read_table(source)
    lines = str(refused.value).splitlines()
    assert lines[0] == f"{source}: line 1, column 2 ('2'): 'a' is not a number: expected a number (NaN for a missing sample)"
    assert lines[1].startswith(f"{source}: line 2, column 2 ('2'): 'b' is not a number")
