"""``fingergait import``: lab exports into the raw data contract (one MCAP run file each).

One sub-command per input format: ``csv`` (CSV/TSV tables described by sidecar JSON or
options), ``wfdb`` (PhysioNet WFDB records), ``gaitpdb`` (the PhysioNet gaitpdb force tables),
and the lab formats of ``LAB_FORMAT_MODULES`` (C3D, EDF/BDF, BIDS-EMG, XDF), each in its own module.
``MANUAL`` is the user's description of every option (``fingergait import -h``).
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import csv
import io
import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import write_json, write_text
from .errors import Defect, InputError
from .layout import TASKS, is_label, run_path
from .rawio import (COMPRESSIONS, EMG_TO_MILLIVOLT, ENCODINGS, FORCE_CHANNELS, FORCE_UNITS, KNOWN_TOPICS, NEWTON_METRE_SPELLINGS,
                    RATE_RANGE, REQUIRED_METADATA, REQUIRED_TOPICS, RunWriter, read_run, valid_rate)

TIME_UNITS_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
DATA_TOPICS = tuple(t for t in KNOWN_TOPICS if t != "/events")
EMG_UNITS = ("mV", "uV")
DEFAULT_UNITS = {"/force": FORCE_UNITS, "/fsr": {}}
DEFAULT_TIME_COLUMNS = ("time", "t")
# Units the contract spells one way, and the factor into it (lab files write EMG in V, moments in N*mm).
_NEWTON_METRE = {spelling: ("N*m", 1.0) for spelling in NEWTON_METRE_SPELLINGS}
_NEWTON_MILLIMETRE = {spelling: ("N*m", 1e-3) for spelling in ("Nmm", "N.mm", "N*mm", "N mm", "N·mm")}
UNIT_CONVERSIONS = {"/emg": {"V": ("mV", 1e3), "µV": ("uV", 1.0), "μV": ("uV", 1.0)},
                    "/force": {**_NEWTON_METRE, **_NEWTON_MILLIMETRE, "kN": ("N", 1e3)}}
GAITPDB_RATE_HZ = 100.0
GAITPDB_CHANNELS = tuple(f"L{i}" for i in range(1, 9)) + tuple(f"R{i}" for i in range(1, 9)) + ("Ltotal", "Rtotal")
SOURCES = {
    "gaitndd": {"Name": "PhysioNet Gait in Neurodegenerative Disease Database 1.0.0",
                "URL": "https://physionet.org/content/gaitndd/1.0.0/", "License": "ODC-By-1.0"},
    "gaitpdb": {"Name": "PhysioNet Gait in Parkinson's Disease 1.0.0",
                "URL": "https://physionet.org/content/gaitpdb/1.0.0/", "License": "ODC-By-1.0"},
}
MAX_LISTED_DEFECTS = 10
# Recording formats with labelled signals (import_signals.py's shared path), one module each.
LAB_FORMAT_MODULES = ("pipeline.import_edf", "pipeline.import_bids", "pipeline.import_c3d", "pipeline.import_xdf")
_SIDECAR_KEYS = {"topic", "topics", "channels", "units", "time_column", "time_unit", "rate_hz", "delimiter", "metadata"}
_BIDS_ENTITY = re.compile(r"(?:^|_)(sub|task|acq|run)-([^_]+)")
_GAITPDB_NAME = re.compile(r"(?P<study>[A-Za-z]{2})(?P<group>Co|Pt)(?P<number>\d+)_(?P<walk>\d+)")

MANUAL = """``fingergait import``: lab exports into the raw data contract (one MCAP run file each).

Three input formats, one sub-command each::

    fingergait import csv FILE [FILE ...] --out STUDY [options]
    fingergait import wfdb RECORD.hea [RECORD.hea ...] --out STUDY [options]
    fingergait import gaitpdb FILE.txt|FILE.csv [...] --out STUDY [options]

**csv** -- a CSV/TSV (or whitespace-separated) table with a time column makes one run; several
files make one run together (e.g. ``force.csv`` and ``emg.csv`` on the same clock).  Each file is
described by a sidecar JSON (``--sidecar FILE.json``, one per input file in order; by default
``<file stem>.json`` next to the file when it exists) and/or by options::

    {"topic": "/fsr",                        # or "topics": {"/force": {...}, "/emg": {...}}
     "time_column": "t", "time_unit": "s",   # s, ms, us or ns; default column "time" or "t"
     "channels": {"col_in_file": "thumb", ...},   # column -> channel (a list keeps the names;
                                                  # default: every column except the time)
     "units": {"thumb": "V", ...},           # or one unit for all channels
     "rate_hz": 50,                          # optional: declared rate (default: inferred)
     "metadata": {"subject": "A", "task": "rotate", "condition": "d65", "run": 1,
                  "object_diameter_mm": "65"}}

The multi-topic form maps column groups of one file to topics:
``"topics": {"/force": {"channels": {"fx": "Fx", ...}}, "/emg": {"channels": {...}, "units": "mV"}}``.
Options (override the sidecar): ``--time-column``, ``--time-unit``, ``--rate``, ``--delimiter``
(every file); ``--topic``, ``--channel COLUMN[=NAME]``, ``--unit [CHANNEL=]UNIT`` (one file only);
``--task``, ``--subject``, ``--condition``, ``--run``, ``--meta KEY=VALUE`` (the run).
Default units: /force Fx Fy Fz in N and Tx Ty Tz in N*m, /fsr in a.u.; /emg needs mV or uV.

