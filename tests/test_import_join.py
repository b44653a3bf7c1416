"""``fingergait import ... --into RUN``: EMG from one device's EDF+ and force from another's, joined on one clock.

The known content is a demo grasp run (lab_recordings): its EMG is written as one EDF+ file starting
0.5 s into the run, its force as another starting at the run's start, each on its own clock, with
sync pulses as annotations at the true times 2.0 and 20.0 s.  The EMG file is imported with
``--partial`` (a grasp run without force), the force file joined ``--into`` it by the pulses or by
the offset; the joined run must hold the original's samples at the original's times.
"""
from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import edfio
import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.import_edf import edf_run
from pipeline.import_join import join
from pipeline.importers import CsvOptions, RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

from conftest import run_cli
from lab_recordings import (EMG_RANGE_MV, FORCE_RANGE, GRASP_METADATA, demo_grasp_run, grasp_results,
                            grip_device_metadata, resolution)

EMG_START_S = 0.5
PULSES_S = (2.0, 20.0)
DIGITAL = (-8388608, 8388607)  # BDF's 24 bits: the comparison's step


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    return demo_grasp_run(tmp_path_factory.mktemp("demo"))


def write_device(path, signals, start_s: float, pulses=PULSES_S, drift_s: float = 0.0):
    """A BDF+ of ``signals`` [(label, values, rate, unit, physical range)] whose time 0 is ``start_s`` of the
    run, with a "sync" annotation at each pulse (the last one ``drift_s`` late)."""
    stamps = [t - start_s + (drift_s if i == len(pulses) - 1 else 0.0) for i, t in enumerate(pulses)]
    bdf = [edfio.BdfSignal(values, rate, label=label, physical_dimension=unit, physical_range=limits,
                           digital_range=DIGITAL) for label, values, rate, unit, limits in signals]
    edfio.Bdf(bdf, annotations=[edfio.EdfAnnotation(t, None, "sync") for t in stamps],
              data_record_duration=0.008).write(path)


def write_devices(root, original, drift_s: float = 0.0):
    force, emg = original.signals["/force"], original.signals["/emg"]
    seconds = 30.0  # whole 8 ms records at both rates
    first = int(EMG_START_S * emg.rate_hz)
    emg_file, force_file = root / "emg.bdf", root / "force.bdf"
    write_device(emg_file, [(m, emg.channel(m)[first:first + int(seconds * emg.rate_hz)], emg.rate_hz, "mV",
                             EMG_RANGE_MV) for m in emg.channels], EMG_START_S)
    write_device(force_file, [(c, force.channel(c)[:int(seconds * force.rate_hz)] * (1e3 if c.startswith("T") else 1),
                               force.rate_hz, "Nmm" if c.startswith("T") else "N",
                               tuple(v * (1e3 if c.startswith("T") else 1) for v in FORCE_RANGE[c]))
                              for c in FORCE_CHANNELS], 0.0, drift_s=drift_s)
    return emg_file, force_file


def labels(original):
    return RunLabels(subject="A", task="grasp", condition="rhythm", run=1, metadata=grip_device_metadata(original))


def partial_run(tmp_path, original, emg_file):
    [run] = write_runs(tmp_path / "study", [edf_run(emg_file, labels=labels(original))], partial=True)
    return run


def test_a_run_written_partial_is_an_honest_error_until_joined(tmp_path, original):
    emg_file, _ = write_devices(tmp_path, original)
    with pytest.raises(InputError, match="missing required topic /force"):
        write_runs(tmp_path / "other", [edf_run(emg_file, labels=labels(original))])
    run = partial_run(tmp_path, original, emg_file)
    assert [d.problem for d in validate_study(tmp_path / "study")[1]][0].startswith("missing required topic /force")
    assert sorted(read_run(run).signals) == ["/emg"]


@pytest.mark.parametrize("how", ["event", "offset"])
def test_force_joined_by_the_sync_pulses_or_the_offset_lands_at_the_original_times(tmp_path, original, how):
    emg_file, force_file = write_devices(tmp_path, original)
    target = partial_run(tmp_path, original, emg_file)
    imported = edf_run(force_file, labels=labels(original))
    # the force file's time 0 is the run's start, which the EMG file (RUN's clock) puts at -0.5 s
    joined = join(target, imported, **({"align_event": "sync"} if how == "event" else {"offset_s": -EMG_START_S}))
    [path] = write_runs(tmp_path / "study", [joined], overwrite=True)
    recording = read_run(path)
    assert recording.defects == [] and validate_study(tmp_path / "study")[1] == []
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    assert force.start_s == 0.0 and emg.start_s == pytest.approx(EMG_START_S, abs=1e-9)
    known_force, known_emg = original.signals["/force"], original.signals["/emg"]
    step = np.array([resolution(FORCE_RANGE[c], DIGITAL) for c in FORCE_CHANNELS])
    assert np.all(np.abs(force.data - known_force.data[:force.n_samples]) <= step)
    first = int(EMG_START_S * known_emg.rate_hz)
    assert np.all(np.abs(emg.data - known_emg.data[first:first + emg.n_samples]) <= resolution(EMG_RANGE_MV, DIGITAL))
    assert [e.t_s for e in recording.events] == pytest.approx(list(PULSES_S), abs=1e-9)  # RUN's pulses, once
    assert recording.metadata["joined_files"] == "force.bdf" and recording.metadata["joined_format"] == "bdf+"
    assert recording.metadata["joined_alignment"] == ("event 'sync' x2: -0.500000 s" if how == "event"
                                                      else "offset -0.500000 s")
    # the grasp analysis finds the original's trials at the original's times
    ours, theirs = grasp_results(recording), grasp_results(original)
    assert [(r["trial"], r["muscle"]) for r in ours] == [(r["trial"], r["muscle"]) for r in theirs]
    assert [r["contact_onset_s"] for r in ours] == pytest.approx([r["contact_onset_s"] for r in theirs], abs=0.002)


