"""Whole-pipeline benchmarks: study ingest, memory growth, DVC incremental reruns, ``--jobs``.

    .venv/bin/python bench/pipeline_bench.py [--quick] [--only NAME ...]

Entries (the ``bench/results.json`` records):

- ``ingest_msamples_per_s``: ``fingergait stage grasp`` in a fresh process on the demo's grasp
  runs with EMG resampled to 2 kHz, relabelled into 24 subjects (288 runs, 66 M samples of
  /force and /emg).  Baseline: mcap's ``iter_messages`` + ``json.loads`` of the same files
  (``ingest_bench.mcap_json_baseline``).  CPU time of the stage and its worker processes,
  imports excluded, best of alternating repeats.
- ``ingest_protobuf_msamples_per_s``: ``read_run`` of every run of the 4x study in protobuf (one
  core, CPU time, a fresh process with the CLI's allocator setting); baseline: mcap-protobuf-support's
  decoder on the same files, in the same process; where the time goes is profiled.
- ``grasp_stage_protobuf_msamples_per_s``: the grasp stage on the protobuf 4x study with ``--jobs 1``
  (CPU time: the stage's own cost, no worker's repeated set-up); baseline: the same on the JSON
  study.  The stage's parts (timed, not profiled) and its CPU time with workers are printed.
- ``peak_rss_growth_1x_to_4x``: peak RSS (VmHWM) of the same grasp stage on the study and on one
  4x its size (6 -> 24 subjects with --quick, 24 -> 96 without); goal about 1.
- ``dvc_incremental_fraction``: in a temporary git copy of the repository, ``dvc repro`` from
  nothing, then one subject's rotate run trimmed by 5 s and ``dvc repro`` again; fraction =
  incremental / full wall time (goal 1.5/N, N = the rotate items).
- ``jobs2_speedup``: ``fingergait run DEMO`` with its default ``--jobs`` (the usable cores) against
  ``--jobs 1`` at the default settings (wall time).  With ``--quick`` the disturbance stage pushes
  at one onset instead of its phase map's 8 (``QUICK_JOBS_PARAMS``).

``--quick`` runs ``dvc repro`` with small simulation settings (``QUICK_PARAMS``), one ingest
repeat with the baseline on the 1x study's 72 runs, two of the protobuf stage (its CPU time moved
by a third between two runs on one machine), and the 6 -> 24 subject memory pair.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import yaml
from mcap.reader import make_reader
from scipy import signal as sps

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from ingest_bench import mcap_json_baseline  # noqa: E402
from timing import best_of, load_note  # noqa: E402

from pipeline.demo import write_demo_study  # noqa: E402
from pipeline.layout import run_path, scan_study  # noqa: E402
from pipeline.rawio import RunWriter, read_run  # noqa: E402

ENTRIES = ("ingest_msamples_per_s", "ingest_protobuf_msamples_per_s", "grasp_stage_protobuf_msamples_per_s",
           "peak_rss_growth_1x_to_4x", "dvc_incremental_fraction", "jobs2_speedup")
EMG_RATE_HZ = 2000.0
T0_NS = 1_700_000_000_000_000_000
# Small simulation settings for --quick (the human-data stages keep their defaults).
QUICK_PARAMS = {
    "cpg": {"population": 8, "generations": 6, "initial_samples": 16, "fit_starts": 1, "check_starts": 2},
    "fingertip": {"duration_s": 6.0, "figure_window_s": [1.0, 5.0], "filmstrip_frames": 2},
    "disturbance": {"duration_s": 8.0, "start_s": 4.0, "end_s": 5.0, "before_window_s": 2.0,
                    "figure_window_s": [1.0, 8.0]},
    "size_sweep": {"rotate_diameters_mm": [60.0], "lift_diameters_mm": [60.0], "duration_s": 5.0},
}
# The jobs entry's settings under --quick: the defaults but the disturbance phase map.
QUICK_JOBS_PARAMS = {"disturbance": {"phase_map_onsets": 1}}


# --------------------------------------------------------------------------- studies


def _study_files(root: Path, labels: list[str]) -> None:
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset_description.json").write_text(json.dumps({"Name": "fingergait benchmark study"}), encoding="utf-8")
    (root / "participants.tsv").write_text("participant_id\n" + "".join(f"sub-{s}\n" for s in labels), encoding="utf-8")


def write_unit_study(demo: Path, root: Path) -> int:
    """The demo's grasp runs with EMG resampled to 2 kHz (polyphase, plus a little white noise
    above the old Nyquist); returns the study's sample count (values of all channels)."""
    rng = np.random.default_rng(0)
    runs = scan_study(demo).runs_of("grasp")
    _study_files(root, sorted({r.subject for r in runs}))
    samples = 0
    for index, run in enumerate(runs):
        recording = read_run(run.path)
        force, emg = recording.signals["/force"], recording.signals["/emg"]
        factor = int(EMG_RATE_HZ / emg.rate_hz)
        emg_data = sps.resample_poly(emg.data, factor, 1, axis=0)
        emg_data += rng.normal(0, 0.003, emg_data.shape)
        t0 = T0_NS + index * 600_000_000_000
        with RunWriter(run_path(root, run.subject, "grasp", run.condition, run.run)) as writer:
            writer.metadata(recording.metadata)
            writer.samples("/force", t0, force.rate_hz, force.channels, force.units, force.data)
            writer.samples("/emg", t0 + int(round(emg.start_s * 1e9)), EMG_RATE_HZ, emg.channels, emg.units, emg_data)
        samples += force.data.size + emg_data.size
    return samples


