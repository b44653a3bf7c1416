"""``fingergait import bids-emg DIR``: a whole BIDS-EMG dataset becomes a study in the contract.

Every ``sub-*/[ses-*/]emg/*_emg.edf|bdf`` is one run, its signals read as ``import edf`` reads
them.  Its ``_channels.tsv``, ``_events.tsv`` and ``_emg.json`` are found by BIDS's inheritance
principle (``inherited``): a file in the recording's folder or above, without an entity the
recording lacks, applies; the nearest table wins and JSON keys merge downwards, so
``sub-01_task-x_events.tsv`` serves every ``recording-`` and ``run-`` of task x.

- _channels.tsv: its EMG rows go to ``/emg`` by default.  Its ``units`` are BIDS's statement and
  are checked against the EDF header's (uV, µV, μV and microV are one unit): a disagreement is
  refused unless ``--units-from channels|edf`` says whose to take (the values are the EDF's
  numbers either way; the unit gives their scale); where the header has none, the table's is used.
- _events.tsv: ``/events`` (onset, duration, trial_type or value) instead of the EDF+ annotations.
- _emg.json: its SamplingFrequency must be the EMG signals' rate.
- participants.tsv: its columns are carried over; dataset_description.json's Name, License,
  Authors, DatasetDOI (as DOI) and HowToAcknowledge become each run's ``source_description``,
  the study's SourceDatasets entry for the dataset.

Entities become labels: sub -> subject, task -> task where it is grasp or rotate (else
``--task-map NAME=grasp|rotate``), acq -> condition (else ``--condition``), run -> run (else 1).
Recordings that differ only in ``recording-`` (concurrent devices) would share a run file:
``--recording-as run`` numbers them, ``--recording-as condition`` makes the label the
condition; without it they are refused.  ``--sidecar`` (one, for every run) and
``--topic/--channel/--unit`` map other channels, e.g. a force sensor's.  The report's notes
say what each of these choices made of a run.
"""
from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

from .errors import Defect, InputError
from .importers import CsvOptions, ImportedRun, RunLabels, _refuse, _refuse_option, sanitized_label
from .import_edf import read_edf_signals
from .import_signals import SourceSignal, add_mapping_arguments, assignments, mapping_options, signal_run, voltage_signals
from .layout import TASKS

FORMAT = "bids-emg"
_RECORDINGS = ("*_emg.edf", "*_emg.bdf")
_SIDECARS = ("channels.tsv", "events.tsv", "emg.json")
_MICRO = ("µ", "μ", "micro")
# dataset_description.json keys -> the keys of the study's SourceDatasets entry (BIDS names the DOI "DOI" there)
_CARRIED = {"Name": "Name", "License": "License", "Authors": "Authors", "DatasetDOI": "DOI",
            "HowToAcknowledge": "HowToAcknowledge"}
RECORDING_AS = ("run", "condition")
UNITS_FROM = ("channels", "edf")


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


def bids_name(name: str) -> tuple[dict[str, str], str] | None:
    """(entities, ``suffix.ext``) of a BIDS file name: ``sub-01_task-x_emg.edf`` -> ({sub: 01, task: x}, emg.edf).

    None when a part before the suffix is not ``key-value`` or a key repeats (not a BIDS name).
    """
    *pairs, kind = name.split("_")
    entities: dict[str, str] = {}
    for pair in pairs:
        key, sep, value = pair.partition("-")
        if not (key and sep and value) or key in entities:
            return None
        entities[key] = value
    return entities, kind


def inherited(data_file: Path, files: Iterable[Path], kind: str) -> list[Path]:
    """The ``files`` of ``kind`` (``events.tsv``, ``emg.json``...) that apply to ``data_file``, top level first.

    BIDS's inheritance principle: a metadata file applies when it lies in the data file's folder
    or above and has no entity that the data file lacks or has with another value.  Two that
    apply at one level are ambiguous (BIDS forbids it) and refused.
    """
    parsed = bids_name(data_file.name)
    entities = parsed[0].items() if parsed else {}.items()
    depth = {folder: level for level, folder in enumerate(reversed(data_file.parents))}
    found: dict[Path, Path] = {}
    for path in sorted(files):
        candidate = bids_name(path.name)
        if path.parent not in depth or candidate is None or candidate[1] != kind or not candidate[0].items() <= entities:
            continue
        if path.parent in found:
            raise _refuse(data_file, kind, f"{found[path.parent].name} and {path.name} both apply from {path.parent}: "
                                           "BIDS allows one per folder (remove or rename one)")
        found[path.parent] = path
    return sorted(found.values(), key=lambda p: depth[p.parent])


