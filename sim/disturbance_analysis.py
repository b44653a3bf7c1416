"""The disturbance test's measures (thesis Ch. 5, Figs. 5.8, 5.9): what one run shows before, during
and after the push, whether a run shows what Fig. 5.8 shows, and one onset's row of the phase map.

Pure functions of a simulated ``Episode`` and of the summaries made from it; ``sim.disturbance``,
the stage, simulates the runs and writes what these return.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .fingertip_model import FINGERS
from .fingertip_rotation import Episode, rotation_metrics
from .physics_util import mean_rate

if TYPE_CHECKING:
    from .disturbance import Params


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
    # The rotation rate changes over the cycle (fingers stand at their targets, some grasps turn
    # slower): the same window one CPG period earlier is the undisturbed rate to compare with.
    earlier, earlier_end = params.start_s - episode.period_s, params.end_s - episode.period_s
    same_window = None
    if earlier >= episode.settle_s and earlier_end <= params.start_s:  # after the hand-over, before the push
        rate = mean_rate(t, yaw, earlier, earlier_end)
        same_window = round(rate, 9) if math.isfinite(rate) else None
    return {
        "dropped": metrics["dropped"],
        "rotation_rate_before_rad_s": round(rate_before, 9),
        "rotation_rate_during_rad_s": round(mean_rate(t, yaw, params.start_s, params.end_s), 9),
        "rotation_rate_same_window_a_cycle_before_rad_s": same_window,
        "rotation_rate_after_rad_s": round(mean_rate(t, yaw, params.end_s, params.duration_s + 1e-9), 9),
        "max_displacement_m": round(float(episode.displacement.max()), 9),
        "max_tilt_rad": round(metrics["max_tilt_rad"], 9),
        "fingers_in_contact_before": round(float(touching[before].sum(axis=1).mean()), 6),
        "fingers_in_contact_during": round(float(touching[during].sum(axis=1).mean()), 6),
        "contact_fingers_at_onset": [f for f in FINGERS if touching[onset, FINGERS.index(f)]],
        "contact_command_kept_through_push": kept,
        "rotation_resumed_s_after_push": _resumed_after(episode, params.end_s, rate_before),
    }


# Thesis line 882 and Fig. 5.8 as criteria ("halted": below this fraction of the rate over the same
# window a cycle before; "resumed": within this fraction of the rate before);
# tests/test_disturbance.py holds the claim with them.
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
        "rotation_halted_during_push": abs(run["rotation_rate_during_rad_s"]) < HALT_FRACTION * abs(_undisturbed(run)),
        "rotation_resumed_after_push": abs(abs(run["rotation_rate_after_rad_s"]) - before) <= RESUME_TOLERANCE * before,
    }
    return {**criteria, "reproduced": all(criteria.values())}


def _undisturbed(run: dict) -> float:
    """The rate the push window would have had: the same window a cycle before, else the rate before."""
    same_window = run.get("rotation_rate_same_window_a_cycle_before_rad_s")
    return run["rotation_rate_before_rad_s"] if same_window is None else same_window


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


def phase_map_row(summaries: dict, push: Params, cycle_starts_s: np.ndarray) -> dict:
    """One onset of the phase map from both runs' ``disturbance_summary``; ``cycle_starts_s`` are the
    with-feedback run's (``Episode.cycle_starts_s``)."""
    def during_over_undisturbed(run):
        undisturbed = _undisturbed(run)
        ratio = run["rotation_rate_during_rad_s"] / undisturbed if undisturbed else math.nan
        return round(ratio, 6) if math.isfinite(ratio) else None

    with_feedback, without = summaries["with_feedback"], summaries["without_feedback"]
    verdict = thesis_fig_5_8(with_feedback)
    starts = cycle_starts_s[cycle_starts_s <= push.start_s]
    return {"start_s": round(push.start_s, 6),
            "after_cycle_start_s": round(push.start_s - float(starts[-1]), 6) if starts.size else None,
            "contact_fingers_at_onset": " ".join(with_feedback["contact_fingers_at_onset"]),
            "with_feedback_dropped": with_feedback["dropped"],
            "with_feedback_rate_during_over_undisturbed": during_over_undisturbed(with_feedback),
            **{k: verdict[k] for k in ("contact_commands_kept", "rotation_halted_during_push",
                                       "rotation_resumed_after_push", "reproduced")},
            "without_feedback_dropped": without["dropped"],
            "without_feedback_rate_during_over_undisturbed": during_over_undisturbed(without),
            # What "undisturbed" was: the same window a cycle before, or (too early a push) the rate before.
            "undisturbed_reference": ("same_window_a_cycle_before"
                                      if with_feedback["rotation_rate_same_window_a_cycle_before_rad_s"] is not None
                                      else "rate_before")}