**wfdb** -- a PhysioNet WFDB record (e.g. gaitndd footswitch records ``control1.hea`` with its
``.let``/``.rit`` signal files) becomes a ``rotate`` run whose ``/fsr`` channels are the record's
signals (gaitndd's ``left-foot``/``right-foot`` are named ``left``/``right``), in physical units
(ADC units / gain, as ``wfdb`` returns them); a header without units gives ``a.u.``.

**gaitpdb** -- a PhysioNet gaitpdb file (time, 8 insole sensors per foot in N, the two foot totals;
whitespace-separated ``.txt`` or a comma-separated conversion with a header row) becomes a ``rotate``
run at the documented 100 Hz with ``/fsr`` channels L1..L8, R1..R8, Ltotal, Rtotal in N.

Labels: subject/condition/run given as options or sidecar metadata are used as given and refused
unless letters and digits.  Otherwise they come from the file name: BIDS entities (``sub-``,
``task-``, ``acq-``, ``run-``) if present, else the name with everything but letters and digits
dropped (gaitndd ``control1`` -> subject ``control1``; gaitpdb ``GaCo01_01`` -> subject ``GaCo01``,
run 1, condition ``walk``, or ``dualtask`` for Ga walk 10); condition defaults to ``walk`` for gait
records and must be given for CSV.  ``rotate`` runs of an object should carry
``--meta object_diameter_mm=MM``; gait records have no object and leave it out (the contract's
``object_diameter_mm`` is optional).

Time and rate: the rate is inferred from the time column -- the median step, refined by a least
squares fit over the whole file and written as the shortest decimal that stays within a tenth of a
sample of that fit over the run -- unless declared (``--rate``/``rate_hz``; gaitpdb: 100 Hz, although
its time column runs at 100.007 Hz).  Steps are counted in whole sample periods, one at a time, and
every time stamp must lie within half a period of the grid fitted to the file: jitter up to a
quarter period is tolerated, and a declared rate slightly off the file's clock is not a defect.
Refused, with the line: time going backwards or repeating, a step under half a period, stamps off
the grid (irregular rows such as a stride table).  A gap (a step of two or more periods) and a NaN
cell are refused too, unless ``--allow-gaps``: then they are written as the contract's real gaps
and nulls (which ``validate`` reports and ``run`` excludes).

Output: ``STUDY/sub-<subject>/sub-<subject>_task-<task>_acq-<condition>_run-<NN>.mcap``; the
study's participants.tsv and dataset_description.json are created or extended.  Input files are
never modified.  Every run file is written to a temporary name in its folder, read back and
checked against the contract, and only then renamed into place -- all inputs of one command or
none.  An existing run file is refused unless ``--overwrite``.  Each import prints its report
(every topic's channels with the signal and unit each came from, what was left out and why, the
reader's notes); ``--dry-run`` prints it and writes nothing.  Units: /force in N and N*m (N*mm
and kN converted; volts need ``--calibration CHANNEL=FACTOR``), EMG in a voltage.

Two devices, one run: write the first file with ``--partial`` (a run still missing a required
topic), then join the second with ``--into RUN --offset S`` or ``--into RUN --align-event KIND``.

Examples::

    fingergait import csv fsr_log.csv --out study --task rotate --subject A --condition d65 \\
        --run 1 --time-column t --unit V --meta object_diameter_mm=65
    fingergait import csv force.csv emg.csv --sidecar force.json --sidecar emg.json --out study
    fingergait import wfdb tests/data/physionet-gaitndd/control1.hea \\
        tests/data/physionet-gaitndd/park1.hea --out gaitndd
    fingergait import gaitpdb tests/data/physionet-gaitpdb/GaCo01_01.txt \\
        tests/data/physionet-gaitpdb/GaPt03_01.csv --out gaitpdb
    fingergait validate gaitpdb --params gaitpdb.yaml   # gaitpdb.yaml: "contact: {reference_channel: R1}"
"""


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class Table:
    """A numeric table as read from a text file; ``lines`` are the file's line numbers (1-based)."""

    path: Path
    columns: tuple[str, ...]
    lines: np.ndarray
    values: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(name)]


@dataclass(frozen=True)
class Grid:
    """Where each row of a table falls on a regular sample grid."""

    rate_hz: float
    slots: np.ndarray  # sample index of each row from the first row (gaps skip slots)

    @property
    def segments(self) -> list[tuple[int, int]]:
        """(first row, end row) of each run of consecutive samples."""
        breaks = np.flatnonzero(np.diff(self.slots) > 1) + 1
        edges = [0, *breaks.tolist(), len(self.slots)]
        return list(zip(edges[:-1], edges[1:]))


@dataclass(frozen=True)
class TopicData:
    topic: str
    channels: tuple[str, ...]
    units: tuple[str, ...]
    t0_ns: int
    grid: Grid
    data: np.ndarray  # rows × channels
    sources: tuple[str, ...] = ()  # per channel, the file's column or signal it came from (empty: the same names)
    source_units: tuple[str, ...] = ()  # per channel, the unit the file gave it (empty: as ``units``)


@dataclass
class ImportedRun:
    """One run ready to be written: labels, metadata, topics, and where it came from."""

    sources: list[Path]
    subject: str
    task: str
    condition: str
    run: int
    metadata: dict[str, str]
    topics: list[TopicData]
    participant: dict[str, str] = field(default_factory=dict)
    source_dataset: str | None = None  # a key of SOURCES
    source_description: dict | None = None  # a SourceDatasets entry the input states itself (a BIDS dataset_description.json)
    events: list[tuple[int, str, str]] = field(default_factory=list)  # (t ns on the topics' clock, kind, label)
    left_out: list[tuple[str, str]] = field(default_factory=list)  # (signal of the file, why it was not imported)
    notes: list[str] = field(default_factory=list)  # choices the import made that the user should know of


def _refuse(file, where: str, problem: str) -> InputError:
    return InputError(Defect(str(file), where, problem))


def _refuse_option(option: str, problem: str) -> InputError:
    return InputError(Defect("command line", option, problem))


def _limited(defects: list[Defect]) -> list[Defect]:
    if len(defects) <= MAX_LISTED_DEFECTS:
        return defects
    rest = len(defects) - MAX_LISTED_DEFECTS
    return defects[:MAX_LISTED_DEFECTS] + [Defect(defects[0].file, "", f"... and {rest} more like these")]


# --------------------------------------------------------------------------- tables


def _delimiter(path: Path, first_line: str, delimiter: str | None) -> str | None:
    """The cell separator; None means runs of whitespace."""
    if delimiter is not None:
        separator = {"tab": "\t", "\\t": "\t", "whitespace": None, "comma": ","}.get(delimiter, delimiter)
        if separator is not None and len(separator) != 1:
            raise _refuse(path, "delimiter", f"{delimiter!r}: expected one character, tab or whitespace")
        return separator
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return ","
    if suffix in (".tsv", ".tab"):
        return "\t"
    if "," in first_line:
        return ","
    if "\t" in first_line and " " not in first_line.strip():
        return "\t"
    return None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _cells(line: str, separator: str | None) -> list[str]:
    if separator is None:
        return line.split()
    return [cell.strip() for cell in next(csv.reader([line], delimiter=separator))]


def _fast_values(text: str, separator: str | None, header: bool, n_columns: int, n_rows: int) -> np.ndarray | None:
    """The table through pandas' C parser, or None unless it is certainly the same as the checked path.

    pandas turns short rows and empty cells into NaN, so any NaN (and any parse error or
    shape mismatch) sends the file to the checked path, which says exactly what is wrong.
    """
    import pandas as pd

    try:
        frame = pd.read_csv(io.StringIO(text), sep=r"\s+" if separator is None else separator,
                            header=0 if header else None, index_col=False, dtype=float,
                            float_precision="round_trip", skip_blank_lines=True, engine="c")
    except (ValueError, TypeError, pd.errors.ParserError):
        return None
    values = frame.to_numpy(dtype=float)
    if values.shape != (n_rows, n_columns) or np.isnan(values).any():
        return None
    return values


def _checked_values(path: Path, rows: list[list[str]], numbers: np.ndarray, columns: tuple[str, ...]) -> np.ndarray:
    """Cell by cell, naming every row of the wrong width and every cell that is not a number."""
    defects = [Defect(str(path), f"line {n}", f"{len(row)} cells: expected {len(columns)} like the first line")
               for n, row in zip(numbers, rows) if len(row) != len(columns)]
    if defects:
        raise InputError(_limited(defects))
    try:
        return np.array(rows, dtype=float).reshape(len(rows), len(columns))
    except ValueError:
        for n, row in zip(numbers, rows):
            for c, cell in enumerate(row):
                if not _is_number(cell):
                    what = "empty cell" if not cell else f"{cell!r} is not a number"
                    defects.append(Defect(str(path), f"line {n}, column {c + 1} ({columns[c]!r})",
                                          f"{what}: expected a number (NaN for a missing sample)"))
        raise InputError(_limited(defects)) from None


