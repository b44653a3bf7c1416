"""``fingergait import bids-emg DIR``: a whole BIDS-EMG dataset becomes a study in the contract.

Every ``sub-*/[ses-*/]emg/*_emg.edf|bdf`` is one run (read as ``import edf`` reads it), with
its sidecars: ``_channels.tsv`` (channels of type EMG go to ``/emg`` by default, in its units),
``_events.tsv`` (onset, duration, trial_type or value: ``/events``; else the file's EDF+
annotations) and the dataset's ``participants.tsv`` (its columns carried over).  BIDS entities
become labels: sub -> subject, task -> task where it is grasp or rotate (else ``--task-map
NAME=grasp|rotate``), acq -> condition (else ``--condition``), run -> run (else 1).  ``--sidecar``
(one, for every run) and ``--topic/--channel/--unit`` map other channels, e.g. a force sensor's.
"""
from __future__ import annotations

import csv
from pathlib import Path

from .errors import Defect, InputError
from .importers import CsvOptions, ImportedRun, RunLabels, _BIDS_ENTITY, _refuse, sanitized_label
from .import_edf import edf_run
from .import_signals import add_mapping_arguments, assignments, mapping_options
from .layout import TASKS

FORMAT = "bids-emg"
_RECORDINGS = ("*_emg.edf", "*_emg.bdf")


def read_tsv(path: Path, first: str) -> list[dict[str, str]]:
    """Rows of a BIDS TSV file whose first column must be ``first``."""
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as exc:
        raise _refuse(path, f"byte {exc.start}", "not UTF-8 text: expected a tab-separated BIDS table") from None
    rows = list(csv.reader(lines, delimiter="\t"))
    if not rows or not rows[0] or rows[0][0].strip() != first:
        raise _refuse(path, "line 1", f"expected a header whose first column is {first!r}")
    header = [cell.strip() for cell in rows[0]]
    table = []
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise _refuse(path, f"line {number}", f"{len(row)} cells: expected {len(header)} like the header")
        table.append(dict(zip(header, (cell.strip() for cell in row))))
    return table


def _companion(recording: Path, suffix: str) -> Path:
    """``sub-A_task-x_emg.edf`` -> ``sub-A_task-x_<suffix>``."""
    return recording.with_name(recording.name.rsplit("_", 1)[0] + "_" + suffix)


def _events(path: Path) -> list[tuple[int, str, str]]:
    events = []
    for number, row in enumerate(read_tsv(path, "onset"), start=2):
        try:
            onset = float(row["onset"])
        except ValueError:
            raise _refuse(path, f"line {number}, onset", f"{row['onset']!r}: expected seconds") from None
        kind = row.get("trial_type") or row.get("value") or "event"
        duration = row.get("duration", "n/a")
        events.append((int(round(onset * 1e9)), kind, "" if duration in ("", "n/a", "0") else f"duration {duration} s"))
    return events


def _emg_channels(path: Path) -> list[str]:
    return [row["name"] for row in read_tsv(path, "name") if row.get("type", "").upper() == "EMG"]


def bids_runs(root: str | Path, options: CsvOptions = CsvOptions(), labels: RunLabels = RunLabels(), task_map: dict[str, str] | None = None,
              sidecar: Path | None = None) -> list[ImportedRun]:
    """Every EMG recording of the dataset at ``root`` as a run; the defects of all of them together."""
    root = Path(root)
    task_map = task_map or {}
    if not root.is_dir():
        raise _refuse(root, "", "no such folder: expected a BIDS dataset (sub-*/emg/*_emg.edf|bdf)")
    participants = {}
    if (root / "participants.tsv").is_file():
        participants = {row["participant_id"]: row for row in read_tsv(root / "participants.tsv", "participant_id")}
    recordings = sorted(p for pattern in _RECORDINGS for p in root.glob(f"sub-*/**/emg/{pattern}"))
    if not recordings:
        raise _refuse(root, "", "no sub-*/emg/*_emg.edf or *_emg.bdf files: expected a BIDS-EMG dataset")
    runs, defects = [], []
    for path in recordings:
        try:
            runs.append(_bids_run(path, options, labels, task_map, sidecar, participants))
        except InputError as exc:
            defects.extend(exc.defects)
    if defects:
        raise InputError(defects)
    return runs


def _bids_run(path: Path, options: CsvOptions, labels: RunLabels, task_map: dict[str, str], sidecar: Path | None,
              participants: dict[str, dict[str, str]]) -> ImportedRun:
    entities = dict(_BIDS_ENTITY.findall(path.name))
    task = task_map.get(entities.get("task", ""), entities.get("task"))
    if labels.task is None and task not in TASKS:
        raise InputError(Defect(str(path), "task", f"BIDS task {entities.get('task')!r}: expected grasp or rotate "
                                                   f"(give --task-map {entities.get('task')}=grasp|rotate)"))
    derived = {"subject": sanitized_label(entities.get("sub", "")), "task": task}
    if "acq" in entities:
        derived["condition"] = sanitized_label(entities["acq"])
    if "run" in entities:
        derived["run"] = entities["run"]
    row = participants.get(f"sub-{entities.get('sub', '')}", {})
    participant = {k: v for k, v in row.items() if k != "participant_id"}
    channels = _companion(path, "channels.tsv")
    events = _companion(path, "events.tsv")
    return edf_run(path, options, labels, sidecar, derived, participant=participant,
                   emg=_emg_channels(channels) if channels.is_file() else None,
                   events=_events(events) if events.is_file() else None)


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="a BIDS-EMG dataset (sub-*/emg/*_emg.edf|bdf with sidecars)")
    parser.add_argument("files", nargs=1, type=Path, metavar="DIR", help="the dataset's root folder")
    parser.add_argument("--task-map", action="append", default=[], metavar="BIDSTASK=TASK",
                        help="import a BIDS task as grasp or rotate (repeatable)")
    add_mapping_arguments(parser)
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    task_map = assignments(args.task_map, "--task-map", TASKS)
    if args.sidecar and len(args.sidecar) > 1:
        raise InputError(Defect("command line", "--sidecar", "give one sidecar: it describes every run of the dataset"))
    return bids_runs(args.files[0], mapping_options(args), labels, task_map, args.sidecar[0] if args.sidecar else None)
