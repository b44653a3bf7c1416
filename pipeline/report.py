"""Stage ``report``: self-contained HTML pages of every stage's results, QC, Methods and provenance.

Reads only files under derived/ (plus dataset_description.json and the raw
files' hashes), never another stage's code, so every stage's results reach the
report the same way and a stage that has not run shows as "stage not run".
Readers tolerate extra keys and columns: stages land at different times.

Pages: ``reports/index.html`` (the whole study) and ``reports/sub-<label>.html``
(one subject).  Figures are embedded as base64 data URIs and CSS is inline, so
a page makes no request but for itself.  Every string from the data is escaped
by Jinja2's autoescape; no template uses ``|safe``.  Beside the pages:
``provenance.json`` and ``methods.md`` (the Methods text to paste into a paper).
"""
from __future__ import annotations

import base64
import io
import json
import math
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd

from . import methods, provenance
from .atomic import write_json, write_text
from .contract import NO_NETWORK, TABLES, Files, Table, read_json, read_table
from .errors import ERROR, SEVERITIES, InputError
from .layout import is_label
from .settings import ReportParams as Params
from .stage import REPO_ROOT

TEMPLATES = Path(__file__).with_name("templates")
FIGURE_SUFFIXES = (".png", ".svg", ".jpg", ".jpeg", ".gif")
# Columns that hold labels in a table the contract does not declare: read as text so a subject
# "07" never becomes the number 7.
TEXT_COLUMNS = ("subject", "condition", "muscle", "finger", "motion", "task", "file", "exclusion_reason",
                "significance", "reason")
# Columns the report computes with: a value that is not a number becomes missing (and a QC note).
NUMBER_COLUMNS = ("object_mass_g", "precontact_mean", "mass_a_g", "mass_b_g", "p_bonferroni", "duration_s",
                  "start_s", "onset_phase", "offset_phase", "n_cycles", "diameter_mm", "run", "trial", "cycle")
CPG_KEYS = ("tau", "tau_prime", "beta", "u0", "weights", "neuron_fingers", "period_s", "pattern", "pattern_error")
SIM_KEYS = ("sim_duration_s", "rotation_rad", "rotation_rad_per_cycle", "dropped", "max_tilt_rad",
            "pattern_error_vs_human")
# The robot_hand comparison's columns (its metrics.json's; the fingertip runs' have the same but the rate).
ROBOT_HAND_KEYS = ("rotation_rad", "rotation_rate_rad_s", "rotation_rad_per_cycle", "dropped", "max_tilt_rad",
                   "pattern_error_vs_human")
DISTURBANCE_KEYS = ("dropped", "rotation_rate_before_rad_s", "rotation_rate_during_rad_s",
                    "rotation_rate_same_window_a_cycle_before_rad_s", "rotation_rate_after_rad_s", "max_displacement_m")
# disturbance.json's phase_map counts, as the report's sentence names them, and its rows' columns in
# reading order (the JSON file sorts keys; any others follow).
PHASE_MAP_COUNTS = ("onsets", "reproduced", "dropped_with_feedback", "dropped_without_feedback")
PHASE_MAP_COLUMNS = ("start_s", "after_cycle_start_s", "contact_fingers_at_onset", "with_feedback_dropped",
                     "with_feedback_rate_during_over_undisturbed", "contact_commands_kept",
                     "rotation_halted_during_push", "rotation_resumed_after_push", "reproduced",
                     "without_feedback_dropped", "without_feedback_rate_during_over_undisturbed",
                     "undisturbed_reference")
_RUN_NAME = re.compile(r"(?P<subject>[A-Za-z0-9]+)_(?P<condition>[A-Za-z0-9]+)")


# --------------------------------------------------------------------------- reading derived/


class Reader:
    """Reads derived files, turning every unreadable one into a QC note instead of an exception."""

    def __init__(self, derived: Path):
        self.derived = derived
        self.files = Files(derived)
        self.notes: list[dict] = []

    def note(self, stage: str, path: Path, problem: str) -> None:
        self.notes.append({"stage": stage, "file": self.rel(path), "problem": problem})

    def rel(self, path: Path) -> str:
        return path.relative_to(self.derived.parent).as_posix() if path.is_relative_to(self.derived.parent) else str(path)

    def json(self, stage: str, path: Path):
        if not path.is_file():
            return None
        try:
            return read_json(path)
        except InputError as error:
            self.note(stage, path, error.defects[0].problem)
            return None

    def csv(self, stage: str, path: Path) -> pd.DataFrame | None:
        """A derived table through the contract's reader (its declared columns checked)."""
        if not path.is_file():
            return None
        name = path.relative_to(self.derived).as_posix() if path.is_relative_to(self.derived) else ""
        try:
            frame = read_table(path, TABLES.get(name, Table((), text=TEXT_COLUMNS)))
        except InputError as error:
            self.note(stage, path, error.defects[0].problem)
            return None
        for column in NUMBER_COLUMNS:
            if column in frame.columns and not pd.api.types.is_numeric_dtype(frame[column]):
                numbers = pd.to_numeric(frame[column], errors="coerce")
                bad = int((numbers.isna() & frame[column].notna() & (frame[column].astype(str) != "")).sum())
                if bad:
                    self.note(stage, path, f"column {column}: {bad} values are not numbers (shown as missing)")
                frame[column] = numbers
        return frame


def _as_bool(series: pd.Series) -> pd.Series:
    return series.astype(str).str.strip().str.lower().isin(("true", "1", "yes"))


def _figures(root: Path) -> list[Path]:
    if not root.is_dir():
        return []
    return sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in FIGURE_SUFFIXES)


def _run_name(text: str) -> tuple[str, str] | None:
    match = _RUN_NAME.fullmatch(text)
    return (match["subject"], match["condition"]) if match else None


def load(derived: Path) -> tuple[dict, list[dict]]:
    """Everything the report shows, per stage; a stage that has not run is None."""
    read = Reader(derived)
    data = {"validate": _load_validate(read), "grasp": _load_grasp(read), "contact": _load_contact(read),
            "cpg": _load_cpg(read), "sim": _load_sim(read), "robot_hand": _load_robot_hand(read)}
    data["stage_qc"] = _load_stage_qc(read)
    return data, read.notes


def _load_validate(read: Reader):
    qc = read.json("validate", read.files.validate_qc)
    recordings = read.csv("validate", read.files.recordings)
    if qc is None and recordings is None:
        return None
    defects = []
    for item in (qc or {}).get("defects", []) if isinstance(qc, dict) else []:
        if isinstance(item, dict):
            defects.append({"file": str(item.get("file", "")), "where": str(item.get("where", "")),
                            "problem": str(item.get("problem", "")),
                            # A severity the report does not know is shown as an error, never hidden.
                            "severity": item.get("severity") if item.get("severity") in SEVERITIES else ERROR})
    return {"study": str(qc.get("study", "")) if isinstance(qc, dict) else "", "defects": defects,
            "recordings": recordings}


