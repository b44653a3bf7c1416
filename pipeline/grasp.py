"""Stage ``grasp``: force and EMG of grasp-and-lift runs, pre-contact windows, ANOVA + Bonferroni (thesis Ch. 3).

For each ``grasp`` run (read one at a time): grip and load force from the
recording's axes, contact episodes (``pipeline.force``), the EMG chain
(``pipeline.emg``), and per grasp and muscle the mean processed EMG over the
pre-contact window [onset - window, onset).  Trials touched by a gap, a
non-finite sample, saturation or a window starting before the recording are
kept in the table with their reason and left out of the statistics.

Outputs under ``derived/grasp/``: ``precontact.csv`` and ``bonferroni.csv`` (the
results contract), ``grasps.csv`` (force measures per grasp),
``mixed_model.csv`` (across subjects), ``significance_grid.csv`` (Table 3.2),
``summary.json`` (DVC metrics), ``methods.json`` (the settings, for the
report's Methods paragraph) and ``figures/``.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np
import pandas as pd

from .atomic import write_folder
from .contract import (BONFERRONI, GRASPS, MIXED_MODEL, PRECONTACT, SIGNIFICANCE_GRID, Table, check_part_runs,
                       defects_from_part, defects_to_part, qc_rows, read_part, write_json, write_part, write_table)
from .emg import process
from .errors import NOTE, Defect, InputError
from .force import detect_contacts, grasp_forces, grip_and_load, load_force
from .layout import RunFile, runs_of_subjects, scan_study
from .params import to_mapping
from .rawio import Recording, Signal, read_run
from .settings import GraspParams as Params, ValidateParams

# Reasons in the order they are listed when several apply.
REASONS = ("window before recording start", "window beyond recording end", "gap", "non-finite", "saturation")
# Factors to millivolts, for pooling EMG recorded in different units.
TO_MILLIVOLT = {"V": 1e3, "mV": 1.0, "uV": 1e-3, "µV": 1e-3, "μV": 1e-3}


# --------------------------------------------------------------------------- one run


@dataclass
class TimeLocked:
    """Running sums of traces time-locked to contact onset, for one subject, condition and mass."""

    grip_sum: np.ndarray
    grip_count: np.ndarray
    emg_sum: np.ndarray
    emg_count: np.ndarray
    emg_unit: str = ""

    def add(self, grip: np.ndarray, emg: np.ndarray | None) -> None:
        self.grip_sum += np.nan_to_num(grip)
        self.grip_count += np.isfinite(grip)
        if emg is not None:
            self.emg_sum += np.nan_to_num(emg)
            self.emg_count += np.isfinite(emg)

    def means(self) -> tuple[np.ndarray, np.ndarray]:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.grip_sum / self.grip_count, self.emg_sum / self.emg_count


@dataclass
class RunResult:
    precontact: list[dict] = field(default_factory=list)
    grasps: list[dict] = field(default_factory=list)
    traces: list[tuple[np.ndarray, np.ndarray | None, str]] = field(default_factory=list)
    # One-line notes for the report's quality control: runs without grasps, muscles lost entirely.
    qc: list[Defect] = field(default_factory=list)


def saturation_mask(raw: np.ndarray, params: Params) -> np.ndarray:
    """Samples (rows) x channels flagged as saturated."""
    mask = np.zeros(raw.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        for c in range(raw.shape[1]):
            x = raw[:, c]
            if params.saturation_level is not None:
                mask[:, c] = np.abs(x) >= params.saturation_level
                continue
            finite = np.isfinite(x)
            if not finite.any():
                continue
            at_rail = (x == np.nanmax(x)) | (x == np.nanmin(x))
            edges = np.diff(np.concatenate([[0], at_rail.astype(np.int8), [0]]))
            for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                if stop - start >= params.saturation_min_samples:
                    mask[start:stop, c] = True
    return mask


def _overlaps(gaps: tuple[tuple[float, float], ...], start_s: float, stop_s: float) -> bool:
    return any(g0 < stop_s and g0 + d > start_s for g0, d in gaps)


def _window(signal: Signal, start_s: float, stop_s: float) -> slice:
    """Samples with start_s <= t < stop_s."""
    i0 = math.ceil((start_s - signal.start_s) * signal.rate_hz - 1e-6)
    i1 = math.ceil((stop_s - signal.start_s) * signal.rate_hz - 1e-6)
    return slice(max(i0, 0), max(i1, 0))


def _ordered(reasons: set[str]) -> str:
    return "; ".join(r for r in REASONS if r in reasons)


def analyse_run(recording: Recording, params: Params, timelock_grid: np.ndarray) -> RunResult:
    """Every grasp of one run: force measures, pre-contact EMG per muscle, time-locked traces."""
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    source = str(recording.path)
    grip, load_raw, _ = grip_and_load(force.data, force.channels, recording.metadata["grip_axis"],
                                      recording.metadata["load_axis"])
    episodes = detect_contacts(grip, force.rate_hz, params)
    load = load_force(load_raw, episodes, force.rate_hz)
    envelope = process(emg.data, emg.rate_hz, params, source=f"{source}: /emg")
    saturated = saturation_mask(emg.data, params)
    recording_start = max(force.start_s, emg.start_s)
    tolerance = 0.5 / emg.rate_hz
    window = params.precontact_window_s
    key = {"subject": recording.subject, "condition": recording.condition,
           "object_mass_g": recording.number("object_mass_g"), "run": recording.run}
    result = RunResult()
    if not episodes:
        result.qc.append(Defect(source, "/force", f"no grasp detected: grip force never stayed {params.contact_threshold_n:g} N "
                                                  f"over baseline for {params.min_contact_s:g} s; run left out", severity=NOTE))
    for trial, episode in enumerate(episodes, start=1):
        measures = grasp_forces(grip, load, episode, force.rate_hz, force.start_s, params.hold_load_fraction,
                                params.friction_coefficient)
        onset = measures.contact_onset_s
        in_contact = slice(episode.start, episode.stop)
        force_reasons = set()
        if _overlaps(force.gaps, onset, measures.release_s):
            force_reasons.add("gap")
        elif not np.isfinite(force.data[in_contact, :3]).all():
            force_reasons.add("non-finite")
        result.grasps.append({**key, "trial": trial, **dataclasses.asdict(measures),
                              "contact_duration_s": measures.release_s - onset,
                              "excluded": bool(force_reasons), "exclusion_reason": _ordered(force_reasons)})

        # Reasons that apply to every muscle of this grasp.
        common = set()
        if onset - window < recording_start - tolerance:
            common.add("window before recording start")
        if onset > emg.start_s + emg.n_samples / emg.rate_hz + tolerance:
            common.add("window beyond recording end")
        force_window = _window(force, onset - window, onset)
        if _overlaps(force.gaps, onset - window, onset) or _overlaps(emg.gaps, onset - window, onset):
            common.add("gap")
        elif not np.isfinite(force.data[force_window, :3]).all():
            common.add("non-finite")
        samples = _window(emg, onset - window, onset)
        for c, muscle in enumerate(emg.channels):
            reasons = set(common)
            if "gap" not in reasons and not np.isfinite(emg.data[samples, c]).all():
                reasons.add("non-finite")
            if saturated[samples, c].any():
                reasons.add("saturation")
            values = envelope[samples, c]
            if not reasons and (values.size == 0 or not np.isfinite(values).all()):
                reasons.add("non-finite")  # a finite stretch too short to filter
            result.precontact.append({**key, "trial": trial, "muscle": muscle, "contact_onset_s": onset,
                                      "precontact_mean": float(values.mean()) if not reasons else float("nan"),
                                      "excluded": bool(reasons), "exclusion_reason": _ordered(reasons),
                                      "emg_unit": emg.unit(muscle)})
        grip_trace = np.interp(onset + timelock_grid, force.time, grip, left=np.nan, right=np.nan)
        emg_trace = None
        if params.figure_muscle in emg.channels:
            emg_trace = np.interp(onset + timelock_grid, emg.time, envelope[:, emg.channels.index(params.figure_muscle)],
                                  left=np.nan, right=np.nan)
        result.traces.append((grip_trace, emg_trace, emg.unit(params.figure_muscle) if emg_trace is not None else ""))
    result.qc.extend(_lost_muscles(result.precontact, source))
    return result


def _lost_muscles(precontact: list[dict], source: str) -> list[Defect]:
    """A note per muscle whose every pre-contact window in this run was excluded (single
    exclusions are listed row by row in the report; a whole muscle lost deserves a line)."""
    notes = []
    for muscle in dict.fromkeys(row["muscle"] for row in precontact):
        rows = [row for row in precontact if row["muscle"] == muscle]
        if all(row["excluded"] for row in rows):
            counts: dict[str, int] = {}
            for row in rows:
                for reason in row["exclusion_reason"].split("; "):
                    counts[reason] = counts.get(reason, 0) + 1
            why = ", ".join(f"{reason} ({counts[reason]})" for reason in REASONS if reason in counts)
            notes.append(Defect(source, f"/emg {muscle}", f"every pre-contact window of {len(rows)} excluded: {why}", severity=NOTE))
    return notes


def untestable_families(precontact: pd.DataFrame) -> list[Defect]:
    """Subject x condition x muscle families with fewer than two masses among kept trials: no ANOVA."""
    notes = []
    family = ["subject", "condition", "muscle"]
    if precontact.empty:
        return notes
    masses = precontact.groupby(family, sort=True).apply(
        lambda rows: sorted(set(rows.loc[~rows["excluded"], "object_mass_g"])), include_groups=False)
    for (subject, condition, muscle), kept in masses.items():
        if len(kept) < 2:
            which = f"one mass only ({kept[0]:g} g)" if kept else "no trial kept"
            notes.append(Defect(f"sub-{subject}/", f"{condition} {muscle}",
                                f"{which}: no ANOVA or pairwise tests for this subject", severity=NOTE))
    return notes


# --------------------------------------------------------------------------- the stage


def _check_recording(recording: Recording, strict: bool) -> list[Defect]:
    # Warnings (gaps, non-finite stretches) are handled by excluding the trials they touch, unless strict.
    problems = [d for d in recording.defects if d.refuses(strict)]
    for topic in ("/force", "/emg"):
        if topic not in recording.signals and not any(d.where.startswith(topic) for d in problems):
            problems.append(Defect(str(recording.path), topic, f"missing required topic {topic} for task 'grasp'"))
    return problems


def common_unit_values(table: pd.DataFrame) -> tuple[pd.Series, str]:
    """precontact_mean in one unit: as recorded if the study uses one, else converted to mV."""
    units = sorted(set(table["emg_unit"]))
    if len(units) <= 1:
        return table["precontact_mean"], units[0] if units else ""
    unknown = [u for u in units if u not in TO_MILLIVOLT]
    if unknown:
        raise InputError(Defect("/emg", "units", f"EMG recorded in {', '.join(units)}: cannot pool unit(s) "
                                                 f"{', '.join(unknown)} (expected {', '.join(TO_MILLIVOLT)})"))
    return table["precontact_mean"] * table["emg_unit"].map(TO_MILLIVOLT), "mV"


def bonferroni_table(precontact: pd.DataFrame, adjust: str) -> pd.DataFrame:
    """Per subject x condition x muscle; means in the family's EMG unit (mV if a family mixes units)."""
    from .stats import pairwise_tests  # statsmodels: imported where the statistics run, not per part

    kept = precontact[~precontact["excluded"]]
    family = ["subject", "condition", "muscle"]
    if kept.empty:
        return pd.DataFrame(columns=list(BONFERRONI.columns))
    parts = []
    for _, data in kept.groupby(family, sort=True):
        values, unit = common_unit_values(data)
        parts.append(data.assign(value=values, emg_unit=unit))
    kept = pd.concat(parts)
    result = pairwise_tests(kept, "value", "object_mass_g", family, adjust)
    result = result.rename(columns={"level_a": "mass_a_g", "level_b": "mass_b_g"})
    units = kept.groupby(family)["emg_unit"].first()
    result["emg_unit"] = [units[key] for key in zip(result.subject, result.condition, result.muscle)]
    return result[list(BONFERRONI.columns)]


