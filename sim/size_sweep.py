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
period: docs/size_sweep.md (research/noncontact_search.py reproduces the search).  The cycles'
measures, the rows and the Fig. 6.13 summary are ``sim.size_sweep_analysis``'s.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

from pipeline.atomic import write_folder
from pipeline.contract import SIZE_SWEEP, frame, write_json, write_table
from pipeline.errors import Defect, InputError
from pipeline.params import to_mapping
from pipeline.settings import NON_NEGATIVE, POSITIVE, Each, Interval, Settings
from sim.hand_model import ControllerParams, HandGeometry, HandRun, ObjectSpec, simulate_hand
from sim.size_sweep_analysis import case_row, slide_summary, summary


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
