"""Fuzzing every importer: a few hundred mutated inputs per format (truncations, flipped bytes,
garbage headers) through the importer and ``write_runs``.

Each input must either import into a run file that reads back clean, or be refused with an
InputError whose every line is one printable line naming the input (or, for what the read-back
check finds, the run file it would have written), and then nothing may be left in the output
folder.  Anything else escaping (a traceback for the user) fails, and so does a hang.
"""
from __future__ import annotations

import random
import shutil
from pathlib import Path

import edfio
import numpy as np
import pytest

from pipeline import import_c3d
from pipeline.errors import InputError
from pipeline.import_bids import bids_runs
from pipeline.import_c3d import c3d_run
from pipeline.import_edf import edf_run
from pipeline.import_xdf import xdf_run
from pipeline.importers import CsvOptions, RunLabels, csv_run, write_runs
from pipeline.rawio import RunWriter, read_run
from pipeline.protoblocks import encode_block

from conftest import FSR_CHANNELS, T0_NS, rotate_metadata
from test_fuzz_ingest import bounded
from test_import_c3d import write_c3d
from xdf_writer import Stream, write_xdf

CASES = 200
ROTATE = RunLabels(subject="A", task="rotate", condition="d65", metadata={"object_diameter_mm": "65"})
ALL_TO_FSR = CsvOptions(topic="/fsr")


