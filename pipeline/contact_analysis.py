"""The contact analysis (thesis Ch. 4): touch/release, cycles, typical patterns, switching patterns.

No files: recordings in, tables and patterns out (the contact stage, ``pipeline.contact``, reads
the study's runs; the simulation calls this on simulated fingertip logs).

- ``analyse_recordings(recordings, params) -> ContactAnalysis``: any channels, any
  reference channel; recordings are ``rawio.Recording`` objects (read from MCAP
  or built in memory with ``recording_from_arrays``), consumed one at a time.
- ``typical_pattern_of(recordings, params) -> ContactPattern``: the typical
  pattern of all given recordings pooled (raises ``InputError`` with the QC
  findings when no cycle is kept).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from .binarize import ChannelContact, binarize_channel
from .contract import CYCLES, TYPICAL_PATTERNS, frame
from .cycles import (Cycle, check_rules, circular_stats, cut_cycles, cycle_edges, resample_cycle,
                     switching_pattern, typical_pattern)
from .errors import NOTE, Defect, InputError
from .pattern import RESOLUTION, ContactPattern
from .rawio import Recording, Signal
from .settings import ContactParams as Params


@dataclass
class RunContact:
    """One run binarized and cut into cycles (kept small: booleans and a raw excerpt for the raster)."""

    subject: str
    condition: str
    run: int
    file: str
    rate_hz: float
    start_s: float
    channels: tuple[str, ...]
    touch: np.ndarray                      # samples x channels, bool
    valid: np.ndarray                      # samples, bool (every channel finite)
    cycles: list[Cycle]
    binarization: list[ChannelContact]
    excerpt_first: int = 0                  # the excerpt's first sample (the first kept cycle's onset)
    excerpt: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    units: tuple[str, ...] = ()

    @property
    def excerpt_start_s(self) -> float:
        return self.start_s + self.excerpt_first / self.rate_hz

    def raster(self) -> "Raster":
        """The excerpt the raster figure shows: raw output and touch over the first kept cycles."""
        first = self.excerpt_first
        return Raster(self.subject, self.condition, self.run, self.rate_hz, self.excerpt_start_s, self.channels,
                      self.units, self.excerpt, self.touch[first:first + self.excerpt.shape[0]])


@dataclass
class Raster:
    """A run's excerpt for its raster figure (thesis Fig. 4.3/4.4): samples x channels from ``start_s``."""

    subject: str
    condition: str
    run: int
    rate_hz: float
    start_s: float
    channels: tuple[str, ...]
    units: tuple[str, ...]
    output: np.ndarray
    touch: np.ndarray


@dataclass
class GroupResult:
    """One subject and condition: the typical pattern and the statistics beside it."""

    subject: str
    condition: str
    runs: list[int]
    channels: tuple[str, ...]
    n_cycles: int
    n_kept: int
    pattern: ContactPattern | None
    summary: dict


@dataclass
class ContactAnalysis:
    cycles: pd.DataFrame                   # contract.CYCLES columns + duty_<channel>
    groups: dict[tuple[str, str], GroupResult]
    runs: list[RunContact]
    qc: list[Defect]
    params: Params

    def pattern(self, subject: str, condition: str) -> ContactPattern | None:
        group = self.groups.get((subject, condition))
        return group.pattern if group else None

    def typical_rows(self, key: tuple[str, str] | None = None) -> pd.DataFrame:
        """typical_patterns.csv rows: every group's, or one (subject, condition) group's."""
        rows = []
        for (subject, condition), group in sorted(self.groups.items()):
            if group.pattern is not None and key in (None, (subject, condition)):
                rows.extend(group.pattern.rows(subject=subject, condition=condition))
        return frame(rows, TYPICAL_PATTERNS)


# --------------------------------------------------------------------------- building recordings in memory


def recording_from_arrays(data: np.ndarray, channels: Sequence[str], rate_hz: float, subject: str = "sim",
                          condition: str = "sim", run: int = 1, units: Sequence[str] | None = None,
                          topic: str = "/fsr", metadata: dict | None = None, path: str | Path = "<memory>") -> Recording:
    """A rotate-like Recording from a (samples x channels) array, e.g. simulated fingertip forces."""
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != len(channels):
        raise ValueError(f"data must be samples x {len(channels)} channels (got shape {data.shape})")
    signal = Signal(topic, float(rate_hz), tuple(channels), tuple(units or ("a.u.",) * len(channels)), 0.0, data)
    meta = {"subject": subject, "task": "rotate", "condition": condition, "run": str(run), **(metadata or {})}
    return Recording(Path(path), subject, "rotate", condition, run, meta, {topic: signal})


# --------------------------------------------------------------------------- analysis


