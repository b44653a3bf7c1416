"""Stage ``disturbance``: the thesis' Ch. 5 disturbance test on the fingertip simulator (Figs. 5.8, 5.9).

An external force along the vertical (default 3.0 N, 30 times the object's
weight) pushes the rotating object from 25.0 s to 26.5 s; the same run is made
with and without the force feedback S_i of Eq. 5.4.  Writes
``derived/sim/disturbance.json`` (results.md: per run ``dropped``, the object's
rotation rate before, during and after the push, ``max_displacement_m``, plus
how many fingers held the object and which contact fingers kept their contact
command through the push) and figures as Figs. 5.8 and 5.9.

The physical model and controller settings are the ``fingertip`` stage's, so
both stages simulate the same hand.

The network is the thesis' Table 5.1 constants on ``sim.matsuoka.CHAPTER5_STRUCTURE``,
the Fig. 5.1 reconstruction whose pattern follows the Ch. 4 rules (period 4.0 s).

What Eq. 5.4 does here (tests/test_disturbance.py): S_i ≤ 0 inhibits exactly the
neurons of the fingers the push presses upward, and the outcome depends on the
grasp the push meets.  On a three-finger grasp (thumb, index, middle; e.g. 9.6–10.0 s)
the inhibited neurons stay active, every contact finger keeps its contact command
and fingers are added (2.3 → 3.0 in contact, Sec. 5.2.3), as the thesis says (line
882) — but the object keeps turning (0.89–0.97 of its rate before), because each
finger's target moves on over the whole planned contact (``sweep_fraction`` 1).  On a
two-finger grasp (thumb–ring at 8.0 s, index–ring at 25.0 s, the thesis' own timing)
both loaded neurons fall silent, both fingers let go and the object is lost.  Without
the feedback the object is held at 7 of 8 onsets over the cycle, tilting 0.14 rad on a
three-finger grasp and 0.18–0.31 rad on two-finger ones (pivoting about the line through
their contacts); the index–ring grasp met at 9.0 s loses it.

What was tried for the thesis' halt (Fig. 5.8: contact commands kept, rotation halted
during the push, resumed after it, object held):
- the controller: ``FingertipParams.sweep_fraction`` makes each target reach its end
  early and hold there, so "the fingers motions are stopped at the desired position".
  With every contact held through the push (the CPG frozen, the best any S_i could
  do) the rate during the push falls from 0.44–0.97 of the rate before (fraction 1)
  to −0.01–0.07 at 4 of 5 phases (fraction 0.25; the fifth has a finger touching at
  the onset, whose sweep still turns the object for its first 0.65 s).  Undisturbed,
  the demo subjects' networks keep the object at fractions 1, 0.5 and 0.4 (E is lost
  at 0.33 and 0.25); pattern_error_vs_human 0.18–0.27 (1), 0.22–0.29 (0.5),
  0.22–0.39 (0.4), and the rotation per cycle grows (1.57–1.66 → 2.18–2.53 rad at 0.5).
- the feedback with early targets, 16 push onsets over the cycle (Table 5.1 network,
  printed Eq. 5.4, k_s 2, s_min −0.3): the object is lost at 7 of 16 onsets (fraction
  0.5) or 6 of 16 (0.4); the contact commands are kept at 3 onsets (9.5–10.0 s), and
  there the rate over the whole push is 0.43–1.16 of its rate before (over its last
  0.75 s: 0.11 and −0.03 at two of them, fraction 0.4), so the claim as stated (below
  0.2 over the push) holds at no onset;
- the opposite sign of S_i (excitation of the loaded fingers' neurons, the reading in
  which "the output keeps positive"): the strongest loaded neuron wins and silences
  the others, commands are kept at no onset, and the object is lost at 5 of 5 onsets
  at k_s 2 (fraction 0.4);
- the wiring the stages used before (thumb ← index ← ring ← thumb, period 3.07 s):
  the commands were kept in 1 of 20 runs (both signs, k_s 2, fractions 0.4 and 0.25,
  5 onsets) and in one run of the grid k_s 0.5–30, s_min −0.1/−0.3 (fraction 1).
A Matsuoka network cannot be frozen by an input that only lowers the drive of its
active neurons: with all of them active the linear dynamics, and so the instability
that makes it oscillate, do not depend on the inputs.  The defaults stay the printed
equation with k_s = 2, s_min = −0.3 N and sweep_fraction 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from pipeline.errors import Defect, InputError

from .fingertip import (CpgDriver, Disturbance, Episode, Params as FingertipParams, read_network, rotation_metrics,
                        simulate_rotation, thesis_chapter5_network)
from .fingertip_model import FINGERS, FeedbackLaw
from .physics_util import mean_rate

RUNS = ("with_feedback", "without_feedback")


@dataclass(frozen=True)
class Params:
    force_n: float = 3.0
    start_s: float = 25.0
    end_s: float = 26.5
    duration_s: float = 40.0
    # "thesis_table5.1" (the network of the thesis' Ch. 5.3 simulation), "thesis_fig5.2",
    # or SUBJECT_CONDITION for a network fitted by the cpg stage.
    network: str = "thesis_table5.1"
    # Eq. 5.4: k_s and s_min (minus the upward fingertip force that counts as a disturbance).
    feedback_gain: float = 2.0
    s_min_n: float = -0.3
    # The rotation rate before the push is measured over this many seconds before it.
    before_window_s: float = 5.0
    figure_window_s: tuple[float, float] = (20.0, 40.0)
    figures: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.force_n) and self.force_n >= 0):
            raise ValueError(f"force_n must be >= 0 N (got {self.force_n!r})")
        if not 0 < self.start_s < self.end_s < self.duration_s:
            raise ValueError(f"need 0 < start_s < end_s < duration_s (got {self.start_s}, {self.end_s}, {self.duration_s})")
        if not 0 < self.before_window_s <= self.start_s:
            raise ValueError(f"before_window_s must be in (0, start_s] (got {self.before_window_s})")
        if len(self.figure_window_s) != 2 or not 0 <= self.figure_window_s[0] < self.figure_window_s[1]:
            raise ValueError(f"figure_window_s must be (start, end) with 0 <= start < end (got {self.figure_window_s})")
        self.feedback()  # validates k_s and s_min

    def feedback(self) -> FeedbackLaw:
        return FeedbackLaw(self.feedback_gain, self.s_min_n)

    def disturbance(self) -> Disturbance:
        return Disturbance((0.0, 0.0, self.force_n), self.start_s, self.end_s)


def disturbance_summary(episode: Episode, params: Params, drop_distance_m: float, touch_threshold_n: float) -> dict:
    """The per-run keys of disturbance.json."""
    t, yaw = episode.t, episode.yaw
    during = (t >= params.start_s) & (t < params.end_s)
    before = (t >= params.start_s - params.before_window_s) & (t < params.start_s)
    touching = episode.touch > touch_threshold_n
    onset = int(np.searchsorted(t, params.start_s))
    kept = []
    for k, finger in enumerate(episode.neuron_fingers):
        column = FINGERS.index(finger)
        if touching[onset, column] and np.all(episode.y[during, k] > 0):
            kept.append(finger)
    metrics = rotation_metrics(episode, drop_distance_m)
    rate_before = mean_rate(t, yaw, params.start_s - params.before_window_s, params.start_s)
    return {
        "dropped": metrics["dropped"],
        "rotation_rate_before_rad_s": round(rate_before, 9),
        "rotation_rate_during_rad_s": round(mean_rate(t, yaw, params.start_s, params.end_s), 9),
        "rotation_rate_after_rad_s": round(mean_rate(t, yaw, params.end_s, params.duration_s + 1e-9), 9),
        "max_displacement_m": round(float(episode.displacement.max()), 9),
        "max_tilt_rad": round(metrics["max_tilt_rad"], 9),
        "fingers_in_contact_before": round(float(touching[before].sum(axis=1).mean()), 6),
        "fingers_in_contact_during": round(float(touching[during].sum(axis=1).mean()), 6),
        "contact_fingers_at_onset": [f for f in FINGERS if touching[onset, FINGERS.index(f)]],
        "contact_command_kept_through_push": kept,
        "rotation_resumed_s_after_push": _resumed_after(episode, params.end_s, rate_before),
    }


# Thesis line 882 and Fig. 5.8 as criteria ("halted": below this fraction of the rate before;
# "resumed": within this fraction of it); tests/test_disturbance.py holds the claim with them.
HALT_FRACTION = 0.2
RESUME_TOLERANCE = 0.3


def thesis_fig_5_8(run: dict) -> dict:
    """Whether a with-feedback run (its ``disturbance_summary``) shows what Fig. 5.8 shows, one
    criterion at a time, and ``reproduced`` when all hold: written beside the runs, so the report
    says plainly whether this simulation reproduces the thesis."""
    before = abs(run["rotation_rate_before_rad_s"])
    criteria = {
        "object_held": not run["dropped"],
        "contact_commands_kept": set(run["contact_fingers_at_onset"]) <= set(run["contact_command_kept_through_push"]),
        "rotation_halted_during_push": abs(run["rotation_rate_during_rad_s"]) < HALT_FRACTION * before,
        "rotation_resumed_after_push": abs(abs(run["rotation_rate_after_rad_s"]) - before) <= RESUME_TOLERANCE * before,
    }
    return {**criteria, "reproduced": all(criteria.values())}


def _resumed_after(episode: Episode, end_s: float, rate_before: float) -> float | None:
    """Seconds after the push until the rotation rate over one CPG period is back to half its rate before.

    0 if it never fell below that; None if it never came back within the run.
    """
    t, yaw, period = episode.t, episode.yaw, episode.period_s
    lag = max(1, int(round(period / (t[1] - t[0]))))
    rate = (yaw[lag:] - yaw[:-lag]) / (t[lag:] - t[:-lag])
    starts = t[:-lag]
    recovered = (starts >= end_s) & (rate * np.sign(rate_before) >= 0.5 * abs(rate_before))
    if not recovered.any():
        return None
    return round(float(starts[np.argmax(recovered)] - end_s), 6)


def _network(name: str, derived: Path, source: str = "params"):
    if name == "thesis_table5.1":
        return thesis_chapter5_network("5.1")
    if name == "thesis_fig5.2":
        return thesis_chapter5_network("5.2")
    path = derived / "cpg" / f"{name}.json"
    if not path.exists():
        raise InputError(Defect(source, "disturbance.network", f"{name!r}: expected thesis_table5.1, thesis_fig5.2 "
                                                                 f"or a fitted network ({path} not found)"))
    return read_network(path)


def simulate_pair(network, params: Params, fingertip: FingertipParams, map_runs=map) -> dict[str, Episode]:
    """Both runs (with and without the feedback); ``map_runs`` may be a context's parallel map."""
    arguments = [(network, params.feedback() if name == "with_feedback" else None, params, fingertip) for name in RUNS]
    return dict(zip(RUNS, map_runs(_simulate, arguments)))