def read_table(path: str | Path, delimiter: str | None = None, fast: bool = True) -> Table:
    """A numeric text table with an optional header row (without one, columns are named 1, 2, ...).

    Blank lines are skipped; every other line must have as many cells as the first.  A cell
    that is not a number is refused with its line and column; ``NaN`` is a number (missing).
    ``fast`` tries pandas' C parser first (4-5 times faster, bench/bench_import_table.py) and
    falls back to the checked path.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise _refuse(path, "", "no such file") from None
    except IsADirectoryError:
        raise _refuse(path, "", "is a folder: expected a CSV/TSV file") from None
    except UnicodeDecodeError as exc:
        raise _refuse(path, f"byte {exc.start}", "not UTF-8 text: expected a CSV/TSV export") from None
    lines = text.splitlines()
    numbers = np.array([n for n, line in enumerate(lines, start=1) if line.strip()], dtype=np.int64)
    if not numbers.size:
        raise _refuse(path, "", "empty file: expected a table with a time column")
    separator = _delimiter(path, lines[numbers[0] - 1], delimiter)
    first = _cells(lines[numbers[0] - 1], separator)
    # A header names its first column; a first line that starts with a number is data, and a bad
    # cell in it is that line's defect (not a column name that shifts every line number by one).
    header = not _is_number(first[0]) if first else False
    if header:
        columns = tuple(first)
        empty = [i + 1 for i, name in enumerate(columns) if not name]
        duplicate = sorted({name for name in columns if columns.count(name) > 1})
        if empty or duplicate:
            raise _refuse(path, f"line {numbers[0]} (header)",
                          f"column names must be unique and non-empty (empty: {empty}, repeated: {duplicate})")
        numbers = numbers[1:]
    else:
        columns = tuple(str(i) for i in range(1, len(first) + 1))
    if not numbers.size:
        raise _refuse(path, "", "no data rows after the header")
    values = _fast_values(text, separator, header, len(columns), numbers.size) if fast else None
    if values is None:
        values = _checked_values(path, [_cells(lines[n - 1], separator) for n in numbers], numbers, columns)
    return Table(path, columns, numbers, values)


# --------------------------------------------------------------------------- time


def _shortest_rate(rate_hz: float, span_samples: int) -> float:
    """The shortest decimal rate whose grid stays within 0.1 sample of ``rate_hz`` over the span."""
    for digits in range(1, 17):
        rounded = float(f"{rate_hz:.{digits}g}")
        if abs(span_samples / rounded - span_samples / rate_hz) * rate_hz <= 0.1:
            return rounded
    return rate_hz


def sample_grid(times_s: np.ndarray, lines: np.ndarray, file, column: str,
                rate_hz: float | None = None, allow_gaps: bool = False) -> Grid:
    """Place each row's time on a regular grid at ``rate_hz`` (inferred when None).

    Steps are rounded to whole sample periods one at a time, so jitter of up to half a
    period is tolerated and never accumulates; a step of two or more periods is a gap.
    """
    where = lambda i: f"line {lines[i]}, column {column!r}"  # noqa: E731 - row index -> location
    times_s = np.asarray(times_s, dtype=float)
    bad = np.flatnonzero(~np.isfinite(times_s))
    if bad.size:
        raise _refuse(file, where(bad[0]), f"time is {times_s[bad[0]]}: expected a finite number")
    if times_s.size < 2:
        raise _refuse(file, "", f"{times_s.size} sample: at least 2 are needed to infer the sampling rate")
    steps = np.diff(times_s)
    backwards = np.flatnonzero(steps <= 0)
    if backwards.size:
        i = int(backwards[0])
        raise _refuse(file, where(i + 1), f"time {times_s[i + 1]:.9g} s does not follow {times_s[i]:.9g} s "
                                          f"(line {lines[i]}): expected strictly increasing time")
    period = 1.0 / rate_hz if rate_hz else float(np.median(steps))
    slots_per_step = np.rint(steps / period).astype(np.int64)
    short = np.flatnonzero(slots_per_step == 0)
    if short.size:
        i = int(short[0])
        raise _refuse(file, where(i + 1), f"step of {steps[i]:.6g} s is under half the sampling period "
                                          f"({period:.6g} s): expected regularly sampled rows")
    gaps = np.flatnonzero(slots_per_step > 1)
    if gaps.size and not allow_gaps:
        defects = [Defect(str(file), where(int(i) + 1),
                          f"gap of {slots_per_step[i] - 1} samples ({steps[i]:.6g} s step at {1 / period:.6g} Hz): "
                          "expected consecutive samples (pass --allow-gaps to write it as a gap)") for i in gaps]
        raise InputError(_limited(defects))
    slots = np.concatenate([[0], np.cumsum(slots_per_step)])
    # Every stamp must lie within half a period of one regular grid (fitted, so that a
    # declared rate a little off the file's clock is not mistaken for irregular sampling).
    fitted_period, intercept = np.polyfit(slots, times_s - times_s[0], 1)
    off_grid = times_s - times_s[0] - (intercept + fitted_period * slots)
    worst = int(np.argmax(np.abs(off_grid)))
    if abs(off_grid[worst]) > fitted_period / 2:
        raise _refuse(file, where(worst), f"time {times_s[worst]:.9g} s is {abs(off_grid[worst]):.6g} s off the regular "
                                          f"{1 / fitted_period:.6g} Hz grid fitted to the file: expected regularly "
                                          "sampled rows (jitter under half a period)")
    if not rate_hz:
        rate_hz = _shortest_rate(1.0 / float(fitted_period), int(slots[-1]))
    return Grid(float(rate_hz), slots)


def _missing_samples(data: np.ndarray, lines: np.ndarray, columns: list[str], file, allow_gaps: bool,
                     row: str = "line") -> None:
    """Refuse NaN/inf samples unless gaps are allowed; ``row`` says what ``lines`` number."""
    if allow_gaps:
        return
    rows, cols = np.nonzero(~np.isfinite(data))
    defects = [Defect(str(file), f"{row} {lines[r]}, column {columns[c]!r}",
                      f"{data[r, c]} sample: expected a finite number (pass --allow-gaps to write it as missing)")
               for r, c in zip(rows, cols)]
    if defects:
        raise InputError(_limited(defects))


# --------------------------------------------------------------------------- labels and metadata


def _label(value, what: str, file) -> str:
    text = str(value).strip()
    if not is_label(text):
        raise _refuse(file, what, f"{text!r} is not a label: expected letters and digits only (e.g. A, 07, P12)")
    return text


def sanitized_label(text: str) -> str:
    """A label made from a file name: letters and digits kept, everything else dropped."""
    return re.sub(r"[^A-Za-z0-9]", "", text)


def _run_number(value, file) -> int:
    text = str(value).strip()
    if not text.isdigit():
        raise _refuse(file, "run", f"{text!r} is not a run number: expected digits")
    return int(text)


def _parse_assignments(items: list[str] | None, option: str) -> dict[str, str]:
    result = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise _refuse_option(option, f"{item!r}: expected KEY=VALUE")
        result[key.strip()] = value.strip()
    return result


def _metadata_value(value) -> str:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise ValueError
    return str(value)


@dataclass(frozen=True)
class RunLabels:
    """Subject, task, condition and run as given on the command line (None where not given)."""

    subject: str | None = None
    task: str | None = None
    condition: str | None = None
    run: int | None = None
    metadata: dict[str, str] = field(default_factory=dict)


def _finish_run(file, given: dict[str, str], derived: dict[str, str], labels: RunLabels) -> tuple[dict[str, str], tuple]:
    """Metadata with subject/task/condition/run resolved: options > given metadata > file name.

    Given labels are refused when malformed; derived ones were sanitized already.
    """
    metadata = {**given, **labels.metadata}
    for key in ("subject", "task", "condition", "run"):
        value = getattr(labels, key)
        if value is not None:
            metadata[key] = str(value)
    for key in ("subject", "condition"):
        if key in metadata:
            metadata[key] = _label(metadata[key], key, file)
        elif derived.get(key):
            metadata[key] = derived[key]
        else:
            raise _refuse(file, key, f"no {key} label: give --{key} or metadata.{key} in the sidecar")
    task = metadata.get("task", derived.get("task"))
    if task not in TASKS:
        raise _refuse(file, "task", f"task is {task!r}: expected one of {', '.join(TASKS)} (give --task)")
    metadata["task"] = task
    metadata["run"] = str(_run_number(metadata.get("run", derived.get("run", "1")), file))
    for key in REQUIRED_METADATA[task]:
        if key not in metadata:
            raise _refuse(file, key, f"missing metadata {key!r}, required for task {task!r}: "
                                     f"give --meta {key}=VALUE or put it in the sidecar's metadata")
    return metadata, (metadata["subject"], task, metadata["condition"], int(metadata["run"]))


def _name_labels(path: Path) -> dict[str, str]:
    """Labels from a file name: BIDS entities if any, else the sanitized stem as subject."""
    entities = dict(_BIDS_ENTITY.findall(path.stem))
    if entities:
        names = {"sub": "subject", "task": "task", "acq": "condition", "run": "run"}
        return {names[k]: (v if k == "task" else sanitized_label(v)) for k, v in entities.items()}
    return {"subject": sanitized_label(path.stem)}


# --------------------------------------------------------------------------- csv


@dataclass(frozen=True)
class CsvOptions:
    """Command-line overrides of the sidecars (None where not given)."""

    time_column: str | None = None
    time_unit: str | None = None
    rate_hz: float | None = None
    delimiter: str | None = None
    topic: str | None = None
    channels: tuple[str, ...] = ()
    units: tuple[str, ...] = ()
    allow_gaps: bool = False
    calibration: tuple[str, ...] = ()  # CHANNEL=FACTOR: N (or N*m) per unit of the file, for /force channels


def read_sidecar(path: str | Path) -> dict:
    path = Path(path)
    try:
        sidecar = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _refuse(path, "", "no such sidecar file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _refuse(path, "", f"not valid JSON ({exc})") from None
    if not isinstance(sidecar, dict):
        raise _refuse(path, "", "expected a JSON object")
    unknown = sorted(set(sidecar) - _SIDECAR_KEYS)
    if unknown:
        raise _refuse(path, ", ".join(unknown), f"unknown sidecar keys: expected some of {', '.join(sorted(_SIDECAR_KEYS))}")
    for key in ("topic", "time_column", "time_unit", "delimiter"):
        if key in sidecar and not isinstance(sidecar[key], str):
            raise _refuse(path, key, f"{sidecar[key]!r}: expected a string")
    if "topics" in sidecar and {"topic", "channels", "units"} & set(sidecar):
        raise _refuse(path, "topics", "give either \"topics\" or \"topic\"/\"channels\"/\"units\", not both")
    return sidecar


def _channel_map(spec, columns: tuple[str, ...], path, excluded: tuple[str, ...], source,
                 what: str = "column") -> dict[str, str]:
    """column -> channel name, from a sidecar/option spec (dict, list or None = all columns but ``excluded``)."""
    if spec is None:
        mapping = {c: c for c in columns if c not in excluded}
    elif isinstance(spec, list) and all(isinstance(c, str) for c in spec):
        mapping = {c: c for c in spec}
    elif isinstance(spec, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in spec.items()):
        mapping = dict(spec)
    else:
        raise _refuse(source, "channels", "expected {\"column\": \"channel\", ...} or a list of column names")
    missing = [c for c in mapping if c not in columns]
    if missing:
        raise _refuse(path, "header", f"no {what} {', '.join(map(repr, missing))}: the file has {list(columns)}")
    names = list(mapping.values())
    if not mapping or any(not n.strip() for n in names) or len(set(names)) != len(names):
        raise _refuse(source, "channels", f"channel names must be unique and non-empty, got {names}")
    return mapping


def force_unit_problem(channel: str, unit: str) -> str | None:
    """Why ``unit`` cannot be /force channel ``channel``'s (None when it is the contract's N or N*m)."""
    expected = FORCE_UNITS.get(channel)
    if expected is None:
        return f"/force channel {channel!r}: expected the channels {', '.join(FORCE_CHANNELS)}"
    if unit == expected:
        return None
    what = "force" if expected == "N" else "moment"
    if unit in EMG_TO_MILLIVOLT:
        return (f"{channel} in {unit}: a {what} channel must be in {expected}; a force sensor or plate in volts needs "
                f"its calibration (give --calibration {channel}=FACTOR, {expected} per {unit}, for each channel)")
    return f"{channel} in {unit or 'no unit'}: a {what} channel must be in {expected} (or a unit convertible to it)"


def _calibrations(items: tuple[str, ...]) -> dict[str, float]:
    factors = {}
    for channel, text in _parse_assignments(list(items), "--calibration").items():
        try:
            factor = float(text)
        except ValueError:
            factor = float("nan")
        if not (np.isfinite(factor) and factor != 0):
            raise _refuse_option("--calibration", f"{channel}={text}: expected a finite, non-zero number")
        factors[channel] = factor
    return factors


def _channel_units(topic: str, channels: list[str], spec, source,
                   file_units: dict[str, str] | None = None,
                   calibration: dict[str, float] | None = None) -> tuple[list[str], np.ndarray]:
    """Each channel's unit in the contract (given > the file's > the topic's default) and the factor to it.

    /force channels must end in N (forces) and N*m (moments) and EMG in mV or uV: anything else is
    refused, volts with the way to give the calibration (``calibration``: factor into N or N*m)."""
    if isinstance(spec, str):
        spec = {c: spec for c in channels}
    elif spec is None:
        spec = {}
    elif not (isinstance(spec, dict) and all(isinstance(v, str) for v in spec.values())):
        raise _refuse(source, f"{topic} units", "expected a unit string or {\"channel\": \"unit\", ...}")
    unknown = sorted(set(spec) - set(channels))
    if unknown:
        raise _refuse(source, f"{topic} units", f"units given for unknown channels {unknown} (channels: {channels})")
    calibration = (calibration or {}) if topic == "/force" else {}
    uncalibrated = sorted(set(calibration) - set(channels))
    if uncalibrated:
        raise _refuse_option("--calibration", f"channels {uncalibrated}: a calibration applies to /force channels "
                                              f"({', '.join(channels)})")
    defaults = {**DEFAULT_UNITS.get(topic, {}), **(file_units or {})}
    units, scales = [], []
    for channel in channels:
        unit = spec.get(channel, defaults.get(channel, "a.u." if topic == "/fsr" else None))
        if channel in calibration:
            if FORCE_UNITS.get(channel) in (unit, UNIT_CONVERSIONS["/force"].get(unit, (None,))[0]):
                raise _refuse_option("--calibration", f"{channel} is in {unit} already: a calibration converts a "
                                                      "channel recorded in volts (or another unit) into N or N*m")
            unit, scale = FORCE_UNITS.get(channel, unit), calibration[channel]
        else:
            unit, scale = UNIT_CONVERSIONS.get(topic, {}).get(unit, (unit, 1.0))
        scales.append(scale)
        if unit is None or (topic == "/emg" and unit not in EMG_UNITS):
            raise _refuse(source, f"{topic} {channel}", f"unit {unit or 'missing'}: EMG channels need one of {', '.join(EMG_UNITS)}"
                          if topic == "/emg" else f"no unit for channel {channel!r}: give --unit {channel}=UNIT")
        problem = force_unit_problem(channel, unit) if topic == "/force" else None
        if problem:
            raise _refuse(source, f"/force {channel}", problem)
        units.append(unit)
    return units, np.array(scales)


def _option_units(items: tuple[str, ...]):
    """``--unit V`` (all channels) or ``--unit thumb=V`` (one channel)."""
    if not items:
        return None
    if len(items) == 1 and "=" not in items[0]:
        return items[0]
    return _parse_assignments(list(items), "--unit")


def _csv_topics(table: Table, sidecar: dict, options: CsvOptions, source, task: str | None) -> tuple[str, list[tuple]]:
    """The time column and [(topic, {column: channel}, units, scales)] of one file."""
    time_column = options.time_column or sidecar.get("time_column")
    if time_column is None:
        time_column = next((c for c in table.columns if c.lower() in DEFAULT_TIME_COLUMNS), None)
        if time_column is None:
            raise _refuse(table.path, "header", f"no time column: expected a column named 'time' or 't' "
                                                f"(give --time-column; columns: {list(table.columns)})")
    elif time_column not in table.columns:
        raise _refuse(table.path, "header", f"no time column {time_column!r}: the file has {list(table.columns)}")
    return time_column, topic_groups(table.path, table.columns, sidecar, options, source, task, (time_column,))


def topic_groups(path, columns: tuple[str, ...], sidecar: dict, options, source, task: str | None,
                 excluded: tuple[str, ...] = (), file_units: dict[str, str] | None = None,
                 what: str = "column") -> list[tuple]:
    """[(topic, {column: channel}, units, scales)] of one file's ``columns`` by options or sidecar.

    ``options`` has ``topic``, ``channels`` and ``units`` (command-line overrides);
    ``file_units`` are the units the file itself declares per column; ``scales`` convert the
    values into the contract's units (V -> mV for EMG, N*mm -> N*m for torques).
    """
    # --unit alone over several topics (a sidecar's "topics", a format's default mapping) sets units
    # within them; with --topic/--channel it describes the one topic they make.
    over_topics = bool(options.units) and not (options.topic or options.channels) and "topics" in sidecar
    if (options.topic or options.channels or options.units) and not over_topics:
        spec = {"topic": options.topic or sidecar.get("topic"),
                "channels": _parse_channel_options(options.channels) if options.channels else sidecar.get("channels"),
                "units": _option_units(options.units) if options.units else sidecar.get("units")}
        topics = {spec["topic"]: spec}
    elif "topics" in sidecar:
        topics = sidecar["topics"]
        if (not isinstance(topics, dict) or not topics
                or not all(isinstance(v, dict) and set(v) <= {"channels", "units"} for v in topics.values())):
            raise _refuse(source, "topics", "expected {\"/topic\": {\"channels\": ..., \"units\": ...}, ...}")
    else:
        topics = {sidecar.get("topic"): sidecar}
    given_units = _option_units(options.units) if over_topics else None
    if isinstance(given_units, str) and len(topics) > 1:
        raise _refuse_option("--unit", f"{given_units!r} for every channel of {', '.join(map(str, topics))}: give "
                                       "--unit CHANNEL=UNIT for the channels it is meant for")
    result, used, units_used = [], {}, set()
    for topic, spec in topics.items():
        if topic is None:
            if task != "rotate":
                raise _refuse(source, "topic", "no topic: give --topic or \"topic\" in the sidecar (/force, /emg or /fsr)")
            topic = "/fsr"
        if topic not in DATA_TOPICS:
            raise _refuse(source, "topic", f"topic {topic!r}: expected one of {', '.join(DATA_TOPICS)}")
        mapping = _channel_map(spec.get("channels"), columns, path, excluded, source, what)
        for column in excluded:
            if column in mapping:
                raise _refuse(source, topic, f"the time column {column!r} cannot also be a channel")
        for column in mapping:
            if column in used:
                raise _refuse(source, topic, f"column {column!r} is already mapped to {used[column]}")
            used[column] = topic
        declared = {mapping[c]: u for c, u in (file_units or {}).items() if c in mapping}
        units = spec.get("units")
        if isinstance(given_units, str):
            units = given_units
        elif given_units:
            units = {**(units if isinstance(units, dict) else {c: units for c in mapping.values()} if units else {}),
                     **{c: u for c, u in given_units.items() if c in mapping.values()}}
            units_used |= set(given_units) & set(mapping.values())
        result.append((topic, mapping, *_channel_units(topic, list(mapping.values()), units, source, declared,
                                                        _calibrations(getattr(options, "calibration", ())))))
    if isinstance(given_units, dict) and set(given_units) - units_used:
        raise _refuse_option("--unit", f"units for channels {sorted(set(given_units) - units_used)}, which no topic "
                                       "of this import has")
    if getattr(options, "calibration", ()) and "/force" not in {group[0] for group in result}:
        raise _refuse_option("--calibration", "no /force topic in this import: a calibration applies to /force channels")
    return result


def _parse_channel_options(items: tuple[str, ...]) -> dict[str, str]:
    """``--channel COLUMN`` keeps the name; ``--channel COLUMN=NAME`` renames."""
    mapping = {}
    for item in items:
        column, _, name = item.partition("=")
        if column.strip() in mapping:
            raise _refuse_option("--channel", f"column {column.strip()!r} is given twice")
        mapping[column.strip()] = (name or column).strip()
    return mapping


def _load_sidecars(paths: list[Path], sidecars) -> tuple[list[tuple[Path, dict, Path]], dict[str, str]]:
    """[(file, sidecar, where its description came from)] and the sidecars' merged metadata."""
    given: dict[str, str] = {}
    loaded = []
    for i, path in enumerate(paths):
        sidecar_path = Path(sidecars[i]) if sidecars else path.with_suffix(".json")
        sidecar = read_sidecar(sidecar_path) if sidecars or sidecar_path.is_file() else {}
        source = sidecar_path if sidecar else path
        metadata = sidecar.get("metadata", {})
        if not isinstance(metadata, dict):
            raise _refuse(source, "metadata", "expected a JSON object of strings and numbers")
        for key, value in metadata.items():
            try:
                text = _metadata_value(value)
            except ValueError:
                raise _refuse(source, f"metadata.{key}", f"{value!r}: expected a string or a number") from None
            if given.get(key, text) != text:
                raise _refuse(source, f"metadata.{key}", f"{text!r} disagrees with {given[key]!r} from another sidecar")
            given[key] = text
        loaded.append((path, sidecar, source))
    return loaded, given