def mutations(base: bytes, seed: int, count: int = CASES):
    """Truncations, 1-8 flipped bits, and the first 4-64 bytes replaced by garbage, in turn."""
    rng = random.Random(seed)
    for case in range(count):
        data = bytearray(base)
        kind = case % 3
        if kind == 0:
            data = data[:rng.randrange(len(data))]
        elif kind == 1:
            for _ in range(rng.randint(1, 8)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        else:
            size = rng.randint(4, 64)
            data[:size] = bytes(rng.randrange(256) for _ in range(size))
        yield bytes(data)


def check_import(source: Path, out: Path, importer) -> str:
    """'ok' or 'refused'; fails on anything else."""
    try:
        with bounded():
            runs = importer(source)
            paths = write_runs(out, runs)
    except InputError as refused:
        for defect in refused.defects:
            line = str(defect)
            assert line.isprintable() and "\n" not in line, line
            assert defect.file == str(source) or defect.file.startswith(str(out)) or \
                Path(defect.file).parent == source.parent, line
        assert not out.exists(), f"{source}: refused, but {sorted(out.rglob('*'))} were left"
        return "refused"
    for path in paths:
        recording = read_run(path)
        assert recording.fatal_defects == [], recording.fatal_defects
    shutil.rmtree(out)
    return "ok"


def fuzz(tmp_path: Path, base: bytes, suffix: str, importer, seed: int) -> dict[str, int]:
    outcomes = {"ok": 0, "refused": 0}
    source = tmp_path / f"input{suffix}"
    for data in mutations(base, seed):
        source.write_bytes(data)
        outcomes[check_import(source, tmp_path / "out", importer)] += 1
    # the mutations must reach the readers' error paths, not only the happy one
    assert outcomes["refused"] >= CASES // 4, outcomes
    return outcomes


def _edf_bytes(path: Path, bdf: bool) -> bytes:
    rng = np.random.default_rng(2)
    signal_class = edfio.BdfSignal if bdf else edfio.EdfSignal
    signals = [signal_class(rng.normal(0, 0.1, 200), 100, label=f, physical_dimension="mV", physical_range=(-1, 1))
               for f in FSR_CHANNELS[:2]]
    annotations = None if bdf else [edfio.EdfAnnotation(0.5, None, "bell")]
    (edfio.Bdf if bdf else edfio.Edf)(signals, annotations=annotations).write(path)
    return path.read_bytes()


def test_fuzz_csv(tmp_path):
    table = "t,thumb,index\n" + "".join(f"{i / 50:.2f},{np.sin(i):.4f},{np.cos(i):.4f}\n" for i in range(60))
    fuzz(tmp_path, table.encode(), ".csv", lambda p: [csv_run([p], options=ALL_TO_FSR, labels=ROTATE)], seed=1)


@pytest.mark.parametrize("bdf", [False, True], ids=["edf", "bdf"])
def test_fuzz_edf(tmp_path, bdf):
    base = _edf_bytes(tmp_path / "base.edf", bdf)
    fuzz(tmp_path, base, ".bdf" if bdf else ".edf", lambda p: [edf_run(p, ALL_TO_FSR, ROTATE)], seed=2 + bdf)


def test_fuzz_c3d(tmp_path, monkeypatch):
    monkeypatch.setattr(import_c3d, "READ_SECONDS_MIN", 0.3)  # the hangs ezc3d falls into end sooner
    rng = np.random.default_rng(3)
    channels = {finger: (np.abs(rng.normal(1, 0.2, 200)), "V", 0.001, 0) for finger in FSR_CHANNELS[:3]}
    write_c3d(tmp_path / "base.c3d", channels, 200.0, events=[(0.25, "bell", "Right")])
    fuzz(tmp_path, (tmp_path / "base.c3d").read_bytes(), ".c3d", lambda p: [c3d_run(p, ALL_TO_FSR, ROTATE)], seed=4)


def test_fuzz_xdf(tmp_path):
    rng = np.random.default_rng(5)
    stamps = 100.0 + np.arange(300) / 100.0
    streams = [Stream(1, "insoles", "FSR", 100.0, "float32", ["thumb", "index"], ["V", "V"], stamps,
                      rng.uniform(0, 2, (300, 2)), [(100.0, 3.0), (102.0, 3.0)]),
               Stream(2, "marks", "Markers", 0.0, "string", ["m"], ["n/a"], np.array([100.5, 101.0]),
                      ["go", "stop"], [(100.0, 3.0)])]
    write_xdf(tmp_path / "base.xdf", streams, samples_per_chunk=60)
    fuzz(tmp_path, (tmp_path / "base.xdf").read_bytes(), ".xdf", lambda p: [xdf_run(p, None, CsvOptions(), ROTATE)],
         seed=6)


def test_fuzz_bids_emg(tmp_path):
    """Mutations of the recording and of each sidecar table of a one-run dataset."""
    root = tmp_path / "bids"
    folder = root / "sub-01" / "emg"
    folder.mkdir(parents=True)
    stem = "sub-01_task-rotate_acq-d65_run-1"
    files = {"recording": folder / f"{stem}_emg.edf", "channels": folder / f"{stem}_channels.tsv",
             "events": folder / f"{stem}_events.tsv", "participants": root / "participants.tsv"}
    bases = {"recording": _edf_bytes(files["recording"], bdf=False),
             "channels": b"name\ttype\tunits\nthumb\tEMG\tmV\nindex\tEMG\tmV\n",
             "events": b"onset\tduration\ttrial_type\n0.5\tn/a\tbell\n1.0\t0.2\tlift\n",
             "participants": b"participant_id\tage\nsub-01\t30\n"}
    labels = RunLabels(metadata={"object_diameter_mm": "65"})
    outcomes = {"ok": 0, "refused": 0}
    for index, (name, base) in enumerate(bases.items()):
        for other, data in bases.items():
            files[other].write_bytes(data)
        for data in mutations(base, seed=7 + index, count=CASES // 2):
            files[name].write_bytes(data)
            outcomes[check_import(files[name], tmp_path / "out",
                                  lambda _: bids_runs(root, CsvOptions(topic="/fsr"), labels))] += 1
    assert outcomes["refused"] >= CASES // 4, outcomes


def test_fuzz_protobuf_payloads(tmp_path):
    """Mutated protobuf SampleBlock payloads in a run file: defects, never an internal error."""
    rng = np.random.default_rng(8)
    good = encode_block(T0_NS, 50.0, FSR_CHANNELS, ("V",) * 4, rng.uniform(0, 1, (25, 4)))
    for case, payload in enumerate(mutations(good, seed=9, count=2 * CASES)):
        path = tmp_path / f"sub-A_task-rotate_acq-d65_run-{case + 1:03d}.mcap"
        with RunWriter(path, encoding="protobuf") as writer:
            writer.metadata(rotate_metadata("A", "d65", case + 1))
            writer.samples("/fsr", T0_NS - 10**9, 50.0, FSR_CHANNELS, ("V",) * 4, np.ones((50, 4)))
            writer.raw_message("/fsr", payload, T0_NS, encoding="protobuf")
        with bounded():
            recording = read_run(path)
        for defect in recording.defects:
            line = str(defect)
            assert defect.file == str(path) and line.isprintable() and "internal error" not in line, line
        path.unlink()
