"""The report stage: pages, escaping, Table 3.2, QC, Methods, provenance, absent stages.

Inputs: a real MCAP study validated by the real ``fingergait stage validate``
plus hand-written stage outputs in the results contract's formats
(tests/report_study.py).  The HTML is checked with Python's own HTML parser
(an independent reader of what a browser would build), not by searching for
the strings the templates write.
"""
from __future__ import annotations

import base64
import hashlib
import io
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import report_study as study
from html_page import Page
from pipeline import methods
from pipeline.contract import BONFERRONI, PRECONTACT


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    raw, out = study.build(tmp)
    assert study.report(raw, out) == 0
    return raw, out


def page(out: Path, name: str) -> Page:
    return Page((out / "reports" / name).read_text(encoding="utf-8"))


def test_index_and_one_page_per_subject(built):
    raw, out = built
    names = sorted(p.name for p in (out / "reports").iterdir())
    assert names == ["index.html", "methods.md", "provenance.json", "sub-07.html", "sub-A.html"]


def test_hostile_strings_are_text_not_markup(built):
    raw, out = built
    for name in ("index.html", "sub-A.html", "sub-07.html"):
        parsed = page(out, name)
        tags = [t for t, _ in parsed.tags]
        assert "script" not in tags and "b" not in tags, name
        for tag, attrs in parsed.tags:
            assert not any(key.startswith("on") for key in attrs), (name, tag, attrs)
            if tag == "img":
                assert attrs["src"].startswith("data:image/"), (name, attrs["src"][:40])
        assert study.HOSTILE_NAME in parsed.all_text
    index = page(out, "index.html")
    for text in (study.HOSTILE_DESCRIPTION, study.HOSTILE_MUSCLE, study.HOSTILE_FINGER):
        assert text in index.all_text
    # The study name also reaches the <title> — as text.
    assert f"— {study.HOSTILE_NAME}" in index.all_text


def test_table_3_2_grid_shows_each_subjects_marks(built):
    raw, out = built
    grid = page(out, "index.html").table("AbPB · rhythm condition")
    header, *rows = grid["rows"]
    assert header == ["masses (g)", "Sub. 07", "Sub. A"]
    # Thesis order: adjacent pairs first, the widest last.
    assert [r[0] for r in rows] == ["300–600", "600–900", "300–900"]
    for row, titles in zip(rows, grid["titles"][1:]):
        a, b = (int(m) for m in row[0].split("–"))
        for subject, mark, title in zip(("07", "A"), row[1:], titles[1:]):
            expected_mark, expected_p = study.SIGNIFICANCE[(subject, a, b)]
            assert mark == expected_mark
            assert float(title.removeprefix("p = ")) == pytest.approx(expected_p, rel=1e-3)
    # A subject's page has only that subject's column.
    own = page(out, "sub-A.html").table("AbPB · rhythm condition")
    assert own["rows"][0] == ["masses (g)", "Sub. A"]


def _rows_with(parsed: Page, header_start: list[str]) -> list[list[str]]:
    for t in parsed.tables:
        if t["rows"] and t["rows"][0][:len(header_start)] == header_start:
            return t["rows"][1:]
    raise AssertionError(f"no table with header {header_start}")


def test_precontact_means_match_the_trials(built):
    raw, out = built
    rows = _rows_with(page(out, "index.html"), ["subject", "condition", "muscle", "300 g", "600 g", "900 g"])
    by_key = {(r[0], r[2]): r for r in rows}
    assert len(rows) == 4
    # report_study writes precontact_mean = 0.01 * mass / 300 + 0.001 * trial; A's run-1 trial 2 is excluded.
    for subject in study.SUBJECTS:
        for column, mass in enumerate(study.MASSES, start=3):
            values = [0.01 * mass / 300 + 0.001 * t for t in (1, 2) if not (subject == "A" and mass == 300 and t == 2)]
            sd = "—" if len(values) == 1 else f"{np.std(values, ddof=1):.4g}"
            assert by_key[(subject, "AbPB")][column] == f"{np.mean(values):.4g} ± {sd} ({len(values)}/2)"