def _file_topics(path: Path, sidecar: dict, source: Path, options: CsvOptions, task: str) \
        -> tuple[list[tuple], list[tuple[str, str]]]:
    """[(topic, channels, units, grid, data, first time in s, columns)] of one file, and its columns left out."""
    table = read_table(path, options.delimiter or sidecar.get("delimiter"))
    time_column, groups = _csv_topics(table, sidecar, options, source, task)
    unit = options.time_unit or sidecar.get("time_unit", "s")
    if unit not in TIME_UNITS_S:
        raise _refuse(source, "time_unit", f"{unit!r}: expected one of {', '.join(TIME_UNITS_S)}")
    rate = options.rate_hz or sidecar.get("rate_hz")
    if rate is not None and not valid_rate(rate):
        raise _refuse(source, "rate_hz", f"{rate!r}: expected {RATE_RANGE}")
    times_s = table.column(time_column) * TIME_UNITS_S[unit]
    grid = sample_grid(times_s, table.lines, path, time_column, rate, options.allow_gaps)
    parts = []
    for topic, mapping, units, scales in groups:
        columns = list(mapping)
        data = table.values[:, [table.columns.index(c) for c in columns]] * scales
        _missing_samples(data, table.lines, columns, path, options.allow_gaps)
        parts.append((topic, tuple(mapping.values()), tuple(units), grid, data, float(times_s[0]), tuple(columns)))
    mapped = {c for _, mapping, _, _ in groups for c in mapping}
    left_out = [(c, "not mapped to a topic (name it with --channel or in the sidecar's channels)")
                for c in table.columns if c != time_column and c not in mapped]
    return parts, left_out


