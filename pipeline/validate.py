"""Stage ``validate``: check a study against the raw data contract and index its runs.

``validate_study`` lists every defect of every file (it never stops at the
first); the stage writes the index of runs and the QC findings that every
later stage and the report read.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import pandas as pd

from .atomic import write_csv, write_json
from .errors import Defect, InputError
from .layout import Study, scan_study
from .rawio import Recording, read_run


@dataclass(frozen=True)
class Params:
    # The FSR channel whose touch onsets cut cycles must exist in every rotate run.
    reference_channel: str = "thumb"
    # strict: refuse the whole run on any data defect instead of excluding what it touches.
    strict: bool = False


def iter_recordings(study: Study, task: str | None = None) -> Iterator[Recording]:
    """Read the study's runs one at a time (memory is bounded by the largest run)."""
    for run in study.runs:
        if task is None or run.task == task:
            yield read_run(run.path, run)


def recording_defects(recording: Recording, params: Params = Params()) -> list[Defect]:
    defects = list(recording.defects)
    fsr = recording.signals.get("/fsr")
    if recording.task == "rotate" and fsr is not None and params.reference_channel not in fsr.channels:
        defects.append(Defect(str(recording.path), "/fsr",
                              f"missing reference channel {params.reference_channel!r} (channels: {', '.join(fsr.channels)})"))
    return defects


def validate_study(root: str | Path, params: Params = Params()) -> tuple[Study, list[Defect], list[dict]]:
    """Every defect of the study, and one index row per readable run."""
    study = scan_study(root)
    defects = list(study.defects)
    index = []
    for recording in iter_recordings(study):
        found = recording_defects(recording, params)
        defects.extend(found)
        row = {"subject": recording.subject, "task": recording.task, "condition": recording.condition,
               "run": recording.run, "file": recording.path.relative_to(study.root).as_posix(),
               "fatal_defects": sum(d.fatal for d in found)}
        for topic, signal in sorted(recording.signals.items()):
            row[f"{topic.strip('/')}_rate_hz"] = signal.rate_hz
            row[f"{topic.strip('/')}_samples"] = signal.n_samples
        for key in ("object_mass_g", "object_diameter_mm"):
            if key in recording.metadata:
                row[key] = recording.metadata[key]
        index.append(row)
    return study, defects, index


def run(context, only=None) -> None:
    params = context.stage_params("validate", Params)
    study, defects, index = validate_study(context.raw, params)
    fatal = [d for d in defects if d.fatal]
    if params.strict and fatal:
        raise InputError(fatal)
    if not study.runs:
        raise InputError(defects or [Defect(str(context.raw), "", "no run files found")])
    out = context.derived / "validate"
    write_csv(out / "recordings.csv", pd.DataFrame(index))
    write_json(out / "qc.json", {
        "study": study.name,
        "defects": [{"file": Path(d.file).relative_to(study.root).as_posix() if Path(d.file).is_relative_to(study.root) else d.file,
                     "where": d.where, "problem": d.problem, "fatal": d.fatal} for d in defects],
    })
