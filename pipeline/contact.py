"""Stage ``contact`` (thesis Ch. 4): touch/release, cycles, typical patterns, switching patterns.

Library API (no files needed; the simulation stage calls it on simulated fingertip logs):

- ``analyse_recordings(recordings, params) -> ContactAnalysis``: any channels, any
  reference channel; recordings are ``rawio.Recording`` objects (read from MCAP
  or built in memory with ``recording_from_arrays``), consumed one at a time.
- ``typical_pattern_of(recordings, params) -> ContactPattern``: the typical
  pattern of all given recordings pooled (raises ``InputError`` with the QC
  findings when no cycle is kept).

The stage writes ``derived/contact/cycles.csv`` and ``typical_patterns.csv``
(results contract), ``summary.json`` (per subject and condition: cycle counts,
duty factors, onset-phase circular statistics, switching sequence, time in 2-
and 3-finger grasps, the thesis' rules), ``methods.json`` and figures.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from .atomic import write_bytes, write_folder
from .contract import (CYCLES, TYPICAL_PATTERNS, Files, check_part_runs, defects_from_part, defects_to_part, frame,
                       qc_rows, read_part, write_json, write_part, write_table)
from .binarize import ChannelContact, binarize_channel
from .cycles import (Cycle, check_rules, circular_stats, cut_cycles, cycle_edges, resample_cycle,
                     switching_pattern, typical_pattern)
from .errors import NOTE, Defect, InputError
from .layout import RunFile, scan_study
from .pattern import RESOLUTION, ContactPattern
from .rawio import Recording, Signal, read_run
from .settings import ContactParams as Params
from .stage import draw_figures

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
    excerpt_start_s: float = 0.0
    excerpt: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    units: tuple[str, ...] = ()

    @property
    def time(self) -> np.ndarray:
        return self.start_s + np.arange(self.touch.shape[0]) / self.rate_hz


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
    excerpt_start = kept[0].start_s if kept else signal.start_s
    first = max(0, int(round((excerpt_start - signal.start_s) * signal.rate_hz)))
    excerpt = np.column_stack([signal.channel(c) for c in channels])[first:first + int(params.raster_window_s * signal.rate_hz)]
    units = tuple(signal.unit(c) for c in channels)
    return RunContact(recording.subject, recording.condition, recording.run, file, signal.rate_hz, signal.start_s,
                      channels, touch, valid, cycles, binarized, signal.start_s + first / signal.rate_hz, excerpt,
                      units), qc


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


# --------------------------------------------------------------------------- stage


def methods(params: Params) -> dict:
    """Settings and a Methods paragraph for the report, generated from the parameters used."""
    text = (
        f"Fingertip contact was binarized per channel of {params.topic}: where the recording gives fsr_threshold, "
        f"at that threshold; otherwise with a two-level rule, the release and touch levels being sliding medians "
        f"({params.level_window_s:g} s window) of each provisional state, the threshold at "
        f"{params.level_fraction:g} of the touch-release span above the release level with a hysteresis of "
        f"±{params.hysteresis:g} of the span. Releases shorter than {params.min_release_s * 1000:g} ms inside a "
        f"touch were bridged and touches shorter than {params.min_touch_s * 1000:g} ms dropped. The records were "
        f"cut into cycles at the {params.reference_channel} touch onsets; cycles of "
        f"{params.min_cycle_s:g}-{params.max_cycle_s:g} s not touching a data gap were kept, resampled linearly "
        f"to {params.target_period_s:g} s, averaged, and binarized again at 0.5 (Kurita, Ch. 4.2.3). Touch-onset "
        f"phases are summarised by their circular mean and mean resultant length; a rule 'a>b' (a touches when b "
        f"releases) holds when the nearest release of b is within {params.rule_tolerance:g} of the cycle of a's onset.")
    return {"settings": dataclasses.asdict(params) | {"rules": list(params.rules), "channels": list(params.channels)},
            "text": text}


def _write_tables(cycles: pd.DataFrame, groups: dict[tuple[str, str], GroupResult], qc: list[Defect],
                  params: Params, files: Files, raw_root: Path | None) -> None:
    analysis = ContactAnalysis(cycles, groups, [], qc, params)
    write_table(files.contact("cycles.csv"), cycles, CYCLES)
    write_table(files.contact("typical_patterns.csv"), analysis.typical_rows(), TYPICAL_PATTERNS)
    write_json(files.contact("summary.json"), {
        "groups": [g.summary for _, g in sorted(groups.items())],
        # Per SUBJECT_CONDITION, as numbers (DVC metrics keep numbers, not lists): what `dvc metrics
        # diff` compares between two settings.
        "cycles_kept": {f"{s}_{c}": {"kept": g.n_kept, "cut": g.n_cycles} for (s, c), g in sorted(groups.items())},
        "qc": qc_rows(qc, raw_root),
    })
    write_json(files.contact("methods.json"), methods(params))


def _write_pattern(files: Files, key: tuple[str, str], pattern: ContactPattern | None) -> None:
    # One file per subject and condition beside typical_patterns.csv: the per-subject cpg and
    # fingertip stages depend on their own pattern only, so DVC reruns just the subject whose
    # data changed.  Header only where no cycle was kept (cpg notes it and fits nothing).
    rows = pattern.rows(subject=key[0], condition=key[1]) if pattern is not None else []
    write_table(files.pattern(f"{key[0]}_{key[1]}"), frame(rows, TYPICAL_PATTERNS), TYPICAL_PATTERNS)


def write_outputs(analysis: ContactAnalysis, derived: Path, raw_root: Path | None = None) -> None:
    """cycles.csv, typical_patterns.csv, patterns/, summary.json, methods.json and (if asked)
    figures under ``derived``/contact, for an analysis held in memory (e.g. of simulated logs)."""
    files = Files(derived)
    _write_tables(analysis.cycles, analysis.groups, analysis.qc, analysis.params, files, raw_root)
    for key in sorted(analysis.groups):
        _write_pattern(files, key, analysis.pattern(*key))
    if analysis.params.figures:
        from .contact_figures import write_figures
        write_figures(analysis, files.figures("contact"))


# --------------------------------------------------------------------------- the stage: parts per subject and condition


def _pattern_json(pattern: ContactPattern | None):
    if pattern is None:
        return None
    return {"intervals": pattern.to_json(), "period_s": pattern.period_s, "n_cycles": pattern.n_cycles,
            "fingers": list(pattern.fingers)}


def _pattern_of(stored) -> ContactPattern | None:
    if stored is None:
        return None
    return ContactPattern({f: tuple(tuple(span) for span in spans) for f, spans in stored["intervals"].items()},
                          stored["period_s"], stored["n_cycles"], tuple(stored["fingers"]))


def _group_of(key: tuple[str, str], stored) -> GroupResult:
    return GroupResult(*key, stored["runs"], tuple(stored["channels"]), stored["n_cycles"], stored["n_kept"],
                       _pattern_of(stored["pattern"]), stored["summary"])


def _analyse_item(runs: list[RunFile], params: Params) -> tuple[dict, dict[str, bytes]]:
    """One subject and condition: its part (cycle rows, the group's pattern and summary, QC)
    and its figures (a raster per run, its switching pattern), the expensive half of the stage."""
    analysis = analyse_recordings((read_run(r.path, r) for r in runs), params)
    group = next(iter(analysis.groups.values()), None)  # none when no run could be analysed
    figures = {}
    if params.figures:
        from .contact_figures import raster_figure, switching_figure
        figures = {f"raster_{run.subject}_{run.condition}_run-{run.run:02d}.png": raster_figure(run)
                   for run in analysis.runs if run.excerpt.size}
        if group is not None and group.pattern is not None:
            figures[f"switching_{group.subject}_{group.condition}.png"] = switching_figure(
                group.pattern, group.summary["switching"], f"sub-{group.subject} {group.condition}")
    part = {"files": [r.path.name for r in runs], "cycles": analysis.cycles.to_dict("records") if len(analysis.cycles) else [],
            "qc": defects_to_part(analysis.qc), "figures": sorted(figures),
            "group": None if group is None else {
                "runs": group.runs, "channels": list(group.channels), "n_cycles": group.n_cycles,
                "n_kept": group.n_kept, "pattern": _pattern_json(group.pattern), "summary": group.summary}}
    return part, figures


def _items(runs: list[RunFile]) -> dict[str, list[RunFile]]:
    """SUBJECT_CONDITION -> its rotate runs, in study order."""
    items: dict[str, list[RunFile]] = {}
    for r in runs:
        items.setdefault(f"{r.subject}_{r.condition}", []).append(r)
    return items


def write_parts(context, only=None) -> None:
    """Analyse the rotate runs of each SUBJECT_CONDITION in ``only`` (None: all) and write its
    part (``derived/contact/parts/<item>/``, with its raster figures) and its typical pattern
    (``derived/contact/patterns/<item>.csv``).  Items fan out through ``context.map``."""
    params = context.stage_params("contact", Params)
    items = _items(scan_study(context.raw).runs_of("rotate"))
    if only is not None:
        unknown = sorted(set(only) - set(items))
        if unknown:
            raise InputError([Defect(str(context.raw), item, f"no rotate runs for {item} (have: {', '.join(items) or 'none'}; "
                                                             "study.items in params.yaml is stale: run `fingergait study`)") for item in unknown])
        items = {item: runs for item, runs in items.items() if item in set(only)}
    results = context.map(functools.partial(_analyse_item, params=params), items.values(), desc="contact items")
    for (item, runs), (part, figures) in zip(items.items(), results):
        folder = context.files.contact_part_folder(item)
        for name, png in figures.items():
            write_bytes(folder / name, png)
        write_part(context.files.contact_part(item), part)
        _write_pattern(context.files, (runs[0].subject, runs[0].condition), part["group"] and _pattern_of(part["group"]["pattern"]))


def run(context, only=None) -> None:
    """The whole stage (every item's part, then the tables); with ``only`` (SUBJECT_CONDITION),
    just those items' parts and pattern files: ``collect`` makes the tables."""
    write_parts(context, only)
    if not only:
        collect(context)


def collect(context) -> None:
    """cycles.csv, typical_patterns.csv, summary.json, methods.json and the figures across
    subjects from the items' parts (checked against the study's rotate runs)."""
    params = context.stage_params("contact", Params)
    study = scan_study(context.raw)
    rows, groups, qc, item_figures = [], {}, [], {}
    for item, runs in _items(study.runs_of("rotate")).items():
        folder = context.files.contact_part_folder(item)
        part = read_part(context.files.contact_part(item), "contact", item)
        check_part_runs(context.files.contact_part(item), "contact", item, part["files"], [r.path.name for r in runs])
        rows.extend(part["cycles"])
        qc.extend(defects_from_part(part["qc"]))
        item_figures.update({name: folder / name for name in part["figures"]})
        if part["group"] is not None:
            key = (runs[0].subject, runs[0].condition)
            groups[key] = _group_of(key, part["group"])
    if not study.runs_of("rotate"):
        qc.append(Defect(str(context.raw), "", "no rotate runs: nothing to analyse", severity=NOTE))
    cycles = pd.DataFrame(rows) if rows else frame([], CYCLES)
    _write_tables(cycles, groups, qc, params, context.files, study.root)
    if params.figures:
        from .contact_figures import durations_figure, typical_patterns_figure
        # Each item's figures were drawn with its part; only those across items are drawn here.
        across = {}
        patterns = {key: g.pattern for key, g in groups.items() if g.pattern is not None}
        if patterns:
            across["typical_patterns.png"] = functools.partial(typical_patterns_figure, patterns)
        durations = cycles["duration_s"].to_numpy(dtype=float) if len(cycles) else np.zeros(0)
        kept = cycles["kept"].to_numpy(dtype=bool) if len(cycles) else np.zeros(0, bool)
        across["cycle_durations.png"] = functools.partial(durations_figure, durations, kept,
                                                          (params.min_cycle_s, params.max_cycle_s))
        figures = {name: path.read_bytes() for name, path in item_figures.items()}
        write_folder(context.files.figures("contact"), figures | draw_figures(across, context.map))