def csv_run(paths: list[str | Path], sidecars: list[str | Path] | None = None,
            options: CsvOptions = CsvOptions(), labels: RunLabels = RunLabels()) -> ImportedRun:
    """One run from one or more CSV/TSV files sharing a clock (one topic group per file or column group)."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise InputError("no input file given")
    missing = [Defect(str(p), "", "no such file: expected a CSV/TSV export") for p in paths if not p.is_file()]
    if missing:
        raise InputError(missing)
    if sidecars and len(sidecars) != len(paths):
        raise _refuse_option("--sidecar", f"{len(sidecars)} sidecars for {len(paths)} files: give one per file, in order")
    if len(paths) > 1 and (options.topic or options.channels or options.units):
        raise _refuse_option("--topic/--channel/--unit", "these describe one file: with several files, give a sidecar per file")
    loaded, given = _load_sidecars(paths, sidecars)
    metadata, key = _finish_run(paths[0], given, _name_labels(paths[0]), labels)
    pending, left_out = [], []
    for path, sidecar, source in loaded:
        parts, unused = _file_topics(path, sidecar, source, options, metadata["task"])
        pending.extend(parts)
        left_out.extend((f"{path.name}: {column}" if len(paths) > 1 else column, why) for column, why in unused)
    topics_seen = [part[0] for part in pending]
    repeated = sorted({t for t in topics_seen if topics_seen.count(t) > 1})
    if repeated:
        raise _refuse(paths[0], ", ".join(repeated), "topic comes from more than one file or column group")
    # Keep the files' common clock; shift it only if it starts before 0 (t0 must be >= 0).
    origin = min(0.0, *(p[5] for p in pending))
    topics = [TopicData(topic, channels, units, int(round((start - origin) * 1e9)), grid, data, columns)
              for topic, channels, units, grid, data, start, columns in pending]
    metadata.setdefault("source_format", "csv")
    metadata.setdefault("source_files", ",".join(p.name for p in paths))
    return ImportedRun(paths, *key, metadata=metadata, topics=topics, left_out=left_out)


# --------------------------------------------------------------------------- PhysioNet


def _record_header(path: Path) -> tuple[Path, Path]:
    """``control1.hea`` or ``control1`` -> (record path without extension, as wfdb wants it; header)."""
    record = path.with_name(path.name.removesuffix(".hea"))
    return record, record.with_name(record.name + ".hea")


def _header_has_units(header: Path) -> bool:
    """Whether the header's signal lines give units (``gain/unit``); wfdb fills in mV if not."""
    lines = [line.split() for line in header.read_text(encoding="latin-1").splitlines()
             if line.strip() and not line.startswith("#")]
    return all(len(fields) > 2 and "/" in fields[2] for fields in lines[1:])


