"""`fingergait run` end to end through the real CLI on a small study cut from the demo:
every contract table exists with its columns, the report is written, and a second run with
--jobs 2 gives the same bytes (results.md; issue 9's determinism, issue 7's workers)."""
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from small_study import TINY_PARAMS, cut_study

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
    """Subject A (all grasp runs and its rotate run) and subject B (rotate only) of the demo."""
    study = cut_study(tmp_path_factory.mktemp("cut") / "study", seed=3)
    params = tmp_path_factory.mktemp("params") / "tiny.yaml"
    params.write_text(yaml.safe_dump(TINY_PARAMS))
    for path in study.rglob("*"):  # read-only, as a lab's archive would be
        path.chmod(path.stat().st_mode & ~0o222)
    return study, params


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
    study, params = small_study
    first, second = tmp_path_factory.mktemp("run1"), tmp_path_factory.mktemp("run2")
    before = _snapshot(study)
    result = _run(study, params, first, jobs=1)
    _run(study, params, second, jobs=2)
    assert _snapshot(study) == before, "the pipeline touched the raw data"
    return first, second, result


def test_run_prints_the_report_path_last(two_runs):
    first, _, result = two_runs
    assert result.stdout.strip().splitlines()[-1] == str(first / "reports" / "index.html")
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
    assert list(pd.read_csv(derived / "contact" / "cycles.csv").columns) == CYCLES
    patterns = pd.read_csv(derived / "contact" / "typical_patterns.csv")
    assert list(patterns.columns) == PATTERNS and set(patterns["subject"]) == {"A", "B"}
    for key in ("A_d65", "B_d65"):
        fit = json.loads((derived / "cpg" / f"{key}.json").read_text())
        assert CPG_KEYS <= set(fit)
        metrics = json.loads((derived / "sim" / key / "metrics.json").read_text())
        assert METRICS <= set(metrics)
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