def protobuf_study(source: Path, root: Path) -> None:
    """``source``'s runs with their sample blocks in protobuf (float32), block for block."""
    runs = scan_study(source).runs_of("grasp")
    _study_files(root, sorted({r.subject for r in runs}))
    for run in runs:
        with open(run.path, "rb") as stream, \
                RunWriter(run_path(root, run.subject, "grasp", run.condition, run.run), encoding="protobuf") as writer:
            reader = make_reader(stream)
            for record in reader.iter_metadata():
                writer.metadata(record.metadata, record.name)
            for _, channel, message in reader.iter_messages(log_time_order=False):
                block = json.loads(message.data)
                data = np.array(block["data"], dtype=float).T
                writer.sample_block(channel.topic, block["t0"], block["rate_hz"], block["channels"], block["units"], data)


def replicate(unit: Path, root: Path, copies: int) -> None:
    """``copies`` relabelled copies of every subject of ``unit`` (subject A -> A0, A1, ...),
    message by message (no re-encoding)."""
    runs = scan_study(unit).runs_of("grasp")
    subjects = sorted({r.subject for r in runs})
    _study_files(root, [f"{s}{k}" for k in range(copies) for s in subjects])
    for k in range(copies):
        for run in runs:
            label = f"{run.subject}{k}"
            with open(run.path, "rb") as stream, \
                    RunWriter(run_path(root, label, "grasp", run.condition, run.run)) as writer:
                reader = make_reader(stream)
                for record in reader.iter_metadata():
                    writer.metadata({**record.metadata, "subject": label}, record.name)
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    writer.raw_message(channel.topic, message.data, message.log_time, schema.name,
                                       channel.message_encoding)


class Studies:
    """The benchmark's studies, each written once into one temporary folder and shared by the entries."""

    def __init__(self, folder: Path, quick: bool):
        self.folder, self.quick = folder, quick
        self._demo: Path | None = None
        self._studies: dict[tuple[int, str], tuple[Path, int]] = {}

    @property
    def demo(self) -> Path:
        """The demo study (grasp and rotate), as ``fingergait demo-data`` writes it."""
        if self._demo is None:
            write_demo_study(self.folder / "demo", seed=0)
            self._demo = self.folder / "demo"
        return self._demo

    def study(self, copies: int, encoding: str = "json") -> tuple[Path, int]:
        """A 2 kHz grasp study of ``copies`` x the demo's 6 subjects, and its sample count; in
        protobuf, the same blocks as the JSON study's."""
        key = (copies, encoding)
        if key not in self._studies:
            if copies == 1 and encoding == "json":
                root = self.folder / "x1"
                self._studies[key] = (root, write_unit_study(self.demo, root))
            elif copies == 1:
                unit, samples = self.study(1)
                root = self.folder / "x1_protobuf"
                protobuf_study(unit, root)
                self._studies[key] = (root, samples)
            else:
                unit, samples = self.study(1, encoding)
                root = self.folder / f"x{copies}_{encoding}"
                replicate(unit, root, copies)
                self._studies[key] = (root, copies * samples)
        return self._studies[key]