def test_quality_control_lists_every_defect_exclusion_rejection_and_note(built):
    raw, out = built
    index = page(out, "index.html").all_text
    assert "missing reference channel 'thumb'" in index
    exclusions = _rows_with(page(out, "index.html"), ["subject", "condition", "object_mass_g", "run", "trial", "muscle"])
    assert sorted((r[0], r[5], r[-1]) for r in exclusions) == sorted(
        [("A", m, "gap in the pre-contact window") for m in ("AbPB", study.HOSTILE_MUSCLE)])
    rejected = _rows_with(page(out, "index.html"), ["subject", "condition", "run", "cycle", "start_s", "duration_s"])
    assert [(r[0], r[3], r[-1]) for r in rejected] == [("A", "3", "duration 0.900 s outside [0.7, 0.8] s")]
    own_a, own_07 = page(out, "sub-A.html").all_text, page(out, "sub-07.html").all_text
    assert "QC-NOTE-A channel flat" in index
    assert "Excluded rows of derived/grasp/grasps.csv (1)" in index and "GRASP-EXCLUDED" in own_07
    assert "GRASP-EXCLUDED" not in own_a.split("Quality control")[-1]
    assert "07_d65: fit failed: CPG-FAILED no oscillation" in index
    assert "A_d65: pattern_error_vs_human: SIM-NOTE two cycles only" in index and "SIM-NOTE" in own_a
    # Each subject's page has its own QC only.
    own_a, own_07 = page(out, "sub-A.html").all_text, page(out, "sub-07.html").all_text
    assert "missing reference channel" in own_07 and "missing reference channel" not in own_a
    assert "QC-NOTE-A" in own_a and "QC-NOTE-A" not in own_07


def test_quality_control_classifies_the_raw_data_findings_as_validate_does(built):
    """The report's QC shows each finding of qc.json under its severity (docs/results.md), with the
    same counts as ``fingergait validate`` prints: the error (07's missing reference channel), the
    warning (A's null EMG, at its time from the run's first sample) and the note (an unknown topic)."""
    raw, out = built
    index = page(out, "index.html")
    assert "Findings in the raw data (1 errors, 1 warnings, 1 notes)" in index.all_text
    classes = [attrs.get("class") for tag, attrs in index.tags if tag == "li" and attrs.get("class", "").startswith("finding-")]
    assert sorted(classes) == ["finding-error", "finding-note", "finding-warning"]
    text = index.all_text
    assert ("warning: sub-A/sub-A_task-grasp_acq-rhythm_run-02.mcap · /emg t=1.500000 s: 10 non-finite sample values"
            in text)
    assert "note: sub-A/sub-A_task-rotate_acq-d65_run-01.mcap · /camera: unknown topic, ignored" in text
    assert "error: sub-07/sub-07_task-rotate_acq-d65_run-01.mcap · /fsr: missing reference channel 'thumb'" in text
    assert "in the raw data 1 errors, 1 warnings, 1 notes" in text  # the study summary's counts
    validated = study.fingergait(["validate", str(raw)])
    assert validated == 1  # the error; the summary line counts the same (test_validate checks its format)
    own_a = page(out, "sub-A.html").all_text
    assert "Findings in the raw data (0 errors, 1 warnings, 1 notes)" in own_a