def _load_grasp(read: Reader):
    base = read.files.stage_folder("grasp")
    precontact = read.csv("grasp", read.files.grasp("precontact.csv"))
    bonferroni = read.csv("grasp", read.files.grasp("bonferroni.csv"))
    if precontact is None and bonferroni is None:
        return None
    mixed = {}
    for path in sorted(base.glob("mixed*")):
        if path.suffix == ".json":
            mixed[read.rel(path)] = read.json("grasp", path)
        elif path.suffix == ".csv":
            mixed[read.rel(path)] = read.csv("grasp", path)
    return {"precontact": precontact, "bonferroni": bonferroni, "mixed": mixed,
            "grid": read.csv("grasp", read.files.grasp("significance_grid.csv")),
            "figures": _figures(read.files.figures("grasp")),
            "other": _other_files(read, base, {"precontact.csv", "bonferroni.csv", "significance_grid.csv"})}


def _load_contact(read: Reader):
    cycles = read.csv("contact", read.files.contact("cycles.csv"))
    typical = read.csv("contact", read.files.contact("typical_patterns.csv"))
    summary = read.json("contact", read.files.contact("summary.json"))
    if cycles is None and typical is None and summary is None:
        return None
    return {"cycles": cycles, "typical": typical, "summary": summary, "figures": _figures(read.files.figures("contact")),
            "other": _other_files(read, read.files.stage_folder("contact"),
                                  {"cycles.csv", "typical_patterns.csv", "summary.json"})}


def _load_cpg(read: Reader):
    fits = []
    for key, path in read.files.networks().items():
        names = _run_name(key)
        if names is None:
            continue
        fit = read.json("cpg", path)
        if not isinstance(fit, dict):
            if fit is not None:
                read.note("cpg", path, "expected a JSON object")
            continue
        if NO_NETWORK in fit:
            continue  # the cpg stage's placeholder for a subject without a network; its summary.json qc says why
        missing = [k for k in CPG_KEYS if k not in fit]
        if missing:
            read.note("cpg", path, f"missing keys {', '.join(missing)}")
        fits.append({"subject": names[0], "condition": names[1], "fit": fit, "file": read.rel(path)})
    figures = _figures(read.files.cpg_figures)
    summary = read.json("cpg", read.files.cpg_summary)
    if not fits and not figures and summary is None:
        return None
    return {"fits": fits, "figures": figures, "summary": summary if isinstance(summary, dict) else None}


def _load_sim(read: Reader):
    """The three simulation stages: fingertip runs, disturbance and size sweep (all under derived/sim/)."""
    base = read.files.stage_folder("sim")
    runs = []
    for key, folder in read.files.simulations().items():
        names = _run_name(key)
        if names is None:
            continue
        metrics = read.json("fingertip", read.files.metrics(key))
        if metrics is not None and not isinstance(metrics, dict):
            read.note("fingertip", read.files.metrics(key), "expected a JSON object")
            metrics = None
        if isinstance(metrics, dict) and NO_NETWORK in metrics:
            continue  # fingertip's placeholder for a subject without a network; the cpg qc says why
        if isinstance(metrics, dict):
            missing = [k for k in SIM_KEYS if k not in metrics]
            if missing:
                read.note("fingertip", read.files.metrics(key), f"missing keys {', '.join(missing)}")
        details = read.json("fingertip", read.files.details(key))
        runs.append({"subject": names[0], "condition": names[1], "metrics": metrics, "figures": _figures(folder),
                     "details": details if isinstance(details, dict) else None})
    disturbance = read.json("disturbance", read.files.disturbance)
    size_sweep = read.csv("size_sweep", read.files.size_sweep_table)
    size_summary = read.json("size_sweep", read.files.size_sweep_summary)
    disturbance_figures = _figures(read.files.figures("disturbance"))
    sweep_figures = _figures(read.files.figures("size_sweep"))
    if (not runs and disturbance is None and size_sweep is None and size_summary is None
            and not disturbance_figures and not sweep_figures):
        return None
    return {"runs": runs, "disturbance": disturbance if isinstance(disturbance, dict) else None,
            "size_sweep": size_sweep, "size_summary": size_summary,
            "disturbance_figures": disturbance_figures, "size_sweep_figures": sweep_figures,
            "other": _other_files(read, base, {"disturbance.json", "size_sweep.csv", "size_sweep.json"})}


def _load_robot_hand(read: Reader):
    """Each (hand, subject_condition) run of the robot_hand stage: its metrics, details and figures."""
    runs = []
    for (hand, key), folder in read.files.robot_hand_runs().items():
        names = _run_name(key)
        metrics = read.json("robot_hand", read.files.robot_hand_metrics(hand, key))
        if names is None or not isinstance(metrics, dict) or NO_NETWORK in metrics:
            continue  # a placeholder for a subject without a network; the cpg qc says why
        details = read.json("robot_hand", read.files.robot_hand_details(hand, key))
        runs.append({"hand": hand, "subject": names[0], "condition": names[1], "metrics": metrics,
                     "details": details if isinstance(details, dict) else None, "figures": _figures(folder)})
    return {"runs": runs} if runs else None


def _other_files(read: Reader, base: Path, known: set[str]) -> list[dict]:
    """Tables and JSON a stage wrote beyond the contract (shown as they are, so nothing is hidden)."""
    other = []
    for path in sorted(base.glob("*")) if base.is_dir() else []:
        if path.name in known or path.name in ("methods.json", "qc.json") or path.name.startswith("mixed"):
            continue
        if path.suffix == ".csv":
            frame = read.csv(base.name, path)
            if frame is not None:
                other.append({"name": read.rel(path), "table": frame})
        elif path.suffix == ".json":
            value = read.json(base.name, path)
            if value is not None:
                other.append({"name": read.rel(path), "json": value})
    return other


_SUBJECT_FILE = re.compile(r"sub-(?P<subject>[A-Za-z0-9]+)/")


def _load_stage_qc(read: Reader) -> list[dict]:
    """The notes each stage lists under "qc" in its summary.json (contract.Files.qc_summaries):
    ``{"subject", "text"}`` or a defect ``{"file", "where", "problem"}``, which belongs to the
    subject whose folder holds the file.  validate's defects are shown on their own."""
    notes = []
    for stage, path in read.files.qc_summaries().items():
        summary = read.json(stage, path)
        items = summary.get("qc") if isinstance(summary, dict) else None
        for item in items if isinstance(items, list) else []:
            if isinstance(item, dict) and {"subject", "text"} <= set(item):
                notes.append({"stage": stage, "subject": str(item["subject"]), "text": str(item["text"])})
            elif isinstance(item, dict) and {"file", "problem"} <= set(item):
                match = _SUBJECT_FILE.match(str(item["file"]))
                where = f" · {item['where']}" if item.get("where") else ""
                notes.append({"stage": stage, "subject": match["subject"] if match else "",
                              "text": f"{item['file']}{where}: {item['problem']}"})
            else:
                read.note(stage, path, f"qc entry {json.dumps(item)[:80]} is neither a note nor a defect")
    return notes