# --------------------------------------------------------------------------- entries


# Runs the grasp stage in a fresh interpreter and prints its CPU time, wall time and peak RSS.
# The CPU time is the stage's own plus its worker processes' (the stage ends them, so they count
# among the waited-for children): the workers read, analyse and draw most of it.
# Imports are excluded: the stage's modules, the collect's (matplotlib) and the statistics'
# (scipy.stats, patsy) included, which the stage would otherwise import inside the clock.
# With --jobs 1 the stage's parts are timed too (CPU time of this process; with workers they run
# elsewhere): a clock around each call, not a profiler, so the shares are what the stage spends.
# VmHWM (the high-water mark of this process's own memory map) and not ru_maxrss: Linux carries
# the parent's RSS at fork into the child's ru_maxrss across exec.
_FRESH_STAGE = """
import json, resource, sys, time
from fingergait.cli import main
import pipeline.grasp, pipeline.grasp_collect, pipeline.stats
study, out, jobs = sys.argv[1:4]
parts = {}
def timed(module, name, label):
    function = getattr(module, name)
    def clocked(*args, **kwargs):
        start = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            parts[label] = parts.get(label, 0.0) + time.process_time() - start
    setattr(module, name, clocked)
if jobs == "1":
    timed(pipeline.grasp, "read_run", "reading")
    timed(pipeline.grasp, "analyse_run", "per-run analysis")
    timed(pipeline.grasp_collect, "bonferroni_table", "pairwise tests")
    timed(pipeline.grasp_collect, "mixed_models", "mixed models")
    timed(pipeline.grasp_collect.grasp_figures, "all_figures", "figures")
def cpu_s():
    return sum(u.ru_utime + u.ru_stime for u in map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)))
wall, cpu = time.perf_counter(), cpu_s()
code = main(["stage", "grasp", "--raw", study, "--out", out] + (["--jobs", jobs] if jobs else []))
wall, cpu = time.perf_counter() - wall, cpu_s() - cpu
peak_kb = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(json.dumps({"code": code, "wall_s": wall, "cpu_s": cpu, "peak_mb": peak_kb / 1024, "parts": parts}))
"""


