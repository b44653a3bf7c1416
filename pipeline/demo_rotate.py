"""The demo study's rotate half: fingertip FSR logs of five subjects rotating a 65 mm cylinder.

Each subject has a typical contact pattern that obeys the thesis' rules
(Ch. 4.2.3, Fig. 4.5/4.6, Ch. 5.2.1): when the thumb touches the ring finger
releases, when the ring touches the index releases, when the index touches
the thumb releases (each release 2-3 % of the cycle after the touch, so the
grasp switches 2 -> 3 -> 2 fingers), and the middle finger supports around the
ring finger's release; subject E's ring finger lands late and the middle
finger early, as the thesis reports.

Cycle durations scatter around 0.75 s so that about a quarter fall outside
0.7-0.8 s; no true duration is within 30 ms of either limit, so a correct
analysis at 50 Hz (±20 ms duration jitter) keeps exactly the true kept cycles.
Every cycle's edges jitter around the subject's pattern.  Signals carry
per-channel baseline offsets, gains, white noise, slow drift and impact bounce
at touch onsets (the force drops to zero for up to 40 ms just after landing).
Subject C's run is a calibrated recording in kPa with an ``fsr_threshold``;
the others are in volts without one.

Truth: the contact edges are where the force leaves and returns to zero.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .layout import run_path
from .pattern import ContactPattern
from .rawio import RunWriter

FINGERS = ("thumb", "index", "middle", "ring")
RATE_HZ = 50.0
DURATION_S = 60.0
CONDITION = "d65"
DIAMETER_MM = 65
KEPT_RANGE_S = (0.7, 0.8)
# Per subject, per finger: (touch-onset phase, release phase); release < onset means the touch spans the cycle's end.
PATTERNS = {
    "A": {"thumb": (0.0, 0.62), "index": (0.60, 0.32), "middle": (0.85, 0.25), "ring": (0.30, 0.02)},
    "B": {"thumb": (0.0, 0.65), "index": (0.63, 0.37), "middle": (0.04, 0.40), "ring": (0.35, 0.03)},
    "C": {"thumb": (0.0, 0.58), "index": (0.55, 0.30), "middle": (0.90, 0.20), "ring": (0.28, 0.02)},
    "D": {"thumb": (0.0, 0.68), "index": (0.66, 0.35), "middle": (0.05, 0.35), "ring": (0.33, 0.03)},
    "E": {"thumb": (0.0, 0.70), "index": (0.68, 0.44), "middle": (0.80, 0.38), "ring": (0.42, 0.03)},
}
THRESHOLD_SUBJECT = "C"
MEAN_CYCLE_S, SD_CYCLE_S, GUARD_S = 0.75, 0.05, 0.03
EDGE_JITTER_PHASE = 0.012
RAMP_S = 0.04
NOISE_FRACTION = 0.02


def pattern_of(spans: dict[str, tuple[float, float]]) -> ContactPattern:
    """The subject's pattern as phase intervals (wrapping touches split at the cycle's end)."""
    intervals = {}
    for finger in FINGERS:
        on, off = spans[finger]
        intervals[finger] = ((on, off),) if off > on else tuple(s for s in ((0.0, off), (on, 1.0)) if s[1] > s[0])
    return ContactPattern(intervals, period_s=0.8, fingers=FINGERS)


def _cycle_durations(rng: np.random.Generator, n: int) -> np.ndarray:
    durations = []
    while len(durations) < n:
        d = rng.normal(MEAN_CYCLE_S, SD_CYCLE_S)
        near_limit = min(abs(d - KEPT_RANGE_S[0]), abs(d - KEPT_RANGE_S[1])) < GUARD_S
        if 0.5 <= d <= 1.05 and not near_limit:
            durations.append(d)
    return np.array(durations)


def _cycle_starts(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Thumb onsets (cycle starts) and durations; no onset within 0.25 s of the record's ends."""
    while True:
        durations = _cycle_durations(rng, int(DURATION_S / 0.5) + 4)
        starts = np.concatenate([[0.0], np.cumsum(durations)]) - rng.uniform(0.3, 0.8) * durations[0]
        inside = starts[(starts > -0.25) & (starts < DURATION_S + 0.25)]
        if not np.any((inside < 0.25) | (inside > DURATION_S - 0.25)):
            return starts, durations