def mixed_models(precontact: pd.DataFrame) -> pd.DataFrame:
    """Across subjects, per muscle: value ~ mass x condition (random intercept per subject),
    and value ~ mass within each condition."""
    from .stats import mixed_model

    kept = precontact[~precontact["excluded"]].copy()
    parts = []
    if kept.empty:
        return pd.DataFrame(columns=list(MIXED_MODEL.columns))
    kept["value"], unit = common_unit_values(kept)
    kept["mass_kg"] = kept["object_mass_g"] / 1000
    for muscle, data in kept.groupby("muscle", sort=True):
        models = [("mass_kg * C(condition)", "all conditions", data)] if data["condition"].nunique() > 1 else []
        models += [("mass_kg", f"condition={c}", d) for c, d in data.groupby("condition", sort=True)]
        for formula, scope, subset in models:
            fit = mixed_model(subset, "value", formula, "subject")
            if fit.empty:
                continue
            fit.insert(0, "muscle", muscle)
            fit.insert(1, "model", f"value ~ {formula} + (1 | subject)")
            fit.insert(2, "data", scope)
            fit.insert(3, "unit", unit)
            parts.append(fit)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(MIXED_MODEL.columns))


def significance_grid(bonferroni: pd.DataFrame) -> pd.DataFrame:
    """Table 3.2 in long form: one row per condition, muscle, pair and subject."""
    if bonferroni.empty:
        return pd.DataFrame(columns=list(SIGNIFICANCE_GRID.columns))
    # The thesis' row order: adjacent pairs first (300-600, 600-900), the widest last (300-900).
    ordered = bonferroni.assign(span=bonferroni["mass_b_g"] - bonferroni["mass_a_g"]).sort_values(
        ["span", "mass_a_g"], kind="stable")
    grid = ordered[["condition", "muscle", "subject", "significance"]].copy()
    grid["pair"] = [f"{a:g}-{b:g}" for a, b in zip(ordered["mass_a_g"], ordered["mass_b_g"])]
    return grid[list(SIGNIFICANCE_GRID.columns)].reset_index(drop=True)