def grasp_stage_in_fresh_process(study: Path, out: Path, jobs: int | None = None) -> dict:
    """``fingergait stage grasp`` in a new interpreter: {"cpu_s" (workers included), "wall_s", "peak_mb",
    "parts" (CPU s per part, with ``jobs`` 1)} (imports excluded); ``jobs`` None: the CLI's default."""
    done = subprocess.run([sys.executable, "-c", _FRESH_STAGE, str(study), str(out), str(jobs or "")], cwd=REPO,
                          capture_output=True, text=True)
    if done.returncode or not done.stdout.strip():
        raise RuntimeError(f"grasp stage on {study} failed: {done.stderr[-800:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if result["code"]:
        raise RuntimeError(f"grasp stage on {study} exited {result['code']}: {done.stderr[-800:]}")
    return result


def _read_every_run(paths: list[Path]) -> None:
    for path in paths:  # one at a time, as the stage does: no list of recordings kept
        read_run(path)


def _mcap_every_run(paths: list[Path]) -> None:
    for path in paths:
        mcap_json_baseline(path)


class StageRuns:
    """Grasp-stage runs in fresh processes, kept so that the ingest and memory entries share them."""

    def __init__(self, studies: Studies):
        self.studies = studies
        self.results: dict[tuple, list[dict]] = {}

    def run(self, copies: int, encoding: str = "json", jobs: int | None = None) -> dict:
        study, _ = self.studies.study(copies, encoding)
        out = self.studies.folder / f"grasp_out_x{copies}_{encoding}_jobs{jobs or 'default'}"
        result = grasp_stage_in_fresh_process(study, out, jobs)
        self.results.setdefault((copies, encoding, jobs), []).append(result)
        return result

    def best(self, copies: int, encoding: str = "json", jobs: int | None = None) -> dict:
        """The least of each measure over the runs, and the parts of the run of least CPU time."""
        runs = self.results.get((copies, encoding, jobs)) or [self.run(copies, encoding, jobs)]
        best = {key: min(r[key] for r in runs) for key in ("cpu_s", "wall_s", "peak_mb")}
        return {**best, "parts": min(runs, key=lambda r: r["cpu_s"])["parts"]}


def measure_ingest(runs: StageRuns, repeats: int) -> dict:
    copies = 4
    study, samples = runs.studies.study(copies)
    paths = [r.path for r in scan_study(study).runs_of("grasp")]
    # --quick reads the 1x study's files for the baseline: the same runs (the 4x study relabels
    # them), a quarter of the time, and the same throughput.
    base_study, base_samples = runs.studies.study(1) if runs.studies.quick else (study, samples)
    base_paths = [r.path for r in scan_study(base_study).runs_of("grasp")]
    baselines, reads = [], []
    for _ in range(repeats):  # alternating: ours in a fresh process, then the baselines here
        runs.run(copies)
        timings = best_of([lambda: _mcap_every_run(base_paths)] + ([] if runs.studies.quick else
                                                                    [lambda: _read_every_run(paths)]), 1)
        baselines.append(timings[0].cpu_s)
        reads.extend(t.cpu_s for t in timings[1:])
    ours, baseline_cpu = runs.best(copies), min(baselines)
    read_note = (f"; read_run of every run alone {min(reads):.1f} s CPU ({samples / min(reads) / 1e6:.1f} M samples/s)"
                 if reads else "")
    value, baseline_value = samples / ours["cpu_s"] / 1e6, base_samples / baseline_cpu / 1e6
    print(f"  ingest: {len(paths)} runs ({copies * 6} subjects), {samples / 1e6:.1f} M samples; grasp stage "
          f"{ours['cpu_s']:.1f} s CPU ({ours['wall_s']:.1f} s wall){read_note}; mcap+json.loads of {len(base_paths)} "
          f"of the runs {baseline_cpu:.1f} s CPU; {load_note()}")
    return {"name": "ingest_msamples_per_s", "value": value, "unit": "M samples/s (CPU time)",
            "baseline": f"mcap iter_messages + json.loads of {len(base_paths)} of the same runs",
            "baseline_value": baseline_value, "ratio": value / baseline_value}


def _mcap_protobuf_every_run(paths: list[Path]) -> None:
    from mcap_protobuf.decoder import DecoderFactory

    for path in paths:
        with open(path, "rb") as stream:
            for _ in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=False):
                pass


# Both readers in turn in a new interpreter with the CLI's allocator setting (pipeline.allocator), so
# that reading costs what it costs in a stage: in this process the heap's state after whatever ran
# before (the studies written, other entries) decided whether each run's arrays faulted in anew:
# on one machine the same loop took 1.0 s CPU here and 2.0 s in a process of its own.
_FRESH_INGEST = """
import json, sys
from pathlib import Path
sys.path[:0] = sys.argv[3:5]
from pipeline.allocator import keep_freed_memory
from pipeline.layout import scan_study
from pipeline_bench import _mcap_protobuf_every_run, _read_every_run
from timing import best_of
keep_freed_memory()
paths = [r.path for r in scan_study(Path(sys.argv[1])).runs_of("grasp")]
ours, theirs = best_of([lambda: _read_every_run(paths), lambda: _mcap_protobuf_every_run(paths)], int(sys.argv[2]))
print(json.dumps([ours.cpu_s, theirs.cpu_s]))
"""


def _fresh_ingest_protobuf(study: Path, repeats: int) -> tuple[float, float]:
    """CPU s of read_run and of mcap-protobuf-support's decoder over every run of ``study`` (best of ``repeats``)."""
    done = subprocess.run([sys.executable, "-c", _FRESH_INGEST, str(study), str(repeats), str(REPO), str(REPO / "bench")],
                          cwd=REPO, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"reading {study} failed: {done.stderr[-800:]}")
    ours, theirs = json.loads(done.stdout.strip().splitlines()[-1])
    return ours, theirs


