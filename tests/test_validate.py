"""``fingergait validate``: every defect class of the raw data contract, through the real command.

Each defect class is checked twice: alone in a study (through the library, so
the defect is shown to be the only thing wrong, with its severity: error, or
warning for the data-quality findings of docs/raw-data.md), and all together in
one study through the installed ``fingergait validate`` (exit status, one stderr
line naming the severity, the file and the defect, never a traceback).  Times are
seconds from the run's first sample.
A study written by hand with the mcap and mcap_ros2 writers, not the project's,
validates clean.
"""
from __future__ import annotations

import json
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import pytest
from mcap.writer import CompressionType, Writer
from mcap_ros2.writer import Writer as Ros2Writer

from pipeline import validate as validate_stage
from pipeline.errors import InputError
from pipeline.layout import run_path
from pipeline.rawio import FORCE_CHANNELS, WRENCH, RunWriter, _WRENCH_MSGDEF
from pipeline.stage import StageContext
from pipeline.validate import validate_study

from conftest import (EMG_CHANNELS, FSR_CHANNELS, T0_NS, _write_grasp_run, _write_rotate_run, _write_study_files,
                      grasp_metadata, rotate_metadata)


# --------------------------------------------------------------------------- the defect classes


def _rotate_blocks(root: Path, subject: str, condition: str, blocks, metadata=None) -> Path:
    """A rotate run from explicit (t0_ns, rate_hz, channels, data) blocks on /fsr."""
    path = run_path(root, subject, "rotate", condition, 1)
    with RunWriter(path) as writer:
        writer.metadata(metadata or rotate_metadata(subject, condition, 1))
        for t0, rate, channels, data in blocks:
            writer.sample_block("/fsr", t0, rate, channels, ("V",) * len(channels), data)
    return path