def test_methods_text_comes_from_the_settings_used(built):
    raw, out = built
    text = (out / "reports" / "methods.md").read_text(encoding="utf-8")
    # grasp's methods.json (seniam chain, design order 2) and params defaults for the band and envelope.
    assert "band-pass filtered with a Butterworth filter 20–450 Hz" in text
    assert "design order 2, effective order 4" in text
    assert "low-pass at 6 Hz" in text
    assert "0.4 s before contact onset" in text
    assert "Bonferroni-adjusted" in text
    assert "recorded at 2000 Hz" in text  # the EMG rate from recordings.csv
    # contact: the sentence about the recorded data, then those from the settings its methods.json records.
    assert "at 50 Hz" in text and "Cycles were cut at the touch onsets of the thumb" in text
    assert "cycles lasting 0.7–0.8 s were kept" in text
    assert "Each typical pattern was fitted by a Matsuoka oscillator network" in text
    assert "found with CMA-ES (the cma package)" in text  # the optimizer the fit files name
    # The simulation stages' parameters (the results contract's defaults: 3.0 N from 25.0 to 26.5 s).
    assert "A vertical external force of 3 N was applied to the object from 25 to 26.5 s" in text
    assert "(k_s = 2, s_min = -0.3 N)" in text  # from the settings disturbance.json records, over the defaults
    assert "cylinders of 50, 60 and 75 mm were rotated" in text
    assert "Methods" in page(out, "index.html").all_text


def test_methods_follow_changed_parameters():
    facts = {"muscles": ["AbPB"], "emg_rate_hz": [1000.0], "masses_g": [165.0, 330.0]}
    thesis = methods.grasp_text({"chain": "thesis", "design_order": 3, "thesis_lowpass_hz": 25.0,
                                 "remove_dc": False, "adjust": "holm", "precontact_window_s": 0.25}, facts)
    text = " ".join(thesis)
    assert "low-pass filtered with a Butterworth filter at 25 Hz" in text
    assert "design order 3, effective order 6" in text
    assert "Holm-adjusted" in text and "(165 and 330 g)" in text and "0.25 s before" in text
    assert text.startswith("The raw EMG")  # no DC removal sentence when remove_dc is false
    # Absent settings are left out, never invented.
    assert methods.fingertip_text({}, {}) == [] and methods.disturbance_text({}, {}) == []
    assert "3 N" in " ".join(methods.disturbance_text({"force_n": 3.0, "start_s": 25.0, "end_s": 26.5}, {}))


def test_figures_are_embedded_downscaled_and_limited(built, tmp_path):
    from PIL import Image

    raw, out = built
    images = [a for t, a in page(out, "index.html").tags if t == "img"]
    widths = []
    for attrs in images:
        data = base64.b64decode(attrs["src"].split(",", 1)[1])
        with Image.open(io.BytesIO(data)) as image:
            widths.append(image.width)
            assert (image.width, image.height) == (int(attrs["width"]), int(attrs["height"]))
    # table_3_2.png is 1600 px wide: downscaled to the default 1200; the 600 px figures are kept as they are.
    assert max(widths) == 1200 and 600 in widths
    # A params file limits the figures per section; the rest are named.
    params = tmp_path / "params.yaml"
    params.write_text("report:\n  max_figures_per_section: 1\n  figure_max_width_px: 300\n", encoding="utf-8")
    copy = tmp_path / "out"
    shutil.copytree(out / "derived", copy / "derived")
    assert study.report(raw, copy, params) == 0
    limited = page(copy, "index.html")
    assert all(int(a["width"]) <= 300 for t, a in limited.tags if t == "img")
    # grasp has three figures: one embedded (its caption names the file), two listed by name.
    assert limited.all_text.count("derived/grasp/figures/") == 1
    assert "2 more figures not embedded here" in limited.all_text
    # The size sweep's figures (one per case, not per subject) are all shown whatever the limit.
    assert limited.all_text.count("derived/size_sweep/figures/") == 3
    assert (copy / "reports" / "index.html").stat().st_size < (out / "reports" / "index.html").stat().st_size


