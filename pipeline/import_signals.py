"""The path every lab recording format shares into a run: labelled signals -> topics.

EDF/BDF, C3D and XDF readers each turn their file into ``SourceSignal``s (physical values,
unit and rate as the file declares them) and events; ``signal_run`` maps the signals to
``/force``, ``/emg`` and ``/fsr`` by the same sidecar/option rules as ``import csv``
(``--sidecar``, ``--topic``, ``--channel``, ``--unit``), with the format's own default
mapping when neither is given, and ``importers.write_runs`` writes them.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .importers import (DATA_TOPICS, CsvOptions, Grid, ImportedRun, RunLabels, TopicData, _finish_run,
                        _load_sidecars, _missing_samples, _parse_assignments, _refuse, _refuse_option, topic_groups)
from .errors import InputError
from .layout import TASKS
from .rawio import EMG_TO_MILLIVOLT, FORCE_CHANNELS

VOLTAGE_UNITS = tuple(EMG_TO_MILLIVOLT)


@dataclass(frozen=True)
class SourceSignal:
    """One signal as a file holds it: physical values on a regular grid from ``t0_ns``."""

    label: str
    unit: str
    rate_hz: float
    values: np.ndarray
    t0_ns: int = 0


def add_mapping_arguments(parser: argparse.ArgumentParser, what: str = "signal") -> None:
    parser.add_argument("--sidecar", action="append", type=Path, default=None,
                        help="sidecar JSON per file, in order (default: <file stem>.json when it exists); "
                             "the keys of import csv's sidecar")
    parser.add_argument("--task", choices=TASKS, default=None)
    parser.add_argument("--topic", choices=DATA_TOPICS, default=None, help=f"topic of the --channel {what}s")
    parser.add_argument("--channel", action="append", default=[], metavar=f"{what.upper()}[=NAME]",
                        help=f"{what} to import, optionally renamed (repeatable; default: the format's mapping)")
    parser.add_argument("--unit", action="append", default=[], metavar="[CHANNEL=]UNIT",
                        help="unit of every channel, or of one, overriding the file's (repeatable)")
    add_calibration_argument(parser)


def add_calibration_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--calibration", action="append", default=[], metavar="CHANNEL=FACTOR",
                        help="a /force channel recorded in volts (or another unit) times FACTOR is in N (Fx Fy Fz) "
                             "or N*m (Tx Ty Tz): its sensitivity, e.g. Fz=250 for 250 N/V (repeatable)")


def assignments(items: list[str], option: str, allowed: tuple[str, ...]) -> dict[str, str]:
    """``KEY=VALUE`` options whose values must be among ``allowed``."""
    parsed = _parse_assignments(items, option)
    bad = {k: v for k, v in parsed.items() if v not in allowed}
    if bad:
        raise _refuse_option(option, f"{bad}: expected values among {', '.join(allowed)}")
    return parsed


def mapping_options(args) -> CsvOptions:
    return CsvOptions(topic=args.topic, channels=tuple(args.channel), units=tuple(args.unit),
                      allow_gaps=args.allow_gaps, calibration=tuple(args.calibration))


def sidecar_of(args, index: int) -> Path | None:
    """The ``--sidecar`` given for the ``index``-th file (None: the default next to the file)."""
    if args.sidecar is None:
        return None
    if len(args.sidecar) != len(args.files):
        raise _refuse_option("--sidecar", f"{len(args.sidecar)} sidecars for {len(args.files)} files: "
                                          "give one per file, in order")
    return args.sidecar[index]


def each_file(args, reader) -> list[ImportedRun]:
    """``reader(index, path)`` for every input file; the defects of all files together, or the runs."""
    runs, defects = [], []
    for index, path in enumerate(args.files):
        try:
            runs.append(reader(index, path))
        except InputError as exc:
            defects.extend(exc.defects)
    if defects:
        raise InputError(defects)
    return runs


def signal_run(path: Path, signals: list[SourceSignal], default_topics: dict[str, list[str] | dict[str, str]],
               options: CsvOptions, labels: RunLabels, derived: dict[str, str], source_metadata: dict[str, str],
               sidecar: Path | None = None, events: list[tuple[int, str, str]] = (),
               participant: dict[str, str] | None = None, given: dict[str, str] | None = None,
               sidecar_beside: bool = True, reasons: dict[str, str] | None = None,
               notes: list[str] = ()) -> ImportedRun:
    """One run of ``signals``: topics by sidecar/options, else ``default_topics`` ({topic: [labels] or {label: channel}}).

    ``derived`` are labels from the file or dataset (subject, task, condition, run), ``given``
    metadata a dataset states (used like a sidecar's), ``source_metadata`` what the run records
    about its source (``source_format``, ...).  Without ``sidecar``, ``<file stem>.json`` is read
    when it exists, unless ``sidecar_beside`` is False (a BIDS file's .json is BIDS's own sidecar).
    Signals mapped to no topic are listed as left out, with ``reasons[label]`` where the format
    knows why (a force platform not chosen, a footswitch), and ``notes`` go into the import report.
    """
    if sidecar is None and not sidecar_beside:
        description, source, from_sidecar = {}, path, {}
    else:
        loaded, from_sidecar = _load_sidecars([path], [sidecar] if sidecar else None)
        _, description, source = loaded[0]
    metadata, key = _finish_run(path, {**(given or {}), **from_sidecar}, derived, labels)
    by_label: dict[str, SourceSignal] = {}
    for signal in signals:
        if signal.label in by_label:
            raise _refuse(path, f"signal {signal.label!r}", "two signals have this label: expected unique labels")
        by_label[signal.label] = signal
    if not (description or options.topic or options.channels):
        if not any(default_topics.values()):
            raise _refuse(path, "", f"no signal maps to a topic by default (signals: {list(by_label)}): "
                                    "give --topic and --channel, or a sidecar with \"topics\"")
        description = {"topics": {topic: {"channels": labels_} for topic, labels_ in default_topics.items() if labels_}}
    groups = topic_groups(path, tuple(by_label), description, options, source, metadata["task"],
                          file_units={label: s.unit for label, s in by_label.items()}, what="signal")
    topics = [_topic(path, topic, [by_label[label] for label in mapping], tuple(mapping.values()), tuple(units),
                     scales, options.allow_gaps)
              for topic, mapping, units, scales in groups]
    mapped = {label for _, mapping, _, _ in groups for label in mapping}
    left_out = [(label, (reasons or {}).get(label, "not mapped to a topic (name it with --channel or in a sidecar)"))
                for label in by_label if label not in mapped]
    for t_ns, kind, _ in events:
        if not 0 <= t_ns < 2 ** 63:
            raise _refuse(path, f"event {kind[:40]!r}", f"at {t_ns / 1e9:g} s: expected a time from the recording's "
                                                        "start on (events before it cannot be written)")
    for name, value in source_metadata.items():
        metadata.setdefault(name, value)
    notes = list(notes)
    if options.calibration:
        metadata["source_calibration"] = ",".join(options.calibration)
        notes.append(f"calibrated by --calibration: {', '.join(options.calibration)}")
    return ImportedRun([path], *key, metadata=metadata, topics=topics, participant=participant or {},
                       events=sorted(events), left_out=left_out, notes=notes)


def _topic(path: Path, topic: str, chosen: list[SourceSignal], channels: tuple[str, ...], units: tuple[str, ...],
           scales: np.ndarray, allow_gaps: bool) -> TopicData:
    """The signals of one topic as one sample grid: one rate, one start, one length."""
    first = chosen[0]
    for signal in chosen[1:]:
        if signal.rate_hz != first.rate_hz:
            raise _refuse(path, f"signal {signal.label!r}",
                          f"sampled at {signal.rate_hz:g} Hz but {first.label!r} at {first.rate_hz:g} Hz: the "
                          f"signals of {topic} must share one rate (map this one to another topic or leave it out)")
        if signal.values.size != first.values.size or signal.t0_ns != first.t0_ns:
            raise _refuse(path, f"signal {signal.label!r}",
                          f"{signal.values.size} samples from {signal.t0_ns / 1e9:g} s but {first.label!r} has "
                          f"{first.values.size} from {first.t0_ns / 1e9:g} s: the signals of {topic} must cover one span")
    if first.values.size < 2:
        raise _refuse(path, f"signal {first.label!r}", f"{first.values.size} samples: expected at least 2")
    data = np.column_stack([np.asarray(s.values, dtype=float) for s in chosen]) * scales
    _missing_samples(data, np.arange(data.shape[0]), list(channels), path, allow_gaps, row="sample")
    return TopicData(topic, channels, units, first.t0_ns, Grid(float(first.rate_hz), np.arange(data.shape[0])), data,
                     tuple(s.label for s in chosen), tuple(s.unit for s in chosen))


def force_signals(signals: list[SourceSignal]) -> list[str]:
    """Labels of the signals named as /force's channels (Fx, Fy, Fz at least), for a default /force."""
    labels = [s.label for s in signals if s.label in FORCE_CHANNELS]
    return labels if set(FORCE_CHANNELS[:3]) <= set(labels) else []


def voltage_signals(signals: list[SourceSignal], excluded: set[str] = frozenset()) -> list[str]:
    """Labels of the signals in volts (the EMG an amplifier records), for a default /emg."""
    return [s.label for s in signals if s.unit in VOLTAGE_UNITS and s.label not in excluded]
