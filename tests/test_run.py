"""`fingergait run` end to end through the real CLI on a small study cut from the demo:
every contract table exists with its columns, the report is written, and a second run with
--jobs 2 gives the same bytes (results.md; issue 9's determinism, issue 7's workers)."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from small_study import TINY_PARAMS, cut_study, demo_study, session_folder

PRECONTACT = ["subject", "condition", "object_mass_g", "run", "trial", "muscle", "contact_onset_s",
              "precontact_mean", "excluded", "exclusion_reason"]
BONFERRONI = ["subject", "condition", "muscle", "mass_a_g", "mass_b_g", "n_a", "n_b", "mean_a", "mean_b", "sd_a",
              "sd_b", "mse", "df", "t", "p", "p_bonferroni", "significance"]
CYCLES = ["subject", "condition", "run", "cycle", "start_s", "duration_s", "kept"]
PATTERNS = ["subject", "condition", "finger", "onset_phase", "offset_phase", "n_cycles"]
CPG_KEYS = {"tau", "tau_prime", "beta", "u0", "weights", "neuron_fingers", "period_s", "pattern", "pattern_error"}
METRICS = {"sim_duration_s", "rotation_rad", "rotation_rad_per_cycle", "dropped", "max_tilt_rad",
           "pattern_error_vs_human"}
DISTURBANCE = {"dropped", "rotation_rate_before_rad_s", "rotation_rate_during_rad_s", "rotation_rate_after_rad_s",
               "max_displacement_m"}
SWEEP = ["motion", "diameter_mm", "cycle_period_s", "contact_period_s", "noncontact_period_s", "n_cycles", "dropped"]


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    """Subject A (all grasp runs and its rotate run) and subject B (rotate only) of the demo, read only."""
    def build(folder: Path) -> None:
        study = cut_study(folder / "study", demo_study(tmp_path_factory, 3))
        (folder / "tiny.yaml").write_text(yaml.safe_dump(TINY_PARAMS))
        for path in study.rglob("*"):  # read-only, as a lab's archive would be
            path.chmod(path.stat().st_mode & ~0o222)

    folder = session_folder(tmp_path_factory, "run-study", build)
    return folder / "study", folder / "tiny.yaml"


def _snapshot(folder: Path) -> dict:
    """Bytes, modification and status-change times of every file: root ignores write bits,
    so the raw folder's safety is checked by comparing snapshots."""
    return {p.relative_to(folder).as_posix(): (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_ctime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _run(study, params, out, jobs):
    result = subprocess.run([sys.executable, "-m", "fingergait.cli", "run", str(study), "--out", str(out),
                             "--params", str(params), "--jobs", str(jobs)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def _derived_files(out: Path) -> dict[str, bytes]:
    """Every result file: derived/ and reports/ (not timings/, the machine's speed)."""
    return {p.relative_to(out).as_posix(): p.read_bytes()
            for folder in ("derived", "reports") for p in sorted((out / folder).rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def two_runs(small_study, tmp_path_factory):
    """The study run with one job, then with two; built once per test session (the tests of this
    module run on either xdist worker)."""
    study, params = small_study

    def build(folder: Path) -> None:
        before = _snapshot(study)
        result = _run(study, params, folder / "run1", jobs=1)
        _run(study, params, folder / "run2", jobs=2)
        assert _snapshot(study) == before, "the pipeline touched the raw data"
        (folder / "run1.stdout").write_text(result.stdout)

    folder = session_folder(tmp_path_factory, "two-runs", build)
    return folder / "run1", folder / "run2", (folder / "run1.stdout").read_text()


def test_run_prints_the_report_path_last(two_runs):
    first, _, stdout = two_runs
    assert stdout.strip().splitlines()[-1] == str(first / "reports" / "index.html")
    html = (first / "reports" / "index.html").read_text()
    assert "<html" in html and "sub-A" in html


def test_contract_tables_have_their_columns(two_runs):
    derived = two_runs[0] / "derived"
    precontact = pd.read_csv(derived / "grasp" / "precontact.csv")
    assert list(precontact.columns[:len(PRECONTACT)]) == PRECONTACT
    assert set(precontact["muscle"]) == {"AbPB", "AdP"} and set(precontact["subject"].astype(str)) == {"A"}
    bonferroni = pd.read_csv(derived / "grasp" / "bonferroni.csv")
    assert set(BONFERRONI) <= set(bonferroni.columns)
    # 2 conditions x 2 muscles x 3 pairs of masses for subject A
    assert len(bonferroni) == 12 and (bonferroni["mass_a_g"] < bonferroni["mass_b_g"]).all()
    assert set(bonferroni["significance"]) <= {"**", "*", "NS"}
    # results.md's columns first; the stage adds exclusion_reason (its decision, which the report shows).
    assert list(pd.read_csv(derived / "contact" / "cycles.csv").columns) == CYCLES + ["exclusion_reason"]
    patterns = pd.read_csv(derived / "contact" / "typical_patterns.csv")
    assert list(patterns.columns) == PATTERNS and set(patterns["subject"]) == {"A", "B"}
    for key in ("A_d65", "B_d65"):
        fit = json.loads((derived / "cpg" / f"{key}.json").read_text())
        assert CPG_KEYS <= set(fit)
        metrics = json.loads((derived / "sim" / key / "metrics.json").read_text())
        assert METRICS <= set(metrics)
        # the same network on the Allegro hand (robot_hand): the fingertip run's keys and its rate
        on_hand = derived / "robot_hand" / "allegro_right" / key
        assert METRICS | {"rotation_rate_rad_s"} <= set(json.loads((on_hand / "metrics.json").read_text()))
        assert (on_hand / "fsr.mcap").is_file() and (on_hand / "figures" / "filmstrip.png").is_file()
    disturbance = json.loads((derived / "sim" / "disturbance.json").read_text())
    for run in ("with_feedback", "without_feedback"):
        assert DISTURBANCE <= set(disturbance[run])
    sweep = pd.read_csv(derived / "sim" / "size_sweep.csv")
    assert set(SWEEP) <= set(sweep.columns)
    assert {("rotate", 50.0), ("lift", 50.0)} == set(zip(sweep["motion"], sweep["diameter_mm"]))


def test_second_run_with_two_workers_gives_the_same_bytes(two_runs):
    first, second, _ = two_runs
    a, b = _derived_files(first), _derived_files(second)
    assert a.keys() == b.keys()
    # Every file, the simulation metrics included (their wall-clock timing is written apart, in timings/).
    assert [name for name in a if a[name] != b[name]] == []


def test_concurrent_run_raises_the_first_failure_names_the_others_and_skips_their_dependents(tmp_path, monkeypatch):
    """fingergait.run with two jobs, on stand-in stages that record what ran: grasp and cpg fail;
    grasp's error (first in pipeline order) is raised, cpg's is named on the log, and the stage
    that waits for cpg (fingertip) and the report never start; disturbance, driven by a thesis
    network, needs nothing of cpg and runs."""
    import io
    import types

    from fingergait import run as run_module
    from pipeline.stage import StageContext

    ran = []

    def stage(name):
        def run(context):
            ran.append(name)
            if name in ("grasp", "cpg"):
                raise ValueError(f"{name} broke")
        return types.SimpleNamespace(run=run)

    monkeypatch.setattr(run_module, "stage_module", stage)
    log = io.StringIO()
    context = StageContext(raw=tmp_path, out=tmp_path, jobs=2)
    with pytest.raises(ValueError, match="grasp broke"):
        run_module.run_all(context, log)
    assert sorted(ran) == ["contact", "cpg", "disturbance", "grasp", "size_sweep", "validate"]
    assert "fingergait: stage cpg failed too: ValueError: cpg broke" in log.getvalue().splitlines()


# --------------------------------------------------------------------------- the report on this run's outputs
def _shows(cell: str, text: str) -> bool:
    """A report cell shows a CSV field: numbers to 4 significant digits, missing as a dash, booleans yes/no."""
    if text in ("", "nan"):
        return cell in ("—", "")
    if text in ("True", "False"):
        return cell == ("yes" if text == "True" else "no")
    try:
        value = float(text)
    except ValueError:
        return cell == text
    try:
        return math.isclose(float(cell), value, rel_tol=5e-4, abs_tol=1e-12)
    except ValueError:
        return False


def _shows_value(cell: str, value) -> bool:
    if isinstance(value, list):
        return cell == ", ".join(str(v) for v in value)
    if isinstance(value, bool):
        return cell == ("yes" if value else "no")
    return _shows(cell, "" if value is None else str(value))


def _page(out: Path, name: str):
    from html_page import Page
    return Page((out / "reports" / name).read_text(encoding="utf-8"))


def _tables_headed(page, columns: list[str]) -> list[list[list[str]]]:
    return [t["rows"][1:] for t in page.tables if t["rows"] and t["rows"][0] == columns]


# Derived CSVs each page shows whole (a subject page: that subject's rows).
SHOWN_CSVS = {"index.html": ("validate/recordings.csv", "grasp/bonferroni.csv", "grasp/grasps.csv",
                             "contact/typical_patterns.csv", "sim/size_sweep.csv"),
              "sub-A.html": ("validate/recordings.csv", "grasp/bonferroni.csv", "grasp/grasps.csv",
                             "grasp/precontact.csv", "contact/typical_patterns.csv")}


@pytest.mark.parametrize("name", sorted(SHOWN_CSVS))
def test_report_tables_hold_the_derived_csvs_rows(two_runs, name):
    out = two_runs[0]
    page = _page(out, name)
    for csv in SHOWN_CSVS[name]:
        frame = pd.read_csv(out / "derived" / csv, dtype=str, keep_default_na=False)
        if name.startswith("sub-"):
            frame = frame[frame.subject == name[4:-5]]
        tables = _tables_headed(page, list(frame.columns))
        assert len(tables) == 1, (name, csv)
        rows = tables[0]
        assert len(rows) == len(frame) > 0, (name, csv)
        for row, (_, expected) in zip(rows, frame.iterrows()):
            assert all(_shows(c, t) for c, t in zip(row, expected)), (name, csv, row, list(expected))


def test_report_summaries_are_the_derived_numbers_recomputed(two_runs):
    out = two_runs[0]
    derived = out / "derived"
    index, own = _page(out, "index.html"), _page(out, "sub-A.html")
    # Pre-contact EMG per mass: mean ± SD (kept/all) of precontact.csv, recomputed here.
    precontact = pd.read_csv(derived / "grasp" / "precontact.csv")
    (summary,) = _tables_headed(index, ["subject", "condition", "muscle", "300 g", "600 g", "900 g"])
    assert len(summary) == 4
    for subject, condition, muscle, *cells in summary:
        for mass, cell in zip((300, 600, 900), cells):
            trials = precontact[(precontact.subject.astype(str) == subject) & (precontact.condition == condition)
                                & (precontact.muscle == muscle) & (precontact.object_mass_g == mass)]
            kept = trials[~trials.excluded].precontact_mean
            mean, sd, counts = cell.replace("±", " ").split()
            assert _shows(mean, str(kept.mean())) and _shows(sd, str(kept.std(ddof=1))), cell
            assert counts == f"({len(kept)}/{len(trials)})"
    # Table 3.2 grids: each cell is the pair's significance in bonferroni.csv, its title the adjusted p.
    bonferroni = pd.read_csv(derived / "grasp" / "bonferroni.csv")
    for row in bonferroni.itertuples():
        grid = index.table(f"{row.muscle} · {row.condition} condition")
        pair = f"{row.mass_a_g:g}–{row.mass_b_g:g}"
        (k,) = [k for k, cells in enumerate(grid["rows"]) if cells[0] == pair]
        assert grid["rows"][k][1] == row.significance
        assert _shows(grid["titles"][k][1].removeprefix("p = "), str(row.p_bonferroni))
    # Cycles per subject and condition, from cycles.csv.
    cycles = pd.read_csv(derived / "contact" / "cycles.csv")
    (shown,) = _tables_headed(index, ["subject", "condition", "cycles", "kept", "mean_kept_duration_s",
                                      "sd_kept_duration_s"])
    assert [r[0] for r in shown] == ["A", "B"]
    for subject, condition, n, kept, mean, sd in shown:
        mine = cycles[(cycles.subject == subject) & (cycles.condition == condition)]
        durations = mine[mine.kept].duration_s
        assert (int(n), int(kept)) == (len(mine), len(durations)) and len(durations) > 0
        assert _shows(mean, str(durations.mean())) and _shows(sd, str(durations.std(ddof=1)))
    # Rules on the subject page: contact/summary.json's.
    contact_summary = json.loads((derived / "contact" / "summary.json").read_text())
    group = next(g for g in contact_summary["groups"] if g["subject"] == "A")
    (rules,) = _tables_headed(own, ["rule", "touch", "release", "release_lag_phase", "holds"])
    assert len(rules) == len(group["rules"]) > 0
    for shown_rule, rule in zip(rules, group["rules"]):
        assert all(_shows_value(c, rule[k]) for c, k in zip(shown_rule, ("rule", "touch", "release",
                                                                          "release_lag_phase", "holds")))


def test_report_shows_each_fit_and_simulation_as_written(two_runs):
    out = two_runs[0]
    derived = out / "derived"
    index, own = _page(out, "index.html"), _page(out, "sub-A.html")
    fit = json.loads((derived / "cpg" / "A_d65.json").read_text())
    weights = own.table("Inhibitory weights aij (row i receives from column j)")["rows"]
    assert weights[0] == ["", *fit["neuron_fingers"]]
    for shown, row, finger in zip(weights[1:], fit["weights"], fit["neuron_fingers"]):
        assert shown[0] == finger and all(_shows_value(c, w) for c, w in zip(shown[1:], row))
    assert f"pattern_error {float(fit['pattern_error']):.4g}" in index.all_text
    columns = ["subject", "condition", *SIM_COLUMNS]
    (metrics,) = _tables_headed(index, columns)
    assert [r[:2] for r in metrics] == [["A", "d65"], ["B", "d65"]]
    for row in metrics:
        written = json.loads((derived / "sim" / f"{row[0]}_{row[1]}" / "metrics.json").read_text())
        assert all(_shows_value(c, written[k]) for c, k in zip(row[2:], SIM_COLUMNS)), (row, written)
    disturbance = json.loads((derived / "sim" / "disturbance.json").read_text())
    (table,) = [t["rows"] for t in index.tables if t["rows"] and t["rows"][0][:2] == ["run", "dropped"]]
    assert [row[0] for row in table[1:]] == ["with feedback", "without feedback", "undisturbed"]
    for row in table[1:]:
        written = disturbance[row[0].replace(" ", "_")]
        assert all(_shows_value(c, written[k]) for c, k in zip(row[1:], table[0][1:]) if k in written), row


SIM_COLUMNS = ["sim_duration_s", "rotation_rad", "rotation_rad_per_cycle", "dropped", "max_tilt_rad",
               "pattern_error_vs_human", "force_feedback"]


def test_report_embeds_every_figure_and_a_rendered_filmstrip(two_runs):
    import base64
    import ctypes.util
    import io
    import re

    from matplotlib import image

    out = two_runs[0]
    derived = out / "derived"
    figures = sorted(p.relative_to(derived).as_posix() for p in derived.rglob("figures/*.png"))
    embedded = {}
    for name in ("index.html", "sub-A.html", "sub-B.html"):
        html = (out / "reports" / name).read_text(encoding="utf-8")
        for uri, path in re.findall(r'<img src="data:image/png;base64,([^"]+)"[^>]*>\s*<figcaption>.*?'
                                    r'<span class="path">derived/([^<]+)</span>', html):
            embedded[path] = base64.b64decode(uri)
    assert figures and set(figures) <= set(embedded), set(figures) - set(embedded)
    assert all(data[:8] == b"\x89PNG\r\n\x1a\n" for data in embedded.values())
    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("no OSMesa: the filmstrip is not rendered here")
    for key in ("A_d65", "B_d65"):
        details = json.loads((derived / "sim" / key / "details.json").read_text())
        assert details["filmstrip"] == "figures/filmstrip.png", details["filmstrip"]  # not "not rendered: ..."
        film = image.imread(io.BytesIO(embedded[f"sim/{key}/figures/filmstrip.png"]))
        # Frames side by side, a scene with contrast (pixel SD 0.13 measured; a blank render has 0).
        assert film.shape[1] > film.shape[0] and film[..., :3].std() > 0.05, film.shape