def test_simulation_runs_show_filmstrip_on_the_index_and_everything_on_the_subject_page(built):
    raw, out = built
    index, own = page(out, "index.html").all_text, page(out, "sub-A.html").all_text
    assert "derived/sim/A_d65/figures/filmstrip.png" in index and "derived/sim/A_d65/figures/rotation.png" not in index
    assert "derived/sim/A_d65/figures/filmstrip.png" in own and "derived/sim/A_d65/figures/rotation.png" in own
    assert "human and simulated pattern of A d65" in (out / "reports" / "sub-A.html").read_text(encoding="utf-8")
    metrics = _rows_with(page(out, "index.html"), ["subject", "condition", "sim_duration_s", "rotation_rad"])
    assert metrics == [["A", "d65", "30", "4.2", "0.11", "no", "0.05", "0.12"]]
    disturbance = _rows_with(page(out, "index.html"), ["run", "dropped", "rotation_rate_before_rad_s"])
    assert [r[:4] for r in disturbance] == [["with feedback", "no", "0.2", "0.01"], ["without feedback", "yes", "0.2", "0.15"],
                                            ["undisturbed", "no", "—", "—"]]  # Figs. 5.6/5.7: no push, no rates
    # The phase map is a table of its own (one row per push onset), not part of the JSON view.
    phase_map = _rows_with(page(out, "index.html"), ["start_s", "after_cycle_start_s", "contact_fingers_at_onset"])
    assert [r[:4] for r in phase_map] == [["25", "0.5", "thumb index middle", "no"], ["27", "2.5", "thumb ring", "yes"]]
    assert "Fig. 5.8 reproduced at 1 of 2 onsets; object lost at 1 with the feedback and 0 without." in index
    assert "<th>phase_map</th>" not in (out / "reports" / "index.html").read_text(encoding="utf-8")
    sweep = _rows_with(page(out, "index.html"), ["motion", "diameter_mm", "cycle_period_s"])
    assert [r[:3] for r in sweep] == [["rotate", "50", "6.8"], ["rotate", "75", "6.3"], ["lift", "50", "6.5"]]


def test_contact_and_cpg_results_compact_on_the_index_full_on_the_subject_page(built):
    raw, out = built
    overview = _rows_with(page(out, "index.html"), ["subject", "condition", "duty (typical)", "switching pattern"])
    assert overview == [["A", "d65", "thumb 0.5", "{thumb, ring} → {thumb, index}", "no"]]
    own = page(out, "sub-A.html")
    fingers = _rows_with(own, ["finger", "duty (typical)", "duty (cycles mean)"])
    assert fingers == [["thumb", "0.5", "0.49", "0.02", "4", "0", "0.98", "0.03"]]
    assert _rows_with(own, ["rule", "touch", "release", "release_lag_phase", "holds"]) == [
        ["thumb>ring", "thumb", "ring", "0.25", "no"]]
    assert "period 0.81 s · pattern_error 0.05 · reached from every start: yes" in page(out, "index.html").all_text
    weights = own.table("Inhibitory weights aij (row i receives from column j)")
    assert weights["rows"][0] == ["", "thumb", "index", "middle", "ring"]
    assert weights["rows"][1] == ["thumb", "0", "2.1", "0", "0.3"]


def test_every_link_points_to_a_page_or_anchor_that_exists(built):
    raw, out = built
    for name in ("index.html", "sub-A.html", "sub-07.html"):
        parsed = page(out, name)
        ids = {a["id"] for _, a in parsed.tags if "id" in a}
        hrefs = [a["href"] for t, a in parsed.tags if t == "a"]
        assert hrefs
        for href in hrefs:
            target, _, anchor = href.partition("#")
            assert (out / "reports" / (target or name)).is_file(), (name, href)
            if anchor:
                target_ids = ids if not target else {a["id"] for _, a in page(out, target).tags if "id" in a}
                assert anchor in target_ids, (name, href)
        assert not [a for t, a in parsed.tags if t in ("link", "script", "iframe", "object", "embed")]


def test_study_summary_gives_each_stages_headline(built):
    raw, out = built
    rows = {r[0]: r for r in _rows_with(page(out, "index.html"), ["stage", "outputs", "status", "results"])}
    assert rows["validate"][2:] == ["present", "8 runs; 1 errors, 1 warnings, 1 notes"]
    # 24 grasp × muscle rows of which A's run-1 trial 2 (both muscles); 8 of the 12 tests are * or **.
    assert rows["grasp"][3] == "24 grasp × muscle values, 2 excluded; 8 of 12 pairwise tests significant"
    assert rows["contact"][3] == "5 cycles, 4 kept; 1 typical patterns"
    assert rows["cpg"][3] == "1 fitted networks, pattern_error ≤ 0.05"
    assert rows["fingertip"][3] == "1 runs, 0 dropped the object, pattern_error_vs_human ≤ 0.12"
    assert rows["disturbance"][3] == ("with feedback: held; without feedback: dropped; Fig. 5.8 reproduced at 25 s, "
                                      "at 1 of 2 onsets over a cycle")
    assert rows["size_sweep"][3] == "3 motion × diameter cases"