def measure_ingest_protobuf(runs: StageRuns, repeats: int) -> dict:
    """read_run of every run of the 4x study in protobuf (one core, CPU time) against
    mcap-protobuf-support's decoder on the same files; where the time goes is printed."""
    study, samples = runs.studies.study(4, "protobuf")
    paths = [r.path for r in scan_study(study).runs_of("grasp")]
    ours, theirs = _fresh_ingest_protobuf(study, repeats)
    value, baseline_value = samples / ours / 1e6, samples / theirs / 1e6
    print(f"  ingest (protobuf): {len(paths)} runs, {samples / 1e6:.1f} M samples; read_run {ours:.2f} s CPU "
          f"({_read_breakdown(paths[:24])}); mcap-protobuf-support {theirs:.2f} s CPU; {load_note()}")
    return {"name": "ingest_protobuf_msamples_per_s", "value": value, "unit": "M samples/s (CPU time)",
            "baseline": f"mcap-protobuf-support iter_decoded_messages of the same {len(paths)} runs",
            "baseline_value": baseline_value, "ratio": value / baseline_value}


def _profiled_shares(function, parts: dict[str, str]) -> str:
    """Shares of ``function``'s profiled time spent in ``parts`` ({label: "module.function"})."""
    import cProfile
    import pstats

    profile = cProfile.Profile()
    profile.runcall(function)
    stats = pstats.Stats(profile).stats
    total = sum(tottime for _, _, tottime, _, _ in stats.values())
    cumulative: dict[str, float] = {}
    for (file, _, name), (_, _, _, cum, _) in stats.items():
        key = f"{Path(file).stem}.{name}"
        cumulative[key] = max(cumulative.get(key, 0.0), cum)
    return ", ".join(f"{label} {cumulative.get(where, 0.0) / total:.0%}" for label, where in parts.items())


def _read_breakdown(paths: list[Path]) -> str:
    """Shares of read_run's time on a sample of runs: container, protobuf decoding, grid."""
    return _profiled_shares(lambda: _read_every_run(paths), {
        "container": "rawio.read", "protobuf decoding": "rawio.protobuf_blocks", "grid": "rawio._grid_blocks"}) \
        + " of it (profiled)"


def _parts_note(result: dict) -> str:
    """The stage's parts (CPU s and share), the rest being the parts written and read back, tables and scans."""
    parts = dict(result["parts"])
    parts["the rest (parts files, tables, study scans)"] = result["cpu_s"] - sum(parts.values())
    return ", ".join(f"{label} {seconds:.2f} s ({seconds / result['cpu_s']:.0%})" for label, seconds in parts.items())


def measure_grasp_protobuf(runs: StageRuns, repeats: int) -> dict:
    """The whole grasp stage (fresh process, CPU time) on the protobuf 4x study against the JSON one.

    Both with ``--jobs 1``: the entry is the stage's own cost per sample. With worker processes the
    CPU time also holds what each worker repeats (its share of pickled tables, the figure layouts it
    builds, the pages it touches after the fork), which grows with the workers, not with the data,
    and which ``jobs2_speedup`` weighs against the time it saves; it is printed beside."""
    copies = 4
    _, samples = runs.studies.study(copies, "protobuf")
    for _ in range(repeats):  # alternating, as the machine drifts
        runs.run(copies, "protobuf", jobs=1)
        runs.run(copies, "json", jobs=1)
    ours, theirs = runs.best(copies, "protobuf", 1), runs.best(copies, "json", 1)
    workers = runs.run(copies, "protobuf")
    value, baseline_value = samples / ours["cpu_s"] / 1e6, samples / theirs["cpu_s"] / 1e6
    print(f"  grasp stage (protobuf, --jobs 1): {ours['cpu_s']:.1f} s CPU ({ours['wall_s']:.1f} s wall): "
          f"{_parts_note(ours)}; with the default --jobs (workers) {workers['cpu_s']:.1f} s CPU "
          f"({samples / workers['cpu_s'] / 1e6:.2f} M samples/s, {workers['wall_s']:.1f} s wall); "
          f"JSON (--jobs 1) {theirs['cpu_s']:.1f} s CPU; {load_note()}")
    return {"name": "grasp_stage_protobuf_msamples_per_s", "value": value, "unit": "M samples/s (CPU time, --jobs 1)",
            "baseline": "the grasp stage on the same study in JSON (--jobs 1)", "baseline_value": baseline_value,
            "ratio": value / baseline_value}


