"""Ingest throughput: ``read_run`` against the plain way of reading the same file, in the same run.

Two entries (the ``bench/results.json`` record format of issue 8):

- ``read_run_json_msamples_per_s``: a grasp run of JSON SampleBlocks (6-axis force at
  500 Hz, 2 EMG channels at 2 kHz); baseline: the mcap library's ``iter_messages`` plus
  ``json.loads`` of every message (no arrays, no checks; the least a reader must do).
- ``read_run_wrench_msamples_per_s``: /force as ROS 2 WrenchStamped at 1 kHz, one
  message per sample; baseline: the mcap reader with mcap-ros2-support's decoder.

A "sample" is one value of one channel at one time.  Each side is timed several
times, alternating, and the best time kept: these machines are shared and noisy.
The CPU-time ratio (printed on stderr) is the steadier number when other jobs compete for the cores.

    .venv/bin/python bench/ingest_bench.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.layout import run_path  # noqa: E402
from pipeline.rawio import FORCE_CHANNELS, RunWriter, read_run  # noqa: E402

T0_NS = 1_700_000_000_000_000_000
METADATA = {"subject": "A", "task": "grasp", "condition": "rhythm", "run": "1",
            "object_mass_g": "300", "grip_axis": "x", "load_axis": "z"}


def write_json_run(root: Path, duration_s: float) -> tuple[Path, int]:
    rng = np.random.default_rng(0)
    path = run_path(root, "A", "grasp", "rhythm", 1)
    force = rng.normal(size=(int(duration_s * 500), 6))
    emg = rng.normal(scale=0.05, size=(int(duration_s * 2000), 2))
    with RunWriter(path) as writer:
        writer.metadata(METADATA)
        writer.samples("/force", T0_NS, 500.0, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, force)
        writer.samples("/emg", T0_NS, 2000.0, ("AbPB", "AdP"), ("mV", "mV"), emg)
    return path, force.size + emg.size


def write_wrench_run(root: Path, duration_s: float) -> tuple[Path, int]:
    rng = np.random.default_rng(1)
    path = run_path(root, "B", "grasp", "rhythm", 1)
    n = int(duration_s * 1000)
    stamps = T0_NS + np.arange(n) * 1_000_000 + rng.integers(-100_000, 100_000, n)
    with RunWriter(path) as writer:
        writer.metadata({**METADATA, "subject": "B"})
        writer.wrench("/force", stamps, rng.normal(size=(n, 6)))
    return path, n * 6


def mcap_json_baseline(path: Path) -> None:
    with open(path, "rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(log_time_order=False):
            json.loads(message.data)


def mcap_ros2_baseline(path: Path) -> None:
    with open(path, "rb") as stream:
        for _ in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=False):
            pass


def best_of(functions, repeats: int) -> list[tuple[float, float]]:
    """Best (wall, CPU) time of each function, running them in turn ``repeats`` times."""
    best = [(float("inf"), float("inf"))] * len(functions)
    for _ in range(repeats):
        for i, function in enumerate(functions):
            wall, cpu = time.perf_counter(), time.process_time()
            function()
            best[i] = (min(best[i][0], time.perf_counter() - wall), min(best[i][1], time.process_time() - cpu))
    return best


def entry(name: str, samples: int, ours_s: float, baseline: str, baseline_s: float) -> dict:
    value, baseline_value = samples / ours_s / 1e6, samples / baseline_s / 1e6
    return {"name": name, "value": round(value, 3), "unit": "M samples/s", "baseline": baseline,
            "baseline_value": round(baseline_value, 3), "ratio": round(value / baseline_value, 3)}


def measure(quick: bool = False) -> list[dict]:
    """The results.json entries (wall time); each also printed with the CPU-time ratio, steadier on a busy machine."""
    duration_s, repeats = (60.0, 3) if quick else (300.0, 5)
    cases = [("read_run_json_msamples_per_s", write_json_run, duration_s,
              "mcap iter_messages + json.loads", mcap_json_baseline),
             ("read_run_wrench_msamples_per_s", write_wrench_run, duration_s / 5,
              "mcap iter_decoded_messages (mcap_ros2)", mcap_ros2_baseline)]
    entries = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, write, seconds, baseline, read_baseline in cases:
            path, samples = write(Path(tmp), seconds)
            # the runs are clean, but the wrench run holds /force only (so /emg is missing)
            assert [d.where for d in read_run(path).defects] == ([] if name.startswith("read_run_json") else ["/emg"])
            (ours, ours_cpu), (theirs, theirs_cpu) = best_of([lambda: read_run(path), lambda: read_baseline(path)],
                                                             repeats)
            entries.append(entry(name, samples, ours, baseline, theirs))
            print(f"{name}: CPU time {samples / ours_cpu / 1e6:.2f} vs {samples / theirs_cpu / 1e6:.2f} M samples/s, "
                  f"ratio {theirs_cpu / ours_cpu:.2f}", file=sys.stderr)
    return entries


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 60 s run instead of 300 s, fewer repeats")
    args = parser.parse_args()
    entries = measure(args.quick)
    for e in entries:
        print(f"{e['name']:34s} {e['value']:9.2f} {e['unit']}   baseline {e['baseline_value']:8.2f} "
              f"({e['baseline']})   ratio {e['ratio']:.2f}")
    print(json.dumps(entries, indent=2))


if __name__ == "__main__":
    main()
