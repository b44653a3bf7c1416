"""Figures of the fingertip simulations, as thesis Figs. 5.6–5.9.

- ``rotation_figure``: the object's rotation about x, y, z and its displacement
  from the desired centre over time (Figs. 5.6, 5.8), one or more runs overlaid;
- ``neural_sensor_figure``: per finger, the neural output y_i with the fingertip
  sensor's vertical value s_z over a time window (Figs. 5.7, 5.9).
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from pipeline.stage import figure_png  # noqa: E402

from .fingertip_model import FINGERS  # noqa: E402
from .physics_util import euler_zyx  # noqa: E402


def _png(figure: Figure) -> bytes:
    return figure_png(figure, dpi=110)


def _shade(axis, episode) -> None:
    if episode.disturbance is not None:
        axis.axvspan(episode.disturbance.start_s, episode.disturbance.end_s, color="0.85", zorder=0)


def rotation_figure(runs: dict, title: str) -> bytes:
    """``runs``: label -> Episode.  (a) rotation about x, y, z [rad]; (b) displacement from o_d [mm]."""
    figure = Figure(figsize=(7.5, 5.5))
    top, bottom = figure.subplots(2, 1, sharex=True)
    styles = ["-", "--", ":"]
    for (label, episode), style in zip(runs.items(), styles):
        angles = euler_zyx(episode.object_quaternion)
        angles[:, 2] -= angles[0, 2]
        offset = (episode.object_position - episode.desired_center) * 1000.0
        prefix = f"{label}: " if len(runs) > 1 else ""
        for k, (axis_name, colour) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"))):
            top.plot(episode.t, angles[:, k], style, color=colour, lw=1.0, label=f"{prefix}about {axis_name}")
            bottom.plot(episode.t, offset[:, k], style, color=colour, lw=1.0, label=f"{prefix}{axis_name}")
    first = next(iter(runs.values()))
    _shade(top, first)
    _shade(bottom, first)
    top.set_ylabel("rotation [rad]")
    top.set_title(f"(a) rotation of the object — {title}", fontsize=10)
    top.legend(fontsize=7, ncol=2)
    bottom.set_ylabel("displacement from o_d [mm]")
    bottom.set_xlabel("time [s]")
    bottom.set_title("(b) relative position of the object", fontsize=10)
    bottom.legend(fontsize=7, ncol=2)
    figure.tight_layout()
    return _png(figure)


def neural_sensor_figure(episode, window_s: tuple[float, float], title: str) -> bytes:
    """Per finger: neural output y (left) and fingertip sensor s_z (right) over ``window_s``."""
    start, end = window_s
    end = min(end, episode.duration_s)
    start = max(0.0, min(start, end - 1.0))
    inside = (episode.t >= start) & (episode.t <= end)
    t = episode.t[inside]
    figure = Figure(figsize=(7.5, 7.5))
    axes = figure.subplots(len(FINGERS), 1, sharex=True)
    for k, (axis, finger) in enumerate(zip(axes, FINGERS)):
        if finger in episode.neuron_fingers:
            axis.plot(t, episode.y[inside, episode.neuron_fingers.index(finger)], color="tab:purple", lw=1.0)
        axis.set_ylabel(f"{finger}\ny", fontsize=8)
        right = axis.twinx()
        right.plot(t, episode.s_z[inside, k], color="tab:orange", lw=0.8)
        right.set_ylabel("s_z [N]", fontsize=8, color="tab:orange")
        _shade(axis, episode)
        axis.set_title(f"({'abcd'[k]}) neuron and sensor outputs of the {finger}", fontsize=9)
    axes[-1].set_xlabel("time [s]")
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return _png(figure)


def phase_map_figure(rows: list[dict], period_s: float, cycle_start_finger: str | None, title: str) -> bytes:
    """disturbance.json's phase map: the rotation rate during the push over the undisturbed rate, per push
    onset in the cycle, with and without the feedback.  Crosses mark a lost object (its rate, that
    of a falling body, is drawn clipped to the axis); grey bands the onsets where Fig. 5.8 is reproduced."""
    low, high = -0.5, 1.75
    figure = Figure(figsize=(7.5, 4.6))
    axis = figure.subplots()
    step = period_s / max(len(rows), 1)
    rows = [r for r in rows if r["after_cycle_start_s"] is not None]
    for r in rows:
        if r["reproduced"]:
            axis.axvspan(r["after_cycle_start_s"] - step / 2, r["after_cycle_start_s"] + step / 2, color="0.85", zorder=0)
    for arm, colour, offset in (("with_feedback", "tab:blue", -0.02), ("without_feedback", "tab:orange", 0.02)):
        for lost, marker in ((False, "o"), (True, "x")):
            chosen = [r for r in rows if bool(r[f"{arm}_dropped"]) == lost and r[f"{arm}_rate_during_over_undisturbed"] is not None]
            axis.plot([r["after_cycle_start_s"] + offset for r in chosen],
                      [min(max(r[f"{arm}_rate_during_over_undisturbed"], low), high) for r in chosen], marker, color=colour,
                      ms=5 if not lost else 8, label=arm.replace("_", " ") + (": object lost" if lost else ": held"))
    axis.axhline(0.2, color="0.4", lw=0.8, ls=":", label="halted (below 0.2)")
    axis.set_xlim(0.0, period_s)
    axis.set_ylim(low - 0.05, high + 0.05)
    axis.set_xlabel(f"push onset after the {cycle_start_finger or 'first finger'}'s contact command [s]")
    axis.set_ylabel("rotation rate during the push /\nundisturbed rate (undisturbed_reference)")
    axis.set_title(f"Fig. 5.8 over the cycle (grey: reproduced) — {title}", fontsize=10)
    axis.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.2))  # below: the points fill the axes
    figure.tight_layout()
    return _png(figure)
