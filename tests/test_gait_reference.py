"""Real footswitch data against PhysioNet's own tables (gaitndd) and the heel-to-toe rollover (gaitpdb).

The contact analysis is the same as for fingertips: any channels, any reference channel.  The files are
read here with ``wfdb`` / numpy directly (the importer has its own tests).
"""
from pathlib import Path

import numpy as np
import pytest
import wfdb

from pipeline.contact_analysis import Params, analyse_recordings, recording_from_arrays
from pipeline.rawio import RunWriter, read_run

DATA = Path(__file__).parent / "data"  # copies of ../shared/data (tests/data/*/SOURCE.md)
GAITNDD = DATA / "physionet-gaitndd"
GAITPDB = DATA / "physionet-gaitpdb"
# Strides of healthy and Parkinsonian walking last about 1 s; standing at the start is excluded by the range.
GAIT = dict(min_cycle_s=0.5, max_cycle_s=2.0, target_period_s=1.0, rules=())



@pytest.mark.parametrize("record", ["control1", "park1"])
def test_strides_cut_at_left_foot_contact_reproduce_physionet_stride_table(record):
    signals = wfdb.rdrecord(str(GAITNDD / record))
    assert signals.fs == 300 and signals.sig_name == ["left-foot", "right-foot"]
    recording = recording_from_arrays(signals.p_signal, ["left", "right"], signals.fs, subject=record.replace("1", "X"),
                                      condition="walk", units=["adu"] * 2)
    analysis = analyse_recordings([recording], Params(reference_channel="left", **GAIT))
    assert analysis.qc == []
    cycles = analysis.cycles
    # PhysioNet's .ts table: column 1 elapsed time at the stride's end, 2 left stride interval, 10 left stance %.
    table = np.loadtxt(GAITNDD / f"{record}.ts")
    ends = (cycles.start_s + cycles.duration_s).to_numpy()
    match = np.array([np.argmin(np.abs(ends - t)) for t in table[:, 0]])
    assert np.abs(ends[match] - table[:, 0]).max() < 0.1          # every tabulated stride is found
    assert len(set(match)) == len(table)                            # one-to-one
    stride_error_samples = (cycles.duration_s.to_numpy()[match] - table[:, 1]) * signals.fs
    assert np.median(np.abs(stride_error_samples)) <= 2.0
    stance_percent = cycles.duty_left.to_numpy()[match] * 100
    assert abs(stance_percent.mean() - table[:, 9].mean()) <= 2.0
    assert np.median(np.abs(stance_percent - table[:, 9])) <= 2.0


def test_insole_typical_pattern_rolls_over_from_heel_to_toe(tmp_path):
    values = np.loadtxt(GAITPDB / "GaCo01_01.txt")
    sensors = [f"L{i}" for i in range(1, 9)]                       # L1 heel ... L8 toe (PhysioNet format.txt)
    path = tmp_path / "sub-GaCo01" / "sub-GaCo01_task-rotate_acq-walk_run-01.mcap"
    with RunWriter(path) as writer:                                 # through the real file format
        writer.metadata({"subject": "GaCo01", "task": "rotate", "condition": "walk", "run": "1",
                         "object_diameter_mm": "1"})
        writer.samples("/fsr", 1_000_000_000, 100.0, sensors, ["N"] * 8, values[:, 1:9])
    recording = read_run(path)
    analysis = analyse_recordings([recording], Params(reference_channel="L1", **GAIT))
    pattern = analysis.pattern("GaCo01", "walk")
    assert pattern.n_cycles > 80
    (heel_on, heel_off), = pattern.intervals["L1"]
    (toe_on, toe_off), = pattern.intervals["L8"]
    assert heel_on == 0.0 < toe_on < heel_off < toe_off
    # Stance is about 60 % of the stride (PhysioNet gaitndd controls: 64-68 %); the toe lands within 15 %.
    assert 0.5 < toe_off < 0.75 and toe_on < 0.15
