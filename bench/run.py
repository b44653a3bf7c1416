"""Run every benchmark, print a table and write ``bench/results.json`` (issue 8).

    .venv/bin/python bench/run.py [--quick] [--only NAME ...] [--output PATH]

Each entry is ``{"name", "value", "unit", "baseline", "baseline_value", "ratio"}``
with the baseline measured side by side in the same run (the machine is shared
and absolute times drift), plus ``goal`` (the issue's goal, as text) and
``goal_met``; an entry that could not be measured has null numbers and a
``note`` saying why (skipped, missing, or the error).  ``--quick`` uses smaller
sizes and small simulation settings and finishes in about 8 minutes on 2 idle
cores.  The benchmarks themselves live in the modules named in ``PROVIDERS``.
"""
from __future__ import annotations

import argparse
import importlib
import os
import platform
import sys
import time
import traceback
from pathlib import Path

# One thread per process: the benchmarks compare single-core work, and --jobs / dvc children
# must not oversubscribe the two cores with BLAS threads.
for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent))
sys.path.insert(0, str(BENCH))

from pipeline.atomic import write_json  # noqa: E402

# Goals of issue 8: (field, comparison, threshold); the DVC threshold depends on the study (1.5/N).
GOALS = {
    # Issue 16: the JSON study at least as fast as mcap + json.loads; protobuf 40 (reading) and 10 (the stage).
    "ingest_msamples_per_s": ("ratio", ">=", 1.0),
    "ingest_protobuf_msamples_per_s": ("value", ">=", 40.0),
    "grasp_stage_protobuf_msamples_per_s": ("value", ">=", 10.0),
    "peak_rss_growth_1x_to_4x": ("ratio", "<=", 1.2),
    "emg_vs_neurokit2": ("ratio", ">=", 3.0),
    "emg_vs_pyemgpipeline": None,
    "cpg_batch_vs_solve_ivp": ("ratio", ">=", 100.0),
    "cpg_fit_wall_s": ("value", "<=", 60.0),
    # Issue 28 item 3: the five demo subjects' fits, as the demo run does them.
    "cpg_fits_wall_s": ("value", "<=", 20.0),
    "sim_overhead_vs_mj_step": ("value", "<=", 0.5),
    "sim_60s_at_1ms_wall_s": ("value", "<=", 5.0),
    # The Ch. 6 hand (bench/bench_hand.py): issue 6's controller + CPG overhead and 60 s budget;
    # the whole simulate_hand (model build and recording included) is context.
    "hand_controller_overhead_vs_mj_step": ("value", "<=", 0.5),
    "hand_sim_overhead_vs_mj_step": None,
    "hand_sim_60s_at_1ms_cpu_s": ("value", "<=", 5.0),
    "dvc_incremental_fraction": ("ratio", "<=", "1.5/N"),
    # Issue 27: the Ch. 5 controller on the Allegro hand (bench/bench_robot_hand.py).
    "robot_hand_overhead_vs_mj_step": ("value", "<=", 1.0),
    "robot_hand_60s_cpu_s": ("value", "<=", 10.0),
    # Issue 28 item 1: the disturbance stage's runs share their start (against each run from t = 0).
    "disturbance_stage_cpu_s": ("ratio", "<=", 0.4),
    "jobs2_speedup": ("ratio", ">=", 1.6),
    # Issue 28: the Quick start's main job (bench/bench_main_job.py).
    "main_job_wall_s": ("value", "<=", 60.0),
    "main_job_cpu_vs_physics": ("value", "<=", 2.0),
    # Per-file reader throughput from bench/ingest_bench.py (context for the ingest entry).
    "read_run_json_msamples_per_s": None,
    "read_run_wrench_msamples_per_s": None,
}


def _emg(names, args):
    import emg_bench

    nk_seconds = args.emg_seconds or (10.0 if args.quick else 60.0)
    pyemg_seconds = args.emg_seconds or (60.0 if args.quick else 300.0)
    entries = []
    if "emg_vs_neurokit2" in names:
        entries.append(emg_bench.measure_neurokit2(nk_seconds, repeats=2 if args.quick else 3))
    if "emg_vs_pyemgpipeline" in names:
        entries.append(emg_bench.measure_pyemgpipeline(pyemg_seconds))
    return entries


def _pipeline(names, args):
    import pipeline_bench

    return pipeline_bench.measure(args.quick, tuple(names))


def _cpg_fits(names, args):
    import cpg_bench

    return [cpg_bench.measure_fits(args.quick)]


def _measure_function(module_name: str):
    """``module.measure(quick) -> [entries]`` of a benchmark module owned by another helper, or None."""
    if not (BENCH / f"{module_name}.py").exists():
        return None
    return getattr(importlib.import_module(module_name), "measure", None)


def _other(module_name):
    def provide(names, args):
        measure = _measure_function(module_name)
        if measure is None:
            return [_unmeasured(name, f"missing: bench/{module_name}.py has no measure(quick) returning entries")
                    for name in names]
        return [e for e in measure(args.quick) if e["name"] in names]
    return provide


