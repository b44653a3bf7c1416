"""``fingergait import edf``: EDF, EDF+, BDF and BDF+ recordings (read with ``edfio``), one run each.

Signals come out in physical units (edfio maps the stored integers linearly from the digital
to the physical range); each signal keeps its own rate, and the signals of one topic must
share it.  By default signals labelled Fx, Fy, Fz (and Tx, Ty, Tz) go to ``/force`` (in N and
N*m or N*mm) and every other signal in volts (V, mV, uV) to ``/emg`` (V is written as mV);
``--topic/--channel/--unit`` or a sidecar (``import csv``'s keys) map signals elsewhere.
EDF+/BDF+ annotations become ``/events`` (kind = the annotation's text).  A discontinuous
file (EDF+D) is refused: its records do not lie on one sample grid.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .importers import CsvOptions, ImportedRun, RunLabels, _name_labels, _refuse
from .import_signals import (SourceSignal, add_mapping_arguments, each_file, force_signals, mapping_options,
                             sidecar_of, signal_run, voltage_signals)

FORMAT = "edf"
_BDF_MAGIC = b"\xffBIOSEMI"


def read_edf_signals(path: Path) -> tuple[str, list[SourceSignal], list[tuple[int, str, str]], dict[str, str]]:
    """(format name, signals, events, source metadata) of one EDF/BDF file; refused when edfio cannot read it."""
    import edfio

    try:
        with open(path, "rb") as stream:
            magic = stream.read(8)
    except FileNotFoundError:
        raise _refuse(path, "", "no such file: expected an EDF or BDF recording") from None
    except IsADirectoryError:
        raise _refuse(path, "", "is a folder: expected an EDF or BDF recording") from None
    bdf = magic == _BDF_MAGIC
    if not bdf and magic[:1] != b"0":
        raise _refuse(path, "byte 0", f"header starts {magic!r}: expected an EDF ('0') or BDF (0xFF 'BIOSEMI') version")
    try:
        recording = (edfio.read_bdf if bdf else edfio.read_edf)(path)
        # The header says EDF+C or EDF+D; edfio's is_continuous recomputes it from record onsets
        # written as decimal text, which its own writer rounds for short records.
        continuous = not recording.reserved.startswith(("EDF+D", "BDF+D"))
        signals = [SourceSignal(s.label.strip(), s.physical_dimension.strip(), float(s.sampling_frequency),
                                s.data) for s in recording.signals]
        annotations = list(recording.annotations)
        plus = recording.reserved.startswith(("EDF+", "BDF+"))
    except Exception as exc:  # noqa: BLE001 - edfio raises anything (ValueError, IndexError, UnicodeError...)
        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise _refuse(path, "header", f"not a readable {'BDF' if bdf else 'EDF'} file ({reason[:160]})") from None
    name = ("BDF" if bdf else "EDF") + ("+" if plus else "")
    if not continuous:
        raise _refuse(path, "header", f"{name}D (discontinuous records): expected a continuous recording (EDF+C)")
    for signal in signals:
        if not (np.isfinite(signal.rate_hz) and signal.rate_hz > 0):
            raise _refuse(path, f"signal {signal.label!r}", f"sampling rate {signal.rate_hz:g} Hz: expected a positive rate")
    events = [(int(round(a.onset * 1e9)), a.text.strip(), f"duration {a.duration:g} s" if a.duration else "")
              for a in annotations if a.text.strip()]
    metadata = {"source_format": name.lower(), "source_files": path.name,
                "source_signals": ",".join(s.label for s in signals)}
    return name, signals, events, metadata


def edf_run(path: str | Path, options: CsvOptions = CsvOptions(), labels: RunLabels = RunLabels(),
            sidecar: Path | None = None) -> ImportedRun:
    """One run from an EDF/BDF file; labels from options, sidecar, else the file name.

    A BIDS-named file (``*_emg.edf``) has BIDS's ``_emg.json`` beside it, which is not read as
    our sidecar (``import bids-emg`` reads a whole dataset with its sidecars).
    """
    path = Path(path)
    _, signals, annotations, metadata = read_edf_signals(path)
    force = force_signals(signals)
    default = {"/force": force, "/emg": voltage_signals(signals, set(force))}
    return signal_run(path, signals, default, options, labels, _name_labels(path), metadata,
                      sidecar, annotations, sidecar_beside=not path.stem.endswith("_emg"))


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="EDF/EDF+/BDF/BDF+ recordings (EMG amplifiers), one run each")
    parser.add_argument("files", nargs="+", type=Path, help=".edf or .bdf files")
    add_mapping_arguments(parser)
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    options = mapping_options(args)
    return each_file(args, lambda i, path: edf_run(path, options, labels, sidecar_of(args, i)))