# --------------------------------------------------------------------------- figures


class Figures:
    """Encodes figure files as data URIs once per run (index and subject pages share them)."""

    def __init__(self, read_notes: list[dict], derived: Path, max_width: int):
        self.notes = read_notes
        self.derived = derived
        self.max_width = max_width
        self.cache: dict[Path, dict | None] = {}

    def get(self, path: Path) -> dict | None:
        if path not in self.cache:
            self.cache[path] = self._encode(path)
        return self.cache[path]

    def _encode(self, path: Path) -> dict | None:
        name = path.relative_to(self.derived).as_posix()
        caption = path.stem.replace("_", " ")
        raw = path.read_bytes()
        if path.suffix.lower() == ".svg":
            return {"uri": "data:image/svg+xml;base64," + base64.b64encode(raw).decode(), "name": name,
                    "caption": caption, "width": None, "height": None}
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(io.BytesIO(raw)) as image:
                image.load()
                if path.suffix.lower() == ".gif" and getattr(image, "n_frames", 1) > 1:
                    # An animation is embedded as it is (its frames are its point); one too large is a QC note.
                    if len(raw) > 4 << 20:
                        self.notes.append({"stage": "report", "file": name, "problem": "animation over 4 MB not embedded"})
                        return None
                    return {"uri": "data:image/gif;base64," + base64.b64encode(raw).decode(), "name": name,
                            "caption": caption, "width": image.width, "height": image.height}
                if image.width <= self.max_width and image.format == "PNG":
                    # Small enough already: embed the stage's own bytes (re-encoding costs time, gains little).
                    return {"uri": "data:image/png;base64," + base64.b64encode(raw).decode(), "name": name,
                            "caption": caption, "width": image.width, "height": image.height}
                if image.mode not in ("RGB", "RGBA", "L"):
                    # Palette, 16-bit and other modes: resampling filters need plain channels.
                    image = image.convert("RGBA")
                if image.width > self.max_width:
                    height = max(1, round(image.height * self.max_width / image.width))
                    image = image.resize((self.max_width, height), Image.Resampling.LANCZOS)
                buffer = io.BytesIO()
                image.save(buffer, format="PNG")
                width, height = image.width, image.height
        except (UnidentifiedImageError, OSError, ValueError) as exc:
            self.notes.append({"stage": "report", "file": name, "problem": f"figure not readable ({exc})"})
            return None
        return {"uri": "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode(), "name": name,
                "caption": caption, "width": width, "height": height}


def figure_subjects(path: Path, subjects: set[str]) -> set[str]:
    """Subjects a figure belongs to, from the words of its path (``sub-A_rhythm.png``, ``A_d65/film.png``)."""
    words = set(re.split(r"[/_.\-]", path.as_posix()))
    return {s for s in subjects if s in words}


# --------------------------------------------------------------------------- views


def table(frame: pd.DataFrame | None, max_rows: int, columns: list[str] | None = None) -> dict | None:
    if frame is None:
        return None
    if columns is not None:
        frame = frame[[c for c in columns if c in frame.columns]]
    rows = frame.head(max_rows).to_numpy(dtype=object).tolist()
    return {"columns": [str(c) for c in frame.columns], "rows": rows, "omitted": max(0, len(frame) - max_rows)}


def _subset(frame: pd.DataFrame | None, subject: str | None) -> pd.DataFrame | None:
    if frame is None or subject is None or "subject" not in frame.columns:
        return frame
    return frame[frame["subject"] == subject]


def significance_grid(grid: pd.DataFrame) -> list[dict]:
    """Table 3.2 as the grasp stage wrote it (significance_grid.csv, its rows in the thesis' order):
    per condition and muscle, mass pairs × subjects with **, * or NS (p_bonferroni in the tooltip)."""
    grids = []
    subjects = sorted(grid["subject"].unique())
    for (condition, muscle), group in grid.groupby(["condition", "muscle"], sort=True):
        pairs = list(dict.fromkeys(group["pair"]))
        cells = {(r.pair, r.subject): (r.significance, r.p_bonferroni) for r in group.itertuples()}
        rows = [{"pair": pair.replace("-", "–"), "cells": [cells.get((pair, s)) for s in subjects]} for pair in pairs]
        grids.append({"condition": condition, "muscle": muscle, "subjects": subjects, "rows": rows})
    return grids


def precontact_summary(precontact: pd.DataFrame) -> pd.DataFrame:
    """Per subject, condition, muscle and mass: trials, exclusions, mean and SD of the kept trials."""
    rows = []
    keys = ["subject", "condition", "muscle", "object_mass_g"]
    for key, group in precontact.groupby(keys, sort=True):
        kept = group.loc[~group["excluded"], "precontact_mean"].astype(float)
        rows.append({**dict(zip(keys, key)), "trials": len(group), "excluded": int(group["excluded"].sum()),
                     "mean": float(kept.mean()) if len(kept) else math.nan,
                     "sd": float(kept.std(ddof=1)) if len(kept) > 1 else math.nan})
    return pd.DataFrame(rows, columns=keys + ["trials", "excluded", "mean", "sd"])


def precontact_grid(summary: pd.DataFrame) -> pd.DataFrame:
    """The summary with one column per mass, "mean ± SD (kept/trials)", as Figs. 3.17/3.19 plot it."""
    masses = sorted(summary["object_mass_g"].astype(float).unique())
    rows = []
    for (subject, condition, muscle), group in summary.groupby(["subject", "condition", "muscle"], sort=True):
        row = {"subject": subject, "condition": condition, "muscle": muscle}
        for mass in masses:
            hit = group[group["object_mass_g"].astype(float) == mass]
            if not len(hit):
                row[f"{mass:g} g"] = None
                continue
            r = hit.iloc[0]
            row[f"{mass:g} g"] = (f"{format_value(r['mean'])} ± {format_value(r['sd'])} "
                                  f"({r['trials'] - r['excluded']}/{r['trials']})")
        rows.append(row)
    return pd.DataFrame(rows, columns=["subject", "condition", "muscle", *[f"{m:g} g" for m in masses]])


