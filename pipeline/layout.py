"""The study folder: BIDS-style names, participants.tsv, dataset_description.json.

Labels are checked against ``LABEL`` before any path is built from them, so a
hostile ``participant_id`` such as ``sub-../../etc`` never reaches the file system.
"""
from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from pathlib import Path

from .errors import Defect, InputError

TASKS = ("grasp", "rotate")
LABEL = re.compile(r"[A-Za-z0-9]+")
RUN_NUMBER = re.compile(r"[0-9]+")
RUN_FILE = re.compile(
    r"sub-(?P<subject>[^_/]+)_task-(?P<task>[^_/]+)_acq-(?P<condition>[^_/]+)_run-(?P<run>[^_/]+)\.mcap"
)


@dataclass(frozen=True)
class RunFile:
    """One run's MCAP file and what its name says about it."""

    path: Path
    subject: str
    task: str
    condition: str
    run: int

    @property
    def name(self) -> str:
        return self.path.name


def is_label(text: str) -> bool:
    return LABEL.fullmatch(text) is not None


def run_filename(subject: str, task: str, condition: str, run: int) -> str:
    for what, value in (("subject", subject), ("condition", condition)):
        if not is_label(value):
            raise ValueError(f"{what} label {value!r} is not letters and digits only")
    if task not in TASKS:
        raise ValueError(f"task {task!r} is not one of {', '.join(TASKS)}")
    return f"sub-{subject}_task-{task}_acq-{condition}_run-{run:02d}.mcap"


def run_path(root: Path, subject: str, task: str, condition: str, run: int) -> Path:
    return root / f"sub-{subject}" / run_filename(subject, task, condition, run)


def parse_run_filename(path: Path) -> tuple[RunFile | None, list[Defect]]:
    """Parse a run file name; return the RunFile or the defects that prevent it."""
    match = RUN_FILE.fullmatch(path.name)
    if match is None:
        return None, [Defect(str(path), "file name",
                             "expected sub-<label>_task-<task>_acq-<condition>_run-<NN>.mcap")]
    defects = []
    for key in ("subject", "condition"):
        if not is_label(match[key]):
            defects.append(Defect(str(path), "file name", f"{key} label {match[key]!r} is not letters and digits only"))
    if match["task"] not in TASKS:
        defects.append(Defect(str(path), "file name", f"task {match['task']!r} is not one of {', '.join(TASKS)}"))
    if not RUN_NUMBER.fullmatch(match["run"]):
        defects.append(Defect(str(path), "file name", f"run {match['run']!r} is not a number"))
    if defects:
        return None, defects
    return RunFile(path, match["subject"], match["task"], match["condition"], int(match["run"])), []


@dataclass(frozen=True)
class Study:
    """What the study folder holds, as found; defects are collected, not raised."""

    root: Path
    description: dict
    participants: list[dict]
    runs: list[RunFile]
    defects: list[Defect]

    @property
    def name(self) -> str:
        return str(self.description.get("Name", self.root.name))

    def runs_of(self, task: str) -> list[RunFile]:
        return [r for r in self.runs if r.task == task]


def _read_description(root: Path, defects: list[Defect]) -> dict:
    path = root / "dataset_description.json"
    if not path.is_file():
        defects.append(Defect(str(path), "", "missing: expected a JSON object with at least \"Name\""))
        return {}
    try:
        description = json.loads(path.read_text(encoding="utf-8-sig"))  # a BOM (Excel, Notepad) is not data
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        defects.append(Defect(str(path), "", f"not a readable JSON object ({type(exc).__name__}: {str(exc)[:100]})"))
        return {}
    if not isinstance(description, dict) or not isinstance(description.get("Name"), str):
        defects.append(Defect(str(path), "Name", "expected a JSON object with a string \"Name\""))
        return description if isinstance(description, dict) else {}
    return description


def _read_participants(root: Path, defects: list[Defect]) -> list[dict]:
    path = root / "participants.tsv"
    if not path.is_file():
        defects.append(Defect(str(path), "", "missing: expected a tab-separated table with a participant_id column"))
        return []
    try:
        text = path.read_text(encoding="utf-8-sig")  # a BOM (Excel, Notepad) is not data
        rows = list(csv.DictReader(text.splitlines(), delimiter="\t"))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        defects.append(Defect(str(path), "", f"not a readable tab-separated UTF-8 table ({str(exc)[:100]})"))
        return []
    header = text.splitlines()[0].split("\t") if text.strip() else []
    if not header or header[0] != "participant_id":
        defects.append(Defect(str(path), "header", "expected the first column to be participant_id"))
        return []
    participants, seen = [], set()
    for line, row in enumerate(rows, start=2):
        pid = row.get("participant_id") or ""
        label = pid[4:] if pid.startswith("sub-") else None
        if label is None or not is_label(label):
            defects.append(Defect(str(path), f"line {line}",
                                  f"participant_id {pid!r} is not sub-<letters and digits>"))
            continue
        if label in seen:
            defects.append(Defect(str(path), f"line {line}", f"participant_id {pid!r} is listed twice"))
            continue
        seen.add(label)
        participants.append({**row, "participant_id": pid, "label": label})
    return participants


def _listing(folder: Path, defects: list[Defect]) -> list[Path]:
    try:
        return sorted(folder.iterdir())
    except OSError as exc:
        defects.append(Defect(str(folder), "", f"cannot list the folder ({exc.strerror or exc})"))
        return []


def scan_study(root: str | Path) -> Study:
    """Find everything in a study folder without opening any run file."""
    root = Path(root)
    defects: list[Defect] = []
    if not root.is_dir():
        return Study(root, {}, [], [], [Defect(str(root), "", "not a folder: expected a study folder in the raw data contract")])
    description = _read_description(root, defects)
    participants = _read_participants(root, defects)
    listed = {p["label"] for p in participants}
    runs: list[RunFile] = []
    found_subjects = set()
    for entry in _listing(root, defects):
        if not entry.name.startswith("sub-"):
            continue
        label = entry.name[4:]
        if not entry.is_dir():
            defects.append(Defect(str(entry), "", "expected a subject folder"))
            continue
        if not is_label(label):
            defects.append(Defect(str(entry), "", f"subject label {label!r} is not letters and digits only"))
            continue
        found_subjects.add(label)
        if label not in listed and participants is not None:
            defects.append(Defect(str(entry), "", f"subject sub-{label} is not listed in participants.tsv"))
        for file in _listing(entry, defects):
            if file.suffix != ".mcap":
                continue
            run, problems = parse_run_filename(file)
            defects.extend(problems)
            if run is None:
                continue
            if run.subject != label:
                defects.append(Defect(str(file), "file name", f"subject {run.subject!r} does not match its folder sub-{label}"))
                continue
            runs.append(run)
    for label in sorted(listed - found_subjects):
        defects.append(Defect(str(root / "participants.tsv"), f"sub-{label}", "listed but there is no subject folder"))
    return Study(root, description, participants, runs, defects)


def runs_of_subjects(runs: list[RunFile], subjects, root: Path, which: str, params_list: str) -> list[RunFile]:
    """The runs of ``subjects`` (None: all of ``runs``), refusing a subject with none of them —
    under DVC that means params.yaml's ``params_list`` names a subject the study lacks."""
    if subjects is None:
        return runs
    wanted = set(subjects)
    unknown = sorted(wanted - {r.subject for r in runs})
    if unknown:
        raise InputError([Defect(str(root), f"sub-{s}", f"no {which} for this subject ({params_list} in params.yaml "
                                                        "is stale: run `fingergait study`)") for s in unknown])
    return [r for r in runs if r.subject in wanted]
