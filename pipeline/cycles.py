"""Cycles, typical pattern, duty factors, onset phases, switching pattern, the thesis' rules.

Pure functions on binarized contact (``binarize.ChannelContact.touch`` arrays).
Thesis Ch. 4.2.3, steps 1-4:

1. cut at the reference finger's touch onsets (default thumb); the stretches
   before the first and after the last onset are incomplete and are not cycles;
2. keep cycles whose duration is inside the accepted range (0.7-0.8 s);
3. resample each kept cycle linearly to the target period;
4. average the resampled cycles and binarize the average again at 0.5.

Time of an edge: halfway between the last sample of one state and the first of
the next, so that edges are unbiased to within the sampling jitter.  A cycle
is resampled on the phase grid of ``pattern.RESOLUTION`` points; the target
period only scales phases to seconds (linear resampling of every cycle to the
same period is the same operation as mapping it to phase).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .pattern import RESOLUTION, ContactPattern, pattern_from_masks

from .settings import THESIS_RULES  # noqa: F401  (the thesis' rules, checked by check_rules)


@dataclass(frozen=True)
class Cycle:
    """One cycle: samples [first, end) of its run; ``kept`` if its duration is in range and no gap touches it."""

    number: int
    first: int
    end: int
    start_s: float
    duration_s: float
    kept: bool
    reason: str = ""


def touch_onsets(touch: np.ndarray) -> np.ndarray:
    """Indices of the first touch sample of each touch (a touch present at sample 0 has no onset)."""
    return np.flatnonzero(~touch[:-1] & touch[1:]) + 1


def touch_offsets(touch: np.ndarray) -> np.ndarray:
    """Indices of the first release sample after each touch."""
    return np.flatnonzero(touch[:-1] & ~touch[1:]) + 1


def cut_cycles(reference_touch: np.ndarray, valid: np.ndarray, rate_hz: float, start_s: float,
               min_cycle_s: float, max_cycle_s: float) -> list[Cycle]:
    """Cycles between consecutive reference onsets; ``valid`` (all channels finite) guards gaps."""
    onsets = touch_onsets(np.asarray(reference_touch, dtype=bool))
    cycles = []
    for number, (first, end) in enumerate(zip(onsets[:-1], onsets[1:]), start=1):
        duration = (end - first) / rate_hz
        # The sample before the onset must be real too, else the onset may be a gap's edge.
        touches_gap = not valid[first - 1:end + 1].all()
        in_range = min_cycle_s <= duration <= max_cycle_s
        reason = ("touches a gap or non-finite samples" if touches_gap else
                  "" if in_range else f"duration {duration:.3f} s outside [{min_cycle_s:g}, {max_cycle_s:g}] s")
        cycles.append(Cycle(number, int(first), int(end), start_s + (first - 0.5) / rate_hz, duration,
                            in_range and not touches_gap, reason))
    return cycles


def phase_grid(resolution: int = RESOLUTION) -> np.ndarray:
    return (np.arange(resolution) + 0.5) / resolution


def resample_cycle(touch: np.ndarray, cycle: Cycle, resolution: int = RESOLUTION) -> np.ndarray:
    """One channel's touch (0/1) over the cycle, linearly interpolated onto the phase grid.

    Sample i stands for the state at phase (i - first + 0.5) / n: the cycle
    starts half a sample before its first touch sample.  One sample either
    side is included so the interpolation reaches phases 0 and 1.
    """
    n = cycle.end - cycle.first
    index = np.arange(cycle.first - 1, cycle.end + 1)
    phase = (index - cycle.first + 0.5) / n
    return np.interp(phase_grid(resolution), phase, touch[index].astype(float))


def cycle_edges(touch: np.ndarray, cycle: Cycle) -> tuple[np.ndarray, np.ndarray]:
    """Touch-onset and touch-offset phases inside one cycle, in [0, 1)."""
    n = cycle.end - cycle.first
    window = touch[cycle.first - 1:cycle.end + 1]
    onsets = touch_onsets(window) - 1
    offsets = touch_offsets(window) - 1
    keep_on = (onsets >= 0) & (onsets < n)
    keep_off = (offsets >= 0) & (offsets < n)
    return onsets[keep_on] / n, offsets[keep_off] / n


def typical_pattern(mean_touch: Mapping[str, np.ndarray], period_s: float, n_cycles: int) -> ContactPattern:
    """Step 4: the averaged cycles binarized again at 0.5."""
    return pattern_from_masks({finger: np.asarray(m) >= 0.5 for finger, m in mean_touch.items()},
                              period_s=period_s, n_cycles=n_cycles)


# --------------------------------------------------------------------------- statistics


def circular_stats(phases: Sequence[float]) -> dict:
    """Circular mean phase (cycle fraction), mean resultant length R and circular SD sqrt(-2 ln R).

    R = 1 for an onset at the same phase every cycle, near 0 for no preferred phase.
    """
    phases = np.asarray(phases, dtype=float)
    if phases.size == 0:
        return {"n": 0, "mean_phase": None, "resultant_length": None, "circular_sd_phase": None}
    vector = np.mean(np.exp(2j * np.pi * phases))
    length = float(min(1.0, abs(vector)))
    sd = float(np.sqrt(-2.0 * np.log(length)) / (2 * np.pi)) if length > 0 else float("inf")
    return {"n": int(phases.size), "mean_phase": round(float(np.angle(vector) / (2 * np.pi)) % 1.0, 6),
            "resultant_length": round(length, 6), "circular_sd_phase": round(abs(sd), 6) if np.isfinite(sd) else None}


def pattern_edges(pattern: ContactPattern, finger: str) -> tuple[list[float], list[float]]:
    """True touch onsets and releases of a finger in cycle phase, joining intervals split at the cycle's end."""
    spans = sorted(pattern.intervals.get(finger, ()))
    if not spans or spans == [(0.0, 1.0)]:
        return [], []
    wraps = spans[0][0] == 0.0 and spans[-1][1] == 1.0 and len(spans) > 1
    onsets = [on for on, _ in spans if not (wraps and on == 0.0)]
    offsets = [off for _, off in spans if not (wraps and off == 1.0)]
    return onsets, offsets