def methods(params: Params, params_source: str) -> dict:
    import scipy
    import statsmodels

    return {
        "emg": params.describe(),
        "force": {
            "grip": "absolute value of the grip_axis component after removing its unloaded baseline",
            "load": "absolute value of the load_axis component minus its median out of contact",
            "contact_onset": f"grip force first above {params.contact_threshold_n:g} N over baseline",
            "release": f"trailing edge below {params.release_threshold_n:g} N",
            "hysteresis_n": [params.release_threshold_n, params.contact_threshold_n],
            "min_contact_s": params.min_contact_s,
            "min_release_s": params.min_release_s,
            "min_touch_s": params.min_touch_s,
            "hold_phase": f"load force at or above {params.hold_load_fraction:g} of its plateau (95th percentile)",
            "friction_coefficient": params.friction_coefficient,
            "safety_margin": "mu * f_g / f_l (thesis Eq. 3.2)",
        },
        "precontact_window_s": params.precontact_window_s,
        "precontact_measure": "mean processed EMG over [onset - window, onset)",
        "exclusions": list(REASONS),
        "saturation": (f"|EMG| >= {params.saturation_level:g}" if params.saturation_level is not None else
                       f">= {params.saturation_min_samples} consecutive samples at the channel's extreme value"),
        "tests": {
            "anova": "one-way ANOVA over masses per subject x condition x muscle (statsmodels OLS)",
            "pairwise": "pooled-MSe t test of the thesis' Appendix A, df = N - k, two-sided (R pairwise.t.test, pool.sd = TRUE)",
            "adjustment": params.adjust,
            "adjustments_reported": ["bonferroni", "holm"],
            "significance": "** p_adj < 0.01, * p_adj < 0.05, NS otherwise",
            "mixed_model": "statsmodels MixedLM, REML: value ~ mass_kg * C(condition) + (1 | subject), per muscle",
        },
        "software": {"numpy": np.__version__, "scipy": scipy.__version__, "statsmodels": statsmodels.__version__,
                     "pandas": pd.__version__},
        "params_source": params_source,
        "params": to_mapping(params),
    }