def _gait_labels(path: Path, derived: dict[str, str], labels: RunLabels, metadata: dict[str, str]):
    given = {**metadata, "task": "rotate"}
    if labels.task not in (None, "rotate"):
        raise _refuse(path, "task", f"gait records import as task 'rotate', not {labels.task!r}")
    if not derived.get("subject"):
        raise _refuse(path, "subject", "no letters or digits in the file name to make a subject label: give --subject")
    return _finish_run(path, given, derived, labels)


def wfdb_run(path: str | Path, labels: RunLabels = RunLabels(), allow_gaps: bool = False) -> ImportedRun:
    """One PhysioNet WFDB footswitch record (e.g. gaitndd ``control1.hea``) as a rotate-like run."""
    import wfdb

    record_path, header = _record_header(Path(path))
    if not header.is_file():
        raise _refuse(header, "", "no such WFDB header file")
    try:
        record = wfdb.rdrecord(str(record_path))
    except Exception as exc:  # wfdb raises anything (ValueError, IndexError, OSError...) on bad records
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise _refuse(header, "", f"not a readable WFDB record ({reason[:120]})") from None
    if any(n != 1 for n in (record.samps_per_frame or [1])) or record.p_signal is None:
        raise _refuse(header, "", "expected one sample per frame for every signal (a single-rate record)")
    names = [name.removesuffix("-foot") for name in record.sig_name]
    if len(set(names)) != len(names):
        names = list(record.sig_name)
    units = list(record.units) if _header_has_units(header) else ["a.u."] * len(names)
    data = np.asarray(record.p_signal, dtype=float)
    _missing_samples(data, np.arange(data.shape[0]), names, header, allow_gaps, row="sample")
    grid = Grid(float(record.fs), np.arange(data.shape[0]))
    group = re.match(r"[A-Za-z]*", record.record_name).group(0)
    signal_files = {Path(f).suffix for f in record.file_name}
    dataset = "gaitndd" if signal_files == {".let", ".rit"} else None
    metadata, key = _gait_labels(header, {"subject": sanitized_label(record.record_name), "condition": "walk"},
                                 labels, {
                                     "source_format": "wfdb", "source_files": header.name,
                                     "source_signals": ",".join(record.sig_name),
                                     "source_adc_gain": ",".join(f"{g:g}" for g in record.adc_gain),
                                     "source_units": "none given" if units[0] == "a.u." else ",".join(units),
                                 })
    return ImportedRun([header], *key, metadata=metadata,
                       topics=[TopicData("/fsr", tuple(names), tuple(units), 0, grid, data)],
                       participant={"group": group} if group else {}, source_dataset=dataset)


def gaitpdb_run(path: str | Path, labels: RunLabels = RunLabels(), allow_gaps: bool = False) -> ImportedRun:
    """One PhysioNet gaitpdb walk (19 columns: time, L1..L8, R1..R8 in N, the foot totals)."""
    path = Path(path)
    table = read_table(path)
    if len(table.columns) != 1 + len(GAITPDB_CHANNELS):
        raise _refuse(path, "header", f"{len(table.columns)} columns: expected 19 "
                                      "(time, L1..L8, R1..R8, total left, total right)")
    grid = sample_grid(table.values[:, 0], table.lines, path, table.columns[0], GAITPDB_RATE_HZ, allow_gaps)
    data = table.values[:, 1:]
    _missing_samples(data, table.lines, list(GAITPDB_CHANNELS), path, allow_gaps)
    match = _GAITPDB_NAME.fullmatch(path.stem)
    if match:
        walk = int(match["walk"])
        # In the Ga study walk 10 is the dual task (PhysioNet's format notes).
        condition = "dualtask" if match["study"] == "Ga" and walk == 10 else "walk"
        derived = {"subject": f"{match['study']}{match['group']}{match['number']}", "condition": condition, "run": str(walk)}
        participant = {"group": "control" if match["group"] == "Co" else "PD"}
    else:
        derived = {"subject": sanitized_label(path.stem.split("_")[0]), "condition": "walk"}
        participant = {}
    t0_ns = int(round(table.values[0, 0] * 1e9))
    if t0_ns < 0:
        raise _refuse(path, f"line {table.lines[0]}", "the first time is negative: expected seconds from 0")
    metadata, key = _gait_labels(path, derived, labels, {"source_format": "gaitpdb", "source_files": path.name})
    return ImportedRun([path], *key, metadata=metadata,
                       topics=[TopicData("/fsr", GAITPDB_CHANNELS, ("N",) * len(GAITPDB_CHANNELS), t0_ns, grid, data)],
                       participant=participant, source_dataset="gaitpdb")


