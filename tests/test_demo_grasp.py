"""The grasp half of the demo study against its own ground truth, through the grasp stage.

References: the truth returned by ``demo_grasp.write`` (true onsets, designed
exclusions, burst gains), the thesis' Table 3.2 finding (rhythm: the 300-900 g
pair differs for every subject; free: no mass effect), Eq. 3.1 (hold load m g / 2
per digit) and Johansson's ~1.4-fold safety margin that the demo was built with.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import demo_grasp, grasp
from pipeline.stage import StageContext
from pipeline.validate import validate_study


def _study_files(root: Path, truth: dict) -> None:
    (root / "dataset_description.json").write_text(json.dumps({"Name": "demo grasp"}))
    (root / "participants.tsv").write_text("participant_id\n" + "".join(f"sub-{s}\n" for s in truth["subjects"]))


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo_grasp")
    truth = demo_grasp.write(root / "raw", 0, data_defects=True)
    _study_files(root / "raw", truth)
    params = root / "params.yaml"
    params.write_text(f"grasp:\n  friction_coefficient: {truth['friction_coefficient']}\n")
    grasp.run(StageContext.create(raw=root / "raw", out=root, params_file=params))
    out = root / "derived" / "grasp"
    return {"root": root, "truth": json.loads(json.dumps(truth)),  # exactly what truth.json holds
            "precontact": pd.read_csv(out / "precontact.csv", keep_default_na=False, na_values=[""]),
            "bonferroni": pd.read_csv(out / "bonferroni.csv"), "grasps": pd.read_csv(out / "grasps.csv"),
            "mixed": pd.read_csv(out / "mixed_model.csv")}


def test_truth_describes_the_study(demo):
    truth = demo["truth"]
    assert truth["subjects"] == ["A", "B", "C", "D", "E", "F"]
    assert len(truth["runs"]) == 6 * 2 * 3 * 2
    assert all(len(run["onsets_s"]) == 10 for run in truth["runs"])
    mounts = {(r["grip_axis"], r["grip_sign"], r["load_axis"], r["load_sign"]) for r in truth["runs"]}
    assert len(mounts) == 6  # axes and signs differ between subjects


def test_every_onset_within_40_ms_of_the_truth(demo):
    grasps = demo["grasps"]
    worst = 0.0
    for run in demo["truth"]["runs"]:
        found = grasps[(grasps.subject == run["subject"]) & (grasps.condition == run["condition"])
                       & (grasps.run == run["run"])].sort_values("trial")
        assert len(found) == 10, (run["file"], len(found))  # chatter and bounce never split or invent a grasp
        error = np.abs(found.contact_onset_s.to_numpy() - np.array(run["onsets_s"]))
        worst = max(worst, error.max())
    assert worst < 0.040


def test_designed_exclusions_are_found_and_nothing_else(demo):
    table = demo["precontact"]
    found = {(r.subject, r.condition, r.run, r.trial, r.muscle): r.exclusion_reason
             for r in table[table.excluded].itertuples()}
    expected = {(e["subject"], e["condition"], e["run"], e["trial"], e["muscle"]): e["reason"]
                for e in demo["truth"]["exclusions"]}
    assert {e["reason"] for e in demo["truth"]["exclusions"]} == {
        "window before recording start", "gap", "non-finite", "saturation"}
    assert found == expected


def test_rhythm_shows_the_mass_effect_in_every_subject(demo):
    table = demo["bonferroni"]
    rhythm = table[(table.condition == "rhythm") & (table.muscle == "AbPB")]
    heavy_light = rhythm[(rhythm.mass_a_g == 300) & (rhythm.mass_b_g == 900)]
    assert len(heavy_light) == 6 and (heavy_light.significance != "NS").all()  # Table 3.2's bottom row
    assert (rhythm.groupby("subject").anova_p.first() < 0.01).all()
    assert (heavy_light.mean_b > heavy_light.mean_a).all()


def test_free_shows_no_mass_effect(demo):
    table = demo["bonferroni"]
    free = table[(table.condition == "free") & (table.muscle == "AbPB")]
    # Chance findings only: of 6 subjects x 3 pairs, a few at most (each family is tested at 5 %).
    assert (free[(free.mass_a_g == 300) & (free.mass_b_g == 900)].significance != "NS").sum() <= 1
    assert (free.significance != "NS").sum() <= 3
    mixed = demo["mixed"]
    abpb = mixed[mixed.muscle == "AbPB"].set_index(["data", "term"])
    rhythm_slope = abpb.loc[("condition=rhythm", "mass_kg")]
    free_slope = abpb.loc[("condition=free", "mass_kg")]
    interaction = abpb.loc[("all conditions", "mass_kg:C(condition)[T.rhythm]")]
    assert rhythm_slope.p < 1e-6 and interaction.p < 1e-6
    assert abs(free_slope.estimate) < 0.2 * rhythm_slope.estimate


def test_adp_precontact_activity_does_not_follow_mass(demo):
    mixed = demo["mixed"]
    adp = mixed[(mixed.muscle == "AdP") & (mixed.term == "mass_kg")]
    assert (adp.p > 0.01).all()


def test_hold_load_and_safety_margin_match_the_truth(demo):
    grasps = demo["grasps"][~demo["grasps"].excluded]
    for mass, load in grasps.groupby("object_mass_g").hold_load_n.mean().items():
        assert load == pytest.approx(mass / 1000 * demo["truth"]["gravity_m_s2"] / 2, rel=0.03)  # Eq. 3.1
    assert grasps.safety_margin.median() == pytest.approx(1.4, rel=0.05)
    assert (grasps.peak_grip_n > grasps.hold_grip_n).all()


def _run_entry(truth: dict, subject: str, condition: str, run: int) -> dict:
    return next(r for r in truth["runs"] if (r["subject"], r["condition"], r["run"]) == (subject, condition, run))


# The runs with designed problems, and one plain run.
DESIGNED_RUNS = [("B", "rhythm", 1), ("C", "rhythm", 2), ("D", "free", 3), ("F", "rhythm", 5), ("A", "free", 6)]


def test_same_seed_gives_byte_identical_runs(demo, tmp_path):
    exclusions = demo_grasp.QC_EXCLUSIONS + demo_grasp.DATA_DEFECT_EXCLUSIONS
    for subject, condition, run in DESIGNED_RUNS:
        entry = _run_entry(demo["truth"], subject, condition, run)
        again = demo_grasp._write_run(tmp_path, subject, condition, run, entry["object_mass_g"], 0, exclusions)
        assert json.loads(json.dumps(again)) == entry
        assert (tmp_path / entry["file"]).read_bytes() == (demo["root"] / "raw" / entry["file"]).read_bytes()


@pytest.mark.slow
def test_same_seed_gives_byte_identical_study(demo, tmp_path):
    truth = demo_grasp.write(tmp_path, 0, data_defects=True)
    assert json.loads(json.dumps(truth)) == demo["truth"]
    for run in truth["runs"]:
        assert (tmp_path / run["file"]).read_bytes() == (demo["root"] / "raw" / run["file"]).read_bytes(), run["file"]


def test_another_seed_gives_other_data(demo, tmp_path):
    run = demo["truth"]["runs"][0]
    other = demo_grasp._write_run(tmp_path, run["subject"], run["condition"], run["run"], run["object_mass_g"], 1)
    assert other["onsets_s"] != run["onsets_s"]
    assert (tmp_path / run["file"]).read_bytes() != (demo["root"] / "raw" / run["file"]).read_bytes()


def test_default_demo_runs_have_no_contract_defects(demo, tmp_path):
    from pipeline.rawio import read_run

    for subject, condition, run in DESIGNED_RUNS:
        entry = _run_entry(demo["truth"], subject, condition, run)
        demo_grasp._write_run(tmp_path, subject, condition, run, entry["object_mass_g"], 0)
        recording = read_run(tmp_path / entry["file"])
        assert recording.errors == [], entry["file"]
    # ... while the data-defect variant carries exactly the designed ones, each a warning.
    for subject, condition, run in DESIGNED_RUNS[1:4]:
        recording = read_run(demo["root"] / "raw" / _run_entry(demo["truth"], subject, condition, run)["file"])
        assert [d.severity for d in recording.defects] == ["warning"], [str(d) for d in recording.defects]


@pytest.mark.slow
def test_default_demo_validates_clean(tmp_path):
    truth = demo_grasp.write(tmp_path, 0)
    _study_files(tmp_path, truth)
    _, defects, index = validate_study(tmp_path)
    assert [d for d in defects if d.severity == "error"] == [] and len(index) == 72
    assert {e["reason"] for e in truth["exclusions"]} == {"window before recording start", "saturation"}