def measure_memory(runs: StageRuns) -> dict:
    small, large = (1, 4) if runs.studies.quick else (4, 16)
    peaks = {}
    for copies in (small, large):
        _, samples = runs.studies.study(copies)
        peaks[copies] = runs.best(copies)["peak_mb"]
        print(f"  memory: grasp stage on {copies * 6} subjects ({samples / 1e6:.0f} M samples): "
              f"peak RSS {peaks[copies]:.0f} MB")
    return {"name": "peak_rss_growth_1x_to_4x", "value": peaks[large], "unit": "MB peak RSS (4x study)",
            "baseline": f"peak RSS of the grasp stage on the 1x study ({small * 6} subjects)",
            "baseline_value": peaks[small], "ratio": peaks[large] / peaks[small]}


def _environment(code: Path = REPO) -> dict:
    """Subprocess environment: the venv's commands first on PATH, ``code``'s packages imported."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = str(code)
    return env


def timed_command(command: list[str], cwd: Path, env: dict) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode:
        raise RuntimeError(f"{' '.join(command)} exited {done.returncode}: {(done.stderr or done.stdout)[-800:]}")
    return wall, done.stdout + done.stderr


def measure_jobs(studies: Studies) -> dict:
    # The default settings even with --quick: the quick simulation settings shrink the parallel
    # work and leave the serial part (imports, collects, report), which is not what users run.
    command = [sys.executable, "-m", "fingergait.cli", "run", str(studies.demo)]
    if studies.quick:
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        for section, values in QUICK_JOBS_PARAMS.items():
            params[section].update(values)
        path = studies.folder / "jobs_params.yaml"
        path.write_text(yaml.safe_dump(params))
        command += ["--params", str(path)]
    walls = {}
    cores = len(os.sched_getaffinity(0))
    for side, jobs in (("--jobs 1", ["--jobs", "1"]), (f"default --jobs ({cores} usable cores)", [])):
        out = studies.folder / f"jobs{len(walls)}_out"
        walls[side], output = timed_command(command + ["--out", str(out), *jobs], REPO, _environment())
        stages = re.findall(r"fingergait: stage (\S+) done in (\S+) s", output)
        print(f"  jobs: fingergait run, {side}: {walls[side]:.1f} s wall; stages (s): "
              f"{', '.join(f'{name} {seconds}' for name, seconds in stages)}; {load_note()}")
    (baseline, serial), (default, parallel) = walls.items()
    return {"name": "jobs2_speedup", "value": parallel, "unit": f"s wall ({default})",
            "baseline": f"fingergait run {baseline} (default params" + (", one push onset)" if studies.quick else ")"),
            "baseline_value": serial, "ratio": serial / parallel}


def _skipped(name: str, unit: str, baseline: str, note: str) -> dict:
    return {"name": name, "value": None, "unit": unit, "baseline": baseline, "baseline_value": None,
            "ratio": None, "note": note}


def repository_copy(folder: Path, quick: bool) -> Path:
    """The repository's tracked files, the working tree's dvc.yaml/params.yaml, as a fresh git repo."""
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    copy = folder / "repo"
    for name in [n for n in tracked.decode().split("\0") if n] + ["dvc.yaml", "params.yaml"]:
        source = REPO / name
        if source.is_file():
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, copy / name)
    if quick:
        params = yaml.safe_load((copy / "params.yaml").read_text(encoding="utf-8"))
        for section, values in QUICK_PARAMS.items():
            params.setdefault(section, {}).update(values)
        (copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
    git = ["git", "-c", "user.name=bench", "-c", "user.email=bench@localhost"]
    for command in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "benchmark copy"]):
        subprocess.run(git + command, cwd=copy, check=True, capture_output=True)
    return copy


def trim_run(path: Path, seconds: float = 5.0) -> None:
    """Rewrite a run without its last ``seconds`` (a re-exported, trimmed recording): a change
    that reaches the subject's results, unlike one sample a debounce or an average would absorb."""
    trimmed = path.with_suffix(".tmp")
    with open(path, "rb") as stream:
        last_ns = make_reader(stream).get_summary().statistics.message_end_time
    with open(path, "rb") as stream, RunWriter(trimmed) as writer:
        reader = make_reader(stream)
        for record in reader.iter_metadata():
            writer.metadata(record.metadata, record.name)
        for schema, channel, message in reader.iter_messages(end_time=last_ns - int(seconds * 1e9)):
            writer.raw_message(channel.topic, message.data, message.log_time, schema.name)
    trimmed.replace(path)