def merged_json(paths: list[Path]) -> tuple[dict, dict[str, Path]]:
    """The JSON sidecars ``paths`` (top level first) merged as BIDS merges them, and the file each key came from."""
    merged, origin = {}, {}
    for path in paths:
        try:
            content = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _refuse(path, "", f"not valid JSON ({exc})") from None
        if not isinstance(content, dict):
            raise _refuse(path, "", "expected a JSON object (a BIDS sidecar)")
        merged.update(content)
        origin.update(dict.fromkeys(content, path))
    return merged, origin


def source_entry(root: Path) -> dict | None:
    """The study's SourceDatasets entry for the BIDS dataset at ``root`` (None without a description)."""
    path = Path(root) / "dataset_description.json"
    if not path.is_file():
        return None
    description, _ = merged_json([path])
    return {ours: description[theirs] for theirs, ours in _CARRIED.items() if theirs in description} or None


def bids_unit(text: str) -> str:
    """A unit as the contract spells it: µV, μV and microV are uV; BIDS's n/a is no unit ('')."""
    text = text.strip()
    if text.lower() == "n/a":
        return ""
    prefix = next((p for p in _MICRO if text.startswith(p) and len(text) > len(p)), None)
    return "u" + text[len(prefix):] if prefix else text


def settled_units(signals: list[SourceSignal], table: list[dict[str, str]], table_path: Path, recording: Path,
                  units_from: str | None) -> tuple[list[SourceSignal], list[str]]:
    """The signals with the units the EDF header and _channels.tsv settle on, and notes saying how.

    The header's unit stands where the table agrees or says none; the table's where the header
    says none; a disagreement is refused unless ``units_from`` (channels or edf) decides it.
    """
    stated = {row["name"]: bids_unit(row.get("units", "")) for row in table}
    settled, conflicts, filled = [], [], []
    for signal in signals:
        header, listed = bids_unit(signal.unit), stated.get(signal.label, "")
        unit = header
        if listed and not header:
            unit = listed
            filled.append(signal.label)
        elif listed and listed != header:
            conflicts.append((signal.label, listed, header))
            unit = listed if units_from == "channels" else header
        settled.append(replace(signal, unit=unit))
    notes = []
    if filled:
        notes.append(f"units of {_some(filled)} from {table_path.name} (the EDF header gives none)")
    if conflicts:
        label, listed, header = conflicts[0]
        more = f" (and {len(conflicts) - 1} more channels)" if len(conflicts) > 1 else ""
        if units_from is None:
            raise _refuse(table_path, f"{label} units", f"{listed}, but {recording.name}'s header says {header}{more}: "
                                                        f"give --units-from channels (the values are in {listed}) "
                                                        f"or --units-from edf (they are in {header})")
        notes.append(f"units: {table_path.name} says {listed}, the EDF header {header} for {label}{more}: "
                     f"took {listed if units_from == 'channels' else header} (--units-from {units_from})")
    return settled, notes


def _some(labels: list[str]) -> str:
    return ", ".join(labels[:3]) + (f" and {len(labels) - 3} more" if len(labels) > 3 else "")


def placements(recordings: list[Path], recording_as: str | None) -> tuple[dict[Path, dict[str, str]], list[Defect]]:
    """Per recording, the labels its ``recording-`` entity sets, and the collisions refused without ``recording_as``.

    ``run``: the recordings of one subject, session, task and acq that carry ``recording-`` are
    runs 1, 2, ... in the order of their run- index, then their recording- label;
    ``condition``: the label is the condition (after the acq label, if any).
    """
    entities = {path: bids_name(path.name)[0] for path in recordings}

    def without(path: Path, *keys: str) -> tuple:
        return tuple(sorted((k, v) for k, v in entities[path].items() if k not in keys))

    placed: dict[Path, dict[str, str]] = {path: {} for path in recordings}
    defects, first = [], {}
    for path in recordings:
        other = first.setdefault(without(path, "recording"), path)
        if other != path and recording_as is None:
            defects.append(Defect(str(path), "recording", f"recording-{entities[path].get('recording', '')} and "
                                  f"recording-{entities[other].get('recording', '')} ({other.name}) of one task and run "
                                  "would be one run file: give --recording-as run (numbered runs) or "
                                  "--recording-as condition (the recording label as condition)"))
    if recording_as == "run":
        groups: dict[tuple, list[Path]] = {}
        for path in recordings:
            groups.setdefault(without(path, "recording", "run"), []).append(path)
        for members in groups.values():
            if any("recording" in entities[p] for p in members):
                members.sort(key=lambda p: (_index(entities[p].get("run", "")),
                                            entities[p].get("recording", "").casefold()))
                placed.update({p: {"run": str(number)} for number, p in enumerate(members, start=1)})
    elif recording_as == "condition":
        for path in (p for p in recordings if "recording" in entities[p]):
            label, acq = sanitized_label(entities[path]["recording"]), sanitized_label(entities[path].get("acq", ""))
            placed[path] = {"condition": acq + label[:1].upper() + label[1:] if acq else label}
    return placed, defects