def recordings_overview(recordings: pd.DataFrame) -> pd.DataFrame:
    """Runs per subject, task and condition (the full index stays one click away)."""
    rows = []
    for (subject, task, condition), group in recordings.groupby(["subject", "task", "condition"], sort=True):
        row = {"subject": subject, "task": task, "condition": condition, "runs": len(group)}
        for level in ("errors", "warnings"):
            if level in group.columns:
                row[f"runs with {level}"] = int((group[level].fillna(0).astype(float) > 0).sum())
        for column in ("object_mass_g", "object_diameter_mm"):
            if column in group.columns and group[column].notna().any():
                values = sorted(group[column].dropna().astype(float).unique())
                row[column] = ", ".join(f"{v:g}" for v in values)
        rows.append(row)
    return pd.DataFrame(rows)


def cycle_summary(cycles: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (subject, condition), group in cycles.groupby(["subject", "condition"], sort=True):
        kept = group.loc[group["kept"], "duration_s"].astype(float)
        rows.append({"subject": subject, "condition": condition, "cycles": len(group), "kept": int(group["kept"].sum()),
                     "mean_kept_duration_s": float(kept.mean()) if len(kept) else math.nan,
                     "sd_kept_duration_s": float(kept.std(ddof=1)) if len(kept) > 1 else math.nan})
    return pd.DataFrame(rows, columns=["subject", "condition", "cycles", "kept", "mean_kept_duration_s",
                                       "sd_kept_duration_s"])


def _intervals(rows: pd.DataFrame) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}
    for row in rows.itertuples():
        onset, offset = float(row.onset_phase), float(row.offset_phase)
        if math.isfinite(onset) and math.isfinite(offset):
            out.setdefault(row.finger, []).append((onset, offset))
    return out


def _json_intervals(pattern) -> dict[str, list[tuple[float, float]]]:
    """A pattern as JSON: {finger: [[on, off], …]} or rows like typical_patterns.csv."""
    out: dict[str, list[tuple[float, float]]] = {}
    try:
        if isinstance(pattern, dict):
            for finger, spans in pattern.items():
                out[str(finger)] = [(float(a), float(b)) for a, b in spans]
        elif isinstance(pattern, list):
            for row in pattern:
                out.setdefault(str(row["finger"]), []).append((float(row["onset_phase"]), float(row["offset_phase"])))
    except (TypeError, ValueError, KeyError):
        return {}
    return out


CANONICAL_FINGERS = ("thumb", "index", "middle", "ring", "little")


def pattern_chart(human: dict, fitted: dict | None = None) -> dict:
    """Rows of a gait diagram: per finger, the human's touch intervals and (optionally) a fitted network's."""
    found = list(dict.fromkeys([*human, *(fitted or {})]))
    # Thumb to ring first whatever order a JSON file (sorted keys) gave; other channels keep theirs.
    fingers = [f for f in CANONICAL_FINGERS if f in found] + [f for f in found if f not in CANONICAL_FINGERS]
    rows = []
    for finger in fingers:
        spans = human.get(finger, [])
        rows.append({"finger": finger, "human": spans, "fitted": (fitted or {}).get(finger, []) if fitted is not None else None,
                     "duty": sum(b - a for a, b in spans)})
    return {"rows": rows, "compare": fitted is not None}


def typical_patterns(typical: pd.DataFrame) -> list[dict]:
    patterns = []
    for (subject, condition), group in typical.groupby(["subject", "condition"], sort=True):
        most = group["n_cycles"].max() if "n_cycles" in group.columns and len(group) else None
        n_cycles = int(most) if most is not None and np.isfinite(most) else None
        patterns.append({"subject": subject, "condition": condition, "n_cycles": n_cycles,
                         "chart": pattern_chart(_intervals(group))})
    return patterns


RULE_COLUMNS = ("rule", "touch", "release", "release_lag_phase", "holds", "note")


def _ordered(frame: pd.DataFrame, first) -> pd.DataFrame:
    return frame[[c for c in first if c in frame.columns] + [c for c in frame.columns if c not in first]]


def contact_groups(summary, subject: str | None) -> list[dict] | None:
    """The contact stage's summary.json ({"groups": [...]}) as per-group tables, or None for another layout."""
    if not isinstance(summary, dict) or not isinstance(summary.get("groups"), list):
        return None
    views = []
    for group in summary["groups"]:
        if not isinstance(group, dict) or (subject is not None and str(group.get("subject")) != subject):
            continue
        duty = group.get("duty_factor") if isinstance(group.get("duty_factor"), dict) else {}
        onset = group.get("onset_phase") if isinstance(group.get("onset_phase"), dict) else {}
        # The recorded channel order (thumb first), not the JSON's alphabetical one.
        order = [str(c) for c in group.get("channels", [])] if isinstance(group.get("channels"), list) else []
        fingers = [f for f in dict.fromkeys([*order, *duty, *onset]) if f in duty or f in onset]
        rows = []
        for finger in fingers:
            d = duty.get(finger) if isinstance(duty.get(finger), dict) else {"typical": duty.get(finger)}
            o = onset.get(finger) if isinstance(onset.get(finger), dict) else {}
            rows.append([finger, d.get("typical"), d.get("cycles_mean"), d.get("cycles_sd"), o.get("n"),
                         o.get("mean_phase"), o.get("resultant_length"), o.get("circular_sd_phase")])
        switching = group.get("switching") if isinstance(group.get("switching"), dict) else {}
        sequence = [{"fingers": ", ".join(str(f) for f in step.get("fingers", [])) or "none",
                     "onset": step.get("onset_phase"), "offset": step.get("offset_phase")}
                    for step in switching.get("sequence", []) if isinstance(step, dict)]
        time_in = switching.get("time_in_grasp") if isinstance(switching.get("time_in_grasp"), dict) else {}
        rules = group.get("rules") if isinstance(group.get("rules"), list) else []
        shown = {"subject", "condition", "duty_factor", "onset_phase", "switching", "rules", "pattern"}
        views.append({
            "subject": str(group.get("subject", "")), "condition": str(group.get("condition", "")),
            "fingers": {"columns": ["finger", "duty (typical)", "duty (cycles mean)", "duty (cycles SD)", "onsets",
                                    "onset mean phase", "resultant length R", "circular SD (phase)"],
                        "rows": rows, "omitted": 0} if rows else None,
            "sequence": sequence,
            "time_in": sorted((int(k), v.get("fraction"), v.get("seconds")) for k, v in time_in.items()
                              if str(k).isdigit() and isinstance(v, dict)),
            "rules": table(_ordered(pd.DataFrame([r for r in rules if isinstance(r, dict)]), RULE_COLUMNS), 100)
            if rules else None,
            "rules_hold": group.get("rules_hold"),
            "rest": {k: v for k, v in sorted(group.items()) if k not in shown},
        })
    return views


