"""Stage ``contact``, across subjects (``contact-collect``): ``cycles.csv`` and
``typical_patterns.csv`` (results contract), ``summary.json`` (per subject and condition: cycle
counts, duty factors, onset-phase circular statistics, switching sequence, time in 2- and
3-finger grasps, the thesis' rules), ``methods.json`` (the settings applied) and every figure,
from the items' parts (``pipeline.contact``) or from an analysis held in memory.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd

from . import contact_figures
from .atomic import write_folder
from .contact import PARTS, group_of, raster_of, write_pattern
from .contact_analysis import ContactAnalysis, Raster
from .contract import CYCLES, TYPICAL_PATTERNS, Files, defects_from_part, frame, qc_rows, write_json, write_table
from .errors import NOTE, Defect
from .layout import scan_study
from .settings import ContactParams as Params
from .stage import draw_figures


def _write(analysis: ContactAnalysis, rasters: list[Raster], files: Files, raw_root: Path | None, map_function=map) -> None:
    groups, params = analysis.groups, analysis.params
    write_table(files.contact("cycles.csv"), analysis.cycles, CYCLES)
    write_table(files.contact("typical_patterns.csv"), analysis.typical_rows(), TYPICAL_PATTERNS)
    write_json(files.contact("summary.json"), {
        "groups": [g.summary for _, g in sorted(groups.items())],
        # Per SUBJECT_CONDITION, as numbers (DVC metrics keep numbers, not lists): what `dvc metrics
        # diff` compares between two settings.
        "cycles_kept": {f"{s}_{c}": {"kept": g.n_kept, "cut": g.n_cycles} for (s, c), g in sorted(groups.items())},
        "qc": qc_rows(analysis.qc, raw_root),
    })
    write_json(files.contact("methods.json"), {
        "settings": dataclasses.asdict(params) | {"rules": list(params.rules), "channels": list(params.channels)}})
    if params.figures:
        figures = contact_figures.stage_figures(rasters, groups, analysis.cycles, (params.min_cycle_s, params.max_cycle_s))
        write_folder(files.figures("contact"), draw_figures(figures, map_function))


def write_outputs(analysis: ContactAnalysis, derived: Path, raw_root: Path | None = None) -> None:
    """The stage's files under ``derived``/contact (and patterns/) for an analysis held in memory
    (e.g. of simulated logs)."""
    files = Files(derived)
    _write(analysis, [run.raster() for run in analysis.runs if run.excerpt.size], files, raw_root)
    for key in sorted(analysis.groups):
        write_pattern(files, key, analysis.pattern(*key))


def collect(context) -> None:
    """The tables, summary, methods and figures from the items' parts (checked against the
    study's rotate runs)."""
    params = context.stage_params("contact", Params)
    study = scan_study(context.raw)
    rows, groups, qc, rasters = [], {}, [], []
    for _, runs, part in PARTS.read(context):
        rows.extend(part["cycles"])
        qc.extend(defects_from_part(part["qc"]))
        rasters.extend(raster_of(stored) for stored in part["rasters"])
        if part["group"] is not None:
            key = (runs[0].subject, runs[0].condition)
            groups[key] = group_of(key, part["group"])
    if not study.runs_of("rotate"):
        qc.append(Defect(str(context.raw), "", "no rotate runs: nothing to analyse", severity=NOTE))
    cycles = pd.DataFrame(rows) if rows else frame([], CYCLES)
    _write(ContactAnalysis(cycles, groups, [], qc, params), rasters, context.files, study.root, context.map)