def _summary(precontact: pd.DataFrame, grasps: pd.DataFrame, bonferroni: pd.DataFrame, n_runs: int,
             params: Params) -> dict:
    reasons: dict[str, int] = {}
    for text in precontact.loc[precontact["excluded"], "exclusion_reason"]:
        for reason in text.split("; "):
            reasons[reason] = reasons.get(reason, 0) + 1
    significant = bonferroni[bonferroni["significance"] != "NS"]
    pairs: dict[str, list[str]] = {}
    for row in significant.itertuples():
        pairs.setdefault(f"{row.condition}/{row.muscle}", []).append(
            f"{row.subject}:{row.mass_a_g:g}-{row.mass_b_g:g}{row.significance}")
    return {
        "emg_chain": params.emg_chain,
        "runs": n_runs,
        "grasps": int(len(grasps)),
        "precontact_rows": int(len(precontact)),
        "excluded_rows": int(precontact["excluded"].sum()) if len(precontact) else 0,
        "exclusions_by_reason": dict(sorted(reasons.items())),
        "tests": int(len(bonferroni)),
        "significant_pairs": int(len(significant)),
        "significant": {k: sorted(v) for k, v in sorted(pairs.items())},
        # Numbers per condition/muscle (DVC metrics keep numbers, not lists), what two settings are
        # compared by (`dvc metrics diff`): the significant pairs of each tested family, and the
        # median pre-contact EMG of the kept trials per mass.
        "significant_pairs_per_condition": {
            f"{condition}/{muscle}": int((rows["significance"] != "NS").sum())
            for (condition, muscle), rows in bonferroni.groupby(["condition", "muscle"], sort=True)},
        "precontact_median": _precontact_medians(precontact),
        "force": _force_summary(grasps),
    }


