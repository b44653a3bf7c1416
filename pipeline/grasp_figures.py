"""Figures of the grasp stage, after the thesis' Fig. 3.12/3.16, 3.17/3.19 and Table 3.2.

Pure functions from tables to PNG bytes (matplotlib, Agg, no pyplot state), so
the stage writes them atomically and reruns give the same bytes.
"""
from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

DPI = 100


def _png(figure: Figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def _mass_colours(masses) -> dict:
    colours = matplotlib.colormaps["viridis"](np.linspace(0.1, 0.85, max(len(masses), 1)))
    return {m: colours[i] for i, m in enumerate(sorted(masses))}


def timelocked(locked: dict, grid: np.ndarray, condition: str, muscle: str, window_s: float) -> bytes:
    """Grip force (top) and the muscle's processed EMG (bottom) around contact, mean per mass, per subject."""
    keys = sorted(k for k in locked if k[1] == condition)
    subjects = sorted({k[0] for k in keys})
    colours = _mass_colours({k[2] for k in keys})
    figure = Figure(figsize=(2.6 * len(subjects) + 1, 5.2), layout="constrained")
    axes = figure.subplots(2, len(subjects), sharex=True, squeeze=False)
    for column, subject in enumerate(subjects):
        top, bottom = axes[0, column], axes[1, column]
        for key in [k for k in keys if k[0] == subject]:
            grip, emg = locked[key].means()
            top.plot(grid, grip, color=colours[key[2]], lw=1.2, label=f"{key[2]:g} g")
            bottom.plot(grid, emg, color=colours[key[2]], lw=1.2)
        for ax in (top, bottom):
            ax.axvline(0, color="k", lw=0.6)
            ax.axvspan(-window_s, 0, color="0.85", zorder=0)
        top.set_title(f"sub-{subject}")
        bottom.set_xlabel("time from contact (s)")
        if column == 0:
            top.set_ylabel("grip force (N)")
            unit = next((locked[k].emg_unit for k in keys if locked[k].emg_unit), "")
            bottom.set_ylabel(f"{muscle} processed EMG ({unit})")
            top.legend(fontsize=7, frameon=False)
    figure.suptitle(f"Grip force and {muscle} EMG time-locked to contact ({condition}); shaded: pre-contact window")
    return _png(figure)


def precontact_bars(precontact: pd.DataFrame, condition: str) -> bytes:
    """Mean +/- SD of the pre-contact EMG per mass, per subject, one panel per muscle (Fig. 3.17/3.19)."""
    data = precontact[(precontact["condition"] == condition) & ~precontact["excluded"]]
    muscles = sorted(data["muscle"].unique())
    subjects = sorted(data["subject"].unique())
    masses = sorted(data["object_mass_g"].unique())
    colours = _mass_colours(masses)
    figure = Figure(figsize=(max(5.0, 1.1 * len(subjects) + 2), 2.8 * max(len(muscles), 1)), layout="constrained")
    axes = figure.subplots(max(len(muscles), 1), 1, squeeze=False)[:, 0]
    width = 0.8 / max(len(masses), 1)
    for ax, muscle in zip(axes, muscles):
        rows = data[data["muscle"] == muscle]
        stats = rows.groupby(["subject", "object_mass_g"])["precontact_mean"].agg(["mean", "std"])
        for i, mass in enumerate(masses):
            means = [stats["mean"].get((s, mass), np.nan) for s in subjects]
            sds = [stats["std"].get((s, mass), np.nan) for s in subjects]
            ax.bar(np.arange(len(subjects)) + (i - (len(masses) - 1) / 2) * width, means, width, yerr=sds,
                   color=colours[mass], capsize=2, label=f"{mass:g} g")
        ax.set_xticks(np.arange(len(subjects)), [f"sub-{s}" for s in subjects])
        unit = rows["emg_unit"].iloc[0] if len(rows) else ""
        ax.set_ylabel(f"{muscle} pre-contact mean ({unit})")
        ax.legend(fontsize=7, frameon=False, ncol=len(masses))
    figure.suptitle(f"Mean of the pre-contact EMG per mass ({condition}); error bars: SD")
    return _png(figure)


def significance_table(grid: pd.DataFrame, condition: str, muscle: str, adjust: str = "bonferroni") -> bytes:
    """The Table 3.2 grid: pairs of masses x subjects, ** / * / NS."""
    data = grid[(grid["condition"] == condition) & (grid["muscle"] == muscle)]
    table = data.pivot(index="pair", columns="subject", values="significance")
    pairs = list(dict.fromkeys(data["pair"]))
    table = table.reindex(index=pairs)
    figure = Figure(figsize=(1.0 * len(table.columns) + 1.6, 0.45 * len(table) + 1.0), layout="constrained")
    ax = figure.subplots()
    ax.axis("off")
    if len(table):
        cells = table.fillna("").to_numpy()
        shown = ax.table(cellText=cells, rowLabels=list(table.index), colLabels=[f"Sub. {s}" for s in table.columns],
                         loc="center", cellLoc="center")
        shown.scale(1, 1.4)
    ax.set_title(f"Pooled-MSe pairwise t tests ({adjust.capitalize()}), {muscle} pre-contact EMG ({condition})\n"
                 "**: p < 0.01, *: p < 0.05, NS: p >= 0.05 (adjusted)", fontsize=9)
    return _png(figure)


JOHANSSON_MARGIN = 1.4  # grip about 1.4-fold the slip minimum (Johansson & Westling 1984; thesis Ch. 3.3.1)


def forces(grasps: pd.DataFrame, gravity_m_s2: float = 9.81) -> bytes:
    """Hold load force per mass against m g / 2 (Eq. 3.1), and the grip/load ratio or safety margin per mass."""
    data = grasps[~grasps["excluded"]]
    masses = sorted(data["object_mass_g"].unique())
    figure = Figure(figsize=(9, 3.4), layout="constrained")
    load_ax, ratio_ax = figure.subplots(1, 2)
    by_mass = [data.loc[data["object_mass_g"] == m] for m in masses]
    load_ax.boxplot([d["hold_load_n"].dropna() for d in by_mass], positions=range(len(masses)), widths=0.5)
    load_ax.plot(range(len(masses)), [m / 1000 * gravity_m_s2 / 2 for m in masses], "r_", ms=30, mew=2,
                 label="m g / 2 (Eq. 3.1)")
    load_ax.set_xticks(range(len(masses)), [f"{m:g} g" for m in masses])
    load_ax.set_ylabel("hold load force (N)")
    load_ax.legend(fontsize=7, frameon=False, loc="lower right")
    margin = data["safety_margin"].notna().any()
    column = "safety_margin" if margin else "grip_load_ratio"
    for condition, marker in zip(sorted(data["condition"].unique()), "os^vD"):
        rows = data[data["condition"] == condition]
        medians = [rows.loc[rows["object_mass_g"] == m, column].median() for m in masses]
        ratio_ax.plot(range(len(masses)), medians, marker=marker, label=condition)
    if margin:
        ratio_ax.axhline(1.0, color="r", lw=0.8, label="slip limit")
        ratio_ax.axhline(JOHANSSON_MARGIN, color="0.4", ls="--", lw=0.8, label="Johansson 1.4x")
    ratio_ax.set_xticks(range(len(masses)), [f"{m:g} g" for m in masses])
    ratio_ax.set_ylabel("safety margin mu f_g / f_l (median)" if margin else "hold grip / load (median)")
    ratio_ax.legend(fontsize=7, frameon=False)
    figure.suptitle("Hold-phase forces per grasp")
    return _png(figure)


def all_figures(precontact: pd.DataFrame, grid: pd.DataFrame, locked: dict, timelock_grid: np.ndarray,
                muscle: str, window_s: float, adjust: str = "bonferroni",
                grasps: pd.DataFrame | None = None) -> dict[str, bytes]:
    """Every figure by file name; nothing when there is nothing to draw."""
    figures = {}
    if grasps is not None and (~grasps["excluded"]).any() and grasps["hold_load_n"].notna().any():
        figures["forces.png"] = forces(grasps)
    conditions = sorted(precontact["condition"].unique()) if len(precontact) else []
    for condition in conditions:
        if any(k[1] == condition for k in locked):
            figures[f"timelocked_{condition}.png"] = timelocked(locked, timelock_grid, condition, muscle, window_s)
        if (~precontact.loc[precontact["condition"] == condition, "excluded"]).any():
            figures[f"precontact_{condition}.png"] = precontact_bars(precontact, condition)
        if ((grid["condition"] == condition) & (grid["muscle"] == muscle)).any():
            figures[f"significance_{condition}.png"] = significance_table(grid, condition, muscle, adjust)
    return figures