def _simulate(arguments) -> Episode:
    network, feedback, params, fingertip = arguments
    driver = CpgDriver(network, feedback, fingertip.control_dt_s)
    return simulate_rotation(driver, params.duration_s, fingertip.model_spec(), fingertip.gains(),
                             fingertip.control_dt_s, fingertip.settle_s, params.disturbance())


def write_outputs(episodes: dict[str, Episode], params: Params, fingertip: FingertipParams, derived: Path,
                  map_function=map) -> dict:
    """derived/sim/disturbance.json (results.md) and the figures under derived/disturbance/figures
    (apart from derived/sim/<subject>_<condition>/, which the fingertip stage owns); returns the JSON content.
    ``map_function`` may be a context's parallel map (the three figures are drawn side by side)."""
    out = derived / "sim"
    from pipeline.atomic import write_folder, write_json
    from pipeline.stage import draw_figures

    touch_threshold = fingertip.gains().touch_threshold_n
    result = {name: disturbance_summary(episode, params, fingertip.drop_distance_m, touch_threshold)
              for name, episode in episodes.items()}
    result["settings"] = {"network": params.network, "force_n": params.force_n, "start_s": params.start_s,
                          "end_s": params.end_s, "duration_s": params.duration_s,
                          "feedback_gain": params.feedback_gain, "s_min_n": params.s_min_n,
                          "period_s": round(episodes["with_feedback"].period_s, 9)}
    result["thesis_fig_5_8"] = thesis_fig_5_8(result["with_feedback"])
    write_json(out / "disturbance.json", result)
    if params.figures:
        from .fingertip_figures import neural_sensor_figure, rotation_figure

        label = f"{params.force_n:g} N push {params.start_s:g}–{params.end_s:g} s"
        figures = {"disturbance_rotation.png": partial(
            rotation_figure, {"with feedback": episodes["with_feedback"], "without feedback": episodes["without_feedback"]},
            label)}
        for name, episode in episodes.items():
            figures[f"disturbance_neural_{name}.png"] = partial(
                neural_sensor_figure, episode, params.figure_window_s, f"{label}, {name.replace('_', ' ')}")
        write_folder(derived / "disturbance" / "figures", draw_figures(figures, map_function))
    return result


def run(context, only=None) -> None:
    params = context.stage_params("disturbance", Params)
    fingertip = context.stage_params("fingertip", FingertipParams)
    network = _network(params.network, context.derived, context.params_source)
    episodes = simulate_pair(network, params, fingertip, context.map)
    result = write_outputs(episodes, params, fingertip, context.derived, context.map)
    for name in RUNS:
        r = result[name]
        print(f"disturbance {name}: rotation rate {r['rotation_rate_before_rad_s']:.3f} / "
              f"{r['rotation_rate_during_rad_s']:.3f} / {r['rotation_rate_after_rad_s']:.3f} rad/s "
              f"(before / during / after), dropped {r['dropped']}, fingers in contact "
              f"{r['fingers_in_contact_before']:.2f} before, {r['fingers_in_contact_during']:.2f} during the push")