def _index(text: str) -> int:
    return int(text) if text.isdigit() else 0


def bids_runs(root: str | Path, options: CsvOptions = CsvOptions(), labels: RunLabels = RunLabels(),
              task_map: dict[str, str] | None = None, sidecar: Path | None = None, units_from: str | None = None,
              recording_as: str | None = None) -> list[ImportedRun]:
    """Every EMG recording of the dataset at ``root`` as a run; the defects of all of them together."""
    root = Path(root)
    task_map = task_map or {}
    if not root.is_dir():
        raise _refuse(root, "", "no such folder: expected a BIDS dataset (sub-*/emg/*_emg.edf|bdf)")
    if units_from not in (None, *UNITS_FROM):
        raise _refuse_option("--units-from", f"{units_from!r}: expected one of {', '.join(UNITS_FROM)}")
    if recording_as not in (None, *RECORDING_AS):
        raise _refuse_option("--recording-as", f"{recording_as!r}: expected one of {', '.join(RECORDING_AS)}")
    participants = {}
    if (root / "participants.tsv").is_file():
        participants = {row["participant_id"]: row for row in read_tsv(root / "participants.tsv", "participant_id")}
    recordings = sorted(p for pattern in _RECORDINGS for p in root.glob(f"sub-*/**/emg/{pattern}"))
    if not recordings:
        raise _refuse(root, "", "no sub-*/emg/*_emg.edf or *_emg.bdf files: expected a BIDS-EMG dataset")
    unnamed = [Defect(str(p), "name", "not a BIDS name: expected key-value entities before the suffix, each key once "
                                      "(sub-01_task-x_emg.edf)") for p in recordings if bids_name(p.name) is None]
    if unnamed:
        raise InputError(unnamed)
    placed, defects = placements(recordings, recording_as)
    if defects:
        raise InputError(defects)
    metadata_files = [p for p in root.rglob("*") if p.name.endswith(_SIDECARS) and p.is_file()]
    description = source_entry(root)
    runs = []
    for path in recordings:
        try:
            run = _bids_run(path, root, metadata_files, options, labels, task_map, sidecar, participants,
                            units_from, placed[path], recording_as)
        except InputError as exc:
            defects.extend(exc.defects)
            continue
        run.source_description = description  # importers' _update_description carries it into SourceDatasets
        runs.append(run)
    if defects:
        raise InputError(defects)
    return runs


def _bids_run(path: Path, root: Path, metadata_files: list[Path], options: CsvOptions, labels: RunLabels,
              task_map: dict[str, str], sidecar: Path | None, participants: dict[str, dict[str, str]],
              units_from: str | None, placed: dict[str, str], recording_as: str | None) -> ImportedRun:
    entities, _ = bids_name(path.name)
    task = task_map.get(entities.get("task", ""), entities.get("task"))
    if labels.task is None and task not in TASKS:
        raise InputError(Defect(str(path), "task", f"BIDS task {entities.get('task')!r}: expected grasp or rotate "
                                                   f"(give --task-map {entities.get('task')}=grasp|rotate)"))
    derived = {"subject": sanitized_label(entities.get("sub", "")), "task": task}
    if "acq" in entities:
        derived["condition"] = sanitized_label(entities["acq"])
    if "run" in entities:
        derived["run"] = entities["run"]
    derived.update(placed)
    notes = []
    if placed:
        source = f"recording-{entities['recording']}" if "recording" in entities else "no recording- entity"
        labels_set = ", ".join(f"{k} {v}" for k, v in placed.items())
        notes.append(f"{source} -> {labels_set} (--recording-as {recording_as})")
    elif "recording" in entities:
        notes.append(f"recording-{entities['recording']}: not kept as a label (no other recording shares its task "
                     "and run; --recording-as keeps it)")
    row = participants.get(f"sub-{entities.get('sub', '')}", {})
    participant = {k: v for k, v in row.items() if k != "participant_id"}
    _, signals, annotations, source_metadata = read_edf_signals(path)
    emg = None
    channels = inherited(path, metadata_files, "channels.tsv")
    if channels:
        table = read_tsv(channels[-1], "name")
        signals, unit_notes = settled_units(signals, table, channels[-1], path, units_from)
        notes += unit_notes
        emg = [row["name"] for row in table if row.get("type", "").upper() == "EMG"]
    emg = voltage_signals(signals) if emg is None else emg
    _check_rate(inherited(path, metadata_files, "emg.json"), signals, emg, path)
    events = annotations
    tables = inherited(path, metadata_files, "events.tsv")
    if tables:
        events = read_events(tables[-1])
        notes.append(_events_note(tables[-1], root, events, annotations, signals))
    return signal_run(path, signals, {"/emg": emg}, options, labels, derived, source_metadata, sidecar, events,
                      participant, sidecar_beside=False, notes=notes)


