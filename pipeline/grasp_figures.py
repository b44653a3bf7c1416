"""Figures of the grasp stage, after the thesis' Fig. 3.12/3.16, 3.17/3.19 and Table 3.2.

Pure functions from tables to PNG bytes (matplotlib, Agg, no pyplot state), so
the stage writes them atomically and reruns give the same bytes.

Figures with a panel or column per subject hold at most ``SUBJECTS_PER_FIGURE``
subjects: a larger study gets several pages, each named after its subjects
(``timelocked_rhythm_sub-A_B_C.png``) so that the report files every page
under the subjects it shows.  The cost and the memory of one figure are then
bounded whatever the size of the study.  Layouts are fixed margins in inches
(matplotlib's constrained layout costs more than the drawing itself), at a
fixed DPI.  The pages of one layout reuse one figure and its axes (``_page_axes``;
building axes costs about as much as drawing them), and a time-locked page is drawn
over an image of its layout's fixed part (``_TimelockedLayout``).
"""
from __future__ import annotations

import threading
from functools import partial

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from .stage import draw_figures  # noqa: E402

DPI = 100
SUBJECTS_PER_FIGURE = 6
# A page's file name lists its subjects; labels so long that the name would pass this are cut to first and last.
_MAX_NAME_CHARS = 160


def _png(figure: Figure) -> bytes:
    """The figure drawn on its Agg canvas at ``DPI``, as PNG (``_rgb_png``)."""
    canvas = figure.canvas if isinstance(figure.canvas, FigureCanvasAgg) else FigureCanvasAgg(figure)
    figure.set_dpi(DPI)
    canvas.draw()
    return _rgb_png(canvas)


def _rgb_png(canvas: FigureCanvasAgg) -> bytes:
    """PNG of what the canvas holds, without matplotlib's "Software" stamp (reruns give the same bytes):
    RGB, the figures being opaque, at zlib level 3 (level 6 takes twice the time for 5 % fewer bytes)."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3]).save(buffer, format="png", compress_level=3)
    return buffer.getvalue()


def _margins(figure: Figure, left: float, right: float, bottom: float, top: float, wspace: float = 0.2,
             hspace: float = 0.2) -> None:
    """Fixed margins in inches (the layout does not depend on what is drawn, and costs nothing)."""
    width, height = figure.get_size_inches()
    figure.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height,
                           wspace=wspace, hspace=hspace)


# One figure per layout, reused page after page in this process (under the lock: ``fingergait run``
# runs stages in threads).  Bounded: a layout is a figure kind, a page's subject count and its rows.
_PAGE_FIGURES: dict[tuple, tuple[Figure, np.ndarray]] = {}
_PAGE_LOCK = threading.RLock()


def _page_axes(kind: str, size: tuple[float, float], rows: int, columns: int, **margins) -> tuple[Figure, np.ndarray]:
    """The layout's figure and its rows x columns axes, emptied of the last page's artists.

    What a page sets (limits, locators, labels, titles) it sets on every page; what it draws is
    removed here and the data limits reset, so a page is drawn as on a new figure."""
    key = (kind, size, rows, columns, tuple(sorted(margins.items())))
    if key not in _PAGE_FIGURES:
        figure = Figure(figsize=size)
        _margins(figure, **margins)
        _PAGE_FIGURES[key] = figure, figure.subplots(rows, columns, squeeze=False)
    figure, axes = _PAGE_FIGURES[key]
    for ax in axes.flat:
        for artists in (ax.lines, ax.patches, ax.collections, ax.texts, ax.tables, ax.images, ax.artists):
            for artist in list(artists):
                artist.remove()
        if ax.legend_ is not None:
            ax.legend_.remove()
        ax.containers.clear()
        ax.relim()
    return figure, axes


def _few_ticks(ax, x: bool = True) -> None:
    """At most four ticks a side: a tick is a handful of artists, the larger part of a small panel's cost."""
    if x:
        ax.xaxis.set_major_locator(MaxNLocator(3))
    ax.yaxis.set_major_locator(MaxNLocator(3))