def _for_subject(value, subject: str):
    """The part of a free-form summary that belongs to one subject, or None if it cannot be told."""
    if isinstance(value, dict):
        if subject in value:
            return value[subject]
        for key in ("groups", "subjects", "by_subject", "per_subject"):
            if isinstance(value.get(key), dict) and subject in value[key]:
                return value[key][subject]
            if isinstance(value.get(key), list):
                hits = [v for v in value[key] if isinstance(v, dict) and str(v.get("subject")) == subject]
                if hits:
                    return hits
    if isinstance(value, list):
        hits = [v for v in value if isinstance(v, dict) and str(v.get("subject")) == subject]
        return hits or None
    return None


class Pages:
    """Builds the template context of the index page (subject=None) or of one subject's page."""

    def __init__(self, data: dict, notes: list[dict], figures: Figures, params: Params, subjects: list[str]):
        self.data, self.notes, self.figures, self.params = data, notes, figures, params
        self.subjects = subjects

    def figure_block(self, paths: list[Path], subject: str | None, every: bool = False) -> dict:
        """The figures a section shows (at most ``max_figures_per_section``, or all with
        ``every``) and the names of the rest."""
        limit = len(paths) if every else self.params.max_figures_per_section
        known = set(self.subjects)
        if subject is not None:
            chosen = [p for p in paths if subject in figure_subjects(p.relative_to(self.figures.derived), known)]
        else:
            # Study-wide figures first, then subjects' figures in order, up to the limit.
            general = [p for p in paths if not figure_subjects(p.relative_to(self.figures.derived), known)]
            chosen = general + [p for p in paths if p not in general]
        shown = [f for f in (self.figures.get(p) for p in chosen[:limit]) if f]
        return {"shown": shown, "more": [p.relative_to(self.figures.derived).as_posix()
                                         for p in chosen[limit:]]}

    def tab(self, frame, columns=None):
        return table(frame, self.params.max_table_rows, columns)

    def grasp(self, subject):
        grasp = self.data["grasp"]
        if grasp is None:
            return None
        precontact = _subset(grasp["precontact"], subject)
        bonferroni = _subset(grasp["bonferroni"], subject)
        grid = _subset(grasp["grid"], subject)
        return {
            "grids": significance_grid(grid) if grid is not None and len(grid) else [],
            "summary": self.tab(precontact_grid(precontact_summary(precontact))) if precontact is not None else None,
            "trials": self.tab(precontact) if precontact is not None and subject is not None else None,
            "bonferroni": self.tab(bonferroni),
            "mixed": [{"name": name, "table": self.tab(value) if isinstance(value, pd.DataFrame) else None,
                       "json": None if isinstance(value, pd.DataFrame) else value}
                      for name, value in grasp["mixed"].items() if value is not None] if subject is None else [],
            "figures": self.figure_block(grasp["figures"], subject),
            "other": self.other(grasp["other"], subject),
        }

    def contact(self, subject):
        contact = self.data["contact"]
        if contact is None:
            return None
        cycles = _subset(contact["cycles"], subject)
        typical = _subset(contact["typical"], subject)
        summary = contact["summary"]
        groups = contact_groups(summary, subject)
        if groups is not None:
            summary = {k: v for k, v in summary.items() if k not in ("groups", "qc")} or None
        if subject is not None and summary is not None:
            summary = _for_subject(summary, subject)
        overview = None
        if groups and subject is None:
            # The index gets one line per group; the per-finger tables and rules are on the subject pages.
            overview = self.tab(pd.DataFrame([{
                "subject": g["subject"], "condition": g["condition"],
                "duty (typical)": ", ".join(f"{r[0]} {format_value(r[1])}" for r in (g["fingers"] or {}).get("rows", [])),
                "switching pattern": " → ".join("{" + step["fingers"] + "}" for step in g["sequence"]),
                "rules hold": g["rules_hold"]} for g in groups]))
            groups = None
        return {
            "groups": groups, "overview": overview,
            "cycles": self.tab(cycle_summary(cycles)) if cycles is not None else None,
            "patterns": typical_patterns(typical) if typical is not None else None,
            "typical": self.tab(typical) if typical is not None else None,
            "summary": summary,
            "figures": self.figure_block(contact["figures"], subject),
            "other": self.other(contact["other"], subject),
        }

    def cpg(self, subject):
        cpg = self.data["cpg"]
        if cpg is None:
            return None
        typical = self.data["contact"]["typical"] if self.data["contact"] else None
        fits = []
        for entry in cpg["fits"]:
            if subject is not None and entry["subject"] != subject:
                continue
            fit = entry["fit"]
            human = {}
            if typical is not None:
                human = _intervals(typical[(typical["subject"] == entry["subject"])
                                           & (typical["condition"] == entry["condition"])])
            if not human:
                human = _json_intervals(fit.get("human_pattern"))
            fitted = _json_intervals(fit.get("pattern"))
            weights = fit.get("weights") if isinstance(fit.get("weights"), list) else None
            fingers = [str(f) for f in fit.get("neuron_fingers", [])] if isinstance(fit.get("neuron_fingers"), list) else []
            scalars = {k: v for k, v in sorted(fit.items()) if k not in ("weights", "pattern", "human_pattern", "neuron_fingers")}
            fits.append({**entry, "scalars": scalars, "weights": weights, "neurons": fingers,
                         "chart": pattern_chart(human, fitted) if human or fitted else None})
        summary = cpg["summary"]
        if summary is not None and subject is not None:
            summary = {k: v for k, v in summary.items() if k != "fits"} | {
                "fits": [f for f in summary.get("fits", []) if isinstance(f, dict)
                         and str(f.get("key", "")).split("_")[0] == subject]}
        return {"fits": fits, "summary": summary, "figures": self.figure_block(cpg["figures"], subject)}

    def sim(self, subject):
        sim = self.data["sim"]
        if sim is None:
            return None
        runs = [r for r in sim["runs"] if subject is None or r["subject"] == subject]
        metric_keys = list(SIM_KEYS) + sorted({k for r in runs if r["metrics"] for k in r["metrics"]} - set(SIM_KEYS))
        metrics = pd.DataFrame([{"subject": r["subject"], "condition": r["condition"],
                                 **{k: (r["metrics"] or {}).get(k) for k in metric_keys}} for r in runs],
                               columns=["subject", "condition", *metric_keys]) if runs else None
        films = []
        for run in runs:
            paths = run["figures"]
            if subject is None:
                # The index shows each run's filmstrip (or its first figure); the subject page shows them all.
                paths = [p for p in paths if "filmstrip" in p.name] or paths[:1]
            shown = [f for f in (self.figures.get(p) for p in paths[:self.params.max_figures_per_section]) if f]
            details = {k: v for k, v in sorted((run["details"] or {}).items())
                       if k not in ("simulated_pattern", "human_pattern")}
            simulated = _json_intervals((run["details"] or {}).get("simulated_pattern"))
            human = _json_intervals((run["details"] or {}).get("human_pattern"))
            if shown or details:
                renderer = (run["details"] or {}).get("filmstrip_renderer")
                films.append({"subject": run["subject"], "condition": run["condition"], "shown": shown,
                              "renderer": str(renderer) if renderer and any("filmstrip" in f["name"] for f in shown)
                              else None,
                              "details": details if subject is not None else None,
                              "chart": pattern_chart(human, simulated) if subject is not None and human and simulated
                              else None})
        disturbance = None
        if sim["disturbance"] is not None and subject is None:
            rows = []
            # The undisturbed run (no push, feedback on: thesis Figs. 5.6, 5.7) is the table's last row.
            arms = ("with_feedback", "without_feedback", "undisturbed")
            for arm in arms:
                values = sim["disturbance"].get(arm)
                if isinstance(values, dict):
                    keys = list(DISTURBANCE_KEYS) + sorted(set(values) - set(DISTURBANCE_KEYS))
                    rows.append({"run": arm.replace("_", " "), **{k: values.get(k) for k in keys}})
            phase_map = _phase_map(sim["disturbance"].get("phase_map"))
            # A phase map the report cannot lay out as a table stays in the JSON view.
            shown = arms + (("phase_map",) if phase_map else ())
            extra = {k: v for k, v in sorted(sim["disturbance"].items()) if k not in shown}
            disturbance = {"table": self.tab(pd.DataFrame(rows)) if rows else None, "extra": extra,
                           "phase_map": {"counts": phase_map["counts"], "table": self.tab(
                               phase_map["rows"], [c for c in PHASE_MAP_COLUMNS if c in phase_map["rows"]]
                               + sorted(set(phase_map["rows"].columns) - set(PHASE_MAP_COLUMNS)))}
                           if phase_map else None}
        return {
            # One figure per run of the push and of the sweep's cases: their number does not grow
            # with the study, so the sections show them all.
            "disturbance_figures": self.figure_block(sim["disturbance_figures"], None, every=True) if subject is None else None,
            "size_sweep_figures": self.figure_block(sim["size_sweep_figures"], None, every=True) if subject is None else None,
            "metrics": self.tab(metrics) if metrics is not None else None,
            "films": films if subject is not None else films[:self.params.max_figures_per_section],
            "films_more": max(0, len(films) - self.params.max_figures_per_section) if subject is None else 0,
            "disturbance": disturbance,
            "size_sweep": self.tab(sim["size_sweep"]) if subject is None else None,
            "size_summary": sim["size_summary"] if subject is None else None,
            "other": self.other(sim["other"], subject),
        }

    def robot_hand(self, subject):
        """The comparison table (per subject: the human pattern's error 0, the idealised fingertips'
        and each hand's rotation, drop and pattern error, as their stages wrote them) and filmstrips."""
        hands = self.data["robot_hand"]
        if hands is None:
            return None
        runs = [r for r in hands["runs"] if subject is None or r["subject"] == subject]
        fingertip = {(r["subject"], r["condition"]): r["metrics"] for r in (self.data["sim"] or {}).get("runs", [])
                     if isinstance(r["metrics"], dict)}
        rows = []
        for key in sorted({(r["subject"], r["condition"]) for r in runs}):
            plants = [("idealised fingertips", fingertip.get(key))]
            plants += [(r["hand"], r["metrics"]) for r in runs if (r["subject"], r["condition"]) == key]
            for plant, metrics in plants:
                if metrics is not None:
                    rows.append({"subject": key[0], "condition": key[1], "plant": plant,
                                 **{k: metrics.get(k) for k in ROBOT_HAND_KEYS}})
        films = []
        for run in runs:
            shown = [f for f in (self.figures.get(p) for p in run["figures"] if "filmstrip" in p.name) if f]
            if shown:
                films.append({"hand": run["hand"], "subject": run["subject"], "condition": run["condition"],
                              "shown": shown, "renderer": (run["details"] or {}).get("filmstrip_renderer")})
        limit = self.params.max_figures_per_section
        return {"table": self.tab(pd.DataFrame(rows)) if rows else None,
                "films": films if subject is not None else films[:limit],
                "films_more": max(0, len(films) - limit) if subject is None else 0}

    def other(self, items: list[dict], subject: str | None) -> list[dict]:
        out = []
        for item in items:
            if "table" in item:
                frame = _subset(item["table"], subject)
                if subject is None or "subject" in item["table"].columns:
                    out.append({"name": item["name"], "table": self.tab(frame), "json": None})
            elif subject is None:
                out.append({"name": item["name"], "table": None, "json": item["json"]})
            else:
                part = _for_subject(item["json"], subject)
                if part is not None:
                    out.append({"name": item["name"], "table": None, "json": part})
        return out

    def qc(self, subject):
        validate = self.data["validate"]
        defects = None
        if validate is not None:
            defects = [d for d in validate["defects"]
                       if subject is None or d["file"].startswith(f"sub-{subject}/") or f"sub-{subject}" in d["where"]]
        grasp, contact = self.data["grasp"], self.data["contact"]
        exclusions = rejected = None
        if grasp is not None and grasp["precontact"] is not None:
            frame = _subset(grasp["precontact"], subject)
            exclusions = self.tab(frame[frame["excluded"]],
                                  ["subject", "condition", "object_mass_g", "run", "trial", "muscle",
                                   "contact_onset_s", "exclusion_reason"])
        if contact is not None and contact["cycles"] is not None:
            frame = _subset(contact["cycles"], subject)
            rejected = self.tab(frame[~frame["kept"]], ["subject", "condition", "run", "cycle", "start_s", "duration_s",
                                           "exclusion_reason"])
        stage_notes = [n for n in self.data["stage_qc"] if subject is None or n["subject"] in ("", subject)]
        # Exclusions in a stage's further tables (e.g. grasp/grasps.csv: grasps whose force measures were excluded).
        other_exclusions = []
        for stage in ("grasp", "contact", "sim"):
            for item in (self.data[stage] or {}).get("other", []):
                frame = item.get("table")
                if frame is None or "excluded" not in frame.columns:
                    continue
                frame = _subset(frame, subject)
                excluded = frame[_as_bool(frame["excluded"])]
                if len(excluded):
                    other_exclusions.append({"name": item["name"], "table": self.tab(excluded)})
        sim_runs = [r for r in (self.data["sim"] or {}).get("runs", []) if subject is None or r["subject"] == subject]
        sims_dropped = [f"{r['subject']}_{r['condition']}" for r in sim_runs
                        if isinstance(r["metrics"], dict) and r["metrics"].get("dropped") is True]
        for r in sim_runs:
            details = r["details"] or {}
            key = f"{r['subject']}_{r['condition']}"
            if details.get("pattern_error_note"):
                stage_notes.append({"stage": "fingertip", "subject": r["subject"],
                                    "text": f"{key}: pattern_error_vs_human: {details['pattern_error_note']}"})
            if str(details.get("filmstrip", "")).startswith("not rendered"):
                stage_notes.append({"stage": "fingertip", "subject": r["subject"],
                                    "text": f"{key}: filmstrip {details['filmstrip']}"})
        return {"defects": defects, "exclusions": exclusions, "rejected": rejected, "stage_notes": stage_notes,
                "other_exclusions": other_exclusions,
                "report_notes": self.notes if subject is None else [], "sims_dropped": sims_dropped}

    def recordings(self, subject):
        validate = self.data["validate"]
        if validate is None or validate["recordings"] is None:
            return None
        recordings = _subset(validate["recordings"], subject)
        return {"overview": self.tab(recordings_overview(recordings)) if len(recordings) else None,
                "all": self.tab(recordings)}

    def context(self, subject: str | None) -> dict:
        return {"recordings": self.recordings(subject), "grasp": self.grasp(subject), "contact": self.contact(subject),
                "cpg": self.cpg(subject), "sim": self.sim(subject), "robot_hand": self.robot_hand(subject),
                "qc": self.qc(subject)}


