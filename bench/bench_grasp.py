"""Benchmark: the grasp demo's generation and the grasp stage against reading the same files.

Run: ``.venv/bin/python bench/bench_grasp.py``.  Baseline = ``read_run`` of every demo grasp run
(the I/O the stage cannot avoid), measured in the same run as: ``demo_grasp.write`` (budget 10 s),
the per-run analysis (force, contacts, EMG chain, windows) of the same recordings, the whole stage
(statistics, mixed model and figures included), and the EMG chain on one run's EMG with a gap
against a single ``sosfiltfilt`` over the whole signal (the cost of filtering finite stretches apart).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from scipy import signal as sps

from pipeline import demo_grasp, grasp, grasp_trials
from pipeline.emg import EmgChain, process
from pipeline.rawio import read_run
from timing import timed
from pipeline.stage import StageContext


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        write_s, _ = timed(lambda: demo_grasp.write(root / "raw", seed=0, data_defects=True))
        paths = sorted((root / "raw").rglob("*.mcap"))
        read_s, recordings = timed(lambda: [read_run(p) for p in paths])
        grid = np.arange(-1.0, 1.5, 0.01)
        analyse_s, _ = timed(lambda: [grasp_trials.analyse_run(r, grasp_trials.Params(), grid) for r in recordings])
        emg = recordings[0].signals["/emg"]
        del recordings
        stage_s, _ = timed(lambda: grasp.run(StageContext(raw=root / "raw", out=root)))
    data = emg.data.copy()
    data[10_000:10_050] = np.nan
    repeats = 20
    ours_s, _ = timed(lambda: [process(data, emg.rate_hz, EmgChain("seniam")) for _ in range(repeats)])
    band = sps.butter(4, (20, 450), "bandpass", fs=emg.rate_hz, output="sos")
    low = sps.butter(4, 6, "lowpass", fs=emg.rate_hz, output="sos")
    clean = np.nan_to_num(emg.data)
    plain_s, _ = timed(lambda: [sps.sosfiltfilt(low, np.abs(sps.sosfiltfilt(band, clean, axis=0)), axis=0)
                                for _ in range(repeats)])
    print(f"grasp demo: {len(paths)} runs; write {write_s:.2f} s (budget 10 s); read {read_s:.2f} s (baseline)")
    print(f"per-run analysis {analyse_s:.2f} s = {analyse_s / read_s:.2f} x read; "
          f"whole stage (read + analysis + stats + figures) {stage_s:.2f} s = {stage_s / read_s:.2f} x read")
    print(f"EMG seniam chain on {emg.n_samples} x {len(emg.channels)} samples with a gap: {ours_s / repeats * 1e3:.1f} ms "
          f"vs one sosfiltfilt pass over the whole signal {plain_s / repeats * 1e3:.1f} ms "
          f"= {ours_s / plain_s:.2f} x")


if __name__ == "__main__":
    main()