def read_events(path: Path) -> list[tuple[int, str, str]]:
    """(t ns, kind, label) of an _events.tsv: kind = trial_type (else value), label = a value beside it, the duration."""
    events = []
    for number, row in enumerate(read_tsv(path, "onset"), start=2):
        try:
            onset = float(row["onset"])
        except ValueError:
            raise _refuse(path, f"line {number}, onset", f"{row['onset']!r}: expected seconds") from None
        given = {key: row[key] for key in ("trial_type", "value") if row.get(key, "n/a") not in ("", "n/a")}
        kind = given.pop("trial_type", None) or given.pop("value", "event")
        duration = row.get("duration", "n/a")
        label = [*given.values()] + ([] if duration in ("", "n/a", "0") else [f"duration {duration} s"])
        events.append((int(round(onset * 1e9)), kind, ", ".join(label)))
    return events


def _events_note(path: Path, root: Path, events: list, annotations: list, signals: list[SourceSignal]) -> str:
    """``events from sub-01/emg/sub-01_task-x_events.tsv``, with what lies after the recording and what it replaced."""
    note = f"events from {path.relative_to(root).as_posix()}"
    end_ns = max((int(round(s.values.size / s.rate_hz * 1e9)) for s in signals), default=0)
    late = sum(t_ns >= end_ns for t_ns, _, _ in events)
    if late:
        note += f"; {late} of {len(events)} at or after the recording's end ({end_ns / 1e9:g} s)"
    if annotations:
        note += f"; the EDF's {len(annotations)} annotations are not used"
    return note


def _check_rate(sidecars: list[Path], signals: list[SourceSignal], emg: list[str], path: Path) -> None:
    """The EMG signals' rate must be the SamplingFrequency the applicable _emg.json files state."""
    description, origin = merged_json(sidecars)
    if "SamplingFrequency" not in description:
        return
    stated = description["SamplingFrequency"]
    source = origin["SamplingFrequency"]
    if isinstance(stated, bool) or not isinstance(stated, (int, float)):
        raise _refuse(source, "SamplingFrequency", f"{stated!r}: expected a number of Hz")
    for signal in signals:
        if signal.label in emg and signal.rate_hz != stated:
            raise _refuse(source, "SamplingFrequency", f"{stated:g} Hz, but {path.name} samples {signal.label!r} at "
                                                       f"{signal.rate_hz:g} Hz: one of the two files is wrong")


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="a BIDS-EMG dataset (sub-*/emg/*_emg.edf|bdf with sidecars)")
    parser.add_argument("files", nargs=1, type=Path, metavar="DIR", help="the dataset's root folder")
    parser.add_argument("--task-map", action="append", default=[], metavar="BIDSTASK=TASK",
                        help="import a BIDS task as grasp or rotate (repeatable)")
    parser.add_argument("--units-from", choices=UNITS_FROM, default=None,
                        help="where _channels.tsv and the EDF header give a channel different units, take the table's "
                             "(channels) or the header's (edf); the values are the EDF's numbers either way, the unit "
                             "says their scale (default: refuse)")
    parser.add_argument("--recording-as", choices=RECORDING_AS, default=None,
                        help="recordings that differ only in recording- (concurrent devices): 'run' numbers those of "
                             "one subject, task and acq runs 1, 2, ... (by run-, then recording- label); 'condition' "
                             "makes the label the condition, after acq if any (default: refuse when two would share "
                             "one run file)")
    add_mapping_arguments(parser)
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    task_map = assignments(args.task_map, "--task-map", TASKS)
    if args.sidecar and len(args.sidecar) > 1:
        raise InputError(Defect("command line", "--sidecar", "give one sidecar: it describes every run of the dataset"))
    return bids_runs(args.files[0], mapping_options(args), labels, task_map, args.sidecar[0] if args.sidecar else None,
                     args.units_from, args.recording_as)
