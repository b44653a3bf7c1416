"""Figures of the contact stage (thesis Fig. 4.3-4.6), PNG via atomic writes.

- ``raster_<subject>_<condition>_run-<NN>.png``: FSR output and touch raster over time (Fig. 4.3/4.4);
- ``typical_patterns.png``: the typical pattern of every subject and condition (Fig. 4.5);
- ``switching_<subject>_<condition>.png``: contact sets over the cycle, 2- vs 3-finger grasps (Fig. 4.6);
- ``cycle_durations.png``: cycle-duration histogram with the accepted band.
"""
from __future__ import annotations

from functools import partial

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from .pattern import ContactPattern  # noqa: E402
from .stage import figure_png  # noqa: E402

_COLOURS = matplotlib.colormaps["tab10"]


def _png(figure, hspace: float = 0.35, bottom: float = 0.12) -> bytes:
    # Fixed margins: tight_layout costs more than drawing these small figures.
    figure.subplots_adjust(left=0.12, right=0.97, bottom=bottom, top=0.92, hspace=hspace)
    return figure_png(figure, dpi=100)


def raster_figure(run) -> bytes:
    """FSR output (a) and contact condition (b) over the run's first kept cycles (a contact_analysis.Raster)."""
    n = run.output.shape[0]
    time = run.start_s + np.arange(n) / run.rate_hz
    touch = run.touch
    figure = Figure(figsize=(8, 5))
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    for k, channel in enumerate(run.channels):
        top.plot(time, run.output[:, k], color=_COLOURS(k), lw=1, label=f"{channel} [{run.units[k]}]")
        edges = np.flatnonzero(np.diff(np.concatenate([[0], touch[:, k].astype(int), [0]])))
        for on, off in zip(edges[::2], edges[1::2]):
            bottom.broken_barh([(time[0] + (on - 0.5) / run.rate_hz, (off - on) / run.rate_hz)], (k - 0.4, 0.8),
                               color=_COLOURS(k))
    top.set_ylabel("FSR output")
    top.legend(fontsize=7, loc="upper right", ncol=len(run.channels))
    top.set_title(f"sub-{run.subject} {run.condition} run {run.run}: (a) FSR output, (b) contact condition", fontsize=9)
    bottom.set_yticks(range(len(run.channels)), run.channels)
    bottom.set_ylim(len(run.channels) - 0.5, -0.5)
    bottom.set_xlabel("time [s]")
    return _png(figure)


def _pattern_axes(axes, pattern: ContactPattern, title: str) -> None:
    period = pattern.period_s
    for k, finger in enumerate(pattern.fingers):
        spans = [(on * period, (off - on) * period) for on, off in pattern.intervals.get(finger, ())]
        axes.broken_barh(spans, (k - 0.35, 0.7), color=_COLOURS(k))
    axes.set_yticks(range(len(pattern.fingers)), pattern.fingers)
    axes.set_ylim(len(pattern.fingers) - 0.5, -0.5)
    axes.set_xlim(0, period)
    axes.set_title(f"{title} (n = {pattern.n_cycles})", fontsize=9)
    axes.grid(axis="x", alpha=0.3)


def typical_patterns_figure(patterns: dict[tuple[str, str], ContactPattern]) -> bytes:
    keys = sorted(patterns)
    figure = Figure(figsize=(6, 1.6 * len(keys) + 0.6))
    axes = figure.subplots(len(keys), 1, squeeze=False)
    for ax, key in zip(axes[:, 0], keys):
        _pattern_axes(ax, patterns[key], f"sub-{key[0]} {key[1]}")
    axes[-1, 0].set_xlabel("time in the cycle [s]")
    return _png(figure, hspace=0.7)


def switching_figure(pattern: ContactPattern, switching: dict, title: str) -> bytes:
    """The contact pattern with each stretch of one contact set shaded by how many fingers grasp."""
    figure = Figure(figsize=(8, 3.8))
    ax, band = figure.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    _pattern_axes(ax, pattern, title)
    period = pattern.period_s
    shades = {0: "#ffffff", 1: "#f4cccc", 2: "#cfe2f3", 3: "#6fa8dc", 4: "#0b5394"}
    for segment in switching["sequence"]:
        start, width = segment["onset_phase"] * period, (segment["offset_phase"] - segment["onset_phase"]) * period
        count = len(segment["fingers"])
        band.broken_barh([(start, width)], (0, 1), color=shades.get(count, "#000000"), edgecolor="k", lw=0.3)
        if width > 0.04 * period:
            band.text(start + width / 2, 0.5, str(count), ha="center", va="center", fontsize=8,
                      color="w" if count >= 3 else "k")
    time_in = switching["time_in_grasp"]
    band.set_yticks([])
    band.set_xlabel("time in the cycle [s]   (number = fingers in contact)")
    band.set_title(f"2-finger grasp {time_in.get('2', {}).get('fraction', 0):.0%} of the cycle, "
                   f"3-finger {time_in.get('3', {}).get('fraction', 0):.0%}", fontsize=9)
    return _png(figure)


def _duration_bins(durations: np.ndarray, kept_range: tuple[float, float]) -> np.ndarray:
    """Bins one sampling step wide when durations sit on a sample grid (they do: onsets are samples)."""
    low, high = min(durations.min(), kept_range[0]), max(durations.max(), kept_range[1])
    steps = np.diff(np.unique(np.round(durations, 6)))
    step = float(steps.min()) if steps.size else 0.0
    if step <= 0 or (high - low) / step > 200:
        return np.linspace(low - 0.02, high + 0.02, 41)
    return np.arange(low - 1.5 * step, high + 2 * step, step)


def durations_figure(durations: np.ndarray, kept: np.ndarray, kept_range: tuple[float, float]) -> bytes:
    figure = Figure(figsize=(6, 3.2))
    ax = figure.subplots()
    durations = np.asarray(durations, dtype=float)
    if durations.size:
        ax.hist(durations, bins=_duration_bins(durations, kept_range), color="#888888")
    ax.axvspan(*kept_range, color="#6aa84f", alpha=0.3, label=f"accepted {kept_range[0]:g}-{kept_range[1]:g} s")
    ax.set_title(f"{durations.size} cycles, {int(np.sum(kept))} kept", fontsize=9)
    ax.set_xlabel("cycle duration [s]")
    ax.set_ylabel("cycles")
    ax.legend(fontsize=8)
    return _png(figure, bottom=0.16)


def stage_figures(rasters, groups: dict, cycles, kept_range: tuple[float, float]) -> dict:
    """Every figure of the contact stage by file name, each a no-argument callable
    (``stage.draw_figures`` draws them): a raster per run, the typical patterns, a switching
    figure per subject and condition with a pattern, the cycle durations."""
    figures = {f"raster_{r.subject}_{r.condition}_run-{r.run:02d}.png": partial(raster_figure, r) for r in rasters}
    patterns = {key: g.pattern for key, g in groups.items() if g.pattern is not None}
    if patterns:
        figures["typical_patterns.png"] = partial(typical_patterns_figure, patterns)
    for (subject, condition), group in sorted(groups.items()):
        if group.pattern is not None:
            figures[f"switching_{subject}_{condition}.png"] = partial(
                switching_figure, group.pattern, group.summary["switching"], f"sub-{subject} {condition}")
    durations = cycles["duration_s"].to_numpy(dtype=float) if len(cycles) else np.zeros(0)
    kept = cycles["kept"].to_numpy(dtype=bool) if len(cycles) else np.zeros(0, bool)
    figures["cycle_durations.png"] = partial(durations_figure, durations, kept, kept_range)
    return figures