def _touches(spans, starts, durations, rng) -> dict[str, np.ndarray]:
    """Absolute (onset, release) times of every touch of every finger."""
    n = durations.size
    touches = {}
    for finger in FINGERS:
        on, off = spans[finger]
        jitter_on = np.zeros(n) if finger == "thumb" else rng.normal(0, EDGE_JITTER_PHASE, n)
        jitter_off = rng.normal(0, EDGE_JITTER_PHASE, n)
        onsets = starts[:n] + (on + jitter_on) * durations
        if off > on:
            releases = starts[:n] + (off + jitter_off) * durations
            touches[finger] = np.column_stack([onsets, releases])
        else:  # the release falls in the next cycle
            releases = starts[1:n] + (off + jitter_off[1:]) * durations[1:]
            touches[finger] = np.column_stack([onsets[:-1], releases])
    return touches


def _force(time: np.ndarray, touches: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Unit-scale force: linear ramps of RAMP_S inside each touch, a hump on top, bounce after some landings."""
    onsets, releases = touches[:, :1], touches[:, 1:]
    amplitude = rng.uniform(0.8, 1.2, (len(touches), 1))
    ramp = np.clip(np.minimum(time - onsets, releases - time) / RAMP_S, 0.0, 1.0)
    hump = 0.85 + 0.15 * np.sin(np.pi * np.clip((time - onsets) / (releases - onsets), 0, 1))
    bounce_s = np.where(rng.random((len(touches), 1)) < 0.4, rng.uniform(0.02, 0.04, (len(touches), 1)), 0.0)
    lost = (time >= onsets + RAMP_S) & (time < onsets + RAMP_S + bounce_s)
    return np.sum(np.where(lost, 0.0, amplitude * ramp * hump), axis=0)


def _truth_cycles(starts: np.ndarray, durations: np.ndarray) -> tuple[list[float], list[bool]]:
    """Complete cycles in the record: both bounding thumb onsets inside it."""
    complete = (starts[:-1] > 0) & (starts[1:] < DURATION_S)
    chosen = durations[complete]
    kept = [bool(KEPT_RANGE_S[0] <= d <= KEPT_RANGE_S[1]) for d in chosen]
    return [round(float(d), 6) for d in chosen], kept


def write(root: Path, seed: int, encoding: str = "json") -> dict:
    root = Path(root)
    subjects = sorted(PATTERNS)
    time = np.arange(int(DURATION_S * RATE_HZ)) / RATE_HZ
    truth = {"subjects": subjects, "task": "rotate", "condition": CONDITION, "object_diameter_mm": DIAMETER_MM,
             "rate_hz": RATE_HZ, "duration_s": DURATION_S, "fingers": list(FINGERS), "reference_channel": "thumb",
             "kept_range_s": list(KEPT_RANGE_S), "per_subject": {}}
    for index, subject in enumerate(subjects):
        rng = np.random.default_rng([seed, 4, index])
        spans = PATTERNS[subject]
        starts, durations = _cycle_starts(rng)
        touches = _touches(spans, starts, durations, rng)
        calibrated = subject == THRESHOLD_SUBJECT
        columns = []
        for finger in FINGERS:
            force = _force(time, touches[finger], rng)
            if calibrated:  # kPa: small offsets, little drift, gains within a factor of two
                gain, offset, drift = rng.uniform(150, 300), rng.uniform(0, 5), rng.uniform(-2, 2) * time / DURATION_S
            else:          # volts: any offset and gain, drift up to a fifth of the span
                gain, offset = rng.uniform(0.5, 3.0), rng.uniform(0.1, 1.0)
                drift = gain * (rng.uniform(-0.2, 0.2) * time / DURATION_S
                                + 0.08 * np.sin(2 * np.pi * time / rng.uniform(30, 60) + rng.uniform(0, 2 * np.pi)))
            noise = rng.normal(0, NOISE_FRACTION * gain, time.size)
            columns.append(np.round(offset + drift + gain * force + noise, 5))
        metadata = {"subject": subject, "task": "rotate", "condition": CONDITION, "run": "1",
                    "object_diameter_mm": str(DIAMETER_MM)}
        if calibrated:
            metadata["fsr_threshold"] = "30"
        path = run_path(root, subject, "rotate", CONDITION, 1)
        with RunWriter(path, compression="lz4" if calibrated else "zstd", encoding=encoding) as writer:
            writer.metadata(metadata)
            writer.samples("/fsr", 1_700_000_000_000_000_000 + index * 3_600_000_000_000, RATE_HZ, FINGERS,
                           ("kPa" if calibrated else "V",) * len(FINGERS), np.column_stack(columns))
        cycle_durations, kept = _truth_cycles(starts, durations)
        truth["per_subject"][subject] = {
            "run": 1, "units": "kPa" if calibrated else "V",
            "fsr_threshold": 30.0 if calibrated else None,
            "pattern": pattern_of(spans).to_json(),
            "cycle_durations_s": cycle_durations, "kept": kept,
            "n_cycles": len(kept), "n_kept": int(sum(kept)),
        }
    return truth
