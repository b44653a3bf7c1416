"""Stage ``validate``: check a study against the raw data contract and index its runs.

``validate_study`` lists every defect of every file (it never stops at the
first); the stage writes the index of runs and the QC findings that every
later stage and the report read.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Iterator

import pandas as pd

from .contract import RECORDINGS, Files, defects_from_part, defects_to_part, qc_rows, write_json, write_table
from .errors import Defect, InputError, count_severities
from .layout import RunFile, Study, scan_study
from .rawio import Recording, read_run
from .settings import ContactParams, ValidateParams as Params
from .stage import Parts


def iter_recordings(study: Study, task: str | None = None) -> Iterator[Recording]:
    """Read the study's runs one at a time (memory is bounded by the largest run)."""
    for run in study.runs:
        if task is None or run.task == task:
            yield read_run(run.path, run)


def recording_defects(recording: Recording, reference_channel: str = ContactParams.reference_channel) -> list[Defect]:
    """The run's defects, and a missing reference channel (the contact stage cuts cycles at its touches)."""
    defects = list(recording.defects)
    fsr = recording.signals.get("/fsr")
    if recording.task == "rotate" and fsr is not None and reference_channel not in fsr.channels:
        defects.append(Defect(str(recording.path), "/fsr",
                              f"missing reference channel {reference_channel!r} (channels: {', '.join(fsr.channels)})"))
    return defects


def _index_row(recording: Recording, root: Path, found: list[Defect]) -> dict:
    row = {"subject": recording.subject, "task": recording.task, "condition": recording.condition,
           "run": recording.run, "file": recording.path.relative_to(root).as_posix(),
           **{f"{level}s": count for level, count in count_severities(found).items()}}
    for topic, signal in sorted(recording.signals.items()):
        row[f"{topic.strip('/')}_rate_hz"] = signal.rate_hz
        row[f"{topic.strip('/')}_samples"] = signal.n_samples
    for key in ("object_mass_g", "object_diameter_mm"):
        if key in recording.metadata:
            row[key] = recording.metadata[key]
    return row


def _check_run(run: RunFile, root: Path, reference_channel: str) -> tuple[list[Defect], dict]:
    """One run read and checked: its defects and its index row."""
    recording = read_run(run.path, run)
    found = recording_defects(recording, reference_channel)
    return found, _index_row(recording, root, found)


def validate_study(root: str | Path, reference_channel: str = ContactParams.reference_channel) -> tuple[Study, list[Defect], list[dict]]:
    """Every defect of the study, and one index row per readable run."""
    study = scan_study(root)
    defects = list(study.defects)
    index = []
    for run in study.runs:
        found, row = _check_run(run, study.root, reference_channel)
        defects.extend(found)
        index.append(row)
    return study, defects, index


# --------------------------------------------------------------------------- the stage: a part per subject


def _subjects(context) -> dict[str, list[RunFile]]:
    runs: dict[str, list[RunFile]] = {}
    for run in scan_study(context.raw).runs:
        runs.setdefault(run.subject, []).append(run)
    return runs


def write_parts(context, subjects: dict[str, list[RunFile]], whole: bool) -> None:
    """Read and check every run of ``subjects`` and write one part per subject (its runs' defects
    and index rows); runs fan out through ``context.map``.  With ``strict``, any error or warning
    refuses them all (and, for the ``whole`` study, the study's own defects)."""
    params = context.stage_params("validate", Params)
    study = scan_study(context.raw)
    runs = [run for group in subjects.values() for run in group]
    reference = context.stage_params("contact", ContactParams).reference_channel
    checked = context.map(functools.partial(_check_run, root=study.root, reference_channel=reference), runs,
                          desc="validate runs")
    # strict: refused before any part is written.
    refused = [d for d in (study.defects if whole else []) if d.refuses(params.strict)]
    refused += [d for found, _ in checked for d in found if d.refuses(params.strict)]
    if params.strict and refused:
        raise InputError(refused)
    results = iter(checked)
    for subject, group in subjects.items():
        found = [next(results) for _ in group]
        PARTS.save(context, subject, group, {"subject": subject, "defects": [d for f, _ in found for d in defects_to_part(f)],
                                             "index": [row for _, row in found]})


PARTS = Parts("validate", "runs", "study.subjects", _subjects, write_parts, "pipeline.validate", part=Files.validate_part)
run = PARTS.run


def collect(context) -> None:
    """``recordings.csv`` and ``qc.json`` from the study's own defects and the subjects' parts."""
    params = context.stage_params("validate", Params)
    study = scan_study(context.raw)
    defects, index = list(study.defects), []
    for _, _, part in PARTS.read(context):
        defects.extend(defects_from_part(part["defects"]))
        index.extend(part["index"])
    refused = [d for d in defects if d.refuses(params.strict)]
    if params.strict and refused:
        raise InputError(refused)
    if not study.runs:
        raise InputError(defects or [Defect(str(context.raw), "", "no run files found")])
    write_table(context.files.recordings, pd.DataFrame(index), RECORDINGS)
    write_json(context.files.validate_qc, {"study": study.name, "counts": count_severities(defects),
                                           "defects": qc_rows(defects, study.root, severity=True)})