def subject_pages(subjects, per_page: int = SUBJECTS_PER_FIGURE) -> list[list[str]]:
    """Sorted subjects cut into pages of at most ``per_page``."""
    subjects = sorted(subjects)
    return [subjects[i:i + per_page] for i in range(0, len(subjects), per_page)] or [[]]


def page_name(stem: str, page: list[str], pages: int) -> str:
    """``stem.png`` for a study that fits one figure, else ``stem_sub-A_B_C.png`` (the report reads the labels)."""
    if pages == 1:
        return f"{stem}.png"
    labels = "_".join(page)
    if len(labels) > _MAX_NAME_CHARS:
        labels = f"{page[0]}_{page[-1]}"
    return f"{stem}_sub-{labels}.png"


def _mass_colours(masses) -> dict:
    colours = matplotlib.colormaps["viridis"](np.linspace(0.1, 0.85, max(len(masses), 1)))
    return {m: colours[i] for i, m in enumerate(sorted(masses))}


def timelocked(locked: dict, grid: np.ndarray, condition: str, muscle: str, window_s: float,
               subjects: list[str] | None = None) -> bytes:
    """Grip force (top) and the muscle's processed EMG (bottom) around contact, mean per mass, per subject.

    ``subjects``: the page's subjects (default: all); mass colours are the condition's, the same on every page.
    """
    with _PAGE_LOCK:
        return _timelocked(locked, grid, condition, muscle, window_s, subjects)


class _TimelockedLayout:
    """A time-locked page layout whose fixed part (frames, x axes, the shaded window) is drawn once.

    Each page then restores that image and draws over it only what changes from page to page:
    the traces, the y axes, the titles and the legend (``Axes.draw_artist``): a third less time
    than drawing the page whole."""

    def __init__(self, columns: int, grid: np.ndarray, window_s: float):
        self.figure = Figure(figsize=(2.6 * columns + 1, 5.2), dpi=DPI)
        FigureCanvasAgg(self.figure)
        _margins(self.figure, left=0.75, right=0.15, bottom=0.5, top=0.7, wspace=0.3, hspace=0.15)
        self.axes = self.figure.subplots(2, columns, squeeze=False)
        self.traces: dict = {ax: [] for ax in self.axes.flat}
        # Straight lines gain nothing from antialiasing; the traces keep it.
        plain = {"antialiased": False}
        for top, bottom in self.axes.T:
            for ax in (top, bottom):
                ax.set_xlim(grid[0], grid[-1])
                _few_ticks(ax)
                ax.axvline(0, color="k", lw=0.6, **plain)
                ax.axvspan(-window_s, 0, color="0.85", zorder=0, **plain)
                ax.yaxis.set_visible(False)
                # a fixed place (the left margin less the label's height), not one measured on each page
                ax.yaxis.set_label_coords(-0.52 / (ax.get_position().width * self.figure.get_figwidth()), 0.5)
                ax.title.set_visible(False)
            top.tick_params(labelbottom=False)
            bottom.set_xlabel("time from contact (s)")
        self.title = self.figure.suptitle("")
        self.figure.canvas.draw()
        self.background = self.figure.canvas.copy_from_bbox(self.figure.bbox)
        for ax in self.axes.flat:
            ax.yaxis.set_visible(True)
            ax.title.set_visible(True)

    def trace(self, ax, index: int):
        """The axes' ``index``-th trace line (made when first needed)."""
        while len(self.traces[ax]) <= index:
            self.traces[ax].append(ax.plot([], [], lw=1.2)[0])
        return self.traces[ax][index]

    def page(self, columns: list[list[tuple[str, tuple, np.ndarray, np.ndarray]]], grid: np.ndarray,
             titles: list[str], ylabels: tuple[str, str], title: str) -> bytes:
        """PNG of one page: per column, its traces (label, colour, grip, emg)."""
        canvas = self.figure.canvas
        canvas.restore_region(self.background)
        for column, (traces, subject_title) in enumerate(zip(columns, titles)):
            top, bottom = self.axes[:, column]
            for ax, row in ((top, 2), (bottom, 3)):
                lines = [self.trace(ax, i) for i in range(len(traces))]
                for line, trace in zip(lines, traces):
                    line.set_data(grid, trace[row])
                    line.set_color(trace[1])
                    line.set_label(trace[0])
                for line in self.traces[ax][len(traces):]:  # a previous page's, past this one's traces
                    line.set_data([], [])
                ax.relim()
                ax.autoscale_view(scalex=False)
                ax.set_ylabel(ylabels[ax is bottom] if column == 0 else "")
                for line in lines:
                    ax.draw_artist(line)
                for spine in ax.spines.values():
                    ax.draw_artist(spine)
                ax.draw_artist(ax.yaxis)
            top.set_title(subject_title, y=1.0)  # a fixed place: no search for overlapping tick labels
            top.draw_artist(top.title)
            if column == 0:
                top.draw_artist(top.legend(handles=self.traces[top][:len(traces)], fontsize=7, frameon=False))
                top.legend_.remove()
        self.title.set_text(title)
        self.figure.draw_artist(self.title)
        return _rgb_png(canvas)