# --------------------------------------------------------------------------- rendering


def environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = format_value
    env.tests["mapping"] = lambda v: isinstance(v, dict)
    env.tests["listing"] = lambda v: isinstance(v, (list, tuple))
    env.tests["records"] = lambda v: (isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)
                                      and all(set(x) == set(v[0]) for x in v))
    return env


def format_value(value) -> str:
    """Numbers to 4 significant digits, missing values as a dash; everything else as text."""
    if value is None:
        return "—"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return "—"
        return f"{float(value):.4g}"
    return str(value)


def study_facts(context, validate) -> dict:
    """Name and description from the raw dataset_description.json (qc.json's name when raw is absent)."""
    description = {}
    path = Path(context.raw) / "dataset_description.json"
    if path.is_file():
        try:
            loaded = json.loads(path.read_text(encoding="utf-8"))
            description = loaded if isinstance(loaded, dict) else {}
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            description = {}
    name = description.get("Name") if isinstance(description.get("Name"), str) else None
    if name is None:
        name = (validate or {}).get("study") or Path(context.raw).name
    def text(value) -> str:
        if isinstance(value, str):
            return value
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            return ", ".join(value)
        return json.dumps(value, sort_keys=True, ensure_ascii=False)

    fields = [(str(k), text(v)) for k, v in sorted(description.items()) if k != "Name"]
    return {"name": name, "fields": fields}


