"""Stage ``size_sweep``: the thesis' Ch. 6 object-size experiment on the four-finger 3-DOF hand.

For every object diameter and motion the CPG-controlled hand (``sim.hand_model``) runs in
MuJoCo with joint-margin feedback; the cycles of neuron N1 (contact command to contact command,
Fig. 6.10's A → C) give the cycle, contact (A → B) and non-contact (B → C) periods and the object
rotation (or lift) per cycle.

Outputs (results.md): ``derived/sim/size_sweep.csv`` (one row per motion and diameter) and
``derived/sim/size_sweep.json`` (the thesis' Fig. 6.13 numbers beside ours, the size ratios and
the trend checks); figures under ``derived/size_sweep/figures/``.  Rows: rotation at 50, 60 and
75 mm (Fig. 6.13), lifting at 50, 60, 75 and 80 mm (results.md asks for every default diameter
and both motions; the thesis lifted 50 and 80 mm).  Sliding (Eq. 6.11, adjacent finger pairs,
on a table) is not a results.md motion: its runs go to size_sweep.json under "slide" and to the
figures, not to the CSV.

Why the periods change with size, and how far the controller's own knobs move the non-contact
period: docs/size_sweep.md (research/noncontact_search.py reproduces the search).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.atomic import write_folder
from pipeline.contract import SIZE_SWEEP, frame, write_json, write_table
from pipeline.errors import Defect, InputError
from pipeline.params import to_mapping
from pipeline.settings import NON_NEGATIVE, POSITIVE, Each, Interval, Settings
from sim.hand_model import ControllerParams, HandGeometry, HandRun, ObjectSpec, simulate_hand

# Fig. 6.13 and its text (rotation, Sec. 6.3.3): per diameter in mm.
THESIS_FIG_6_13 = {
    "cycle_period_s": {50: 6.8, 60: 6.6, 75: 6.3},
    "contact_period_s": {50: 4.0, 60: 3.7, 75: 3.4},
    "noncontact_period_s": {50: 2.8, 60: 2.9, 75: 2.9},
    "rotation_rad_per_cycle": {50: np.pi / 3, 60: 11 * np.pi / 36, 75: np.pi / 4},
}


@dataclass(frozen=True)
class Params(Settings):
    rotate_diameters_mm: tuple[float, ...] = (50.0, 60.0, 75.0)
    lift_diameters_mm: tuple[float, ...] = (50.0, 60.0, 75.0, 80.0)
    # Simulated time per case; the first cycles after the start are a transient (settle_cycles).
    duration_s: float = 48.0
    settle_cycles: int = 1
    timestep_s: float = 0.001
    feedback_gain: float = ControllerParams.feedback_gain
    back_duration_s: float = ControllerParams.back_duration_s
    velocity_gain: float = ControllerParams.velocity_gain
    lift_gain: float = ControllerParams.lift_gain
    # Eqs. 6.5–6.7: each grasping fingertip's least normal force and the cones' μ divisor.
    min_normal_force_n: float = ControllerParams.min_normal_force_n
    friction_safety: float = ControllerParams.friction_safety
    object_mass_kg: float = ObjectSpec.mass_kg
    # Rotation holds the object at its middle; lifting regrasps lower on it every stroke, so
    # the lifted cylinder is long and first grasped near its top (see ObjectSpec.grasp_offset_m).
    rotate_object_length_m: float = 0.08
    lift_object_length_m: float = 0.36
    lift_grasp_offset_m: float = 0.12
    # The lift's preset initial position, below the finger bases (HandGeometry.finger_depth_m
    # for rotating: 0.09 m).  The thesis' lift runs joint 3 to its limit 0 within a stroke;
    # 10 mm further out the fingertips start extended enough (θ3 ≈ 0.8–1.0 rad) for that.
    lift_grasp_depth_m: float = 0.10
    # Lifting's own k_s and back motion (the thesis gives neither for either motion): with the
    # rotation's (28, 2.5 s, set for Fig. 6.13's periods) the 50 mm lift, its joint 3 at the
    # limit 0 with S ≈ 0, falls into a 1.3 s chatter of the network instead of regrasping.
    lift_feedback_gain: float = 20.0
    lift_back_duration_s: float = 0.8
    slide_diameters_mm: tuple[float, ...] = (60.0,)
    # Dropped: the object fell this far below its highest point so far, or tilted past max_tilt_rad.
    drop_distance_m: float = 0.03
    max_tilt_rad: float = 0.5

    CONSTRAINTS = {**{name: Each(Interval(10.0, 150.0)) for name in ("rotate_diameters_mm", "lift_diameters_mm",
                                                                    "slide_diameters_mm")},
                   "settle_cycles": NON_NEGATIVE,
                   # At most the control period.
                   "timestep_s": Interval(0, 0.003, "right"),
                   **{name: POSITIVE for name in ("duration_s", "object_mass_kg", "rotate_object_length_m",
                                                  "lift_object_length_m", "lift_grasp_depth_m", "back_duration_s",
                                                  "lift_back_duration_s", "drop_distance_m", "max_tilt_rad")},
                   # The controller's own constraints on the knobs it takes from here.
                   **{name: ControllerParams.CONSTRAINTS[name] for name in ("feedback_gain", "min_normal_force_n",
                                                                           "friction_safety")},
                   "lift_feedback_gain": ControllerParams.CONSTRAINTS["feedback_gain"]}

    def cases(self) -> list[tuple[str, float]]:
        """The results.md rows: rotation, then lifting."""
        return [("rotate", d) for d in self.rotate_diameters_mm] + [("lift", d) for d in self.lift_diameters_mm]

    def slide_cases(self) -> list[tuple[str, float]]:
        return [("slide", d) for d in self.slide_diameters_mm]


def case_label(motion: str, diameter_mm: float) -> str:
    return f"{motion}_{diameter_mm:g}"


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


def simulate_case(params: Params, motion: str, diameter_mm: float) -> HandRun:
    geometry = HandGeometry()
    feedback_gain, back_duration_s = params.feedback_gain, params.back_duration_s
    if motion == "lift":
        length, offset = params.lift_object_length_m, params.lift_grasp_offset_m
        geometry = HandGeometry(finger_depth_m=params.lift_grasp_depth_m)
        feedback_gain, back_duration_s = params.lift_feedback_gain, params.lift_back_duration_s
    else:
        length, offset = params.rotate_object_length_m, 0.0
    obj = ObjectSpec(diameter_mm=diameter_mm, length_m=length, mass_kg=params.object_mass_kg, grasp_offset_m=offset)
    controller = ControllerParams(motion=motion, feedback_gain=feedback_gain, back_duration_s=back_duration_s,
                                  velocity_gain=params.velocity_gain, lift_gain=params.lift_gain,
                                  min_normal_force_n=params.min_normal_force_n, friction_safety=params.friction_safety)
    return simulate_hand(obj, controller, params.duration_s, geometry=geometry, timestep_s=params.timestep_s)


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


def _selected_cases(params: Params, only) -> list[tuple[str, float]]:
    cases = params.cases() + params.slide_cases()
    if not only:
        return cases
    labels = {case_label(m, d): (m, d) for m, d in cases}
    unknown = [o for o in only if o not in labels]
    if unknown:
        raise InputError([Defect("--only", o, f"not a size_sweep case (cases: {', '.join(labels)})") for o in unknown])
    return [labels[o] for o in only]


def _simulate(params: Params, case: tuple[str, float]) -> HandRun:
    return simulate_case(params, *case)


def run(context, only=None) -> None:
    from pipeline.stage import draw_figures
    from sim import hand_figures

    params = context.stage_params("size_sweep", Params)
    cases = _selected_cases(params, only)
    runs = dict(zip(cases, context.map(functools.partial(_simulate, params), cases, desc="size_sweep")))
    rows = [(m, d) for m, d in cases if m != "slide"]
    table = frame([case_row(params, m, d, runs[(m, d)]) for m, d in rows], SIZE_SWEEP)
    slides = {case: r for case, r in runs.items() if case[0] == "slide"}
    write_table(context.files.size_sweep_table, table, SIZE_SWEEP)
    write_json(context.files.size_sweep_summary,
               summary(table) | {"slide": slide_summary(params, slides), "params": to_mapping(params)})
    write_folder(context.files.figures("size_sweep"), draw_figures(hand_figures.figures(runs, table), context.map))