def timed_repro(command: list[str], cwd: Path, env: dict) -> tuple[float, list[tuple[str, float]]]:
    """Wall time of ``dvc repro`` and, per stage it ran, the seconds from its "Running stage"
    line to the next one (DVC's own bookkeeping included)."""
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    starts, tail = [], []
    for line in process.stdout:
        tail = (tail + [line])[-40:]
        if line.startswith("Running stage '"):
            starts.append((line.split("'")[1], time.perf_counter() - start))
    process.wait()
    wall = time.perf_counter() - start
    if process.returncode:
        raise RuntimeError(f"{' '.join(command)} exited {process.returncode}: {''.join(tail)[-800:]}")
    ends = [t for _, t in starts[1:]] + [wall]
    return wall, [(name, end - begin) for (name, begin), end in zip(starts, ends)]


def _stage_list(stages: list[tuple[str, float]]) -> str:
    return ", ".join(f"{name} {seconds:.1f}" for name, seconds in stages)


def measure_dvc(studies: Studies) -> dict:
    name, unit = "dvc_incremental_fraction", "s wall (dvc repro after one subject's file changed)"
    if not (REPO / "dvc.yaml").exists():
        return _skipped(name, unit, "full dvc repro", "skipped: no dvc.yaml")
    copy = repository_copy(studies.folder, studies.quick)
    env = _environment(copy)
    dvc = [str(Path(sys.executable).parent / "dvc"), "repro"]
    full, stages = timed_repro(dvc, copy, env)
    print(f"  dvc: full repro {full:.1f} s wall; stages (s): {_stage_list(stages)}")
    raw = copy / str(yaml.safe_load((copy / "params.yaml").read_text(encoding="utf-8"))["study"]["raw"])
    study = scan_study(raw)
    # One subject's rotate run if there is one (it feeds that subject's CPG fit and simulation).
    changed = sorted(study.runs, key=lambda r: (r.task != "rotate", r.subject, r.condition, r.run))[0]
    # N: the per-subject items the change could reach (subject x condition of the rotate runs, or
    # the grasp subjects), of which one should rerun.
    items = ({(r.subject, r.condition) for r in study.runs_of("rotate")} if changed.task == "rotate"
             else {r.subject for r in study.runs_of("grasp")})
    trim_run(changed.path)
    incremental, stages = timed_repro(dvc, copy, env)
    print(f"  dvc: after changing {changed.path.name}: {incremental:.1f} s wall; stages (s): {_stage_list(stages)}; "
          f"goal <= 1.5/{len(items)} = {1.5 / len(items):.2f}; {load_note()}")
    return {"name": name, "value": incremental, "unit": unit,
            "baseline": f"full dvc repro ({len(items)} {changed.task} items; {changed.path.name} trimmed by 5 s)",
            "baseline_value": full, "ratio": incremental / full}


def measure(quick: bool = False, only: tuple[str, ...] = ENTRIES) -> list[dict]:
    entries = []
    with tempfile.TemporaryDirectory(prefix="fingergait-bench-") as folder:
        studies = Studies(Path(folder), quick)
        runs = StageRuns(studies)
        steps = {
            "ingest_msamples_per_s": lambda: measure_ingest(runs, 1 if quick else 3),
            "ingest_protobuf_msamples_per_s": lambda: measure_ingest_protobuf(runs, 3),
            "grasp_stage_protobuf_msamples_per_s": lambda: measure_grasp_protobuf(runs, 2 if quick else 3),
            "peak_rss_growth_1x_to_4x": lambda: measure_memory(runs),
            "dvc_incremental_fraction": lambda: measure_dvc(studies),
            "jobs2_speedup": lambda: measure_jobs(studies),
        }
        for name in ENTRIES:
            if name not in only:
                continue
            try:
                entries.append(steps[name]())
            except Exception as exc:  # one failing entry (a broken dvc.yaml, say) must not lose the others
                traceback.print_exc()
                entries.append(_skipped(name, "", "", f"error: {type(exc).__name__}: {exc}"[:400]))
    return entries


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--only", action="append", choices=ENTRIES, default=None)
    args = parser.parse_args()
    for e in measure(args.quick, tuple(args.only or ENTRIES)):
        print(e)


if __name__ == "__main__":
    main()
