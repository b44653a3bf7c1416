"""Ingest throughput: ``read_run`` against the plain way of reading the same file, in the same run.

Two entries (the ``bench/results.json`` record format of issue 8):

- ``read_run_json_msamples_per_s``: a grasp run of JSON SampleBlocks (6-axis force at
  500 Hz, 2 EMG channels at 2 kHz); baseline: the mcap library's ``iter_messages`` plus
  ``json.loads`` of every message (no arrays, no checks; the least a reader must do).
- ``read_run_wrench_msamples_per_s``: /force as ROS 2 WrenchStamped at 1 kHz, one
  message per sample; baseline: the mcap reader with mcap-ros2-support's decoder.

A "sample" is one value of one channel at one time.  Each side is timed several
times, alternating, and the best time kept: these machines are shared and noisy.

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


def best_of(functions, repeats: int) -> list[float]:
    """Best wall time of each function, running them in turn ``repeats`` times."""
    best = [float("inf")] * len(functions)
    for _ in range(repeats):
        for i, function in enumerate(functions):
            start = time.perf_counter()
            function()
            best[i] = min(best[i], time.perf_counter() - start)
    return best


def entry(name: str, samples: int, ours_s: float, baseline: str, baseline_s: float) -> dict:
    value, baseline_value = samples / ours_s / 1e6, samples / baseline_s / 1e6
    return {"name": name, "value": round(value, 3), "unit": "M samples/s", "baseline": baseline,
            "baseline_value": round(baseline_value, 3), "ratio": round(value / baseline_value, 3)}


def measure(quick: bool = False) -> list[dict]:
    duration_s, repeats = (60.0, 3) if quick else (300.0, 5)
    with tempfile.TemporaryDirectory() as tmp:
        json_path, json_samples = write_json_run(Path(tmp), duration_s)
        wrench_path, wrench_samples = write_wrench_run(Path(tmp), duration_s / 5)
        assert not read_run(json_path).defects
        # the wrench run holds /force only: its sole defect is the missing /emg
        assert [d.where for d in read_run(wrench_path).defects] == ["/emg"]
        ours, theirs = best_of([lambda: read_run(json_path), lambda: mcap_json_baseline(json_path)], repeats)
        entries = [entry("read_run_json_msamples_per_s", json_samples, ours,
                         "mcap iter_messages + json.loads", theirs)]
        ours, theirs = best_of([lambda: read_run(wrench_path), lambda: mcap_ros2_baseline(wrench_path)], repeats)
        entries.append(entry("read_run_wrench_msamples_per_s", wrench_samples, ours,
                             "mcap iter_decoded_messages (mcap_ros2)", theirs))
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