def subjects_of(data: dict) -> list[str]:
    found: set[str] = set()
    validate = data["validate"]
    if validate and validate["recordings"] is not None:
        found |= set(validate["recordings"]["subject"])
    for stage, key in (("grasp", "precontact"), ("grasp", "bonferroni"), ("contact", "cycles"), ("contact", "typical")):
        if data[stage] is not None and data[stage][key] is not None:
            found |= set(data[stage][key]["subject"])
    for fit in (data["cpg"] or {}).get("fits", []):
        found.add(fit["subject"])
    for run in (data["sim"] or {}).get("runs", []):
        found.add(run["subject"])
    # Only labels can name a page file; anything else would be a defect validate already reported.
    return sorted(s for s in found if is_label(str(s)))


def stage_status(data: dict) -> list[dict]:
    """Per stage: whether its outputs are there, and its headline numbers."""
    sim = data["sim"] or {}
    status = [{"stage": name, "ran": data[key] is not None, "outputs": f"derived/{key}/", "headline": headline(name, data)}
              for name, key in (("validate", "validate"), ("grasp", "grasp"), ("contact", "contact"), ("cpg", "cpg"))]
    status += [
        {"stage": "fingertip", "ran": any(r["metrics"] is not None for r in sim.get("runs", [])),
         "outputs": "derived/sim/<subject>_<condition>/", "headline": headline("fingertip", data)},
        {"stage": "disturbance", "ran": sim.get("disturbance") is not None, "outputs": "derived/sim/disturbance.json",
         "headline": headline("disturbance", data)},
        {"stage": "size_sweep", "ran": sim.get("size_sweep") is not None or sim.get("size_summary") is not None,
         "outputs": "derived/sim/size_sweep.csv", "headline": headline("size_sweep", data)},
        {"stage": "robot_hand", "ran": data["robot_hand"] is not None,
         "outputs": "derived/robot_hand/<hand>/<subject>_<condition>/", "headline": headline("robot_hand", data)},
    ]
    return status


def headline(stage: str, data: dict) -> str:
    """One line of a stage's results for the study summary ("" when it has not run)."""
    if stage == "validate" and data["validate"]:
        v = data["validate"]
        runs = len(v["recordings"]) if v["recordings"] is not None else 0
        counts = Counter(d["severity"] for d in v["defects"])
        return f"{runs} runs; " + ", ".join(f"{counts[level]} {level}s" for level in SEVERITIES)
    if stage == "grasp" and data["grasp"]:
        g, parts = data["grasp"], []
        if g["precontact"] is not None:
            parts.append(f"{len(g['precontact'])} grasp × muscle values, {int(g['precontact']['excluded'].sum())} excluded")
        if g["bonferroni"] is not None:
            significant = int((g["bonferroni"]["significance"] != "NS").sum())
            parts.append(f"{significant} of {len(g['bonferroni'])} pairwise tests significant")
        return "; ".join(parts)
    if stage == "contact" and data["contact"]:
        c, parts = data["contact"], []
        if c["cycles"] is not None:
            parts.append(f"{len(c['cycles'])} cycles, {int(c['cycles']['kept'].sum())} kept")
        if c["typical"] is not None:
            parts.append(f"{len(c['typical'].groupby(['subject', 'condition']))} typical patterns")
        return "; ".join(parts)
    if stage == "cpg" and data["cpg"]:
        errors = [f["fit"].get("pattern_error") for f in data["cpg"]["fits"]]
        errors = [e for e in errors if isinstance(e, (int, float))]
        return f"{len(data['cpg']['fits'])} fitted networks" + (f", pattern_error ≤ {max(errors):.3g}" if errors else "")
    sim = data["sim"] or {}
    if stage == "fingertip":
        metrics = [r["metrics"] for r in sim.get("runs", []) if isinstance(r["metrics"], dict)]
        if not metrics:
            return ""
        errors = [m.get("pattern_error_vs_human") for m in metrics]
        errors = [e for e in errors if isinstance(e, (int, float))]
        return (f"{len(metrics)} runs, {sum(m.get('dropped') is True for m in metrics)} dropped the object"
                + (f", pattern_error_vs_human ≤ {max(errors):.3g}" if errors else ""))
    if stage == "disturbance" and sim.get("disturbance"):
        parts = []
        for arm in ("with_feedback", "without_feedback"):
            run = sim["disturbance"].get(arm)
            if isinstance(run, dict):
                parts.append(f"{arm.replace('_', ' ')}: {'dropped' if run.get('dropped') else 'held'}")
        verdict = sim["disturbance"].get("thesis_fig_5_8")
        phase_map = _phase_map(sim["disturbance"].get("phase_map"))
        if isinstance(verdict, dict):
            settings = sim["disturbance"].get("settings")
            start = settings.get("start_s") if isinstance(settings, dict) else None
            part = f"Fig. 5.8 {'reproduced' if verdict.get('reproduced') else 'not reproduced'}"
            part += f" at {start:g} s" if isinstance(start, (int, float)) else ""
            if phase_map:
                part += f", at {phase_map['counts']['reproduced']} of {phase_map['counts']['onsets']} onsets over a cycle"
            parts.append(part)
        return "; ".join(parts)
    if stage == "size_sweep" and sim.get("size_sweep") is not None:
        return f"{len(sim['size_sweep'])} motion × diameter cases"
    if stage == "robot_hand" and data["robot_hand"]:
        metrics = [r["metrics"] for r in data["robot_hand"]["runs"]]
        hands = sorted({r["hand"] for r in data["robot_hand"]["runs"]})
        rotations = [m.get("rotation_rad") for m in metrics if isinstance(m.get("rotation_rad"), (int, float))]
        return (f"{len(metrics)} runs on {', '.join(hands)}, {sum(m.get('dropped') is True for m in metrics)} dropped "
                "the object" + (f", |rotation| ≥ {min(abs(r) for r in rotations):.3g} rad" if rotations else ""))
    return ""


