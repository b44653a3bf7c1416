"""Contact patterns in cycle phase: the record shared by the contact, cpg and simulation stages.

A pattern says, per finger, when in the cycle it touches the object, as
(onset_phase, offset_phase) intervals in [0, 1].  An interval that spans the
cycle's end is kept as two intervals, one ending at 1 and one starting at 0,
exactly as ``contact/typical_patterns.csv`` writes it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np

# Phase resolution of masks: 1/1000 of a cycle is 0.8 ms at the thesis' 0.8 s period.
RESOLUTION = 1000


@dataclass(frozen=True)
class ContactPattern:
    intervals: Mapping[str, tuple[tuple[float, float], ...]]
    period_s: float = float("nan")
    n_cycles: int = 0
    fingers: tuple[str, ...] = field(default=())

    def __post_init__(self):
        if not self.fingers:
            object.__setattr__(self, "fingers", tuple(self.intervals))
        for finger, spans in self.intervals.items():
            for onset, offset in spans:
                if not 0.0 <= onset <= offset <= 1.0:
                    raise ValueError(f"{finger}: interval ({onset}, {offset}) is not inside [0, 1] in order")

    def mask(self, finger: str, resolution: int = RESOLUTION) -> np.ndarray:
        """Touch (True) at phases (k + 0.5) / resolution, k = 0 … resolution − 1."""
        phase = (np.arange(resolution) + 0.5) / resolution
        touching = np.zeros(resolution, dtype=bool)
        for onset, offset in self.intervals.get(finger, ()):
            touching |= (phase >= onset) & (phase < offset)
        return touching

    def duty_factor(self, finger: str) -> float:
        return float(sum(off - on for on, off in self.intervals.get(finger, ())))

    def rows(self, **keys) -> list[dict]:
        """Rows of typical_patterns.csv (``keys`` gives subject, condition, …)."""
        return [{**keys, "finger": finger, "onset_phase": onset, "offset_phase": offset, "n_cycles": self.n_cycles}
                for finger in self.fingers for onset, offset in self.intervals.get(finger, ())]

    def to_json(self) -> dict:
        return {finger: [[on, off] for on, off in self.intervals.get(finger, ())] for finger in self.fingers}


def pattern_from_masks(masks: Mapping[str, np.ndarray], period_s: float = float("nan"),
                       n_cycles: int = 0) -> ContactPattern:
    """Intervals from boolean phase masks sampled at (k + 0.5) / len(mask)."""
    intervals = {}
    for finger, touching in masks.items():
        touching = np.asarray(touching, dtype=bool)
        n = touching.size
        edges = np.diff(np.concatenate([[False], touching, [False]]).astype(np.int8))
        onsets, offsets = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        intervals[finger] = tuple((round(float(on) / n, 6), round(float(off) / n, 6)) for on, off in zip(onsets, offsets))
    return ContactPattern(intervals, period_s, n_cycles, tuple(masks))


def pattern_from_rows(rows: Iterable[Mapping], fingers: Iterable[str] | None = None,
                      period_s: float = float("nan")) -> ContactPattern:
    """Read back the rows of typical_patterns.csv (one subject and condition)."""
    intervals: dict[str, list[tuple[float, float]]] = {f: [] for f in (fingers or ())}
    n_cycles = 0
    for row in rows:
        intervals.setdefault(str(row["finger"]), []).append((float(row["onset_phase"]), float(row["offset_phase"])))
        n_cycles = int(row.get("n_cycles", n_cycles))
    return ContactPattern({f: tuple(sorted(s)) for f, s in intervals.items()}, period_s, n_cycles)


def pattern_error(a: ContactPattern, b: ContactPattern, resolution: int = RESOLUTION) -> float:
    """Fraction of the cycle, summed over fingers, where the two patterns differ.

    Fingers missing from one pattern count as never touching there.
    """
    fingers = list(dict.fromkeys([*a.fingers, *b.fingers]))
    return float(sum(np.mean(a.mask(f, resolution) != b.mask(f, resolution)) for f in fingers))