def _threshold(recording: Recording, qc: list[Defect]) -> float | None:
    text = recording.metadata.get("fsr_threshold")
    if text is None:
        return None
    try:
        value = float(text)
        if not np.isfinite(value):
            raise ValueError
        return value
    except ValueError:
        qc.append(Defect(str(recording.path), "metadata", f"fsr_threshold {text!r} is not a number; "
                                                          "the data-driven rule is used instead", severity=NOTE))
        return None


def analyse_run(recording: Recording, params: Params = Params()) -> tuple[RunContact | None, list[Defect]]:
    """Binarize one run and cut it into cycles; (None, QC) when it cannot be analysed."""
    qc: list[Defect] = []
    file = str(recording.path)
    signal = recording.signals.get(params.topic)
    if signal is None:
        return None, [Defect(file, params.topic, f"no {params.topic} topic: run not analysed", severity=NOTE)]
    channels = tuple(params.channels) or signal.channels
    missing = [c for c in (*channels, params.reference_channel) if c not in signal.channels]
    if params.reference_channel in missing:
        return None, [Defect(file, params.topic, f"missing reference channel {params.reference_channel!r} "
                                                 f"(channels: {', '.join(signal.channels)}): run not analysed", severity=NOTE)]
    if missing:
        qc.append(Defect(file, params.topic, f"channels {missing} not recorded: left out", severity=NOTE))
    channels = tuple(c for c in dict.fromkeys((params.reference_channel, *channels)) if c in signal.channels)
    threshold = _threshold(recording, qc)
    binarized = [binarize_channel(signal.channel(c), signal.rate_hz, c, params, threshold) for c in channels]
    for contact in binarized:
        if contact.problem:
            qc.append(Defect(file, f"{params.topic} {contact.channel}", contact.problem, severity=NOTE))
        elif threshold is not None and not contact.release_level < threshold < contact.touch_level:
            qc.append(Defect(file, f"{params.topic} {contact.channel}",
                             f"fsr_threshold {threshold:g} is not between the channel's release level "
                             f"{contact.release_level:.4g} and touch level {contact.touch_level:.4g}", severity=NOTE))
    touch = np.column_stack([c.touch for c in binarized])
    valid = np.all([c.valid for c in binarized], axis=0)
    if binarized[0].problem:
        cycles = []
    else:
        cycles = cut_cycles(touch[:, 0], valid, signal.rate_hz, signal.start_s, params.min_cycle_s, params.max_cycle_s)
    where = f"{params.topic} {params.reference_channel}"
    if not binarized[0].problem and not cycles:
        qc.append(Defect(file, where, "fewer than two touch onsets of the reference channel: no cycles", severity=NOTE))
    elif cycles and not any(c.kept for c in cycles):
        durations = np.array([c.duration_s for c in cycles])
        qc.append(Defect(file, where, f"every cycle rejected: {len(cycles)} cycles, durations "
                                      f"{durations.min():.3f}-{durations.max():.3f} s (median {np.median(durations):.3f} s) "
                                      f"vs accepted [{params.min_cycle_s:g}, {params.max_cycle_s:g}] s", severity=NOTE))
    gapped = sum("gap" in c.reason for c in cycles)
    if gapped:
        qc.append(Defect(file, params.topic, f"{gapped} of {len(cycles)} cycles excluded: they touch a gap or "
                                             "non-finite samples", severity=NOTE))
    kept = [c for c in cycles if c.kept]
    first = kept[0].first if kept else 0  # the first kept cycle's onset sample
    excerpt = np.column_stack([signal.channel(c) for c in channels])[first:first + int(params.raster_window_s * signal.rate_hz)]
    units = tuple(signal.unit(c) for c in channels)
    return RunContact(recording.subject, recording.condition, recording.run, file, signal.rate_hz, signal.start_s,
                      channels, touch, valid, cycles, binarized, first, excerpt, units), qc


@dataclass
class _Group:
    runs: list[int] = field(default_factory=list)
    channels: list[str] = field(default_factory=list)
    sums: dict[str, np.ndarray] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    n_cycles: int = 0
    n_kept: int = 0
    duty: dict[str, list[float]] = field(default_factory=dict)
    onsets: dict[str, list[float]] = field(default_factory=dict)
    durations: list[float] = field(default_factory=list)
    excluded: dict[str, int] = field(default_factory=lambda: {"duration": 0, "gap": 0})

    def add(self, run: RunContact) -> None:
        self.runs.append(run.run)
        for c in run.channels:
            if c not in self.channels:
                self.channels.append(c)
        self.n_cycles += len(run.cycles)
        for cycle in run.cycles:
            if not cycle.kept:
                self.excluded["gap" if "gap" in cycle.reason else "duration"] += 1
                continue
            self.n_kept += 1
            self.durations.append(cycle.duration_s)
            for k, channel in enumerate(run.channels):
                if run.binarization[k].problem:
                    continue
                column = run.touch[:, k]
                self.sums[channel] = self.sums.get(channel, 0.0) + resample_cycle(column, cycle)
                self.counts[channel] = self.counts.get(channel, 0) + 1
                self.duty.setdefault(channel, []).append(float(column[cycle.first:cycle.end].mean()))
                self.onsets.setdefault(channel, []).extend(cycle_edges(column, cycle)[0].tolist())