@pytest.mark.parametrize("how", ["event", "offset"])
def test_the_alignment_is_on_the_run_files_own_clock(tmp_path, original, how):
    """A RUN whose first sample is 1 s into its file (a CSV whose time column starts at 1 s, or a run
    joined before): --offset and the events are on that file clock, the one its import report
    prints, so the force file's time 0 is 0.5 s on it and the EMG still starts 0.5 s after the force."""
    emg_file, force_file = write_devices(tmp_path, original)
    emg = edf_run(emg_file, labels=labels(original))
    emg.topics = [dataclasses.replace(t, t0_ns=t.t0_ns + 1_000_000_000) for t in emg.topics]
    emg.events = [(t + 1_000_000_000, kind, label) for t, kind, label in emg.events]
    [target] = write_runs(tmp_path / "study", [emg], partial=True)
    assert read_run(target).origin_ns == 1_000_000_000
    joined = join(target, edf_run(force_file, labels=labels(original)),
                  **({"align_event": "sync"} if how == "event" else {"offset_s": 1.0 - EMG_START_S}))
    assert joined.metadata["joined_alignment"].endswith("+0.500000 s")
    recording = read_run(write_runs(tmp_path / "study", [joined], overwrite=True)[0])
    assert recording.signals["/force"].start_s == 0.0
    assert recording.signals["/emg"].start_s == pytest.approx(EMG_START_S, abs=1e-9)
    assert [e.t_s for e in recording.events] == pytest.approx(list(PULSES_S), abs=1e-9)


def test_clocks_that_drift_apart_are_refused(tmp_path, original):
    emg_file, force_file = write_devices(tmp_path, original, drift_s=0.003)  # 3 ms over 18 s: 1.5 samples at 500 Hz
    target = partial_run(tmp_path, original, emg_file)
    with pytest.raises(InputError) as refused:
        join(target, edf_run(force_file, labels=labels(original)), align_event="sync")
    message = str(refused.value)
    assert len(message.splitlines()) == 1 and "force.bdf" in message
    assert "cannot be aligned by one offset (a spread of 3.000 ms, over one sample at 500 Hz)" in message


def test_a_join_without_an_alignment_or_with_nothing_new_is_refused(tmp_path, original):
    emg_file, force_file = write_devices(tmp_path, original)
    target = partial_run(tmp_path, original, emg_file)
    imported = edf_run(force_file, labels=labels(original))
    with pytest.raises(InputError, match="give one of them"):
        join(target, imported)
    with pytest.raises(InputError, match="no event 'bell'"):
        join(target, imported, align_event="bell")
    with pytest.raises(InputError, match="do not overlap the run's"):
        join(target, imported, offset_s=100.0)
    emg_again = edf_run(emg_file, CsvOptions(), labels(original))
    with pytest.raises(InputError, match="has this topic already"):
        join(target, emg_again, offset_s=0.0)


def test_the_command_line_join(tmp_path, original):
    emg_file, force_file = write_devices(tmp_path, original)
    meta = [arg for key, value in grip_device_metadata(original).items() for arg in ("--meta", f"{key}={value}")]
    first = run_cli("import", "edf", emg_file, "--out", tmp_path / "study", "--task", "grasp", "--subject", "A",
                    "--condition", "rhythm", *meta, "--partial")
    assert first.returncode == 0, first.stderr
    target = first.stdout.splitlines()[0]
    refused = run_cli("import", "edf", force_file, "--into", target)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr and "--offset/--align-event" in refused.stderr
    refused = run_cli("import", "edf", force_file, "--into", target, "--offset", "-0.5", "--meta", "object_mass_g=9")
    assert refused.returncode == 2 and refused.stderr.strip().endswith(
        "--meta: with --into, the run file names the study, the labels and the metadata")
    moved = tmp_path / "elsewhere" / Path(target).name
    moved.parent.mkdir()
    shutil.copyfile(target, moved)  # outside a study, the run could not be rewritten where it belongs
    refused = run_cli("import", "edf", force_file, "--into", moved, "--offset", "-0.5")
    assert refused.returncode == 2 and f"{moved}: not in its subject's folder sub-A/ of a study" in refused.stderr
    done = run_cli("import", "edf", force_file, "--into", target, "--align-event", "sync")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == target and lines[1] == "  from force.bdf (bdf+)"
    assert "  note: joined /force of force.bdf into sub-A_task-grasp_acq-rhythm_run-01.mcap (event 'sync' x2: " \
           "-0.500000 s); the run's clock moves by +0.500000 s so that its earliest sample, the joined file's, is at 0; " \
           "2 of its events are the run's own, kept once" in lines
    assert sorted(read_run(target).signals) == ["/emg", "/force"] and set(GRASP_METADATA) <= set(read_run(target).metadata)
