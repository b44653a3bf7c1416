"""The grasp stage's statistics across trials (thesis Ch. 3, Appendix A): one-way ANOVA and
pooled-MSe Bonferroni pairs per subject, condition and muscle, the mixed models across subjects,
Table 3.2's significance grid and the numbers of the stage's summary.  Tables in, tables out.
"""
from __future__ import annotations

import pandas as pd

from .contract import BONFERRONI, MIXED_MODEL, SIGNIFICANCE_GRID
from .errors import NOTE, Defect, InputError
from .rawio import EMG_TO_MILLIVOLT as TO_MILLIVOLT
from .settings import GraspParams as Params

# Factors to millivolts, for pooling EMG recorded in different units.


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
    kept = kept.assign(value=kept["precontact_mean"])
    # Only a family that mixes units is converted (to mV); the others keep theirs.
    mixed = kept.groupby(family, sort=True)["emg_unit"].transform("nunique") > 1
    for _, data in kept[mixed].groupby(family, sort=True):
        values, unit = common_unit_values(data)
        kept.loc[data.index, "value"], kept.loc[data.index, "emg_unit"] = values, unit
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
            parts.append(fit.assign(muscle=muscle, model=f"value ~ {formula} + (1 | subject)", data=scope, unit=unit))
    if not parts:
        return pd.DataFrame(columns=list(MIXED_MODEL.columns))
    return pd.concat(parts, ignore_index=True)[list(MIXED_MODEL.columns)]


def significance_grid(bonferroni: pd.DataFrame) -> pd.DataFrame:
    """Table 3.2 in long form: one row per condition, muscle, pair and subject."""
    if bonferroni.empty:
        return pd.DataFrame(columns=list(SIGNIFICANCE_GRID.columns))
    # The thesis' row order: adjacent pairs first (300-600, 600-900), the widest last (300-900).
    ordered = bonferroni.assign(span=bonferroni["mass_b_g"] - bonferroni["mass_a_g"]).sort_values(
        ["span", "mass_a_g"], kind="stable")
    grid = ordered[["condition", "muscle", "subject", "significance", "p_bonferroni"]].copy()
    grid["pair"] = [f"{a:g}-{b:g}" for a, b in zip(ordered["mass_a_g"], ordered["mass_b_g"])]
    return grid[list(SIGNIFICANCE_GRID.columns)].reset_index(drop=True)


def summary(precontact: pd.DataFrame, grasps: pd.DataFrame, bonferroni: pd.DataFrame, n_runs: int,
            params: Params) -> dict:
    """summary.json's numbers: counts, exclusions by reason, significant pairs, medians per mass."""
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
        "force": {"median_per_mass_g": _force_medians(grasps)},
    }


def _precontact_medians(precontact: pd.DataFrame) -> dict:
    kept = precontact[~precontact["excluded"]] if len(precontact) else precontact
    out: dict[str, dict[str, float]] = {}
    for (condition, muscle, mass), rows in kept.groupby(["condition", "muscle", "object_mass_g"], sort=True):
        out.setdefault(f"{condition}/{muscle}", {})[f"{mass:g}"] = round(float(rows["precontact_mean"].median()), 9)
    return out


def _force_medians(grasps: pd.DataFrame) -> dict:
    """Medians per mass of the hold measures (JSON numbers; null where not computed)."""
    kept = grasps[~grasps["excluded"]] if len(grasps) else grasps
    out = {}
    for mass, rows in kept.groupby("object_mass_g", sort=True):
        out[f"{mass:g}"] = {column: (None if pd.isna(value) else round(float(value), 6))
                            for column in ("peak_grip_n", "hold_grip_n", "hold_load_n", "grip_load_ratio",
                                           "safety_margin")
                            for value in [rows[column].median()]}
    return out