def test_stages_not_run_are_said_so(tmp_path):
    raw = study.write_raw(tmp_path / "raw")
    out = tmp_path / "out"
    assert study.report(raw, out) == 0  # nothing under derived/ at all
    text = page(out, "index.html").all_text
    for stage in ("validate", "grasp", "contact", "cpg", "fingertip / disturbance / size_sweep"):
        assert f"Stage {stage} not run" in text
    assert sorted(p.name for p in (out / "reports").glob("*.html")) == ["index.html"]
    # Only some stages: the others still say so, the present ones do not.
    assert study.fingergait(["stage", "validate", "--raw", str(raw), "--out", str(out)]) == 0
    study.write_cpg(out / "derived")
    assert study.report(raw, out) == 0
    text = page(out, "index.html").all_text
    assert "Stage validate not run" not in text and "Stage cpg not run" not in text
    assert "Stage grasp not run" in text and "Stage contact not run" in text
    assert "pattern_error" in text and sorted(p.name for p in (out / "reports").glob("*.html")) == [
        "index.html", "sub-07.html", "sub-A.html"]


def test_degenerate_outputs_render_with_their_qc(tmp_path):
    """Zero grasps, every cycle rejected, no kept cycle, no fit: headers-only tables and empty summaries."""
    from PIL import Image

    raw, out = study.build(tmp_path, stages=())
    derived = out / "derived"
    (derived / "grasp").mkdir(parents=True)
    # Header only, as the grasp stage writes a table without rows.
    for name, table in (("precontact.csv", PRECONTACT), ("bonferroni.csv", BONFERRONI)):
        (derived / "grasp" / name).write_text(",".join(table.columns) + "\n", encoding="utf-8")
    (derived / "contact").mkdir()
    (derived / "contact" / "cycles.csv").write_text(
        "subject,condition,run,cycle,start_s,duration_s,kept,exclusion_reason\n"
        'A,d65,1,1,0.5,1.5,False,"duration 1.500 s outside [0.7, 0.8] s"\n'
        'A,d65,1,2,2.0,0.3,False,"duration 0.300 s outside [0.7, 0.8] s"\n',
        encoding="utf-8")
    (derived / "contact" / "typical_patterns.csv").write_text(
        "subject,condition,finger,onset_phase,offset_phase,n_cycles\n", encoding="utf-8")
    (derived / "contact" / "summary.json").write_text(json.dumps({"groups": [
        {"subject": "A", "condition": "d65", "n_cycles": 2, "n_kept": 0, "pattern": None, "duty_factor": None,
         "onset_phase": None, "switching": None, "rules": None, "rules_hold": None}],
        "qc": [{"file": "sub-A/x.mcap", "where": "/fsr", "problem": "every cycle rejected: 2 cycles"}]}),
        encoding="utf-8")
    (derived / "cpg_fits").mkdir()
    (derived / "cpg_fits" / "summary.json").write_text(json.dumps(
        {"fits": [], "n_fits": 0, "qc": [{"subject": "A", "text": "A_d65: fit failed: no typical pattern"}]}),
        encoding="utf-8")
    # A palette PNG wider than the limit (the resize must convert it first).
    (derived / "contact" / "figures").mkdir()
    Image.new("P", (2000, 100), 3).save(derived / "contact" / "figures" / "palette.png")
    assert study.report(raw, out) == 0
    index = page(out, "index.html")
    text = index.all_text
    assert "Stage grasp not run" not in text and "Stage contact not run" not in text
    assert "No Bonferroni tests" in text and "No trial was excluded" in text
    assert "Rejected cycles (2)" in text and "every cycle rejected: 2 cycles" in text
    assert "duration 1.500 s outside [0.7, 0.8] s" in text and "duration 0.300 s outside [0.7, 0.8] s" in text
    assert "No fitted networks" in text and "A_d65: fit failed: no typical pattern" in text
    assert [a["width"] for t, a in index.tags if t == "img"] == ["1200"]


