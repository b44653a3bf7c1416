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

What Eq. 5.4 does here (tests/test_disturbance.py): S_i ≤ 0 inhibits exactly
the neurons of the fingers the push presses upward.  Their outputs fall, which
disinhibits the others, so fingers are added during the push (Sec. 5.2.3), and
after it the network oscillates low and positive for a while, so no finger lets
go and the rotation is held back until the rhythm returns (on the order of the
adaptation time constant τ′).  The thesis' own claims — the contact fingers keep
their contact command and the rotation halts *during* the push — are not
reproduced: inhibited neurons fall silent and let go, and the added fingers keep
turning the object; at some phases of the cycle the object is lost, which never
happens without the feedback.  A Matsuoka network cannot be frozen by an input
that only lowers the drive of its active neurons: with all of them active the
linear dynamics, and so the instability that makes it oscillate, do not depend
on the inputs.

Readings of the thesis checked (Table 5.1 network, 3 N for 1.5 s, five push
phases 8.0–10.4 s over the 3.07 s cycle):
- the sign of s_z and the push: z is "the opposite direction of the gravitational
  force" (Sec. 5.3.3), the push is "along z" and the contact fingers' sensors
  "respond in the positive direction" (Fig. 5.9), and S_i must fall as s_z rises
  under an upward push (Sec. 5.2.3) — one consistent reading: an upward push, s_z
  the upward force on the fingertip (as coded), s_min < 0 minus the threshold;
- the sign S_i enters Eq. 5.1 with: as printed (inhibition, here) or with the
  sign of the printed w_ij, which the thesis quotes positive for inhibition
  (then S_i excites the loaded fingers' neurons, and "the output keeps positive");
- k_s and s_min (the thesis gives no values): k_s 0.5–30, s_min −0.1 and −0.3.
None halts the rotation: wherever the grasp survives, the rate during the push
stays at 0.88–1.0 of the rate before; all the contact fingers at the onset keep
their command in one run only (printed sign, k_s = 2, push at 10.4 s), which
loses the object; from k_s ≈ 1–2 on both readings lose it at some phases, and
at most phases for k_s ≥ 5.  The reason lies in the controller, not the
CPG: even the CPG's outputs held still through the push (every contact kept, no
finger switching — the best any S_i could do) leave the rate during the push at
0.63–0.85 of the rate before, because a touching finger's target moves on until
its planned sweep ends (the network's contacts last 2.2 s, longer than the push),
whereas the thesis' fingers "are stopped at the desired position".  The thesis'
fixed targets themselves (p_d at π from home, π/12 for the middle finger, with
k_p1 = 5, 20 or 60 N/m) lose the object within 8 s without any push.  So the
defaults stay the printed equation with k_s = 2 and s_min = −0.3 N.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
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


def write_outputs(episodes: dict[str, Episode], params: Params, fingertip: FingertipParams, derived: Path) -> dict:
    """derived/sim/disturbance.json (results.md) and the figures under derived/disturbance/figures
    (apart from derived/sim/<subject>_<condition>/, which the fingertip stage owns); returns the JSON content."""
    out, figures = derived / "sim", derived / "disturbance" / "figures"
    from pipeline.atomic import write_json

    touch_threshold = fingertip.gains().touch_threshold_n
    result = {name: disturbance_summary(episode, params, fingertip.drop_distance_m, touch_threshold)
              for name, episode in episodes.items()}
    result["settings"] = {"network": params.network, "force_n": params.force_n, "start_s": params.start_s,
                          "end_s": params.end_s, "duration_s": params.duration_s,
                          "feedback_gain": params.feedback_gain, "s_min_n": params.s_min_n,
                          "period_s": round(episodes["with_feedback"].period_s, 9)}
    write_json(out / "disturbance.json", result)
    if params.figures:
        from .fingertip_figures import neural_sensor_figure, rotation_figure

        label = f"{params.force_n:g} N push {params.start_s:g}–{params.end_s:g} s"
        rotation_figure(figures / "disturbance_rotation.png",
                        {"with feedback": episodes["with_feedback"], "without feedback": episodes["without_feedback"]},
                        label)
        for name, episode in episodes.items():
            neural_sensor_figure(figures / f"disturbance_neural_{name}.png", episode, params.figure_window_s,
                                 f"{label}, {name.replace('_', ' ')}")
    return result


def run(context, only=None) -> None:
    params = context.stage_params("disturbance", Params)
    fingertip = context.stage_params("fingertip", FingertipParams)
    network = _network(params.network, context.derived, context.params_source)
    episodes = simulate_pair(network, params, fingertip, context.map)
    result = write_outputs(episodes, params, fingertip, context.derived)
    for name in RUNS:
        r = result[name]
        print(f"disturbance {name}: rotation rate {r['rotation_rate_before_rad_s']:.3f} / "
              f"{r['rotation_rate_during_rad_s']:.3f} / {r['rotation_rate_after_rad_s']:.3f} rad/s "
              f"(before / during / after), dropped {r['dropped']}, fingers in contact "
              f"{r['fingers_in_contact_before']:.2f} before, {r['fingers_in_contact_during']:.2f} during the push")
