"""The benchmark runner cannot silently rot: its smallest entry runs and writes the results schema.

Not a timed test: it checks that ``bench/run.py`` still runs end to end, that
every entry of issue 8 is registered under its exact name, and that
``results.json`` holds the record format, with the ratio consistent with the
two throughputs it was computed from.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from small_study import cut_study, demo_study

REPO = Path(__file__).resolve().parents[1]
RUNNER = REPO / "bench" / "run.py"
# The entry names of issue 8, exactly.
ISSUE_ENTRIES = {"ingest_msamples_per_s", "peak_rss_growth_1x_to_4x", "emg_vs_neurokit2", "emg_vs_pyemgpipeline",
                 "cpg_batch_vs_solve_ivp", "cpg_fit_wall_s", "sim_overhead_vs_mj_step", "sim_60s_at_1ms_wall_s",
                 "dvc_incremental_fraction", "jobs2_speedup"}
FIELDS = {"name", "value", "unit", "baseline", "baseline_value", "ratio"}


def _runner(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(RUNNER), *args], cwd=REPO, capture_output=True, text=True, timeout=120)


def test_every_issue_entry_is_registered():
    listed = _runner("--list")
    assert listed.returncode == 0, listed.stderr
    assert ISSUE_ENTRIES <= set(listed.stdout.split())


def test_smallest_entry_writes_the_results_schema(tmp_path):
    output = tmp_path / "results.json"
    done = _runner("--only", "emg_vs_pyemgpipeline", "--emg-seconds", "8", "--output", str(output))
    assert done.returncode == 0, done.stderr
    entries = json.loads(output.read_text(encoding="utf-8"))
    assert isinstance(entries, list) and [e["name"] for e in entries] == ["emg_vs_pyemgpipeline"]
    entry = entries[0]
    assert FIELDS <= set(entry)
    assert isinstance(entry["unit"], str) and entry["unit"] and isinstance(entry["baseline"], str) and entry["baseline"]
    for field in ("value", "baseline_value", "ratio"):
        assert isinstance(entry[field], float) and entry[field] > 0, (field, entry[field])
    # The ratio is ours over the baseline measured in the same run.
    assert abs(entry["ratio"] - entry["value"] / entry["baseline_value"]) <= 1e-9 * entry["ratio"]
    assert "emg_vs_pyemgpipeline" in done.stdout  # the printed table


def test_unknown_entry_is_refused(tmp_path):
    done = _runner("--only", "no_such_entry", "--output", str(tmp_path / "results.json"))
    assert done.returncode == 2 and "no_such_entry" in done.stderr
    assert not (tmp_path / "results.json").exists()


def test_grasp_stage_parts_are_timed_in_one_process(tmp_path_factory, tmp_path):
    """The protobuf stage entry's fresh-process run with --jobs 1: every part is clocked, and the
    parts (each inside the stage) add up to less than the stage's CPU time."""
    sys.path.insert(0, str(REPO / "bench"))
    from pipeline_bench import grasp_stage_in_fresh_process

    study = cut_study(tmp_path / "raw", demo_study(tmp_path_factory, 1), rotate_subjects=(), grasp_subjects=("A", "B"), grasp_runs="*run-0[12]")
    result = grasp_stage_in_fresh_process(study, tmp_path / "out", jobs=1)
    assert set(result["parts"]) == {"reading", "per-run analysis", "pairwise tests", "mixed models", "figures"}
    assert all(seconds > 0 for seconds in result["parts"].values())
    assert sum(result["parts"].values()) < result["cpu_s"]
    assert (tmp_path / "out" / "derived" / "grasp" / "precontact.csv").exists()


def test_every_explained_mutation_survivor_names_a_mutant_the_tool_makes():
    """bench/mutation.py's reasons are keyed by module, function, mutation and source line: an entry
    whose line was rewritten or removed would explain nothing and hide that it is stale."""
    sys.path.insert(0, str(REPO / "bench"))
    import mutation

    made = set()
    for module, target in mutation.MODULES.items():
        lines = (REPO / module).read_text().splitlines()
        made |= {(module, m.function, m.description, lines[m.line - 1].strip())
                 for m in mutation.mutants_of(REPO / module, target.skip)}
    assert set(mutation.EXPLAINED) - made == set()
    # and the check itself finds a stale entry
    assert ("pipeline/stats.py", "mixed_model", "call statement -> pass", 'warnings.simplefilter("ignore")') not in made