def _summarise(subject: str, condition: str, group: _Group, params: Params) -> GroupResult:
    reference = params.reference_channel
    pattern = None
    summary: dict = {"subject": subject, "condition": condition, "runs": sorted(group.runs),
                     "reference_channel": reference, "channels": group.channels,
                     "n_cycles": group.n_cycles, "n_kept": group.n_kept, "n_excluded": dict(group.excluded),
                     "kept_duration_s": {"mean": round(float(np.mean(group.durations)), 6),
                                         "sd": round(float(np.std(group.durations, ddof=1)), 6) if group.n_kept > 1 else None}
                     if group.durations else None}
    if group.n_kept:
        # A channel unusable in every run never touches; in some runs, it is averaged over the others.
        mean = {c: group.sums[c] / group.counts[c] if c in group.counts else np.zeros(RESOLUTION) for c in group.channels}
        pattern = typical_pattern(mean, params.target_period_s, group.n_kept)
        summary["pattern"] = pattern.to_json()
        summary["duty_factor"] = {
            c: {"typical": round(pattern.duty_factor(c), 6),
                "cycles_mean": round(float(np.mean(group.duty[c])), 6) if c in group.duty else None,
                "cycles_sd": round(float(np.std(group.duty[c], ddof=1)), 6) if len(group.duty.get(c, ())) > 1 else None}
            for c in group.channels}
        summary["onset_phase"] = {c: circular_stats(group.onsets.get(c, [])) for c in group.channels}
        summary["switching"] = switching_pattern(pattern)
        rules = check_rules(pattern, params.rules, params.rule_tolerance)
        applicable = [r["holds"] for r in rules if r["holds"] is not None]
        summary["rules"] = rules
        summary["rules_hold"] = bool(all(applicable)) if applicable else None
    else:
        summary.update(pattern=None, duty_factor=None, onset_phase=None, switching=None, rules=None, rules_hold=None)
    return GroupResult(subject, condition, sorted(group.runs), tuple(group.channels), group.n_cycles, group.n_kept,
                       pattern, summary)


def analyse_recordings(recordings: Iterable[Recording], params: Params = Params(), pool: bool = False,
                       keep_runs: bool = True) -> ContactAnalysis:
    """Binarize, cut, average: the whole Ch. 4 analysis of any set of recordings.

    Groups are (subject, condition); ``pool=True`` puts every recording in one
    group ("all", "all").  ``keep_runs=False`` drops per-run contact arrays
    (only needed for figures).
    """
    qc: list[Defect] = []
    rows: list[dict] = []
    groups: dict[tuple[str, str], _Group] = {}
    runs: list[RunContact] = []
    for recording in recordings:
        run_contact, found = analyse_run(recording, params)
        qc.extend(found)
        if run_contact is None:
            continue
        key = ("all", "all") if pool else (recording.subject, recording.condition)
        groups.setdefault(key, _Group()).add(run_contact)
        for cycle in run_contact.cycles:
            row = {"subject": key[0] if pool else recording.subject, "condition": key[1] if pool else recording.condition,
                   "run": recording.run, "cycle": cycle.number, "start_s": round(cycle.start_s, 9),
                   "duration_s": round(cycle.duration_s, 9), "kept": cycle.kept, "exclusion_reason": cycle.reason}
            for k, channel in enumerate(run_contact.channels):
                row[f"duty_{channel}"] = float(run_contact.touch[cycle.first:cycle.end, k].mean())
            rows.append(row)
        if keep_runs:
            runs.append(run_contact)
    results = {key: _summarise(*key, group, params) for key, group in sorted(groups.items())}
    cycles = pd.DataFrame(rows) if rows else frame([], CYCLES)
    return ContactAnalysis(cycles, results, runs, qc, params)


def typical_pattern_of(recordings: Iterable[Recording], params: Params = Params()) -> ContactPattern:
    """The typical contact pattern of these recordings pooled (thesis Ch. 4.2.3 steps 1-4)."""
    analysis = analyse_recordings(recordings, params, pool=True, keep_runs=False)
    group = analysis.groups.get(("all", "all"))
    if group is None or group.pattern is None:
        problems = analysis.qc or [Defect("", params.reference_channel, "no recordings given")]
        raise InputError([Defect(d.file, d.where, d.problem) for d in problems]
                         + [Defect("", "", "no kept cycle: no typical pattern")])
    return group.pattern
