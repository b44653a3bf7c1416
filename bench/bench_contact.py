"""Benchmark: the contact analysis against reading the same files, and the rotate demo's generation.

Run: ``.venv/bin/python bench/bench_contact.py``.  Baseline = ``read_run`` of the five demo runs
(the I/O every stage pays); measured in the same run: ``demo_rotate.write`` (budget 3 s), the analysis
of the in-memory recordings (binarize, cut, resample, average, statistics), and a 300 Hz footswitch-sized
record (PhysioNet gaitndd: 2 channels x 90,000 samples).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pipeline import demo_rotate
from pipeline.contact_analysis import Params, analyse_recordings, recording_from_arrays
from pipeline.rawio import read_run
from timing import timed


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        write_s, _ = timed(lambda: demo_rotate.write(root, seed=0))
        paths = sorted(root.rglob("*.mcap"))
        read_s, recordings = timed(lambda: [read_run(p) for p in paths])
        analyse_s, _ = timed(lambda: analyse_recordings(recordings, Params(figures=False)))
    rng = np.random.default_rng(0)
    t = np.arange(90_000) / 300.0
    feet = np.column_stack([(t % 1.07) / 1.07 < 0.62, ((t + 0.53) % 1.07) / 1.07 < 0.62]).astype(float)
    gait = recording_from_arrays(feet + rng.normal(0, 0.02, feet.shape), ["left", "right"], 300.0)
    gait_s, _ = timed(lambda: analyse_recordings([gait], Params(reference_channel="left", min_cycle_s=0.5,
                                                                max_cycle_s=2.0, rules=())))
    print(f"rotate demo: write {write_s:.2f} s (budget 3 s), read {read_s:.2f} s, analyse {analyse_s:.2f} s "
          f"-> analyse/read ratio {analyse_s / read_s:.2f}")
    print(f"300 Hz x 2 channels x 300 s footswitch record: analyse {gait_s:.2f} s "
          f"({90_000 * 2 / gait_s / 1e6:.2f} M samples/s)")


if __name__ == "__main__":
    main()
