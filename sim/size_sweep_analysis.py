"""The size sweep's measures (thesis Ch. 6, Fig. 6.10 and 6.13): each run's cycles of neuron N1,
their periods and the object's motion per cycle, whether it dropped, the CSV row of a case, and
the summary beside Fig. 6.13's numbers.  Pure functions of a simulated ``HandRun``;
``sim.size_sweep``, the stage, simulates the cases and writes what these return.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sim.hand_model import HandRun

if TYPE_CHECKING:
    from .size_sweep import Params

# Fig. 6.13 and its text (rotation, Sec. 6.3.3): per diameter in mm.
THESIS_FIG_6_13 = {
    "cycle_period_s": {50: 6.8, 60: 6.6, 75: 6.3},
    "contact_period_s": {50: 4.0, 60: 3.7, 75: 3.4},
    "noncontact_period_s": {50: 2.8, 60: 2.9, 75: 2.9},
    "rotation_rad_per_cycle": {50: np.pi / 3, 60: 11 * np.pi / 36, 75: np.pi / 4},
}



@dataclass(frozen=True)
class CycleStats:
    cycle_period_s: float
    contact_period_s: float
    noncontact_period_s: float
    rotation_rad_per_cycle: float
    lift_m_per_cycle: float  # against gravity
    slide_m_per_cycle: float  # along x (Eq. 6.11)
    n_cycles: int


def neuron_cycles(run: HandRun, neuron: int = 0) -> list[tuple[int, int, int]]:
    """(onset, offset, next onset) sample indices of every complete cycle of one neuron."""
    active = run.y[:, neuron] > 0
    onsets = np.flatnonzero(active[1:] & ~active[:-1]) + 1
    offsets = np.flatnonzero(~active[1:] & active[:-1]) + 1
    cycles = []
    for start, end in zip(onsets[:-1], onsets[1:]):
        inside = offsets[(offsets > start) & (offsets < end)]
        if inside.size == 1:
            cycles.append((int(start), int(inside[0]), int(end)))
    return cycles


def cycle_stats(run: HandRun, settle_cycles: int = 1) -> CycleStats:
    """Means over the steady cycles of N1 (the first ``settle_cycles`` complete cycles dropped)."""
    cycles = neuron_cycles(run)[settle_cycles:]
    if not cycles:
        nan = float("nan")
        return CycleStats(nan, nan, nan, nan, nan, nan, 0)
    t, yaw, z, x = run.t, run.object_yaw, run.object_height, run.object_position[:, 0]
    a, b, c = (np.array(i) for i in zip(*cycles))
    return CycleStats(float(np.mean(t[c] - t[a])), float(np.mean(t[b] - t[a])), float(np.mean(t[c] - t[b])),
                      float(np.mean(yaw[c] - yaw[a])), float(np.mean(z[c] - z[a])), float(np.mean(x[c] - x[a])),
                      len(cycles))


def dropped(run: HandRun, drop_distance_m: float, max_tilt_rad: float) -> bool:
    z = run.object_height
    fall = np.maximum.accumulate(z) - z
    return bool(fall.max() > drop_distance_m or run.object_tilt.max() > max_tilt_rad)


def case_row(params: Params, motion: str, diameter_mm: float, run: HandRun) -> dict:
    stats = cycle_stats(run, params.settle_cycles)
    return {"motion": motion, "diameter_mm": float(diameter_mm),
            "cycle_period_s": stats.cycle_period_s, "contact_period_s": stats.contact_period_s,
            "noncontact_period_s": stats.noncontact_period_s,
            "rotation_rad_per_cycle": stats.rotation_rad_per_cycle if motion == "rotate" else np.nan,
            "lift_m_per_cycle": stats.lift_m_per_cycle if motion == "lift" else np.nan,
            "n_cycles": stats.n_cycles, "dropped": dropped(run, params.drop_distance_m, params.max_tilt_rad)}


def _finite(value):
    return None if value is None or not np.isfinite(value) else float(value)


def summary(table: pd.DataFrame) -> dict:
    """Fig. 6.13 beside ours: the values, the ratios to the smallest size, and the trend checks."""
    rotate = table[table["motion"] == "rotate"].set_index("diameter_mm").sort_index()
    out: dict = {"thesis_fig_6_13": {k: {f"{d:g}": float(v) for d, v in per.items()}
                                     for k, per in THESIS_FIG_6_13.items()},
                 "ours_rotate": {}, "ratios_to_smallest": {}, "trend": {}}
    for key in THESIS_FIG_6_13:
        ours = rotate[key] if key in rotate else pd.Series(dtype=float)
        out["ours_rotate"][key] = {f"{d:g}": _finite(v) for d, v in ours.items()}
        if len(ours) < 2:
            continue
        smallest = ours.index[0]
        ratios = {}
        for d, value in ours.items():
            if d == smallest:
                continue
            thesis = THESIS_FIG_6_13[key]
            ratios[f"{d:g}/{smallest:g}"] = {
                "ours": _finite(value / ours[smallest]),
                "thesis": float(thesis[int(d)] / thesis[int(smallest)]) if int(d) in thesis and int(smallest) in thesis
                and float(d).is_integer() and float(smallest).is_integer() else None}
        out["ratios_to_smallest"][key] = ratios
    if len(rotate) >= 2:
        diffs = {key: np.diff(rotate[key].to_numpy()) for key in THESIS_FIG_6_13}
        noncontact = rotate["noncontact_period_s"].to_numpy()
        cycle = rotate["cycle_period_s"].to_numpy()
        out["trend"] = {
            "cycle_period_falls_with_size": bool(np.all(diffs["cycle_period_s"] < 0)),
            "contact_period_falls_with_size": bool(np.all(diffs["contact_period_s"] < 0)),
            "rotation_per_cycle_falls_with_size": bool(np.all(diffs["rotation_rad_per_cycle"] < 0)),
            # "about constant": its spread across sizes relative to the spread of the cycle period.
            "noncontact_spread_s": _finite(np.ptp(noncontact)),
            "cycle_spread_s": _finite(np.ptp(cycle)),
            # The thesis: the cycle's change is the contact period's; the non-contact period stays.
            "contact_share_of_cycle_change": _finite((rotate["contact_period_s"].iloc[-1]
                                                      - rotate["contact_period_s"].iloc[0]) / (cycle[-1] - cycle[0])),
        }
    lift = table[table["motion"] == "lift"].set_index("diameter_mm").sort_index()
    out["ours_lift"] = {f"{d:g}": {"cycle_period_s": _finite(r["cycle_period_s"]),
                                   "lift_m_per_cycle": _finite(r["lift_m_per_cycle"]),
                                   "dropped": bool(r["dropped"])} for d, r in lift.iterrows()}
    if len(lift) >= 2:
        # Sec. 6.3.3: joint 3 reaches its limit sooner on the smaller object, so it switches sooner.
        cycle = lift["cycle_period_s"]
        out["trend"]["lift_cycle_grows_with_size"] = bool(cycle.iloc[0] < cycle.iloc[-1])
    out["dropped_any"] = bool(table["dropped"].any())
    return out


def slide_summary(params: Params, runs: dict) -> dict:
    """Per sliding run: the shift along x per cycle and in all, the drift across it, the grasp."""
    out = {}
    for (_, diameter), run in sorted(runs.items()):
        stats = cycle_stats(run, params.settle_cycles)
        position = run.object_position - run.object_position[0]
        touching = (run.touch > 0.05).sum(axis=1)
        out[f"{diameter:g}"] = {"slide_m_per_cycle": _finite(stats.slide_m_per_cycle), "n_cycles": stats.n_cycles,
                                "slide_m": float(position[-1, 0]), "max_drift_y_m": float(np.abs(position[:, 1]).max()),
                                "max_tilt_rad": float(run.object_tilt.max()),
                                "fraction_touched_by_two_or_more": float(np.mean(touching >= 2)),
                                "dropped": dropped(run, params.drop_distance_m, params.max_tilt_rad)}
    return out