# --------------------------------------------------------------------------- writing


def _write_temporary(target: Path, imported: ImportedRun, compression: str, encoding: str) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    temporary = Path(name)
    try:
        with RunWriter(temporary, compression=compression, encoding=encoding) as writer:
            writer.metadata(imported.metadata)
            for topic in imported.topics:
                period_ns = 1e9 / topic.grid.rate_hz
                for first, end in topic.grid.segments:
                    t0 = topic.t0_ns + int(round(int(topic.grid.slots[first]) * period_ns))
                    writer.samples(topic.topic, t0, topic.grid.rate_hz, topic.channels, topic.units,
                                   topic.data[first:end])
            for t_ns, kind, label in imported.events:
                writer.event(t_ns, kind, label)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return temporary


def partial_defect(defect: Defect) -> bool:
    """A run written with --partial may lack a required topic: the one finding a later --into join mends."""
    return defect.problem.startswith("missing required topic")


def _check_written(temporary: Path, target: Path, imported: ImportedRun, allow_gaps: bool,
                   partial: bool = False) -> list[Defect]:
    """Read the written file back through ingest: it must be in the contract."""
    from .layout import RunFile

    recording = read_run(temporary, RunFile(target, imported.subject, imported.task, imported.condition, imported.run))
    # Gaps and nulls (warnings) are what --allow-gaps asked for.
    return [Defect(str(target), d.where, d.problem) for d in recording.defects
            if d.refuses(strict=not allow_gaps) and not (partial and partial_defect(d))]


def _update_participants(root: Path, runs: list[ImportedRun]) -> None:
    path = root / "participants.tsv"
    header, rows = ["participant_id"], []
    if path.is_file():
        lines = path.read_text(encoding="utf-8").splitlines()
        if not lines or lines[0].split("\t")[0] != "participant_id":
            raise _refuse(path, "header", "expected the first column to be participant_id")
        header = lines[0].split("\t")
        rows = [dict(zip(header, line.split("\t"))) for line in lines[1:] if line.strip()]
    known = {row.get("participant_id") for row in rows}
    for imported in runs:
        for column in imported.participant:
            if column not in header:
                header.append(column)
        pid = f"sub-{imported.subject}"
        if pid not in known:
            rows.append({"participant_id": pid, **imported.participant})
            known.add(pid)
    text = "\t".join(header) + "\n" + "".join("\t".join(row.get(c, "n/a") or "n/a" for c in header) + "\n" for row in rows)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        write_text(path, text)


def _update_description(root: Path, runs: list[ImportedRun], name: str | None) -> None:
    path = root / "dataset_description.json"
    before = None
    if path.is_file():
        try:
            description = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _refuse(path, "", f"not valid JSON ({exc})") from None
        if not isinstance(description, dict):
            raise _refuse(path, "", "expected a JSON object")
        before = json.dumps(description, sort_keys=True)
    else:
        description = {"Name": name or root.resolve().name,
                       "GeneratedBy": [{"Name": "fingergait import"}]}
    sources = description.get("SourceDatasets", [])
    if not isinstance(sources, list):
        raise _refuse(path, "SourceDatasets", "expected a list of objects")
    entries = [SOURCES[dataset] for dataset in sorted({r.source_dataset for r in runs if r.source_dataset})]
    entries += [r.source_description for r in runs if r.source_description]
    for entry in entries:
        if entry not in sources:
            sources.append(entry)
    if sources:
        description["SourceDatasets"] = sources
        if "License" not in description and {s.get("License") for s in sources} == {"ODC-By-1.0"} and not path.is_file():
            description["License"] = "ODC-By-1.0"
    if json.dumps(description, sort_keys=True) != before:  # leave a user's file alone when nothing is new
        write_json(path, description)


def planned_targets(out_root: str | Path, runs: list[ImportedRun], overwrite: bool = False) -> dict[Path, ImportedRun]:
    """The run file each imported run goes to; refused when two share one, or one exists (unless ``overwrite``)."""
    out_root = Path(out_root)
    targets: dict[Path, ImportedRun] = {}
    defects = []
    inputs = {p.resolve() for r in runs for p in r.sources}
    for imported in runs:
        target = run_path(out_root, imported.subject, imported.task, imported.condition, imported.run)
        if target in targets:
            defects.append(Defect(str(imported.sources[0]), "", f"maps to the same run file {target.name} as "
                                  f"{targets[target].sources[0]}: give distinct --subject/--condition/--run"))
        elif target.resolve() in inputs:
            defects.append(Defect(str(target), "", "is also an input file: choose another --out folder"))
        elif target.exists() and not overwrite:
            defects.append(Defect(str(target), "", "exists already: pass --overwrite to replace it"))
        targets[target] = imported
    if defects:
        raise InputError(defects)
    return targets


def write_runs(out_root: str | Path, runs: list[ImportedRun], compression: str = "zstd",
               overwrite: bool = False, allow_gaps: bool = False, name: str | None = None,
               encoding: str = "json", partial: bool = False) -> list[Path]:
    """Write imported runs into a study folder: all of them, checked, or none (``partial``: a run may
    still lack a required topic, which ``import_join`` adds later)."""
    out_root = Path(out_root)
    targets = planned_targets(out_root, runs, overwrite)
    defects = []
    written: dict[Path, Path] = {}
    # folders this call creates, deepest first, removed again if it writes nothing
    created = sorted({p for t in targets for p in (t.parent, *t.parent.parents) if not p.exists()}, key=lambda p: -len(p.parts))
    done = False
    try:
        if out_root.exists() and not out_root.is_dir():
            raise _refuse(out_root, "", "is not a folder: expected a study folder to create or extend")
        for target, imported in targets.items():
            written[target] = _write_temporary(target, imported, compression, encoding)
            defects.extend(_check_written(written[target], target, imported, allow_gaps, partial))
        if defects:
            raise InputError(defects)
        for target, temporary in written.items():
            os.replace(temporary, target)
        _update_participants(out_root, runs)
        _update_description(out_root, runs, name)
        done = True
    except OSError as exc:  # a folder we may not write, a full disk: the user's to fix
        raise _refuse(exc.filename or out_root, "", f"cannot write ({exc.strerror or exc})") from None
    finally:
        for temporary in written.values():
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()
        for folder in created if not done else ():
            with contextlib.suppress(OSError):  # not empty: someone else's files appeared; leave it
                folder.rmdir()
    return list(targets)


# --------------------------------------------------------------------------- command line


def _labels(args) -> RunLabels:
    return RunLabels(subject=args.subject, task=getattr(args, "task", None), condition=args.condition,
                     run=args.run, metadata=_parse_assignments(args.meta, "--meta"))