def test_unreadable_outputs_become_qc_notes(tmp_path):
    raw, out = study.build(tmp_path, stages=("grasp", "cpg"))
    (out / "derived" / "cpg" / "A_d65.json").write_text("{not json", encoding="utf-8")
    (out / "derived" / "grasp" / "figures" / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    (out / "derived" / "grasp" / "bonferroni.csv").write_text("subject,condition\nA,rhythm\n", encoding="utf-8")
    precontact = out / "derived" / "grasp" / "precontact.csv"
    precontact.write_text(precontact.read_text(encoding="utf-8").replace(",300,", ",heavy,", 1), encoding="utf-8")
    (out / "derived" / "contact").mkdir()
    (out / "derived" / "contact" / "typical_patterns.csv").write_text(
        "subject,condition,finger,onset_phase,offset_phase,n_cycles\nA,d65,thumb,x,0.5,many\nA,d65,index,0.2,0.6,\n",
        encoding="utf-8")
    assert study.report(raw, out) == 0
    text = page(out, "index.html").all_text
    assert "derived/cpg/A_d65.json (cpg): not readable JSON" in text
    assert "grasp/figures/broken.png (report): figure not readable" in text
    assert "derived/grasp/bonferroni.csv (grasp): missing columns" in text
    assert "derived/grasp/precontact.csv (grasp): column object_mass_g: 1 values are not numbers" in text
    assert "typical_patterns.csv (contact): column onset_phase: 1 values are not numbers" in text
    assert "typical pattern of A d65" in (out / "reports" / "index.html").read_text(encoding="utf-8")


def test_rerun_is_byte_identical_and_drops_pages_of_vanished_subjects(built, tmp_path, monkeypatch):
    raw, out = built
    # Provenance names the checkout's commit, which other work may move between two runs here:
    # point it at a folder outside any git checkout so both runs see the same ("unknown").
    monkeypatch.setattr("pipeline.report.REPO_ROOT", tmp_path)
    shutil.copytree(out / "derived", tmp_path / "out" / "derived")
    out = tmp_path / "out"
    assert study.report(raw, out) == 0
    before = {p.name: p.read_bytes() for p in (out / "reports").iterdir()}
    assert study.report(raw, out) == 0
    assert {p.name: p.read_bytes() for p in (out / "reports").iterdir()} == before
    stale = out / "reports" / "sub-Z.html"
    stale.write_text("old", encoding="utf-8")
    assert study.report(raw, out) == 0
    assert not stale.exists()


def test_provenance_hashes_params_packages_and_commit(built, tmp_path):
    raw, out = built
    record = json.loads((out / "reports" / "provenance.json").read_text(encoding="utf-8"))
    files = sorted(p for p in raw.rglob("*") if p.is_file())
    # sha256sum (coreutils) is a second implementation of the hash.
    listed = subprocess.run(["sha256sum", *map(str, files)], capture_output=True, text=True, check=True).stdout
    expected = {Path(line.split(None, 1)[1].strip()).relative_to(raw).as_posix(): line.split()[0]
                for line in listed.splitlines()}
    assert record["inputs"]["raw"] == expected
    assert record["derived"]["grasp/precontact.csv"] == hashlib.sha256(
        (out / "derived" / "grasp" / "precontact.csv").read_bytes()).hexdigest()
    # The checkout's commit (other work may have moved HEAD since, so: a commit of this repository).
    repo = Path(__file__).parents[1]
    if (repo / ".git").exists():
        assert len(record["git"]["commit"]) == 40 and record["git"]["dirty"] in (True, False)
        kind = subprocess.run(["git", "-C", str(repo), "cat-file", "-t", record["git"]["commit"]],
                              capture_output=True, text=True).stdout.strip()
        assert kind == "commit"
    else:
        assert record["git"] == {"commit": "unknown", "dirty": None}
    assert record["packages"]["numpy"] == np.__version__
    assert record["params"]["validate"] == {"strict": False}
    assert record["params"]["report"]["max_figures_per_section"] == 8
    assert record["inputs"]["params_file"] == {"name": "defaults", "sha256": None}


def test_report_on_the_outputs_of_the_real_stages(tmp_path):
    """The validate, grasp and contact stages run on a clean study; the report shows what they wrote."""
    raw = study.write_raw(tmp_path / "raw", hostile=False)
    out = tmp_path / "out"
    for stage in ("validate", "grasp", "contact"):
        assert study.fingergait(["stage", stage, "--raw", str(raw), "--out", str(out)]) == 0, stage
    assert study.report(raw, out) == 0
    index = page(out, "index.html")
    text = index.all_text
    assert "Stage cpg not run" in text
    assert "Stage grasp not run" not in text
    grid = index.table("AbPB · rhythm condition")
    assert grid["rows"][0] == ["masses (g)", "Sub. 07", "Sub. A"]
    assert all(cell in ("**", "*", "NS", "—") for row in grid["rows"][1:] for cell in row[1:])
    assert "Surface EMG of AbPB and AdP was recorded at 2000 Hz" in text
    assert "Stage contact not run" not in text
    assert [t for t, a in index.tags if t == "svg" and "typical pattern of A d65" in a.get("aria-label", "")]
    assert "Force-sensing resistors on the thumb, index, middle and ring fingertips were sampled at 50 Hz" in text


@pytest.mark.parametrize("phase_map", [None, {"rows": [{"start_s": 25.0}]}, {"onsets": 2, "reproduced": 1,
                                       "dropped_with_feedback": 1, "dropped_without_feedback": 0, "rows": []}],
                         ids=["absent", "counts_missing", "rows_empty"])
def test_a_disturbance_without_a_usable_phase_map_still_reports(tmp_path, phase_map):
    """Older or hand-edited disturbance.json: no phase map, or one the report cannot lay out as a table
    (the page then keeps it in the JSON view, and the headline leaves the onsets out)."""
    raw, out = study.build(tmp_path)
    path = out / "derived" / "sim" / "disturbance.json"
    content = json.loads(path.read_text())
    content.pop("phase_map")
    if phase_map is not None:
        content["phase_map"] = phase_map
    path.write_text(json.dumps(content))
    assert study.report(raw, out) == 0
    index = page(out, "index.html")
    with pytest.raises(AssertionError, match="no table"):
        _rows_with(index, ["start_s", "after_cycle_start_s"])
    rows = {r[0]: r for r in _rows_with(index, ["stage", "outputs", "status", "results"])}
    assert rows["disturbance"][3] == "with feedback: held; without feedback: dropped; Fig. 5.8 reproduced at 25 s"
    assert "The push at" not in index.all_text
    assert ("<th>phase_map</th>" in (out / "reports" / "index.html").read_text(encoding="utf-8")) == (phase_map is not None)


def test_methods_state_the_hand_facing_the_grasp_forces_and_the_fingertip_feedback():
    sweep = " ".join(methods.size_sweep_text({"min_normal_force_n": 2.0, "friction_safety": 1.4,
                                              "lift_diameters_mm": [50.0]}, {}))
    assert "facing down to rotate and slide and facing up to lift" in sweep
    assert "at least 2 N normal force each, friction cones of μ/1.4" in sweep and "Appendix B" in sweep
    assert "Eq. 5.4 was on" in " ".join(methods.fingertip_text({"feedback": True, "duration_s": 60.0}, {}))
    assert "Eq. 5.4 was off" in " ".join(methods.fingertip_text({"feedback": False, "duration_s": 60.0}, {}))