_TIMELOCKED_LAYOUTS: dict[tuple, _TimelockedLayout] = {}


def _timelocked(locked: dict, grid: np.ndarray, condition: str, muscle: str, window_s: float,
                subjects: list[str] | None) -> bytes:
    keys = sorted(k for k in locked if k[1] == condition)
    colours = _mass_colours({k[2] for k in keys})
    subjects = sorted({k[0] for k in keys}) if subjects is None else subjects
    layout_key = (len(subjects), float(grid[0]), float(grid[-1]), float(window_s))
    if layout_key not in _TIMELOCKED_LAYOUTS:
        _TIMELOCKED_LAYOUTS[layout_key] = _TimelockedLayout(len(subjects), grid, window_s)
    columns = [[(f"{key[2]:g} g", colours[key[2]], *locked[key].means()) for key in keys if key[0] == subject]
               for subject in subjects]
    unit = next((locked[k].emg_unit for k in keys if locked[k].emg_unit), "")
    return _TIMELOCKED_LAYOUTS[layout_key].page(
        columns, grid, [f"sub-{s}" for s in subjects], ("grip force (N)", f"{muscle} processed EMG ({unit})"),
        f"Grip force and {muscle} EMG time-locked to contact ({condition}); shaded: pre-contact window")


def precontact_bars(precontact: pd.DataFrame, condition: str, subjects: list[str] | None = None) -> bytes:
    """Mean +/- SD of the pre-contact EMG per mass, per subject, one panel per muscle (Fig. 3.17/3.19).

    ``subjects``: the page's subjects (default: all); muscles and mass colours are the condition's.
    """
    with _PAGE_LOCK:
        return _precontact_bars(precontact, condition, subjects)


def _precontact_bars(precontact: pd.DataFrame, condition: str, subjects: list[str] | None) -> bytes:
    data = precontact[(precontact["condition"] == condition) & ~precontact["excluded"]]
    muscles = sorted(data["muscle"].unique())
    masses = sorted(data["object_mass_g"].unique())
    colours = _mass_colours(masses)
    subjects = sorted(data["subject"].unique()) if subjects is None else subjects
    data = data[data["subject"].isin(subjects)]
    figure, axes = _page_axes("precontact", (max(5.0, 1.1 * len(subjects) + 2), 2.8 * max(len(muscles), 1) + 0.4),
                              max(len(muscles), 1), 1, left=0.9, right=0.2, bottom=0.35, top=0.45, hspace=0.25)
    axes = axes[:, 0]
    width = 0.8 / max(len(masses), 1)
    for ax, muscle in zip(axes, muscles):
        rows = data[data["muscle"] == muscle]
        stats = rows.groupby(["subject", "object_mass_g"])["precontact_mean"].agg(["mean", "std"])
        # All bars of a panel as one collection and one set of error-bar lines: far fewer artists than a
        # patch per bar (the same pixels as Axes.bar draws).
        cells = pd.MultiIndex.from_product([subjects, masses])
        means, sds = (stats[column].reindex(cells).to_numpy() for column in ("mean", "std"))
        offsets = (np.arange(len(masses)) - (len(masses) - 1) / 2) * width
        x = (np.arange(len(subjects))[:, None] + offsets).ravel()
        shown = np.isfinite(means)
        x, means, sds = x[shown], means[shown], sds[shown]
        base = np.zeros_like(x)
        corners = [(x - width / 2, base), (x - width / 2, means), (x + width / 2, means), (x + width / 2, base)]
        bars = PolyCollection(np.stack([np.column_stack(c) for c in corners], axis=1), edgecolors="none",
                              facecolors=np.array([colours[m] for m in masses] * len(subjects))[shown])
        bars.sticky_edges.y.append(0)  # as a bar's: the axis starts at the bars' base
        ax.add_collection(bars)
        ax.errorbar(x, means, yerr=sds, fmt="none", ecolor="k", capsize=2)
        ax.legend(handles=[Patch(color=colours[m], label=f"{m:g} g") for m in masses], fontsize=7, frameon=False,
                  ncol=len(masses))
        ax.set_xticks(np.arange(len(subjects)), [f"sub-{s}" for s in subjects])
        _few_ticks(ax, x=False)
        unit = rows["emg_unit"].iloc[0] if len(rows) else ""
        ax.set_ylabel(f"{muscle} pre-contact mean ({unit})")
    figure.suptitle(f"Mean of the pre-contact EMG per mass ({condition}); error bars: SD")
    return _png(figure)


