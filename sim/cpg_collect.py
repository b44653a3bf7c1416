"""Stage ``cpg``, across subjects (``cpg-collect``): the summary of every fit (its quality, and
a QC note per subject without a network) and each fitted network's figure (thesis Fig. 5.2),
from the files the per-item cpg stage wrote (``sim.cpg``).

They live in ``derived/cpg_fits/``, beside ``derived/cpg/``: under DVC this stage reads that
whole folder, so its own outputs cannot be inside it.
"""
from __future__ import annotations

from functools import partial

import numpy as np

from pipeline.atomic import write_folder
from pipeline.contract import Files, no_network_reason, read_json, write_json
from pipeline.pattern import pattern_from_rows
from pipeline.stage import draw_figures

from .cpg import Params
from .cpg_figures import fit_figure
from .matsuoka import MatsuokaNetwork


def _note(key: str, reason: str) -> dict:
    return {"subject": key.split("_", 1)[0], "text": f"{key}: {reason}: no network fitted"}


def summary(files: Files) -> dict:
    """Fit quality of every network the cpg folder holds, and a QC note per subject without one."""
    fits, notes = [], {}
    for key, path in files.networks().items():
        data = read_json(path)
        reason = no_network_reason(data)
        if reason is not None:
            notes[key] = _note(key, reason)
            continue
        fits.append({"key": key, "pattern_error": data["pattern_error"], "period_s": data["period_s"],
                     "max_start_pattern_error": max(data["start_pattern_errors"]),
                     "reached_from_all_starts": data["reached_from_all_starts"]})
    first = [] if files.patterns.is_dir() else [{"subject": "", "text": "no typical patterns (the contact stage "
                                                                          "analysed no rotate run): no network fitted"}]
    errors = [f["pattern_error"] for f in fits]
    return {"fits": fits, "n_fits": len(fits),
            "max_pattern_error": max(errors) if errors else None,
            "mean_pattern_error": float(np.mean(errors)) if errors else None,
            "qc": first + [notes[key] for key in sorted(notes)]}


def _figure(data: dict, cycles: int, title: str) -> bytes:
    network = MatsuokaNetwork.from_json(data)
    fingers, period = network.neuron_fingers, data["period_s"]
    generated = pattern_from_rows(data["pattern"], fingers, period)
    human = pattern_from_rows(data["human_pattern"], fingers, period)
    return fit_figure(network, generated, human, cycles, title)


def collect(context) -> None:
    params = context.stage_params("cpg", Params)
    files = context.files
    write_json(files.cpg_summary, summary(files))
    if params.figures:
        fitted = {key: data for key, data in ((key, read_json(path)) for key, path in files.networks().items())
                  if no_network_reason(data) is None}
        figures = {f"{key}.png": partial(_figure, data, params.figure_cycles, key) for key, data in fitted.items()}
        write_folder(files.cpg_figures, draw_figures(figures, context.map))