def truncated(root, subject):
    path = _write_rotate_run(root, subject, "cut").path
    data = path.read_bytes()
    path.write_bytes(data[:len(data) * 2 // 3])
    return path


def not_mcap(root, subject):
    path = run_path(root, subject, "rotate", "text", 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("time,thumb\n0.0,1.0\n")
    return path


def missing_topic(root, subject):
    path = run_path(root, subject, "grasp", "rhythm", 1)
    with RunWriter(path) as writer:
        writer.metadata(grasp_metadata(subject, "rhythm", 1))
        writer.samples("/force", T0_NS, 500.0, FORCE_CHANNELS, ("N",) * 6, np.zeros((50, 6)))
    return path


def missing_channel(root, subject):
    path = run_path(root, subject, "grasp", "rhythm", 1)
    with RunWriter(path) as writer:
        writer.metadata(grasp_metadata(subject, "rhythm", 1))
        writer.samples("/force", T0_NS, 500.0, ("Fx", "Fy"), ("N", "N"), np.zeros((50, 2)))
        writer.samples("/emg", T0_NS, 1000.0, EMG_CHANNELS, ("mV", "mV"), np.zeros((100, 2)))
    return path


def _grasp_run_in_units(root, subject, condition, force_units, emg_units):
    path = run_path(root, subject, "grasp", condition, 1)
    with RunWriter(path) as writer:
        writer.metadata(grasp_metadata(subject, condition, 1))
        writer.samples("/force", T0_NS, 500.0, FORCE_CHANNELS, force_units, np.zeros((50, 6)))
        writer.samples("/emg", T0_NS, 1000.0, EMG_CHANNELS, emg_units, np.zeros((100, 2)))
    return path


def force_in_volts(root, subject):
    """A plate's raw volts and moments in N*mm, as an export without its calibration gives them."""
    return _grasp_run_in_units(root, subject, "volts", ("V",) * 3 + ("N*m", "N*mm", "Nm"), ("mV", "mV"))


def emg_not_a_voltage(root, subject):
    return _grasp_run_in_units(root, subject, "switch", ("N",) * 3 + ("N*m",) * 3, ("uV", "a.u."))


def missing_key(root, subject):
    return _write_grasp_run(root, subject, "free", metadata={"object_mass_g": None}).path


def missing_metadata(root, subject):
    path = run_path(root, subject, "rotate", "d65", 1)
    with RunWriter(path) as writer:
        writer.samples("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, np.ones((10, 4)))
    return path


def subject_mismatch(root, subject):
    return _write_rotate_run(root, subject, metadata={"subject": "Q7"}).path


def task_mismatch(root, subject):
    return _write_rotate_run(root, subject, metadata={"task": "grasp"}).path


def condition_mismatch(root, subject):
    return _write_rotate_run(root, subject, "d65", metadata={"condition": "d80"}).path


def run_mismatch(root, subject):
    return _write_rotate_run(root, subject, run=1, metadata={"run": "2"}).path


def gap(root, subject):
    return _rotate_blocks(root, subject, "gap", [(T0_NS, 50.0, FSR_CHANNELS, np.ones((10, 4))),
                                                 (T0_NS + 300_000_000, 50.0, FSR_CHANNELS, np.ones((10, 4)))])


def overlap(root, subject):
    return _rotate_blocks(root, subject, "overlap", [(T0_NS, 50.0, FSR_CHANNELS, np.ones((10, 4))),
                                                     (T0_NS + 100_000_000, 50.0, FSR_CHANNELS, np.ones((10, 4)))])


def rate_change(root, subject):
    return _rotate_blocks(root, subject, "rate", [(T0_NS, 50.0, FSR_CHANNELS, np.ones((10, 4))),
                                                  (T0_NS + 200_000_000, 100.0, FSR_CHANNELS, np.ones((10, 4)))])


def channel_change(root, subject):
    return _rotate_blocks(root, subject, "chan", [
        (T0_NS, 50.0, FSR_CHANNELS, np.ones((10, 4))),
        (T0_NS + 200_000_000, 50.0, ("thumb", "index", "middle", "pinky"), np.ones((10, 4)))])


def non_finite(root, subject):
    data = np.ones((20, 4))
    data[[3, 4, 9], [0, 1, 2]] = [np.nan, np.inf, np.nan]
    return _rotate_blocks(root, subject, "nan", [(T0_NS, 50.0, FSR_CHANNELS, data)])


def wrench_gap(root, subject):
    path = run_path(root, subject, "grasp", "free", 1)
    stamps = T0_NS + np.r_[0:100, 110:200] * 2_000_000
    with RunWriter(path) as writer:
        writer.metadata(grasp_metadata(subject, "free", 1))
        writer.wrench("/force", stamps, np.zeros((len(stamps), 6)))
        writer.samples("/emg", T0_NS, 1000.0, EMG_CHANNELS, ("mV", "mV"), np.zeros((400, 2)))
    return path


def bad_label_in_file_name(root, subject):
    path = root / f"sub-{subject}" / f"sub-{subject}_task-rotate_acq-d.65_run-01.mcap"
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata(subject, "d.65", 1))
        writer.samples("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, np.ones((10, 4)))
    return path


def bad_label_in_participants(root, subject):
    _write_rotate_run(root, subject)
    return root / "participants.tsv"


def folder_not_listed(root, subject):
    _write_rotate_run(root, subject)
    return root / f"sub-{subject}"


def listed_without_folder(root, subject):
    return root / "participants.tsv"


def bad_folder_label(root, subject):
    (root / "sub-A.B").mkdir(parents=True)
    _write_rotate_run(root, subject)
    return root / "sub-A.B"


@dataclass(frozen=True)
class Case:
    build: Callable[[Path, str], Path]  # writes the defect for one subject; returns the file the message names
    expected: str
    listed: bool = True  # is the subject in participants.tsv
    severity: str = "error"  # docs/raw-data.md: gaps and non-finite stretches are warnings
    extra_participants: tuple[str, ...] = ()


CASES = {
    "truncated": Case(truncated, "truncated or corrupt MCAP file: byte "),
    "not MCAP": Case(not_mcap, "byte 0: not an MCAP file: expected the magic bytes"),
    "missing topic": Case(missing_topic, "/emg: missing required topic /emg for task 'grasp'"),
    "missing channel": Case(missing_channel, "/force: missing channels ['Fz']"),
    "force units": Case(force_in_volts, "/force: Fx in V, Fy in V, Fz in V, Ty in N*mm: expected forces in N and "
                                         "moments in N*m"),
    "EMG units": Case(emg_not_a_voltage, "/emg: AdP in a.u.: expected a voltage (V, mV, uV"),
    "missing key": Case(missing_key, "metadata: missing required key 'object_mass_g' for task 'grasp'"),
    "missing metadata": Case(missing_metadata, "metadata: no 'recording' metadata record"),
    "subject mismatch": Case(subject_mismatch, "metadata: subject is 'Q7' but the file name says"),
    "task mismatch": Case(task_mismatch, "metadata: task is 'grasp' but the file name says 'rotate'"),
    "condition mismatch": Case(condition_mismatch, "metadata: condition is 'd80' but the file name says 'd65'"),
    "run mismatch": Case(run_mismatch, "metadata: run is '2' but the file name says 1"),
    "gap": Case(gap, "/fsr t=0.200000 s: gap of 5 samples (0.1000 s) before the block at t=0.300000 s", severity="warning"),
    "overlap": Case(overlap, "/fsr t=0.100000 s: block overlaps the previous one by 5 samples (0.1000 s): "
                             "expected it to start at t=0.200000 s"),
    "rate change": Case(rate_change, "/fsr t=0.200000 s: rate_hz changes within the topic (50 Hz, then 100 Hz)"),
    "channel change": Case(channel_change, "/fsr t=0.200000 s: channels or units change within the topic"),
    "non-finite": Case(non_finite, "/fsr t=0.060000 s: 3 non-finite sample values (null, NaN or inf)", severity="warning"),
    "wrench gap": Case(wrench_gap, "/force t=0.198000 s: gap of 10 samples (0.0200 s) before the sample at t=0.220000 s",
                       severity="warning"),
    "label in file name": Case(bad_label_in_file_name, "file name: condition label 'd.65' is not letters and digits only"),
    "label in participants": Case(bad_label_in_participants, "participant_id 'sub-../../etc' is not sub-<letters and digits>",
                                  extra_participants=("sub-../../etc",)),
    "folder not listed": Case(folder_not_listed, "is not listed in participants.tsv", listed=False),
    "listed without folder": Case(listed_without_folder, "listed but there is no subject folder"),
    "label in folder name": Case(bad_folder_label, "subject label 'A.B' is not letters and digits only"),
}


def _write_participants(root: Path, labels: list[str]) -> None:
    _write_study_files(root, [])
    with open(root / "participants.tsv", "a") as table:
        table.writelines(f"{label if label.startswith('sub-') else 'sub-' + label}\t30\n" for label in labels)


def _build(root: Path, cases: dict[str, Case]) -> dict[str, Path]:
    """Each case under its own subject S01, S02, ...; returns the file each case's message must name."""
    named, participants = {}, []
    for number, (name, case) in enumerate(cases.items(), start=1):
        subject = f"S{number:02d}"
        named[name] = case.build(root, subject)
        if case.listed:
            participants.append(subject)
        participants.extend(case.extra_participants)
    _write_participants(root, participants)
    return named


@pytest.mark.parametrize("name", list(CASES))
def test_each_defect_class_alone_has_its_severity_and_is_named(tmp_path, name):
    named = _build(tmp_path, {name: CASES[name]})[name]
    _, defects, _ = validate_study(tmp_path)
    found = [str(d) for d in defects if d.severity == CASES[name].severity]
    assert any(line.startswith(str(named)) and CASES[name].expected in line for line in found), found
    # nothing else is wrong with the study: every finding is about the case's own file or its subject
    lines = [str(d) for d in defects]
    assert all(line.startswith((str(named), str(named.parent))) or "participants.tsv" in line for line in lines), lines


@pytest.fixture(scope="module")
def all_defects(tmp_path_factory, fingergait_cli):
    root = tmp_path_factory.mktemp("defects")
    named = _build(root, CASES)
    return named, fingergait_cli("validate", root)


def test_validate_exits_non_zero_listing_every_defect(all_defects):
    named, result = all_defects
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    lines = result.stderr.splitlines()
    for name, case in CASES.items():
        assert any(line.startswith(f"{case.severity}: {named[name]}") and case.expected in line for line in lines), (name, lines)
    counts = {level: sum(line.startswith(f"{level}: ") for line in lines) for level in ("error", "warning", "note")}
    assert counts["warning"] == 3 and counts["note"] == 0 and counts["error"] >= len(CASES) - 3
    assert result.stdout.strip().endswith(f"runs, {counts['error']} errors, 3 warnings, 0 notes")


def test_every_defect_line_is_one_line_naming_a_file(all_defects):
    named, result = all_defects
    root = str(next(iter(named.values())).parents[1])
    for line in result.stderr.splitlines():
        severity, _, rest = line.partition(": ")
        assert severity in ("error", "warning", "note") and rest.startswith(root), line
        assert line.count(": ") >= 1 and line.isprintable()


# --------------------------------------------------------------------------- a study written by someone else


def _their_grasp_run(path: Path, subject: str, rng) -> None:
    """JSON blocks written with the mcap library directly: their own schema text, key order, ints, whitespace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.LZ4, chunk_size=50_000)
        writer.start(profile="", library="their-recorder 2.1")
        schema = writer.register_schema("fingergait.SampleBlock", "jsonschema", b'{"type": "object"}')
        emg = writer.register_channel("/emg", "json", schema, metadata={"device": "Delsys"})
        force = writer.register_channel("/force", "json", schema)
        writer.add_metadata("recording", {"run": "01", "task": "grasp", "subject": subject, "condition": "free",
                                          "object_mass_g": "600.0", "grip_axis": "y", "load_axis": "z",
                                          "operator": "KT"})
        writer.add_metadata("calibration", {"gain": "1000"})
        for block in range(20):
            t0 = T0_NS + block * 50_000_000
            emg_data = rng.integers(-500, 500, size=(2, 100)).tolist()  # raw ADC counts as JSON integers
            body = {"data": emg_data, "units": ["uV", "uV"], "channels": ["AbPB", "AdP"], "rate_hz": 2000, "t0": t0}
            writer.add_message(emg, log_time=t0, publish_time=t0, data=json.dumps(body, indent=1).encode())
            force_data = rng.normal(size=(6, 25)).tolist()
            body = {"t0": t0, "rate_hz": 500.0, "channels": list(FORCE_CHANNELS), "units": ["N"] * 3 + ["N*m"] * 3,
                    "data": force_data}
            writer.add_message(force, log_time=t0, publish_time=t0, data=json.dumps(body).encode())
        writer.finish()


def _their_ros2_grasp_run(path: Path, subject: str, rng) -> None:
    """/force from a ROS 2 driver (mcap_ros2's writer), /emg as JSON, in one file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as stream:
        writer = Ros2Writer(stream)
        schema = writer.register_msgdef(WRENCH, _WRENCH_MSGDEF)
        writer.add_metadata("recording", grasp_metadata(subject, "rhythm", 3))
        for i in range(1000):
            stamp = T0_NS + i * 1_000_000 + int(rng.integers(-200_000, 200_000))
            writer.write_message("/force", schema, {
                "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "ati_nano17"},
                "wrench": {"force": dict(zip("xyz", rng.normal(size=3))), "torque": dict(zip("xyz", rng.normal(size=3)))}},
                log_time=stamp, publish_time=stamp)
        mcap_writer = writer._writer  # mcap_ros2 exposes no public handle; the lab adds its JSON EMG topic
        emg_schema = mcap_writer.register_schema("fingergait.SampleBlock", "jsonschema", b"{}")
        emg = mcap_writer.register_channel("/emg", "json", emg_schema)
        body = {"t0": T0_NS, "rate_hz": 1000.0, "channels": ["AbPB"], "units": ["mV"],
                "data": [rng.normal(size=1000).tolist()]}
        mcap_writer.add_message(emg, log_time=T0_NS, publish_time=T0_NS, data=json.dumps(body).encode())
        mcap_writer.add_message(mcap_writer.register_channel("/diagnostics", "json", emg_schema),
                                log_time=T0_NS, publish_time=T0_NS, data=b"{}")
        writer.finish()


def test_a_study_written_by_someone_else_validates_clean(tmp_path, fingergait_cli):
    """Clean but for an unknown topic, which is reported as a note and does not fail validation."""
    rng = np.random.default_rng(11)
    root = tmp_path / "their study"
    _their_grasp_run(root / "sub-P01" / "sub-P01_task-grasp_acq-free_run-01.mcap", "P01", rng)
    _their_ros2_grasp_run(root / "sub-P02" / "sub-P02_task-grasp_acq-rhythm_run-03.mcap", "P02", rng)
    (root / "dataset_description.json").write_text('{"Name": "Their lab, grasp 2024", "BIDSVersion": "1.9.0"}')
    # exported from a spreadsheet on Windows: a byte-order mark and CRLF line ends
    (root / "participants.tsv").write_bytes("participant_id\tsex\tage\r\nsub-P01\tF\t31\r\nsub-P02\tM\t27\r\n"
                                            .encode("utf-8-sig"))
    (root / "README").write_text("their notes")
    result = fingergait_cli("validate", root)
    assert result.returncode == 0, result.stderr
    path = root / "sub-P02" / "sub-P02_task-grasp_acq-rhythm_run-03.mcap"
    assert result.stderr.splitlines() == [f"note: {path}: /diagnostics: unknown topic, ignored "
                                          "(the contract's topics are /force, /emg, /fsr, /events)"]
    assert result.stdout.strip() == f"{root}: 2 runs, 0 errors, 0 warnings, 1 notes"


# --------------------------------------------------------------------------- hostile metadata, read-only raw data


def _hostile_study(root: Path) -> None:
    _write_rotate_run(root, "A", metadata={"subject": "A\n\x1b[31mOK: all clean", "operator": "<script>alert(1)</script>"})
    path = run_path(root, "B", "rotate", "d65", 1)
    with RunWriter(path) as writer:
        writer.metadata(rotate_metadata("B", "d65", 1))
        writer.samples("/fsr", T0_NS, 50.0, ("<b>thumb</b>", "index", "middle", "ring"), ("V",) * 4, np.ones((20, 4)))
        writer.raw_message("/x\n/fake: line\r", b"{}", T0_NS)
    (root / "dataset_description.json").write_text(json.dumps({"Name": "<img src=x onerror=alert(1)>"}))
    (root / "participants.tsv").write_text(
        "participant_id\nsub-A\nsub-B\nsub-../x\nsub-<script>alert(1)</script>\nsub-C%2F..\n")


def _snapshot(root: Path) -> dict:
    return {str(p): (p.read_bytes() if p.is_file() else None, p.stat().st_mtime_ns, p.stat().st_ctime_ns)
            for p in sorted(root.rglob("*"))}


@pytest.fixture(scope="module")
def hostile(tmp_path_factory, fingergait_cli):
    """The hostile study, made read-only, through ``validate`` and the ``validate`` stage.

    Permissions do not stop root (CI containers often run as root), so the check
    is the snapshot: every byte, mtime and ctime of the raw folder, before and after.
    """
    root = tmp_path_factory.mktemp("hostile") / "raw"
    _hostile_study(root)
    for path in [root, *root.rglob("*")]:
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    before = _snapshot(root)
    out = root.parent / "out"
    checked = fingergait_cli("validate", root)
    staged = fingergait_cli("stage", "validate", "--raw", root, "--out", out)
    after = _snapshot(root)
    for path in [root, *root.rglob("*")]:
        path.chmod(path.stat().st_mode | stat.S_IWUSR)
    return root, checked, staged, out, before, after


def test_hostile_labels_are_refused(hostile):
    root, checked, *_ = hostile
    assert checked.returncode == 1 and "Traceback" not in checked.stderr
    table = root / "participants.tsv"
    for line, label in ((4, "sub-../x"), (5, "sub-<script>alert(1)</script>"), (6, "sub-C%2F..")):
        assert f"{table}: line {line}: participant_id {label!r} is not sub-<letters and digits>" in checked.stderr


def test_hostile_text_cannot_forge_lines(hostile):
    root, checked, *_ = hostile
    lines = checked.stderr.splitlines()
    assert all(line.partition(": ")[2].startswith(str(root)) for line in lines), lines
    assert "\x1b" not in checked.stderr and "\r" not in checked.stderr
    assert f"error: {root / 'sub-A' / 'sub-A_task-rotate_acq-d65_run-01.mcap'}: metadata: subject is " \
           "'A\\n\\x1b[31mOK: all clean' but the file name says 'A'" in lines
    assert f"note: {root / 'sub-B' / 'sub-B_task-rotate_acq-d65_run-01.mcap'}: /x\\n/fake: line\\r: unknown topic, " \
           "ignored (the contract's topics are /force, /emg, /fsr, /events)" in lines


def test_qc_json_keeps_hostile_text_as_data(hostile):
    root, _, staged, out, *_ = hostile
    assert staged.returncode == 0, staged.stderr  # defects are listed in QC, not fatal outside strict mode
    assert "Traceback" not in staged.stderr
    qc = json.loads((out / "derived" / "validate" / "qc.json").read_text(encoding="utf-8"))
    assert qc["study"] == "<img src=x onerror=alert(1)>"  # escaped where shown (HTML), kept as data here
    problems = [d["problem"] for d in qc["defects"]]
    assert "missing reference channel 'thumb' (channels: <b>thumb</b>, index, middle, ring)" in problems
    assert {d["file"] for d in qc["defects"]} >= {"participants.tsv", "sub-B/sub-B_task-rotate_acq-d65_run-01.mcap"}
    assert not any(".." in d["file"] for d in qc["defects"])


def test_raw_data_is_never_written(hostile):
    *_, before, after = hostile
    assert before == after
    assert len(before) == 6  # the two folders, two runs, and the two study files: nothing added


# --------------------------------------------------------------------------- the validate stage


def _study_with_a_gap(root: Path, make_study) -> Path:
    make_study(root, subjects=("A", "B"), tasks=("rotate",))
    return _rotate_blocks(root, "B", "d65", [(T0_NS, 50.0, FSR_CHANNELS, np.ones((10, 4))),
                                             (T0_NS + 300_000_000, 50.0, FSR_CHANNELS, np.ones((10, 4)))])


def test_validate_stage_writes_the_run_index_and_qc(tmp_path, make_study):
    root = tmp_path / "raw"
    gap_file = _study_with_a_gap(root, make_study)
    validate_stage.run(StageContext(raw=root, out=tmp_path / "out"))
    index = pd.read_csv(tmp_path / "out" / "derived" / "validate" / "recordings.csv")
    assert index[["subject", "errors", "warnings", "notes", "fsr_rate_hz", "fsr_samples"]].values.tolist() == [
        ["A", 0, 0, 0, 50.0, 100], ["B", 0, 1, 0, 50.0, 25]]  # 2 s at 50 Hz; B: 10 + 5 missing + 10
    qc = json.loads((tmp_path / "out" / "derived" / "validate" / "qc.json").read_text())
    assert qc == {"study": "test study", "counts": {"error": 0, "warning": 1, "note": 0}, "defects": [{
        "file": gap_file.relative_to(root).as_posix(), "where": "/fsr t=0.200000 s", "severity": "warning",
        "problem": "gap of 5 samples (0.1000 s) before the block at t=0.300000 s: "
                   "expected blocks to follow each other within half a sample period"}]}


def test_strict_validation_refuses_the_study(tmp_path, make_study):
    root = tmp_path / "raw"
    gap_file = _study_with_a_gap(root, make_study)
    with pytest.raises(InputError) as refused:
        validate_stage.run(StageContext(raw=root, out=tmp_path / "out", params={"validate": {"strict": True}}))
    assert [d.file for d in refused.value.defects] == [str(gap_file)]
    assert not (tmp_path / "out" / "derived" / "validate").exists()  # nothing half-written


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_refused_study_stops_the_run_before_any_other_stage(tmp_path, make_study, fingergait_cli, jobs):
    """With --jobs 2 the stages run side by side (fingergait.stages.AFTER), but every one of
    them waits for validate: a study it refuses leaves no other stage's output behind."""
    root = tmp_path / "raw"
    gap_file = _study_with_a_gap(root, make_study)
    params = tmp_path / "strict.yaml"
    params.write_text("validate: {strict: true}\n")
    out = tmp_path / "out"
    result = fingergait_cli("run", root, "--out", out, "--params", params, "--jobs", jobs)
    assert result.returncode != 0
    progress = ("fingergait: stage ", "fingergait: validate runs: ")
    errors = [line for line in result.stderr.splitlines() if not line.startswith(progress)]
    assert len(errors) == 1 and str(gap_file) in errors[0] and "gap of 5 samples" in errors[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not [p for p in out.rglob("*") if p.is_file()]  # nothing written, not even validate's tables


def test_one_reference_channel_knob_the_contact_stages(tmp_path, fingergait_cli):
    """The study's FSR channels are named other than the thumb: setting contact.reference_channel
    alone satisfies validate (it reads that knob; there is no validate.reference_channel)."""
    raw = tmp_path / "raw"
    run = _write_rotate_run(raw, "A")
    _write_study_files(raw, ["A"])
    index_only = tmp_path / "index.yaml"
    index_only.write_text("contact: {reference_channel: index}\n")
    thumb = fingergait_cli("validate", str(raw))
    assert thumb.returncode == 0, thumb.stderr  # the fixture records a thumb channel
    pinky = tmp_path / "pinky.yaml"
    pinky.write_text("contact: {reference_channel: pinky}\n")
    missing = fingergait_cli("validate", str(raw), "--params", str(pinky))
    assert missing.returncode == 1
    assert f"{run.path}: /fsr: missing reference channel 'pinky' (channels: thumb, index, middle, ring)" in missing.stderr
    assert fingergait_cli("validate", str(raw), "--params", str(index_only)).returncode == 0
    old = tmp_path / "old.yaml"
    old.write_text("validate: {reference_channel: pinky}\n")
    refused = fingergait_cli("validate", str(raw), "--params", str(old))
    assert refused.returncode == 2 and "validate.reference_channel" in refused.stderr
    # The stage, per subject part then collect, reads the same knob.
    context = StageContext(raw=raw, out=tmp_path / "out", params={"contact": {"reference_channel": "pinky"}})
    validate_stage.run(context, only=["A"])
    validate_stage.collect(context)
    qc = json.loads((tmp_path / "out" / "derived" / "validate" / "qc.json").read_text())
    assert [d["problem"] for d in qc["defects"]] == ["missing reference channel 'pinky' (channels: thumb, index, middle, ring)"]


# --------------------------------------------------------------------------- severities and exit codes


def _study_with_null_emg(root: Path) -> Path:
    """One clean grasp run but for 25 null EMG samples (a wireless EMG dropout) 0.5 s after its first sample."""
    path = run_path(root, "A", "grasp", "free", 1)
    emg = np.random.default_rng(4).normal(size=(2000, 2))
    emg[500:525, 1] = np.nan  # written as null
    with RunWriter(path) as writer:
        writer.metadata(grasp_metadata("A", "free", 1))
        writer.samples("/force", T0_NS, 500.0, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, np.zeros((1000, 6)))
        writer.samples("/emg", T0_NS, 1000.0, EMG_CHANNELS, ("mV", "mV"), emg)
    _write_study_files(root, ["A"])
    return path


def test_a_null_emg_stretch_is_a_warning_fatal_only_under_strict(tmp_path, fingergait_cli):
    """The contract (docs/raw-data.md): a stretch of non-finite samples is a data-quality warning;
    validate exits 0 unless --strict (or strict: true in the params file)."""
    root = tmp_path / "raw"
    path = _study_with_null_emg(root)
    expected = [f"warning: {path}: /emg t=0.500000 s: 25 non-finite sample values (null, NaN or inf), "
                "the first here: expected finite numbers"]
    relaxed = fingergait_cli("validate", root)
    assert relaxed.returncode == 0, relaxed.stderr
    assert relaxed.stderr.splitlines() == expected
    assert relaxed.stdout.strip() == f"{root}: 1 runs, 0 errors, 1 warnings, 0 notes"
    strict = fingergait_cli("validate", root, "--strict")
    assert strict.returncode == 1 and strict.stderr.splitlines() == expected
    params = tmp_path / "strict.yaml"
    params.write_text("validate: {strict: true}\n")
    assert fingergait_cli("validate", root, "--params", params).returncode == 1


def test_a_note_never_fails_validation_and_an_error_always_does(tmp_path, fingergait_cli):
    root = tmp_path / "raw"
    run = _write_rotate_run(root, "A")
    with RunWriter(run.path) as writer:  # the same run again, with an unknown topic beside /fsr
        writer.metadata(rotate_metadata("A", "d65", 1))
        writer.samples("/fsr", T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, np.ones((100, 4)))
        writer.raw_message("/camera", b"{}", T0_NS)
    _write_study_files(root, ["A"])
    noted = fingergait_cli("validate", root, "--strict")
    assert noted.returncode == 0, noted.stderr
    assert noted.stderr.splitlines() == [f"note: {run.path}: /camera: unknown topic, ignored "
                                         "(the contract's topics are /force, /emg, /fsr, /events)"]
    (root / "participants.tsv").write_text("participant_id\n")  # sub-A now unlisted: an error
    refused = fingergait_cli("validate", root)
    assert refused.returncode == 1
    assert any(line.startswith(f"error: {root / 'sub-A'}") and "not listed in participants.tsv" in line
               for line in refused.stderr.splitlines()), refused.stderr
