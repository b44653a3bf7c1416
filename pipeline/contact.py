"""Stage ``contact``, per subject and condition (an item, SUBJECT_CONDITION): its rotate runs
analysed (``pipeline.contact_analysis``) into its part, ``derived/contact/parts/<item>/part.json``
(cycle rows, the group's typical pattern and summary, QC, the raster excerpts), and its typical
pattern, ``derived/contact/patterns/<item>.csv``, which the per-subject cpg and fingertip stages read.

``pipeline.contact_collect`` makes the stage's tables and every figure from the parts.
"""
from __future__ import annotations

import functools

from .contact_analysis import GroupResult, Raster, analyse_recordings
from .contract import TYPICAL_PATTERNS, Files, defects_to_part, frame, write_table
from .layout import RunFile, scan_study
from .pattern import ContactPattern
from .rawio import read_run
from .settings import ContactParams as Params
from .stage import Parts


def pattern_json(pattern: ContactPattern | None):
    if pattern is None:
        return None
    return {"intervals": pattern.to_json(), "period_s": pattern.period_s, "n_cycles": pattern.n_cycles,
            "fingers": list(pattern.fingers)}


def pattern_of(stored) -> ContactPattern | None:
    if stored is None:
        return None
    return ContactPattern({f: tuple(tuple(span) for span in spans) for f, spans in stored["intervals"].items()},
                          stored["period_s"], stored["n_cycles"], tuple(stored["fingers"]))


def group_of(key: tuple[str, str], stored) -> GroupResult:
    return GroupResult(*key, stored["runs"], tuple(stored["channels"]), stored["n_cycles"], stored["n_kept"],
                       pattern_of(stored["pattern"]), stored["summary"])


def raster_of(stored) -> Raster:
    import numpy as np

    return Raster(stored["subject"], stored["condition"], stored["run"], stored["rate_hz"], stored["start_s"],
                  tuple(stored["channels"]), tuple(stored["units"]), np.asarray(stored["output"], dtype=float),
                  np.asarray(stored["touch"], dtype=bool))


def write_pattern(files: Files, key: tuple[str, str], pattern: ContactPattern | None) -> None:
    """One file per subject and condition beside typical_patterns.csv: the per-subject cpg and
    fingertip stages depend on their own pattern only, so DVC reruns just the subject whose data
    changed.  Header only where no cycle was kept (cpg notes it and fits nothing)."""
    rows = pattern.rows(subject=key[0], condition=key[1]) if pattern is not None else []
    write_table(files.pattern(f"{key[0]}_{key[1]}"), frame(rows, TYPICAL_PATTERNS), TYPICAL_PATTERNS)


def _analyse_item(runs: list[RunFile], params: Params) -> dict:
    """One subject and condition: its part, the expensive half of the stage."""
    analysis = analyse_recordings((read_run(r.path, r) for r in runs), params, keep_runs=params.figures)
    group = next(iter(analysis.groups.values()), None)  # none when no run could be analysed
    rasters = [run.raster() for run in analysis.runs if run.excerpt.size]
    return {"cycles": analysis.cycles.to_dict("records") if len(analysis.cycles) else [],
            "qc": defects_to_part(analysis.qc),
            "rasters": [vars(raster) for raster in rasters],
            "group": None if group is None else {
                "runs": group.runs, "channels": list(group.channels), "n_cycles": group.n_cycles,
                "n_kept": group.n_kept, "pattern": pattern_json(group.pattern), "summary": group.summary}}


def _items(context) -> dict[str, list[RunFile]]:
    """SUBJECT_CONDITION -> its rotate runs, in study order."""
    items: dict[str, list[RunFile]] = {}
    for r in scan_study(context.raw).runs_of("rotate"):
        items.setdefault(f"{r.subject}_{r.condition}", []).append(r)
    return items


def write_parts(context, items: dict[str, list[RunFile]], whole: bool) -> None:
    """Analyse the rotate runs of each item and write its part and its typical pattern; items
    fan out through ``context.map``."""
    params = context.stage_params("contact", Params)
    parts = context.map(functools.partial(_analyse_item, params=params), items.values(), desc="contact items")
    for (item, runs), part in zip(items.items(), parts):
        PARTS.save(context, item, runs, part)
        write_pattern(context.files, (runs[0].subject, runs[0].condition),
                      part["group"] and pattern_of(part["group"]["pattern"]))


PARTS = Parts("contact", "rotate runs", "study.items", _items, write_parts, "pipeline.contact_collect",
              part=Files.contact_part)
run = PARTS.run