# Which module measures which entries, in the order they run.
PROVIDERS = [
    (("emg_vs_neurokit2", "emg_vs_pyemgpipeline"), _emg),
    (("read_run_json_msamples_per_s", "read_run_wrench_msamples_per_s"), _other("ingest_bench")),
    (("ingest_msamples_per_s", "ingest_protobuf_msamples_per_s", "grasp_stage_protobuf_msamples_per_s",
      "peak_rss_growth_1x_to_4x", "dvc_incremental_fraction", "jobs2_speedup"), _pipeline),
    (("cpg_batch_vs_solve_ivp", "cpg_fit_wall_s"), _other("cpg_bench")),
    (("cpg_fits_wall_s",), _cpg_fits),
    (("sim_overhead_vs_mj_step", "sim_60s_at_1ms_wall_s"), _other("sim_bench")),
    (("hand_controller_overhead_vs_mj_step", "hand_sim_overhead_vs_mj_step", "hand_sim_60s_at_1ms_cpu_s"),
     _other("bench_hand")),
    (("disturbance_stage_cpu_s",), _other("bench_disturbance")),
    (("robot_hand_overhead_vs_mj_step", "robot_hand_60s_cpu_s"), _other("bench_robot_hand")),
    (("main_job_wall_s", "main_job_cpu_vs_physics"), _other("bench_main_job")),
]
ENTRIES = [name for names, _ in PROVIDERS for name in names]
# Context entries, not goals of the issue: left out of --quick unless asked for with --only.
CONTEXT_ENTRIES = ("read_run_json_msamples_per_s", "read_run_wrench_msamples_per_s")


def _unmeasured(name: str, note: str) -> dict:
    return {"name": name, "value": None, "unit": "", "baseline": "", "baseline_value": None, "ratio": None,
            "note": note}


def _subjects(entry: dict) -> int | None:
    """N of the DVC goal: the count of subjects (or rotate items) the entry's baseline text names."""
    words = entry.get("baseline", "").replace("(", " ").replace("rotate items", "items").split()
    for number, word in zip(words, words[1:]):
        if word.startswith(("subject", "item")) and number.isdigit():
            return int(number)
    return None


def with_goal(entry: dict) -> dict:
    goal = GOALS.get(entry["name"])
    if goal is None:
        return {**entry, "goal": None, "goal_met": None}
    field, comparison, threshold = goal
    if threshold == "1.5/N":
        n = _subjects(entry)
        threshold = 1.5 / n if n else None
    text = f"{field} {comparison} {threshold:.3g}" if threshold is not None else f"{field} {comparison} {goal[2]}"
    value = entry.get(field)
    if value is None or threshold is None:
        return {**entry, "goal": text, "goal_met": None}
    met = value >= threshold if comparison == ">=" else value <= threshold
    return {**entry, "goal": text, "goal_met": bool(met)}


def _number(value) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}"


def table(entries: list[dict]) -> str:
    rows = [("entry", "value", "unit", "baseline", "ratio", "goal", "met")]
    for e in entries:
        met = {True: "yes", False: "NO", None: "-"}[e.get("goal_met")]
        rows.append((e["name"], _number(e["value"]), e["unit"], _number(e["baseline_value"]), _number(e["ratio"]),
                     e.get("goal") or "-", met))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows]
    for e in entries:
        lines.append(f"  {e['name']}: baseline = {e['baseline'] or '-'}" + (f"; {e['note']}" if e.get("note") else ""))
    return "\n".join(lines)


def machine() -> str:
    model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor() or "unknown CPU")
    return (f"{os.cpu_count()} cores ({model}), Python {platform.python_version()}, "
            f"load average {os.getloadavg()[0]:.1f} at the start")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes and simulation settings (about 8 min)")
    parser.add_argument("--only", action="append", choices=ENTRIES, default=None, metavar="NAME",
                        help=f"measure only this entry (repeatable): {', '.join(ENTRIES)}")
    parser.add_argument("--output", type=Path, default=BENCH / "results.json", help="where to write the results")
    parser.add_argument("--emg-seconds", type=float, default=None,
                        help="seconds of 2 kHz EMG per channel for the EMG entries (default by --quick)")
    parser.add_argument("--list", action="store_true", help="print the entry names and exit")
    args = parser.parse_args(argv)
    if args.list:
        print("\n".join(ENTRIES))
        return 0
    wanted = args.only or [n for n in ENTRIES if not (args.quick and n in CONTEXT_ENTRIES)]
    print(f"machine: {machine()}", flush=True)
    entries, failed = [], False
    started = time.perf_counter()
    for names, provide in PROVIDERS:
        names = [n for n in names if n in wanted]
        if not names:
            continue
        print(f"measuring {', '.join(names)} ...", flush=True)
        began = time.perf_counter()
        try:
            measured = provide(names, args)
        except Exception as exc:  # one broken benchmark must not lose the others' numbers
            traceback.print_exc()
            measured, failed = [_unmeasured(n, f"error: {type(exc).__name__}: {exc}"[:300]) for n in names], True
        failed = failed or any(str(e.get("note", "")).startswith("error") for e in measured)
        found = {e["name"]: e for e in measured}
        for name in names:
            entries.append(with_goal(found.get(name) or _unmeasured(name, "missing: its benchmark returned no entry")))
        print(f"  ({time.perf_counter() - began:.0f} s)", flush=True)
    write_json(args.output, entries)
    print(table(entries))
    print(f"total {time.perf_counter() - started:.0f} s wall; wrote {args.output}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
