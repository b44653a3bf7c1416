"""One grasp-and-lift run analysed (thesis Ch. 3): contact episodes, grip and load force, the
EMG chain and the pre-contact window of every grasp and muscle, with the reason of each exclusion.

For each run: grip and load force from the recording's axes, contact episodes
(``pipeline.force``), the EMG chain (``pipeline.emg``), and per grasp and muscle the mean
processed EMG over the pre-contact window [onset - window, onset).  Trials touched by a gap, a
non-finite sample, saturation or a window starting before the recording are kept with their
reason and left out of the statistics (``pipeline.grasp_statistics``).  A recording in, rows
and arrays out: no file is read or written here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .emg import process
from .errors import NOTE, Defect
from .force import detect_contacts, grasp_forces, grip_and_load, load_force
from .rawio import Recording, Signal
from .settings import GraspParams as Params

# Reasons in the order they are listed when several apply.
REASONS = ("window before recording start", "window beyond recording end", "gap", "non-finite", "saturation")
# --------------------------------------------------------------------------- one run


@dataclass
class TimeLocked:
    """Running sums of traces time-locked to contact onset, for one subject, condition and mass."""

    grip_sum: np.ndarray
    grip_count: np.ndarray
    emg_sum: np.ndarray
    emg_count: np.ndarray
    emg_unit: str = ""

    def add(self, grip: np.ndarray, emg: np.ndarray | None) -> None:
        self.grip_sum += np.nan_to_num(grip)
        self.grip_count += np.isfinite(grip)
        if emg is not None:
            self.emg_sum += np.nan_to_num(emg)
            self.emg_count += np.isfinite(emg)

    def means(self) -> tuple[np.ndarray, np.ndarray]:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.grip_sum / self.grip_count, self.emg_sum / self.emg_count


@dataclass
class RunResult:
    precontact: list[dict] = field(default_factory=list)
    grasps: list[dict] = field(default_factory=list)
    traces: list[tuple[np.ndarray, np.ndarray | None, str]] = field(default_factory=list)
    # One-line notes for the report's quality control: runs without grasps, muscles lost entirely.
    qc: list[Defect] = field(default_factory=list)


def saturation_mask(raw: np.ndarray, params: Params) -> np.ndarray:
    """Samples (rows) x channels flagged as saturated."""
    mask = np.zeros(raw.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        for c in range(raw.shape[1]):
            x = raw[:, c]
            if params.saturation_level is not None:
                mask[:, c] = np.abs(x) >= params.saturation_level
                continue
            finite = np.isfinite(x)
            if not finite.any():
                continue
            at_rail = (x == np.nanmax(x)) | (x == np.nanmin(x))
            if np.count_nonzero(at_rail) < params.saturation_min_samples:
                continue  # too few samples at the extremes for one stretch: no edge search
            edges = np.diff(np.concatenate([[0], at_rail.astype(np.int8), [0]]))
            for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                if stop - start >= params.saturation_min_samples:
                    mask[start:stop, c] = True
    return mask


def _overlaps(gaps: tuple[tuple[float, float], ...], start_s: float, stop_s: float) -> bool:
    return any(g0 < stop_s and g0 + d > start_s for g0, d in gaps)


def _window(signal: Signal, start_s: float, stop_s: float) -> slice:
    """Samples with start_s <= t < stop_s."""
    i0 = math.ceil((start_s - signal.start_s) * signal.rate_hz - 1e-6)
    i1 = math.ceil((stop_s - signal.start_s) * signal.rate_hz - 1e-6)
    return slice(max(i0, 0), max(i1, 0))


def _ordered(reasons: set[str]) -> str:
    return "; ".join(r for r in REASONS if r in reasons)


def analyse_run(recording: Recording, params: Params, timelock_grid: np.ndarray) -> RunResult:
    """Every grasp of one run: force measures, pre-contact EMG per muscle, time-locked traces."""
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    source = str(recording.path)
    grip, load_raw, _ = grip_and_load(force.data, force.channels, recording.metadata["grip_axis"],
                                      recording.metadata["load_axis"])
    episodes = detect_contacts(grip, force.rate_hz, params)
    load = load_force(load_raw, episodes, force.rate_hz)
    envelope = process(emg.data, emg.rate_hz, params, source=f"{source}: /emg")
    saturated = saturation_mask(emg.data, params)
    recording_start = max(force.start_s, emg.start_s)
    tolerance = 0.5 / emg.rate_hz
    window = params.precontact_window_s
    key = {"subject": recording.subject, "condition": recording.condition,
           "object_mass_g": recording.number("object_mass_g"), "run": recording.run}
    result = RunResult()
    if not episodes:
        result.qc.append(Defect(source, "/force", f"no grasp detected: grip force never stayed {params.contact_threshold_n:g} N "
                                                  f"over baseline for {params.min_contact_s:g} s; run left out", severity=NOTE))
    # Per run, not per trial: which samples are finite, and the figure muscle's envelope as one
    # contiguous column (np.interp would copy the strided column on every call).
    force_finite = np.isfinite(force.data[:, :3]).all(axis=1)
    emg_finite = np.isfinite(emg.data)
    figure_envelope = (np.ascontiguousarray(envelope[:, emg.channels.index(params.figure_muscle)])
                       if params.figure_muscle in emg.channels else None)
    figure_unit = emg.unit(params.figure_muscle) if figure_envelope is not None else ""
    units = [emg.unit(muscle) for muscle in emg.channels]
    for trial, episode in enumerate(episodes, start=1):
        measures = grasp_forces(grip, load, episode, force.rate_hz, force.start_s, params.hold_load_fraction,
                                params.friction_coefficient)
        onset = measures.contact_onset_s
        force_reasons = set()
        if _overlaps(force.gaps, onset, measures.release_s):
            force_reasons.add("gap")
        elif not force_finite[episode.start:episode.stop].all():
            force_reasons.add("non-finite")
        result.grasps.append({**key, "trial": trial, **vars(measures),
                              "contact_duration_s": measures.release_s - onset,
                              "excluded": bool(force_reasons), "exclusion_reason": _ordered(force_reasons)})

        # Reasons that apply to every muscle of this grasp.
        common = set()
        if onset - window < recording_start - tolerance:
            common.add("window before recording start")
        if onset > emg.start_s + emg.n_samples / emg.rate_hz + tolerance:
            common.add("window beyond recording end")
        if _overlaps(force.gaps, onset - window, onset) or _overlaps(emg.gaps, onset - window, onset):
            common.add("gap")
        elif not force_finite[_window(force, onset - window, onset)].all():
            common.add("non-finite")
        samples = _window(emg, onset - window, onset)
        # every muscle's window at once (booleans: the same whatever the order)
        window_samples = envelope[samples].shape[0]
        raw_finite = emg_finite[samples].all(axis=0)
        saturated_any = saturated[samples].any(axis=0)
        envelope_finite = np.isfinite(envelope[samples]).all(axis=0)
        for c, muscle in enumerate(emg.channels):
            reasons = set(common)
            if "gap" not in reasons and not raw_finite[c]:
                reasons.add("non-finite")
            if saturated_any[c]:
                reasons.add("saturation")
            if not reasons and (window_samples == 0 or not envelope_finite[c]):
                reasons.add("non-finite")  # a finite stretch too short to filter
            result.precontact.append({**key, "trial": trial, "muscle": muscle, "contact_onset_s": onset,
                                      "precontact_mean": float(envelope[samples, c].mean()) if not reasons else float("nan"),
                                      "excluded": bool(reasons), "exclusion_reason": _ordered(reasons),
                                      "emg_unit": units[c]})
        grip_trace = np.interp(onset + timelock_grid, force.time, grip, left=np.nan, right=np.nan)
        emg_trace = None
        if figure_envelope is not None:
            emg_trace = np.interp(onset + timelock_grid, emg.time, figure_envelope, left=np.nan, right=np.nan)
        result.traces.append((grip_trace, emg_trace, figure_unit))
    result.qc.extend(_lost_muscles(result.precontact, source))
    return result


def _lost_muscles(precontact: list[dict], source: str) -> list[Defect]:
    """A note per muscle whose every pre-contact window in this run was excluded (single
    exclusions are listed row by row in the report; a whole muscle lost deserves a line)."""
    notes = []
    for muscle in dict.fromkeys(row["muscle"] for row in precontact):
        rows = [row for row in precontact if row["muscle"] == muscle]
        if all(row["excluded"] for row in rows):
            counts: dict[str, int] = {}
            for row in rows:
                for reason in row["exclusion_reason"].split("; "):
                    counts[reason] = counts.get(reason, 0) + 1
            why = ", ".join(f"{reason} ({counts[reason]})" for reason in REASONS if reason in counts)
            notes.append(Defect(source, f"/emg {muscle}", f"every pre-contact window of {len(rows)} excluded: {why}", severity=NOTE))
    return notes


def timelock_grid(params: Params) -> np.ndarray:
    return np.round(np.arange(params.timelock_s[0], params.timelock_s[1] + 1e-9, 0.01), 6)