def significance_table(grid: pd.DataFrame, condition: str, muscle: str, adjust: str = "bonferroni",
                       subjects: list[str] | None = None) -> bytes:
    """The Table 3.2 grid: pairs of masses x subjects (default: all; else the page's), ** / * / NS."""
    data = grid[(grid["condition"] == condition) & (grid["muscle"] == muscle)]
    pairs = list(dict.fromkeys(data["pair"]))
    if subjects is not None:
        data = data[data["subject"].isin(subjects)]
    table = data.pivot(index="pair", columns="subject", values="significance").reindex(index=pairs)
    with _PAGE_LOCK:
        # the row labels sit left of the axes
        figure, axes = _page_axes("significance", (1.0 * len(table.columns) + 1.6, 0.45 * len(table) + 1.0), 1, 1,
                                  left=1.0, right=0.1, bottom=0.05, top=0.55)
        ax = axes[0, 0]
        ax.axis("off")
        if len(table):
            cells = table.fillna("").to_numpy()
            shown = ax.table(cellText=cells, rowLabels=list(table.index),
                             colLabels=[f"Sub. {s}" for s in table.columns], loc="center", cellLoc="center")
            shown.scale(1, 1.4)
        ax.set_title(f"Pooled-MSe pairwise t tests ({adjust.capitalize()}), {muscle} pre-contact EMG ({condition})\n"
                     "**: p < 0.01, *: p < 0.05, NS: p >= 0.05 (adjusted)", fontsize=9, y=1.0)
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
                grasps: pd.DataFrame | None = None, map_function=map) -> dict[str, bytes]:
    """Every figure by file name (per-subject figures in pages, see ``page_name``);
    nothing when there is nothing to draw.  ``map_function`` may be a stage context's
    ``map``, to draw the figures in parallel."""
    figures = {}
    if grasps is not None and (~grasps["excluded"]).any() and grasps["hold_load_n"].notna().any():
        figures["forces.png"] = partial(forces, grasps)
    conditions = sorted(precontact["condition"].unique()) if len(precontact) else []
    for condition in conditions:
        drawn = []
        if any(k[1] == condition for k in locked):
            drawn.append((f"timelocked_{condition}", {k[0] for k in locked if k[1] == condition},
                          partial(timelocked, locked, timelock_grid, condition, muscle, window_s)))
        kept = precontact[(precontact["condition"] == condition) & ~precontact["excluded"]]
        if len(kept):
            drawn.append((f"precontact_{condition}", set(kept["subject"]), partial(precontact_bars, precontact, condition)))
        table = grid[(grid["condition"] == condition) & (grid["muscle"] == muscle)]
        if len(table):
            drawn.append((f"significance_{condition}", set(table["subject"]),
                          partial(significance_table, grid, condition, muscle, adjust)))
        for stem, subjects, draw in drawn:
            pages = subject_pages(subjects)
            for page in pages:
                figures[page_name(stem, page, len(pages))] = partial(draw, subjects=page)
    return draw_figures(figures, map_function)
