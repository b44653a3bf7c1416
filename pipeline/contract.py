"""The derived files: where each one lives, its columns or keys, and its one writer and reader.

Every stage, the report, the Methods text and the benchmarks reach ``derived/`` through this
module only (tests/test_contract.py checks that no other module builds a derived path), so a
table's columns, a placeholder such as ``no_network`` or a part's layout is defined once.

- ``Files(derived)``: the path of every derived file, by what it holds.
- ``Table``: a CSV's declared columns (written in that order; the readers check them) and the
  columns read as text or booleans; ``write_table`` and ``read_table``.
- ``write_json`` / ``read_json``: the JSON files (sorted keys; an unreadable file is an
  InputError naming it).
- Networks: a fitted network's JSON or the placeholder ``{"no_network": why}`` of a subject
  without one (``write_no_network``, ``no_network_reason``).
- Parts of split stages: ``write_part``, ``read_part``, ``check_part_runs``.
- QC rows: defects as the stages write them, files relative to the study folder.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import pandas as pd

from . import atomic
from .errors import Defect, InputError


@dataclass(frozen=True)
class Files:
    """The path of every derived file under ``root`` (an output folder's ``derived/``)."""

    root: Path

    @classmethod
    def of(cls, out: Path) -> "Files":
        """The derived files of the output folder ``out``."""
        return cls(Path(out) / "derived")

    # validate
    def validate_part(self, subject: str) -> Path:
        return self.root / "validate" / "parts" / f"{subject}.json"

    @property
    def recordings(self) -> Path:
        return self.root / "validate" / "recordings.csv"

    @property
    def validate_qc(self) -> Path:
        return self.root / "validate" / "qc.json"

    # grasp
    def grasp_part(self, subject: str) -> Path:
        return self.root / "grasp" / "parts" / f"{subject}.json"

    def grasp(self, name: str) -> Path:
        """``precontact.csv``, ``bonferroni.csv``, ``grasps.csv``, ``mixed_model.csv``,
        ``significance_grid.csv``, ``summary.json`` or ``methods.json``."""
        return self.root / "grasp" / name

    # contact
    def contact_part_folder(self, item: str) -> Path:
        return self.root / "contact" / "parts" / item

    def contact_part(self, item: str) -> Path:
        return self.contact_part_folder(item) / "part.json"

    def pattern(self, item: str) -> Path:
        return self.patterns / f"{item}.csv"

    @property
    def patterns(self) -> Path:
        return self.root / "contact" / "patterns"

    def contact(self, name: str) -> Path:
        """``cycles.csv``, ``typical_patterns.csv``, ``summary.json`` or ``methods.json``."""
        return self.root / "contact" / name

    # cpg
    def network(self, item: str) -> Path:
        return self.root / "cpg" / f"{item}.json"

    def networks(self) -> dict[str, Path]:
        """SUBJECT_CONDITION -> its cpg file (fitted network or placeholder), in name order."""
        folder = self.root / "cpg"
        return {p.stem: p for p in sorted(folder.glob("*_*.json"))} if folder.is_dir() else {}

    # The fits across subjects (cpg-collect) sit beside cpg/: under DVC that stage reads the whole
    # cpg/ folder, and a stage's outputs may not lie inside what it reads.
    @property
    def cpg_summary(self) -> Path:
        return self.root / "cpg_fits" / "summary.json"

    @property
    def cpg_figures(self) -> Path:
        """One figure per fitted network, ``<subject>_<condition>.png``."""
        return self.root / "cpg_fits" / "figures"

    # fingertip
    def simulation(self, item: str) -> Path:
        """The folder of one subject's fingertip run: metrics.json, details.json, fsr.mcap, figures/."""
        return self.root / "sim" / item

    def metrics(self, item: str) -> Path:
        return self.simulation(item) / "metrics.json"

    def details(self, item: str) -> Path:
        return self.simulation(item) / "details.json"

    def contact_log(self, item: str) -> Path:
        """The simulated fingertip contacts as a rotate run (MCAP)."""
        return self.simulation(item) / "fsr.mcap"

    def simulation_figures(self, item: str) -> Path:
        return self.simulation(item) / "figures"

    def simulations(self) -> dict[str, Path]:
        folder = self.root / "sim"
        return {p.name: p for p in sorted(folder.iterdir()) if p.is_dir() and p.name != "figures"} if folder.is_dir() else {}

    # robot_hand: one folder per hand and SUBJECT_CONDITION, the fingertip run's files on that hand
    def robot_hand(self, hand: str, item: str) -> Path:
        """metrics.json, details.json, fsr.mcap and figures/ of one subject's network on one hand."""
        return self.root / "robot_hand" / hand / item

    def robot_hand_metrics(self, hand: str, item: str) -> Path:
        return self.robot_hand(hand, item) / "metrics.json"

    def robot_hand_details(self, hand: str, item: str) -> Path:
        return self.robot_hand(hand, item) / "details.json"

    def robot_hand_contact_log(self, hand: str, item: str) -> Path:
        return self.robot_hand(hand, item) / "fsr.mcap"

    def robot_hand_figures(self, hand: str, item: str) -> Path:
        return self.robot_hand(hand, item) / "figures"

    def robot_hand_runs(self) -> dict[tuple[str, str], Path]:
        """(hand, SUBJECT_CONDITION) -> its folder, in name order."""
        base = self.root / "robot_hand"
        if not base.is_dir():
            return {}
        return {(hand.name, run.name): run for hand in sorted(base.iterdir()) if hand.is_dir()
                for run in sorted(hand.iterdir()) if run.is_dir()}

    # disturbance and size_sweep
    @property
    def disturbance(self) -> Path:
        return self.root / "sim" / "disturbance.json"

    @property
    def size_sweep_table(self) -> Path:
        return self.root / "sim" / "size_sweep.csv"

    @property
    def size_sweep_summary(self) -> Path:
        return self.root / "sim" / "size_sweep.json"

    def qc_summaries(self) -> dict[str, Path]:
        """The summary.json of each stage that lists QC notes under "qc" (validate has qc.json)."""
        return {"grasp": self.grasp("summary.json"), "contact": self.contact("summary.json"), "cpg": self.cpg_summary}

    def recorded_settings(self, stage: str) -> tuple[Path, str | None] | None:
        """Where a stage records the settings it applied, for the Methods text: the file and the
        key inside it holding them (None: the whole file); None for a stage that records none."""
        return {"grasp": (self.grasp("methods.json"), None), "contact": (self.contact("methods.json"), None),
                "disturbance": (self.disturbance, "settings"),
                "size_sweep": (self.size_sweep_summary, "params")}.get(stage)

    def figures(self, stage: str) -> Path:
        """A stage's figure folder (fingertip's are in each subject's simulation folder, cpg's in
        ``cpg_figures``)."""
        return self.root / stage / "figures"

    def stage_folder(self, stage: str) -> Path:
        return self.root / stage


# --------------------------------------------------------------------------- tables


@dataclass(frozen=True)
class Table:
    """A derived CSV: its columns in order, those read as text (never as numbers) and as booleans."""

    columns: tuple[str, ...]
    text: tuple[str, ...] = ()
    flags: tuple[str, ...] = ()
    # Extra columns after ``columns`` are allowed (recordings.csv: one per topic found).
    open_ended: bool = False


_KEYS = ("subject", "condition")
RECORDINGS = Table(("subject", "task", "condition", "run", "file", "errors", "warnings", "notes"),
                   text=("subject", "task", "condition", "file"), open_ended=True)
PRECONTACT = Table(("subject", "condition", "object_mass_g", "run", "trial", "muscle", "contact_onset_s",
                    "precontact_mean", "excluded", "exclusion_reason", "emg_unit"),
                   text=(*_KEYS, "muscle", "exclusion_reason", "emg_unit"), flags=("excluded",))
BONFERRONI = Table(("subject", "condition", "muscle", "mass_a_g", "mass_b_g", "n_a", "n_b", "mean_a", "mean_b",
                    "sd_a", "sd_b", "mse", "df", "t", "p", "p_bonferroni", "significance", "p_holm",
                    "anova_f", "anova_p", "emg_unit"), text=(*_KEYS, "muscle", "significance", "emg_unit"))
GRASPS = Table(("subject", "condition", "object_mass_g", "run", "trial", "contact_onset_s", "release_s",
                "contact_duration_s", "peak_grip_n", "hold_grip_n", "hold_load_n", "grip_load_ratio",
                "safety_margin", "excluded", "exclusion_reason"), text=(*_KEYS, "exclusion_reason"), flags=("excluded",))
MIXED_MODEL = Table(("muscle", "model", "data", "unit", "term", "estimate", "se", "z", "p", "ci_low", "ci_high",
                     "converged", "n_obs", "n_groups"), text=("muscle", "model", "data", "unit", "term"))
SIGNIFICANCE_GRID = Table(("condition", "muscle", "pair", "subject", "significance", "p_bonferroni"),
                          text=("condition", "muscle", "pair", "subject", "significance"))
CYCLES = Table(("subject", "condition", "run", "cycle", "start_s", "duration_s", "kept", "exclusion_reason"),
               text=(*_KEYS, "exclusion_reason"), flags=("kept",))
TYPICAL_PATTERNS = Table(("subject", "condition", "finger", "onset_phase", "offset_phase", "n_cycles"),
                         text=(*_KEYS, "finger"))
SIZE_SWEEP = Table(("motion", "diameter_mm", "cycle_period_s", "contact_period_s", "noncontact_period_s",
                    "rotation_rad_per_cycle", "lift_m_per_cycle", "n_cycles", "dropped"),
                   text=("motion",), flags=("dropped",))


# The declared tables by their path under derived/ (the report reads any other CSV as it is).
TABLES = {"validate/recordings.csv": RECORDINGS, "grasp/precontact.csv": PRECONTACT, "grasp/bonferroni.csv": BONFERRONI,
          "grasp/grasps.csv": GRASPS, "grasp/mixed_model.csv": MIXED_MODEL,
          "grasp/significance_grid.csv": SIGNIFICANCE_GRID, "contact/cycles.csv": CYCLES,
          "contact/typical_patterns.csv": TYPICAL_PATTERNS, "sim/size_sweep.csv": SIZE_SWEEP}


def frame(rows: list[dict], table: Table) -> pd.DataFrame:
    """Rows as a frame with the table's columns (header only when there are none)."""
    return pd.DataFrame(rows, columns=list(table.columns))


def write_table(path: Path, data: pd.DataFrame, table: Table) -> None:
    """``data``'s columns of ``table``, in its order (and, for an open-ended table, the rest after)."""
    columns = list(table.columns)
    if table.open_ended:
        columns += [c for c in data.columns if c not in columns]
    missing = [c for c in columns if c not in data.columns]
    if missing and len(data):
        raise ValueError(f"{path.name}: the rows lack columns {missing}")
    atomic.write_csv(path, data.reindex(columns=columns))


def read_table(path: Path, table: Table, what: str = "") -> pd.DataFrame:
    """A derived CSV with its declared columns checked, text columns as str ("" where empty)
    and flags as bool; an InputError naming the file (and ``what`` makes it) otherwise."""
    after = f" ({what})" if what else ""
    try:
        data = pd.read_csv(path, dtype={c: str for c in table.text})
    except FileNotFoundError:
        raise InputError(Defect(str(path), "", f"not found{after}")) from None
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(Defect(str(path), "", f"not a readable CSV table ({str(exc).splitlines()[0][:120]})")) from None
    missing = [c for c in table.columns if c not in data.columns]
    if missing:
        raise InputError(Defect(str(path), "header", f"missing columns {', '.join(missing)} "
                                                     f"(expected {', '.join(table.columns)})"))
    for column in (c for c in table.text if c in data.columns):
        data[column] = data[column].fillna("")
    for column in (c for c in table.flags if c in data.columns):
        data[column] = data[column].astype(str).str.strip().str.lower().isin(("true", "1", "yes"))
    return data


def read_pattern_rows(path: Path) -> pd.DataFrame:
    """A typical-pattern CSV (``typical_patterns.csv`` or ``patterns/<item>.csv``), every row's
    phases checked (0 <= onset <= offset <= 1)."""
    rows = read_table(path, TYPICAL_PATTERNS, "run the contact stage first: fingergait stage contact")
    defects = []
    for number, row in enumerate(rows.itertuples(index=False), start=2):
        onset, offset = pd.to_numeric(row.onset_phase, errors="coerce"), pd.to_numeric(row.offset_phase, errors="coerce")
        if not (pd.notna(onset) and pd.notna(offset) and 0.0 <= onset <= offset <= 1.0):
            defects.append(Defect(str(path), f"line {number}", f"onset_phase={row.onset_phase!r}, "
                                                               f"offset_phase={row.offset_phase!r}: expected 0 <= onset <= offset <= 1"))
    if defects:
        raise InputError(defects)
    return rows


# --------------------------------------------------------------------------- JSON


write_json = atomic.write_json


def read_json(path: Path, what: str = ""):
    """A derived JSON file; an InputError naming it (and ``what`` makes it) when missing or unreadable."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(Defect(str(path), "", "not found" + (f" ({what})" if what else ""))) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(Defect(str(path), "", f"not readable JSON ({str(exc).splitlines()[0][:120]})")) from None


# A subject without a network (no kept cycle, a failed fit) still gets its declared cpg file, and
# fingertip its two: this key, holding the reason, with the subject and condition.
NO_NETWORK = "no_network"


def write_no_network(path: Path, item: str, reason: str) -> None:
    subject, condition = item.split("_", 1)
    atomic.write_json(path, {NO_NETWORK: reason, "subject": subject, "condition": condition})


def no_network_reason(data) -> str | None:
    """Why a cpg or fingertip file holds no network (None where it holds one)."""
    return data.get(NO_NETWORK) if isinstance(data, dict) else None


# --------------------------------------------------------------------------- parts of split stages


def _plain(value):
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot store {type(value).__name__} in a part file")


def write_part(path: Path, obj) -> None:
    """One subject's intermediate result of a split stage, as JSON that keeps every value
    exactly (floats round-trip through repr; NaN and Infinity are allowed because these
    files are read back only by the stage's own collect, never by users)."""
    atomic.write_text(path, json.dumps(obj, default=_plain, allow_nan=True, separators=(",", ":")) + "\n")


def read_part(path: Path, stage: str, item: str):
    """A part written by ``write_part``; a missing one is an InputError naming the command that writes it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(Defect(str(path), item, f"no {stage} part for {item}: run `fingergait stage {stage} --only {item}` "
                                                 f"(under DVC: run `fingergait study` to list it in params.yaml's study section, then `dvc repro`)")) from None


def defects_to_part(defects: Iterable[Defect]) -> list[list]:
    return [[d.file, d.where, d.problem, d.severity] for d in defects]


def defects_from_part(rows: list[list]) -> list[Defect]:
    return [Defect(*row) for row in rows]


def check_part_runs(path: Path, stage: str, item: str, stored: list[str], current: list[str]) -> None:
    """A part is stale when the study's runs of its subject are no longer the ones it was made from."""
    if stored != current:
        raise InputError(Defect(str(path), item, f"made from runs {stored or 'none'} but the study now has "
                                                 f"{current or 'none'}: rerun `fingergait stage {stage} --only {item}`"))


# --------------------------------------------------------------------------- QC


def qc_rows(defects: Iterable[Defect], root: Path | None, severity: bool = False) -> list[dict]:
    """Defects as the stages write them for the report: files relative to the study folder
    ``root`` (where inside it), with ``severity`` when asked (validate's qc.json)."""
    def name(file: str) -> str:
        path = Path(file)
        return path.relative_to(root).as_posix() if root is not None and path.is_relative_to(root) else file
    return [{"file": name(d.file), "where": d.where, "problem": d.problem, **({"severity": d.severity} if severity else {})}
            for d in defects]