def _precontact_medians(precontact: pd.DataFrame) -> dict:
    kept = precontact[~precontact["excluded"]] if len(precontact) else precontact
    out: dict[str, dict[str, float]] = {}
    for (condition, muscle, mass), rows in kept.groupby(["condition", "muscle", "object_mass_g"], sort=True):
        out.setdefault(f"{condition}/{muscle}", {})[f"{mass:g}"] = round(float(rows["precontact_mean"].median()), 9)
    return out


def _force_summary(grasps: pd.DataFrame) -> dict:
    """Medians per mass of the hold measures (JSON numbers; null where not computed)."""
    kept = grasps[~grasps["excluded"]] if len(grasps) else grasps
    out = {}
    for mass, rows in kept.groupby("object_mass_g", sort=True):
        out[f"{mass:g}"] = {column: (None if pd.isna(value) else round(float(value), 6))
                            for column in ("peak_grip_n", "hold_grip_n", "hold_load_n", "grip_load_ratio",
                                           "safety_margin")
                            for value in [rows[column].median()]}
    from .grasp_figures import JOHANSSON_MARGIN

    return {"median_per_mass_g": out, "johansson_safety_margin": JOHANSSON_MARGIN}


def _frame(rows: list[dict], table: Table, order: list[str]) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=list(table.columns))
    if frame.empty:
        return frame
    return frame.sort_values(order, kind="stable").reset_index(drop=True)


def _analysed(recording: Recording, params: Params, grid: np.ndarray, strict: bool):
    """(subject, condition, mass), the run's problems, and its RunResult (None if it has problems)."""
    found = _check_recording(recording, strict)
    if found:
        return None, found, None
    key = (recording.subject, recording.condition, recording.number("object_mass_g"))
    try:
        return key, [], analyse_run(recording, params, grid)
    except InputError as error:  # e.g. a cut-off above this run's Nyquist: report every such run
        return key, error.defects, None


def _analyse_file(run_file: RunFile, params: Params, grid: np.ndarray, strict: bool):
    return _analysed(read_run(run_file.path, run_file), params, grid, strict)


def timelock_grid(params: Params) -> np.ndarray:
    return np.round(np.arange(params.timelock_s[0], params.timelock_s[1] + 1e-9, 0.01), 6)


def _run_names(runs: list[RunFile]) -> list[str]:
    return [r.path.name for r in runs]


def _study_problems(study, strict: bool) -> list[Defect]:
    return [d for d in study.defects if strict and d.severity != NOTE]


def write_parts(context, subjects=None, problems: list[Defect] = ()) -> None:
    """Analyse the grasp runs of ``subjects`` (None: every subject) and write one part per
    subject, ``derived/grasp/parts/<subject>.json``: its runs' rows and QC, and its time-locked sums.

    Every bad run of every subject is reported (with ``problems`` found before) and no part
    is written then.  Runs fan out through ``context.map``; each worker reads its own run, so
    memory stays bounded by one run per worker."""
    params = context.stage_params("grasp", Params)
    strict = context.stage_params("validate", ValidateParams).strict
    runs = runs_of_subjects(scan_study(context.raw).runs_of("grasp"), subjects, context.raw, "grasp runs",
                            "study.grasp_subjects")
    grid = timelock_grid(params)
    analysed = context.map(functools.partial(_analyse_file, params=params, grid=grid, strict=strict), runs,
                           desc="grasp runs")
    problems = list(problems) + [d for _, found, _ in analysed for d in found]
    if problems:
        raise InputError(problems)
    parts: dict[str, tuple[list, dict]] = {}
    for run_file, (key, _, result) in zip(runs, analysed):
        entries, locked = parts.setdefault(run_file.subject, ([], {}))
        entries.append({"file": run_file.path.name, "precontact": result.precontact, "grasps": result.grasps,
                        "qc": defects_to_part(result.qc)})
        # The time-locked sums are per subject, condition and mass: summed here, in run order,
        # they are the very sums the collect would make from the traces.
        for grip_trace, emg_trace, unit in result.traces:
            locked.setdefault(key, TimeLocked(*(np.zeros(grid.size) for _ in range(4)), unit)).add(grip_trace, emg_trace)
    for subject, (entries, locked) in parts.items():
        write_part(context.files.grasp_part(subject), {"subject": subject, "runs": entries, "locked": [
            [*key, sums.emg_unit, sums.grip_sum, sums.grip_count, sums.emg_sum, sums.emg_count]
            for key, sums in locked.items()]})


