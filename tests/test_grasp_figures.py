"""Grasp figures stay bounded: at most SUBJECTS_PER_FIGURE subjects per figure, pages named after
their subjects so that the report (pipeline.report.figure_subjects, an independent reader of the
names) files each page under exactly the subjects drawn on it.

References: the PNG header's own width and height (the IHDR chunk), and the report's parser.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import grasp_figures
from pipeline.grasp_trials import TimeLocked
from pipeline.report import figure_subjects

MASSES = (300.0, 600.0, 900.0)


def png_size(png: bytes) -> tuple[int, int]:
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png[12:16] == b"IHDR"
    return struct.unpack(">II", png[16:24])


def study_tables(subjects: list[str], condition: str = "rhythm"):
    """The four inputs of all_figures for ``subjects``, two muscles, three masses, four trials each."""
    rng = np.random.default_rng(len(subjects))
    grid = np.round(np.arange(-1.0, 1.5 + 1e-9, 0.01), 6)
    locked, rows, cells = {}, [], []
    for s in subjects:
        for mass in MASSES:
            entry = locked[(s, condition, mass)] = TimeLocked(*(np.zeros(grid.size) for _ in range(4)), "mV")
            for _ in range(4):
                entry.add(mass / 100 * (grid > 0) + rng.normal(0, 0.1, grid.size), rng.gamma(2, 0.01, grid.size))
            for trial, muscle in [(t, m) for t in range(4) for m in ("AbPB", "AdP")]:
                rows.append({"subject": s, "condition": condition, "object_mass_g": mass, "trial": trial + 1,
                             "muscle": muscle, "precontact_mean": rng.gamma(2, 0.01), "excluded": False,
                             "emg_unit": "mV"})
        for pair, mark in (("300-600", "NS"), ("300-900", "**"), ("600-900", "*")):
            cells.append({"subject": s, "condition": condition, "muscle": "AbPB", "pair": pair, "significance": mark})
    grasps = pd.DataFrame({"object_mass_g": list(MASSES) * 2, "condition": condition, "excluded": False,
                           "hold_load_n": [m / 1000 * 9.81 / 2 for m in MASSES] * 2,
                           "grip_load_ratio": 2.0, "safety_margin": np.nan})
    return pd.DataFrame(rows), pd.DataFrame(cells), locked, grid, grasps


def figures_of(subjects):
    precontact, cells, locked, grid, grasps = study_tables(subjects)
    return grasp_figures.all_figures(precontact, cells, locked, grid, "AbPB", 0.4, grasps=grasps)


def test_pages_hold_at_most_the_limit_and_are_named_deterministically():
    labels = [f"S{i:02d}" for i in range(13)]
    pages = grasp_figures.subject_pages(reversed(labels), per_page=6)
    assert pages == [labels[:6], labels[6:12], labels[12:]]
    assert grasp_figures.page_name("timelocked_rhythm", labels[:6], 1) == "timelocked_rhythm.png"
    assert grasp_figures.page_name("timelocked_rhythm", labels[12:], 3) == "timelocked_rhythm_sub-S12.png"
    long = ["X" * 60, "Y" * 60, "Z" * 60]
    assert grasp_figures.page_name("precontact_free", long, 2) == f"precontact_free_sub-{'X' * 60}_{'Z' * 60}.png"


def test_a_small_study_keeps_one_figure_per_kind_under_the_plain_names():
    names = sorted(figures_of(["A", "B", "C"]))
    assert names == ["forces.png", "precontact_rhythm.png", "significance_rhythm.png", "timelocked_rhythm.png"]


def test_a_large_study_is_paged_with_bounded_figures_the_report_files_under_their_subjects():
    per_page = grasp_figures.SUBJECTS_PER_FIGURE
    subjects = [f"P{i}" for i in range(2 * per_page + 1)]
    figures = figures_of(subjects)
    one_page = figures_of(subjects[:per_page])
    for kind in ("timelocked", "precontact", "significance"):
        pages = sorted(n for n in figures if n.startswith(f"{kind}_rhythm_sub-"))
        assert len(pages) == 3
        # each subject on exactly one page, and the report reads the page's subjects from its name
        filed = [figure_subjects(Path("grasp/figures") / n, set(subjects)) for n in pages]
        assert sorted(s for f in filed for s in f) == sorted(subjects)
        assert filed[0] == set(grasp_figures.subject_pages(subjects)[0])
        # a full page is as large as the figure of a study that fits on one page: bounded by the page, not the study
        full = next(n for n, f in zip(pages, filed) if len(f) == per_page)
        assert png_size(figures[full]) == png_size(one_page[f"{kind}_rhythm.png"])
    assert "timelocked_rhythm.png" not in figures and "forces.png" in figures


@pytest.mark.parametrize("n_subjects", [1, 4])
def test_rerun_gives_the_same_bytes(n_subjects):
    subjects = [f"A{i}" for i in range(n_subjects)]
    assert figures_of(subjects) == figures_of(subjects)


def test_a_page_drawn_after_others_is_the_page_drawn_on_a_new_figure():
    """Pages reuse their layout's figure (and a time-locked page its layout's drawn background):
    a page after a larger page (more masses, other limits) must come out as on a new figure."""
    first, _, first_locked, grid, _ = study_tables(["A", "B"])
    other, cells, other_locked, _, _ = study_tables(["C", "D"])
    other_locked = {**other_locked, ("C", "rhythm", 1200.0): other_locked[("C", "rhythm", 900.0)]}
    for key in other_locked:  # larger values: other y limits
        other_locked[key].grip_sum *= 7
    draws = {"timelocked": lambda locked, table: grasp_figures.timelocked(locked, grid, "rhythm", "AbPB", 0.4),
             "precontact": lambda locked, table: grasp_figures.precontact_bars(table, "rhythm")}
    for kind, draw in draws.items():
        grasp_figures._PAGE_FIGURES.clear()
        grasp_figures._TIMELOCKED_LAYOUTS.clear()
        fresh = draw(first_locked, first)
        draw(other_locked, other.assign(precontact_mean=other["precontact_mean"] * 50))
        assert draw(first_locked, first) == fresh, kind
