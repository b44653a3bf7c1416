"""Stage ``cpg``, per subject and condition (an item): the Matsuoka network fitted
(``sim.cpg_fit``) to its typical pattern, ``derived/contact/patterns/<item>.csv``, written as
``derived/cpg/<item>.json`` (results.md), or the placeholder ``{"no_network": why}`` where the
contact stage kept no cycle or the fit failed.

``sim.cpg_collect`` writes the fits' summary and figures (thesis Fig. 5.2) from those files.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

from pipeline.contract import read_pattern_rows, write_json, write_no_network
from pipeline.errors import Defect, InputError
from pipeline.pattern import ContactPattern, pattern_from_rows
from pipeline.settings import AT_LEAST_ONE, POSITIVE, ContactParams
from pipeline.stage import Parts

from .cpg_fit import FitFailed, FitSettings, fit_json, fit_network

CANONICAL_FINGERS = ("thumb", "index", "middle", "ring")


@dataclass(frozen=True)
class Params(FitSettings):
    # Period the human patterns were resampled to (the contact stage's target_period_s, thesis 0.8 s).
    # (Neuron 1 is the finger at whose touch onsets the patterns were cut: contact.reference_channel.)
    target_period_s: float = 0.8
    figures: bool = True
    # Cycles of neural output shown per figure (thesis Fig. 5.2 shows a few).
    figure_cycles: int = 3

    CONSTRAINTS = {"target_period_s": POSITIVE, "figure_cycles": AT_LEAST_ONE}


def read_typical_patterns(path: Path, reference_finger: str, period_s: float) -> dict[str, tuple[tuple[str, ...], ContactPattern]]:
    """``{SUBJECT_CONDITION: (neuron fingers, pattern)}`` from a typical-pattern CSV, checked;
    the reference finger is neuron 1, the others follow in hand order."""
    table = read_pattern_rows(path)
    groups = {}
    for (subject, condition), rows in table.groupby(["subject", "condition"], sort=True):
        present = set(rows["finger"])
        if reference_finger not in present:
            raise InputError(Defect(str(path), f"{subject}_{condition}",
                                    f"reference finger {reference_finger!r} never touches (fingers: {', '.join(sorted(present))})"))
        others = [f for f in CANONICAL_FINGERS if f in present and f != reference_finger]
        others += sorted(present - set(others) - {reference_finger})
        fingers = (reference_finger, *others)
        groups[f"{subject}_{condition}"] = (fingers, pattern_from_rows(rows.to_dict("records"), fingers, period_s))
    return groups


def _fit_one(group, params: Params):
    key, (fingers, human) = group
    try:
        return key, fit_network(human, params.target_period_s, fingers, params), ""
    except FitFailed as exc:
        return key, None, str(exc)


def _items(context) -> dict[str, list[Path]]:
    """SUBJECT_CONDITION -> its typical-pattern file.  The folder may be missing only where the
    contact stage ran (its summary.json is there) and found no rotate run to analyse."""
    files = context.files
    if not files.patterns.is_dir():
        if files.contact("summary.json").is_file():
            return {}
        raise InputError(Defect(str(files.patterns), "", "not found: run the contact stage first (fingergait stage contact)"))
    return {p.stem: [p] for p in sorted(files.patterns.glob("*.csv"))}


def write_fits(context, items: dict[str, list[Path]], whole: bool) -> None:
    """Fit a network to each item's pattern (fits fan out through ``context.map``) and write it,
    or the placeholder saying why there is none."""
    params = context.stage_params("cpg", Params)
    reference_finger = context.stage_params("contact", ContactParams).reference_channel
    files = context.files
    groups = {}  # every pattern read and checked before anything is written
    for path, in items.values():
        groups.update(read_typical_patterns(path, reference_finger, params.target_period_s))
    for key in items.keys() - groups.keys():  # a file without rows: the contact stage kept no cycle
        write_no_network(files.network(key), key, "no typical pattern (the contact stage kept no cycle)")
    for key, result, reason in context.map(partial(_fit_one, params=params), groups.items(), desc="cpg fits"):
        if result is None:
            write_no_network(files.network(key), key, f"fit failed: {reason}")
        else:
            write_json(files.network(key), fit_json(result, groups[key][1], params))


PARTS = Parts("cpg", "typical pattern", "study.items", _items, write_fits, "sim.cpg_collect",
              source=lambda context: context.files.patterns)
run = PARTS.run