def _circular_difference(a: float, b: float) -> float:
    """b - a wrapped into [-0.5, 0.5)."""
    return (b - a + 0.5) % 1.0 - 0.5


def check_rules(pattern: ContactPattern, rules: Sequence[str], tolerance: float) -> list[dict]:
    """Each rule "a>b" says: when finger a touches, finger b is released (within ``tolerance`` of the cycle).

    ``release_lag_phase`` is b's nearest release minus a's touch onset; positive
    means b lets go after a has landed (a brief three-finger grasp).
    """
    results = []
    for rule in rules:
        toucher, releaser = rule.split(">")
        row = {"rule": rule, "touch": toucher, "release": releaser, "release_lag_phase": None, "holds": None}
        if toucher not in pattern.fingers or releaser not in pattern.fingers:
            row["note"] = "finger not recorded"
            results.append(row)
            continue
        onsets, _ = pattern_edges(pattern, toucher)
        _, offsets = pattern_edges(pattern, releaser)
        if not onsets or not offsets:
            row["note"] = "no touch onset or no release in the typical pattern"
            row["holds"] = False
            results.append(row)
            continue
        lags = [_circular_difference(on, off) for on in onsets for off in offsets]
        # Judged on the lag as reported: a lag of 0.45 - 0.40 is 0.05000000000000002 in floating point.
        lag = round(min(lags, key=abs), 6)
        row.update(release_lag_phase=lag, holds=bool(abs(lag) <= tolerance))
        results.append(row)
    return results


def switching_pattern(pattern: ContactPattern, resolution: int = RESOLUTION) -> dict:
    """The sequence of contact sets over the cycle (Fig. 4.6) and the time in k-finger grasps.

    ``sequence`` starts at phase 0 (the reference finger's touch); a set that
    spans the cycle's end appears first and last.
    """
    fingers = list(pattern.fingers)
    masks = np.array([pattern.mask(f, resolution) for f in fingers]) if fingers else np.zeros((0, resolution), bool)
    sets = [tuple(f for f, on in zip(fingers, column) if on) for column in masks.T]
    sequence = []
    for k, contact in enumerate(sets):
        if sequence and sequence[-1]["fingers"] == list(contact):
            sequence[-1]["offset_phase"] = (k + 1) / resolution
        else:
            sequence.append({"fingers": list(contact), "onset_phase": k / resolution, "offset_phase": (k + 1) / resolution})
    counts = masks.sum(axis=0)
    period = pattern.period_s if np.isfinite(pattern.period_s) else float("nan")
    time_in = {}
    for k in range(len(fingers) + 1):
        fraction = float(np.mean(counts == k))
        time_in[str(k)] = {"fraction": round(fraction, 6),
                           "seconds": round(fraction * period, 6) if np.isfinite(period) else None}
    return {"sequence": [{**s, "onset_phase": round(s["onset_phase"], 6), "offset_phase": round(s["offset_phase"], 6)}
                         for s in sequence],
            "time_in_grasp": time_in}
