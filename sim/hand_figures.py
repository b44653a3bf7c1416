"""Figures of the Ch. 6 hand runs: Figs. 6.10–6.12 (6.15–6.16 for lifting) and Fig. 6.13.

Per run (rotate, lift, slide): (a) the neural output y1, the feedback S1 and the
commanded object velocity over a window of the steady run; (b) finger 1's joint angles
with the movable range of the dominant joint (joint 1 for rotating, joint 3 otherwise).
Per sweep: the rotation per cycle (bars) and the cycle, contact and non-contact periods
(lines) against the object size, ours beside the thesis' Fig. 6.13.
"""
from __future__ import annotations

from functools import partial
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pipeline.stage import figure_png  # noqa: E402
from sim.hand_model import THESIS_JOINT_RANGES, HandRun  # noqa: E402
from sim.size_sweep_analysis import THESIS_FIG_6_13  # noqa: E402

WINDOW_S = 30.0  # the thesis' figures show 30 s


def _png(fig) -> bytes:
    return figure_png(fig, dpi=110)


def run_figure(run: HandRun, motion: str, diameter_mm: float, window_s: float = WINDOW_S) -> bytes:
    """Fig. 6.10-style: (a) y1, S1, velocity command; (b) finger 1 joint angles and the limit."""
    end = run.t[-1]
    keep = run.t >= max(0.0, end - window_s)
    t = run.t[keep] - run.t[keep][0]
    fig = Figure(figsize=(7.5, 5.6))
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(t, run.y[keep, 0], label="neural output $y_1$")
    top.plot(t, run.feedback[keep, 0], label="feedback $S_1$")
    velocity, label = {"rotate": (run.angular_velocity_cmd[keep], r"$\omega_{oz}$ [rad/s]"),
                       "lift": (run.up * run.velocity_cmd[keep, 2], r"$v_{oz}$ [m/s]"),
                       "slide": (run.velocity_cmd[keep, 0], r"$v_{ox}$ [m/s]")}[motion]
    ax2 = top.twinx()
    ax2.plot(t, velocity, color="tab:green", label=label)
    ax2.set_ylabel(label)
    ax2.set_ylim(bottom=0)
    lines = top.get_lines() + ax2.get_lines()
    top.legend(lines, [line.get_label() for line in lines], loc="upper right", fontsize=8)
    top.set_ylabel("$y_1$, $S_1$")
    top.set_title(f"(a) neural output, feedback and object velocity ({motion}, {diameter_mm:g} mm)")
    for j, name in enumerate(("joint 1", "joint 2", "joint 3")):
        bottom.plot(t, run.joint_angles[keep, 0, j], label=f"finger 1 {name}")
    # The joint that dominates the feedback: joint 1 when rotating (Fig. 6.10(b)), joint 3 otherwise
    # (lifting, Sec. 6.3.3; finger 1 slides radially).
    dominant = 0 if motion == "rotate" else 2
    low, high = THESIS_JOINT_RANGES[dominant]
    for limit, style in ((high, "--"), (low, ":")):
        bottom.axhline(limit, color="k", linestyle=style, linewidth=0.8,
                       label=f"joint {dominant + 1} limit ({limit:.3f} rad)")
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("joint angle [rad]")
    bottom.set_title("(b) joint angles")
    bottom.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _png(fig)


def size_figure(table: pd.DataFrame) -> bytes:
    """Fig. 6.13: rotation per cycle (bars) and periods (lines) per object size, thesis beside ours."""
    rotate = table[table["motion"] == "rotate"].sort_values("diameter_mm")
    sizes = rotate["diameter_mm"].to_numpy()
    x = np.arange(len(sizes))
    thesis = {k: np.array([v.get(int(d), np.nan) for d in sizes]) for k, v in THESIS_FIG_6_13.items()}
    fig = Figure(figsize=(7.5, 5.4))
    ax = fig.subplots()
    width = 0.35
    ax.bar(x - width / 2, thesis["rotation_rad_per_cycle"], width, color="0.75", label="rotation, thesis")
    ax.bar(x + width / 2, rotate["rotation_rad_per_cycle"], width, color="tab:blue", label="rotation, simulation")
    ax.set_ylabel("rotation per cycle [rad]")
    ax.set_xticks(x, [f"{d:g} mm" for d in sizes])
    periods = ax.twinx()
    styles = {"cycle_period_s": "o", "contact_period_s": "s", "noncontact_period_s": "^"}
    for key, marker in styles.items():
        name = key.replace("_period_s", "").replace("noncontact", "non-contact")
        periods.plot(x, thesis[key], marker=marker, color="0.4", linestyle="--", label=f"{name}, thesis")
        periods.plot(x, rotate[key], marker=marker, color="tab:red", label=f"{name}, simulation")
    periods.set_ylabel("time period [s]")
    periods.set_ylim(0, None)
    handles = ax.get_legend_handles_labels()
    more = periods.get_legend_handles_labels()
    ax.legend(handles[0] + more[0], handles[1] + more[1], fontsize=7, loc="upper center",
              bbox_to_anchor=(0.5, -0.08), ncol=4, frameon=False)
    ax.set_title("Rotation angle and time period per object size (cf. Fig. 6.13)")
    fig.tight_layout()
    return _png(fig)


def figures(runs: dict, table: pd.DataFrame) -> dict[str, Callable[[], bytes]]:
    """One run figure per case plus the size figure, by file name, each still to draw
    (``pipeline.stage.draw_figures``; a stage draws them in its workers)."""
    drawn = {f"{motion}_{diameter:g}mm.png": partial(run_figure, run, motion, diameter)
             for (motion, diameter), run in sorted(runs.items())}
    if (table["motion"] == "rotate").sum() >= 1:
        drawn["size_rotation_period.png"] = partial(size_figure, table)
    return drawn