def run(context, only=None) -> None:
    """The whole stage (every subject's part, then the tables); with ``only`` (subject labels),
    just those subjects' parts: ``collect`` makes the tables."""
    if only:
        write_parts(context, only)
        return
    strict = context.stage_params("validate", ValidateParams).strict
    write_parts(context, None, _study_problems(scan_study(context.raw), strict))
    collect(context)


def _read_parts(context, runs: list[RunFile]) -> Iterator[dict]:
    """The subjects' parts one at a time, in study order (checked against the study's runs)."""
    for subject in dict.fromkeys(r.subject for r in runs):
        path = context.files.grasp_part(subject)
        part = read_part(path, "grasp", subject)
        check_part_runs(path, "grasp", subject, [e["file"] for e in part["runs"]],
                        _run_names([r for r in runs if r.subject == subject]))
        yield part


def collect(context) -> None:
    """The tables, statistics across subjects and figures from the subjects' parts."""
    from . import grasp_figures

    params = context.stage_params("grasp", Params)
    strict = context.stage_params("validate", ValidateParams).strict
    study = scan_study(context.raw)
    if _study_problems(study, strict):
        raise InputError(_study_problems(study, strict))
    runs = study.runs_of("grasp")
    grid = timelock_grid(params)
    precontact, grasps, qc = [], [], []
    locked: dict[tuple[str, str, float], TimeLocked] = {}
    # Parts come back in study order, so the tables (and the bytes written) do not depend on
    # how the parts were made (one process, --jobs N, one DVC stage per subject).
    for part in _read_parts(context, runs):
        for entry in part["runs"]:
            qc.extend(defects_from_part(entry["qc"]))
            precontact.extend(entry["precontact"])
            grasps.extend(entry["grasps"])
        for subject, condition, mass, unit, *sums in part["locked"]:
            locked[(subject, condition, mass)] = TimeLocked(*(np.asarray(x, dtype=float) for x in sums), unit)

    order = ["subject", "condition", "object_mass_g", "run", "trial"]
    precontact_table = _frame(precontact, PRECONTACT, order + ["muscle"])
    grasp_table = _frame(grasps, GRASPS, order)
    bonferroni = bonferroni_table(precontact_table, params.adjust)
    if not runs:
        qc.append(Defect(str(context.raw), "", "no grasp runs: nothing to analyse", severity=NOTE))
    qc.extend(untestable_families(precontact_table))
    mixed = mixed_models(precontact_table)
    kept_subjects = precontact_table.loc[~precontact_table["excluded"].astype(bool), "subject"].nunique()
    if mixed.empty and kept_subjects:
        why = (f"{kept_subjects} subject(s) with kept trials (a random intercept per subject needs at least two)"
               if kept_subjects < 2 else "too few kept trials per subject")
        qc.append(Defect(context.files.grasp("mixed_model.csv").relative_to(context.out).as_posix(), "", f"mixed model not fitted: {why}", severity=NOTE))
    grid_table = significance_grid(bonferroni)
    figures = grasp_figures.all_figures(precontact_table, grid_table, locked, grid, params.figure_muscle,
                                         params.precontact_window_s, params.adjust, grasp_table,
                                         context.map)

    files = context.files
    for table, data, name in ((PRECONTACT, precontact_table, "precontact.csv"), (BONFERRONI, bonferroni, "bonferroni.csv"),
                              (GRASPS, grasp_table, "grasps.csv"), (MIXED_MODEL, mixed, "mixed_model.csv"),
                              (SIGNIFICANCE_GRID, grid_table, "significance_grid.csv")):
        write_table(files.grasp(name), data, table)
    write_folder(files.figures("grasp"), figures)
    write_json(files.grasp("methods.json"), methods(params, context.params_source))
    write_json(files.grasp("summary.json"), {**_summary(precontact_table, grasp_table, bonferroni, len(runs), params),
                                             "qc": qc_rows(qc, study.root)})