def _positive_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of Hz") from None
    if not valid_rate(value):
        raise argparse.ArgumentTypeError(f"{text!r}: expected {RATE_RANGE}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .import_signals import add_calibration_argument  # import_signals builds on this module

    parser.description = MANUAL
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    formats = parser.add_subparsers(dest="import_format", required=True, metavar="FORMAT")
    csv_parser = formats.add_parser("csv", help="CSV/TSV tables with a time column (one run from all files)")
    csv_parser.add_argument("files", nargs="+", type=Path, help="CSV/TSV files on one clock")
    csv_parser.add_argument("--sidecar", action="append", type=Path, default=None,
                            help="sidecar JSON per file, in order (default: <file>.json when it exists)")
    csv_parser.add_argument("--task", choices=TASKS, default=None)
    csv_parser.add_argument("--time-column", default=None, help="name (or 1-based number without header); default time or t")
    csv_parser.add_argument("--time-unit", choices=list(TIME_UNITS_S), default=None, help="default s")
    csv_parser.add_argument("--rate", type=_positive_rate, default=None, help="declared rate in Hz (default: inferred)")
    csv_parser.add_argument("--delimiter", default=None, help="',', tab, whitespace (default: from the extension)")
    csv_parser.add_argument("--topic", choices=DATA_TOPICS, default=None, help="topic of the channels (one file)")
    csv_parser.add_argument("--channel", action="append", default=[], metavar="COLUMN[=NAME]",
                            help="column to import, optionally renamed (repeatable; default: all but time)")
    csv_parser.add_argument("--unit", action="append", default=[], metavar="[CHANNEL=]UNIT",
                            help="unit of every channel, or of one (repeatable)")
    add_calibration_argument(csv_parser)
    wfdb_parser = formats.add_parser("wfdb", help="PhysioNet WFDB footswitch records (e.g. gaitndd) as rotate runs")
    wfdb_parser.add_argument("files", nargs="+", type=Path, help="record headers (.hea), one run each")
    gaitpdb_parser = formats.add_parser("gaitpdb", help="PhysioNet gaitpdb insole files as rotate runs")
    gaitpdb_parser.add_argument("files", nargs="+", type=Path, help=".txt or .csv walks, one run each")
    lab_formats = {module.FORMAT: module for module in map(importlib.import_module, LAB_FORMAT_MODULES)}
    for sub in (csv_parser, wfdb_parser, gaitpdb_parser, *(m.add_parser(formats) for m in lab_formats.values())):
        sub.add_argument("--out", type=Path, default=None, help="study folder to create or extend")
        sub.add_argument("--partial", action="store_true",
                         help="write a run still missing a required topic (EMG without force), to be completed by "
                              "a later import with --into")
        sub.add_argument("--into", type=Path, default=None, metavar="RUN",
                         help="join this file's topics into the run file RUN (instead of --out), on RUN's clock "
                              "by --offset or --align-event; RUN is rewritten with both")
        sub.add_argument("--offset", type=float, default=None, metavar="SECONDS",
                         help="with --into: this file's time 0 is at SECONDS on RUN's clock")
        sub.add_argument("--align-event", default=None, metavar="KIND",
                         help="with --into: align the clocks on the events of this kind in both files")
        sub.add_argument("--subject", default=None, help="subject label (default: from the file name)")
        sub.add_argument("--condition", default=None, help="condition label (acq-; gait default: walk)")
        sub.add_argument("--run", type=int, default=None, help="run number (default: from the file name, else 1)")
        sub.add_argument("--meta", action="append", default=[], metavar="KEY=VALUE",
                         help="recording metadata, e.g. object_diameter_mm=65 (repeatable)")
        sub.add_argument("--allow-gaps", action="store_true",
                         help="write time gaps and NaN cells as the contract's gaps/nulls instead of refusing")
        sub.add_argument("--compression", choices=list(COMPRESSIONS), default="zstd")
        sub.add_argument("--encoding", choices=list(ENCODINGS), default="json",
                         help="sample block encoding (protobuf: float32, smaller and faster to read)")
        sub.add_argument("--overwrite", action="store_true", help="replace existing run files")
        sub.add_argument("--name", default=None, help="study Name for a new dataset_description.json")
        sub.add_argument("--dry-run", action="store_true",
                         help="print the import report (topics, channels, units, what is left out) and write nothing")


def _destination(args) -> tuple[RunLabels, Path | None]:
    """The labels the inputs are read with and the study written: --out's, or with --into RUN's own."""
    if args.into is None:
        if args.out is None:
            raise _refuse_option("--out", "give the study folder to write (or --into RUN to join a run)")
        if args.offset is not None or args.align_event is not None:
            raise _refuse_option("--offset/--align-event", "these align a file joined with --into RUN")
        return _labels(args), None
    from .import_join import read_target, target_labels

    given = [f"--{name}" for name in ("out", "subject", "condition", "run", "task", "meta") if getattr(args, name, None)]
    if given:
        raise _refuse_option(", ".join(given), "with --into, the run file names the study, the labels and the metadata")
    recording = read_target(args.into)
    study = args.into.parent.parent
    if run_path(study, recording.subject, recording.task, recording.condition, recording.run) != args.into:
        raise _refuse(args.into, "", f"not in its subject's folder sub-{recording.subject}/ of a study: --into "
                                     "expects a run file where an import wrote it")
    return target_labels(recording), args.into


def command(args) -> int:
    labels, into = _destination(args)
    lab_formats = {module.FORMAT: module for module in map(importlib.import_module, LAB_FORMAT_MODULES)}
    if args.import_format in lab_formats:
        runs = lab_formats[args.import_format].runs(args, labels)
    elif args.import_format == "csv":
        options = CsvOptions(args.time_column, args.time_unit, args.rate, args.delimiter, args.topic,
                             tuple(args.channel), tuple(args.unit), args.allow_gaps, tuple(args.calibration))
        runs = [csv_run(args.files, args.sidecar, options, labels)]
    else:
        reader = wfdb_run if args.import_format == "wfdb" else gaitpdb_run
        runs, defects = [], []
        for path in args.files:
            try:
                runs.append(reader(path, labels, args.allow_gaps))
            except InputError as exc:
                defects.extend(exc.defects)
        if defects:
            raise InputError(defects)
    from .import_report import report_lines

    out, overwrite = args.out, args.overwrite
    if into is not None:
        from .import_join import join

        if len(runs) != 1:
            raise _refuse_option("--into", f"{len(runs)} runs from the inputs: a join adds one file's topics to one run")
        runs, out, overwrite = [join(into, runs[0], args.offset, args.align_event)], into.parent.parent, True
    if args.partial:
        for imported in runs:
            missing = [t for t in REQUIRED_TOPICS[imported.task] if t not in {topic.topic for topic in imported.topics}]
            if missing:
                imported.notes.append(f"written --partial without {' and '.join(missing)}: complete it with "
                                      "fingergait import ... --into this run (validate reports it until then)")
    if args.dry_run:
        targets = planned_targets(out, runs, overwrite)
    else:
        targets = dict(zip(write_runs(out, runs, args.compression, overwrite, args.allow_gaps, args.name,
                                      args.encoding, args.partial), runs))
    for target, imported in targets.items():
        print("\n".join(report_lines(imported, str(target))))
    if args.dry_run:
        print(f"dry run: nothing written ({len(targets)} run file{'s' if len(targets) != 1 else ''} planned)")
    return 0