def _phase_map(value) -> dict | None:
    """disturbance.json's phase_map as counts and a table of its rows, or None when it is absent or
    not in that shape (rows a non-empty list of objects, every count an integer)."""
    if not isinstance(value, dict):
        return None
    rows, counts = value.get("rows"), {k: value.get(k) for k in PHASE_MAP_COUNTS}
    if (not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows)
            or not all(isinstance(c, int) and not isinstance(c, bool) for c in counts.values())):
        return None
    return {"counts": counts, "rows": pd.DataFrame(rows)}


def summary_counts(data: dict, subjects: list[str]) -> dict:
    counts = {"subjects": len(subjects)}
    validate = data["validate"]
    if validate and validate["recordings"] is not None:
        recordings = validate["recordings"]
        counts["runs"] = len(recordings)
        counts["tasks"] = {task: int((recordings["task"] == task).sum()) for task in sorted(recordings["task"].unique())}
        counts["conditions"] = sorted(recordings["condition"].unique())
        counts["severities"] = dict(Counter(d["severity"] for d in validate["defects"]))
    return counts


def render(context, params: Params) -> dict[str, str]:
    """Every page of the report: {file name: HTML}; plus the provenance record and the Methods text."""
    data, notes = load(context.derived)
    subjects = subjects_of(data)
    prov = provenance.collect(context, REPO_ROOT)
    status = stage_status(data)
    facts = data_facts(data) | {"mujoco_version": prov["packages"].get("mujoco", "")}
    methods_text = methods.methods_sections(context.derived, prov["params"], facts,
                                            {s["stage"] for s in status if s["ran"]})
    figures = Figures(notes, context.derived, params.figure_max_width_px)
    pages = Pages(data, notes, figures, params, subjects)
    env = environment()
    common = {"title": params.title, "study": study_facts(context, data["validate"]), "subjects": subjects,
              "status": status}
    out = {}
    for subject in subjects:
        out[f"sub-{subject}.html"] = env.get_template("subject.html").render(
            **common, subject=subject, **pages.context(subject))
    # The index last: figure and reader notes found while building subject pages belong in its QC section.
    index_context = pages.context(None)
    out["index.html"] = env.get_template("index.html").render(
        **common, subject=None, counts=summary_counts(data, subjects), **index_context, methods=methods_text,
        provenance=prov)
    return {"pages": out, "provenance": prov, "methods": methods_text}


def data_facts(data: dict) -> dict:
    """What the Methods text says about the data itself (rates, muscles, masses, fingers, counts)."""
    facts: dict = {}
    validate = data["validate"]
    if validate and validate["recordings"] is not None:
        recordings = validate["recordings"]
        for column in recordings.columns:
            if column.endswith("_rate_hz"):
                rates = sorted(float(r) for r in pd.to_numeric(recordings[column], errors="coerce").dropna().unique())
                if rates:
                    facts[column] = rates
        for task in ("grasp", "rotate"):
            subset = recordings[recordings["task"] == task]
            if len(subset):
                facts[f"{task}_subjects"] = int(subset["subject"].nunique())
                facts[f"{task}_runs"] = len(subset)
                facts[f"{task}_conditions"] = sorted(subset["condition"].unique())
    grasp = data["grasp"]
    if grasp and grasp["precontact"] is not None:
        pre = grasp["precontact"]
        facts["muscles"] = sorted(pre["muscle"].unique())
        if "emg_unit" in pre.columns:
            facts["emg_units"] = sorted(u for u in pre["emg_unit"].astype(str).unique() if u and u != "nan")
        facts["masses_g"] = sorted(float(m) for m in pre["object_mass_g"].unique())
        facts["grasps"] = int(len(pre.drop_duplicates([c for c in ("subject", "condition", "run", "trial") if c in pre.columns])))
        facts["excluded_rows"] = int(pre["excluded"].sum())
        facts["precontact_rows"] = len(pre)
    optimizers = {str(f["fit"]["fit"].get("optimizer")) for f in (data["cpg"] or {}).get("fits", [])
                  if isinstance(f["fit"].get("fit"), dict) and f["fit"]["fit"].get("optimizer")}
    if optimizers:
        facts["cpg_optimizers"] = sorted(optimizers)
    contact = data["contact"]
    if contact and contact["typical"] is not None:
        facts["fingers"] = list(dict.fromkeys(contact["typical"]["finger"]))
    if contact and contact["cycles"] is not None:
        facts["cycles"] = len(contact["cycles"])
        facts["cycles_kept"] = int(contact["cycles"]["kept"].sum())
    return facts


def run(context, only=None) -> None:
    # The report always covers the whole study; ``only`` (a per-subject restriction) does not apply.
    params = context.stage_params("report", Params)
    rendered = render(context, params)
    reports = Path(context.reports)
    for stale in sorted(reports.glob("sub-*.html")):
        if stale.name not in rendered["pages"]:
            stale.unlink()
    for name, html in sorted(rendered["pages"].items()):
        write_text(reports / name, html)
    write_json(reports / "provenance.json", rendered["provenance"])
    write_text(reports / "methods.md", methods.as_markdown(rendered["methods"]))
