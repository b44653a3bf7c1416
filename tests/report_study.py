"""A small study and a derived/ tree for the report tests.

The raw study is real MCAP written with ``RunWriter`` and is validated by the
real ``fingergait stage validate``; the later stages' outputs are written by
hand in the exact formats of the results contract (shared/spec/results.md), with
values chosen so the tests know what each table must show.  Strings from the
data carry hostile markup: the study name, its description, an EMG channel
name and FSR channel names (which reach the report through a validate defect).
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd

from fingergait.cli import main as fingergait
from pipeline import grasp_statistics
from pipeline.contract import BONFERRONI, SIGNIFICANCE_GRID, write_table
from pipeline.rawio import RunWriter

HOSTILE_NAME = "<script>alert(1)</script>"
HOSTILE_DESCRIPTION = '"><img src=x onerror=alert(1)>'
HOSTILE_MUSCLE = "<b>AdP</b>"
HOSTILE_FINGER = "<img src=y onerror=alert(2)>"
SUBJECTS = ("A", "07")
MASSES = (300, 600, 900)
T0 = 1_700_000_000_000_000_000


def write_raw(root: Path, hostile: bool = True) -> Path:
    """Two subjects: three grasp runs (300/600/900 g, two grasps each) and one rotate run each.

    ``hostile``: markup in the study name, description and channel names, subject 07's FSR
    without the reference channel (a validate error), a null stretch in subject A's run-2 EMG
    (a warning) and an unknown topic in A's rotate run (a note); otherwise a clean study every
    stage can analyse.
    """
    rng = np.random.default_rng(0)
    root.mkdir(parents=True, exist_ok=True)
    description = ({"Name": HOSTILE_NAME, "Description": HOSTILE_DESCRIPTION} if hostile else
                   {"Name": "report test study", "Description": "two subjects, written by tests/report_study.py"})
    (root / "dataset_description.json").write_text(json.dumps({**description, "License": "CC0-1.0"}), encoding="utf-8")
    (root / "participants.tsv").write_text(
        "participant_id\n" + "".join(f"sub-{s}\n" for s in SUBJECTS), encoding="utf-8")
    for subject in SUBJECTS:
        for run, mass in enumerate(MASSES, start=1):
            path = root / f"sub-{subject}" / f"sub-{subject}_task-grasp_acq-rhythm_run-{run:02d}.mcap"
            with RunWriter(path) as writer:
                writer.metadata({"subject": subject, "task": "grasp", "condition": "rhythm", "run": run,
                                 "object_mass_g": mass, "grip_axis": "x", "load_axis": "z"})
                # Two grasps: grip (x) and load (z) force plateaus from 0.8-1.6 s and 2.4-3.2 s.
                force = rng.normal(0, 0.01, (4000, 6))
                for start in (800, 2400):
                    force[start:start + 800, 0] += 5.0
                    force[start:start + 800, 2] += mass * 9.81e-3
                writer.samples("/force", T0, 1000.0, ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"],
                               ["N", "N", "N", "N*m", "N*m", "N*m"], force)
                emg = rng.normal(0, 0.01, (8000, 2))
                if hostile and subject == "A" and run == 2:
                    emg[3000:3010, 0] = np.nan  # a wireless dropout 1.5 s in: written as null
                writer.samples("/emg", T0, 2000.0, ["AbPB", HOSTILE_MUSCLE if hostile else "AdP"], ["mV", "mV"], emg)
        path = root / f"sub-{subject}" / f"sub-{subject}_task-rotate_acq-d65_run-01.mcap"
        # Subject 07's FSR lacks the reference channel: validate reports it, naming the hostile channels.
        fingers = ["thumb", "index", "middle", "ring"] if subject == "A" or not hostile else [HOSTILE_FINGER, "index"]
        with RunWriter(path) as writer:
            writer.metadata({"subject": subject, "task": "rotate", "condition": "d65", "run": 1,
                             "object_diameter_mm": 65})
            # A 0.75 s cycle, inside the contact stage's default accepted 0.7-0.8 s; fingers in sequence.
            phase = np.arange(600) / 50.0 / 0.75
            fsr = np.stack([(np.sin(2 * np.pi * (phase - k / 4)) > 0).astype(float) for k in range(len(fingers))], 1)
            writer.samples("/fsr", T0, 50.0, fingers, ["V"] * len(fingers), fsr)
            if hostile and subject == "A":
                writer.raw_message("/camera", b"{}", T0)
    return root


def _png(seed: int, width: int = 1600, height: int = 800) -> bytes:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(width / 100, height / 100), dpi=100)
    fig.gca().plot(np.random.default_rng(seed).normal(size=50))
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def _csv(path: Path, header: list[str], rows: list[list]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [",".join(header)] + [",".join(_field(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _field(value) -> str:
    text = str(value)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text


def _json(path: Path, value, sort_keys: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=1, sort_keys=sort_keys), encoding="utf-8")


# Bonferroni significance per subject and pair for AbPB (rhythm), as the tests expect to see it.
SIGNIFICANCE = {("A", 300, 600): ("NS", 0.41), ("A", 600, 900): ("**", 0.003), ("A", 300, 900): ("**", 0.0004),
                ("07", 300, 600): ("*", 0.021), ("07", 600, 900): ("NS", 0.2), ("07", 300, 900): ("**", 0.001)}


def write_grasp(derived: Path) -> None:
    base = derived / "grasp"
    rows = []
    for subject in SUBJECTS:
        for run, mass in enumerate(MASSES, start=1):
            for trial in (1, 2):
                for muscle in ("AbPB", HOSTILE_MUSCLE):
                    excluded = subject == "A" and run == 1 and trial == 2
                    rows.append([subject, "rhythm", mass, run, trial, muscle, 0.8 + trial, 0.01 * mass / 300 + 0.001 * trial,
                                 excluded, "gap in the pre-contact window" if excluded else "", "mV"])
    _csv(base / "precontact.csv", ["subject", "condition", "object_mass_g", "run", "trial", "muscle", "contact_onset_s",
                                   "precontact_mean", "excluded", "exclusion_reason", "emg_unit"], rows)
    rows = []
    for (subject, a, b), (mark, p) in SIGNIFICANCE.items():
        for muscle in ("AbPB", HOSTILE_MUSCLE):
            rows.append([subject, "rhythm", muscle, a, b, 2, 2, 0.01, 0.02, 0.001, 0.001, 1e-6, 3, 2.5, p / 3, p, mark,
                         p, 9.0, 0.004, "mV"])
    _csv(base / "bonferroni.csv", list(BONFERRONI.columns), rows)
    # Table 3.2 as the grasp stage makes it from those rows (its order is the stage's, tested in test_grasp).
    bonferroni = pd.DataFrame(rows, columns=list(BONFERRONI.columns))
    write_table(base / "significance_grid.csv", grasp_statistics.significance_grid(bonferroni), SIGNIFICANCE_GRID)
    # grasp/grasps.csv (force measures per grasp, beyond the results contract): one excluded grasp.
    _csv(base / "grasps.csv", ["subject", "condition", "object_mass_g", "run", "trial", "contact_onset_s", "release_s",
                               "contact_duration_s", "peak_grip_n", "hold_grip_n", "hold_load_n", "grip_load_ratio",
                               "safety_margin", "excluded", "exclusion_reason"],
         [["A", "rhythm", 300, 1, 1, 1.0, 3.0, 2.0, 5.0, 4.0, 3.0, 1.3, "", False, ""],
          ["07", "rhythm", 600, 2, 2, 1.0, 3.0, 2.0, 5.1, 4.1, 3.0, 1.4, "", True, "GRASP-EXCLUDED gap"]])
    _csv(base / "mixed_model.csv", ["muscle", "model", "data", "unit", "term", "estimate", "se", "z", "p", "ci_low",
                                    "ci_high", "converged", "n_obs", "n_groups"],
         [["AbPB", "value ~ mass_kg * C(condition) + (1 | subject)", "all", "mV", "mass_kg", 0.0331, 0.005, 6.6,
           4.1e-11, 0.023, 0.043, True, 22, 2]])
    # The nesting of the grasp stage's own methods.json (pipeline/grasp.py: methods()).
    _json(base / "methods.json", {"emg": {"chain": "seniam", "design_order": 2, "effective_order": 4,
                                          "cutoffs_hz": [20.0, 450.0, 6.0], "remove_dc": True},
                                  "force": {"hysteresis_n": [0.1, 0.2], "min_contact_s": 0.2, "min_release_s": 0.3},
                                  "precontact_window_s": 0.4, "tests": {"adjustment": "bonferroni"}})
    (base / "figures").mkdir(parents=True, exist_ok=True)
    (base / "figures" / "table_3_2.png").write_bytes(_png(1))
    (base / "figures" / "precontact_A.png").write_bytes(_png(2, 600, 400))
    (base / "figures" / "precontact_07.png").write_bytes(_png(3, 600, 400))


def write_contact(derived: Path) -> None:
    base = derived / "contact"
    rows = [["A", "d65", 1, c, 0.8 * c, 0.9 if c == 3 else 0.78, c != 3,
             "duration 0.900 s outside [0.7, 0.8] s" if c == 3 else ""] for c in range(1, 6)]
    _csv(base / "cycles.csv", ["subject", "condition", "run", "cycle", "start_s", "duration_s", "kept", "exclusion_reason"],
         rows)
    _csv(base / "typical_patterns.csv", ["subject", "condition", "finger", "onset_phase", "offset_phase", "n_cycles"],
         [["A", "d65", "thumb", 0.0, 0.5, 4], ["A", "d65", "index", 0.25, 0.75, 4],
          ["A", "d65", "middle", 0.5, 1.0, 4], ["A", "d65", "ring", 0.75, 1.0, 4], ["A", "d65", "ring", 0.0, 0.25, 4]])
    # The layout of the contact stage's summary.json (pipeline/contact.py: write_outputs()).
    _json(base / "summary.json", {
        "groups": [{"subject": "A", "condition": "d65", "runs": [1], "n_cycles": 5, "n_kept": 4,
                    "duty_factor": {"thumb": {"typical": 0.5, "cycles_mean": 0.49, "cycles_sd": 0.02}},
                    "onset_phase": {"thumb": {"n": 4, "mean_phase": 0.0, "resultant_length": 0.98,
                                              "circular_sd_phase": 0.03}},
                    "switching": {"sequence": [{"fingers": ["thumb", "ring"], "onset_phase": 0.0, "offset_phase": 0.25},
                                               {"fingers": ["thumb", "index"], "onset_phase": 0.25, "offset_phase": 0.5}],
                                  "time_in_grasp": {"2": {"fraction": 1.0, "seconds": 0.8}}},
                    "rules": [{"rule": "thumb>ring", "touch": "thumb", "release": "ring", "release_lag_phase": 0.25,
                               "holds": False}],
                    "rules_hold": False}],
        "qc": [{"file": "sub-A/sub-A_task-rotate_acq-d65_run-01.mcap", "where": "/fsr middle",
                "problem": "QC-NOTE-A channel flat"}]})
    _json(base / "methods.json", {"settings": {"reference_channel": "thumb", "min_cycle_s": 0.7, "max_cycle_s": 0.8,
                                               "target_period_s": 0.8}})
    (base / "figures").mkdir(parents=True, exist_ok=True)
    (base / "figures" / "raster_A_d65.png").write_bytes(_png(4, 800, 300))


def write_cpg(derived: Path) -> None:
    _json(derived / "cpg" / "A_d65.json", {
        "tau": 0.1, "tau_prime": 0.6, "beta": 2.5, "u0": 1.0,
        "weights": [[0, 2.1, 0, 0.3], [0.3, 0, 2.1, 0], [0, 0.3, 0, 2.1], [2.1, 0, 0.3, 0]],
        "neuron_fingers": ["thumb", "index", "middle", "ring"], "period_s": 0.81,
        "pattern": [{"finger": f, "onset_phase": a, "offset_phase": b} for f, a, b in
                    (("thumb", 0.0, 0.45), ("index", 0.25, 0.75), ("middle", 0.5, 1.0), ("ring", 0.0, 0.25),
                     ("ring", 0.75, 1.0))],
        "pattern_error": 0.05, "start_pattern_errors": [0.05, 0.06], "reached_from_all_starts": True,
        "fit": {"optimizer": "cma-es", "seed": 0, "generations": 12, "evaluations": 480}})
    # The layout of sim/cpg.py's summary.json: a failed fit is a QC note.
    _json(derived / "cpg_fits" / "summary.json", {"fits": [{"key": "A_d65", "pattern_error": 0.05, "period_s": 0.81}],
                                             "n_fits": 1, "qc": [{"subject": "07", "text": "07_d65: fit failed: "
                                                                  "CPG-FAILED no oscillation: no network fitted"}]})


def write_sim(derived: Path) -> None:
    base = derived / "sim"
    _json(base / "A_d65" / "metrics.json", {"sim_duration_s": 30.0, "rotation_rad": 4.2, "rotation_rad_per_cycle": 0.11,
                                            "dropped": False, "max_tilt_rad": 0.05, "pattern_error_vs_human": 0.12})
    # The layout of sim/fingertip.py: figures/ and details.json beside metrics.json.
    (base / "A_d65" / "figures").mkdir(parents=True, exist_ok=True)
    (base / "A_d65" / "figures" / "filmstrip.png").write_bytes(_png(5, 1200, 240))
    (base / "A_d65" / "figures" / "rotation.png").write_bytes(_png(6, 600, 300))
    _json(base / "A_d65" / "details.json", {
        "period_s": 0.81, "filmstrip": "figures/filmstrip.png", "pattern_error_note": "SIM-NOTE two cycles only",
        "simulated_pattern": {"thumb": [[0.0, 0.5]], "index": [[0.3, 0.7]]},
        "human_pattern": {"thumb": [[0.0, 0.5]], "index": [[0.25, 0.75]]}})
    # Sorted keys, as the stage writes it (pipeline.atomic.write_json).
    _json(base / "disturbance.json", sort_keys=True, value={
        # sim/disturbance.py records the settings it used here.
        "settings": {"force_n": 3.0, "start_s": 25.0, "end_s": 26.5, "feedback_gain": 2.0, "s_min_n": -0.3,
                     "network": "thesis_table5.1"},
        "with_feedback": {"dropped": False, "rotation_rate_before_rad_s": 0.2, "rotation_rate_during_rad_s": 0.01,
                          "rotation_rate_after_rad_s": 0.19, "max_displacement_m": 0.004},
        "without_feedback": {"dropped": True, "rotation_rate_before_rad_s": 0.2, "rotation_rate_during_rad_s": 0.15,
                             "rotation_rate_after_rad_s": 0.0, "max_displacement_m": 0.05},
        "undisturbed": {"dropped": False, "max_displacement_m": 0.003, "rotation_rad": 19.0,
                        "rotation_rad_per_cycle": 1.91, "max_tilt_rad": 0.02, "force_feedback": True},
        "thesis_fig_5_8": {"object_held": True, "contact_commands_kept": True, "rotation_halted_during_push": True,
                           "rotation_resumed_after_push": True, "reproduced": True},
        "phase_map": {"onsets": 2, "reproduced": 1, "dropped_with_feedback": 1, "dropped_without_feedback": 0, "rows": [
            {"start_s": 25.0, "after_cycle_start_s": 0.5, "contact_fingers_at_onset": "thumb index middle",
             "with_feedback_dropped": False, "with_feedback_rate_during_over_undisturbed": 0.15,
             "contact_commands_kept": True, "rotation_halted_during_push": True, "rotation_resumed_after_push": True,
             "reproduced": True, "without_feedback_dropped": False, "without_feedback_rate_during_over_undisturbed": 1.03},
            {"start_s": 27.0, "after_cycle_start_s": 2.5, "contact_fingers_at_onset": "thumb ring",
             "with_feedback_dropped": True, "with_feedback_rate_during_over_undisturbed": 12.7,
             "contact_commands_kept": False, "rotation_halted_during_push": False, "rotation_resumed_after_push": False,
             "reproduced": False, "without_feedback_dropped": False, "without_feedback_rate_during_over_undisturbed": 0.98}]}})
    _csv(base / "size_sweep.csv", ["motion", "diameter_mm", "cycle_period_s", "contact_period_s", "noncontact_period_s",
                                   "rotation_rad_per_cycle", "lift_m_per_cycle", "n_cycles", "dropped"],
         [["rotate", 50, 6.8, 4.0, 2.8, 1.047, "", 5, False], ["rotate", 75, 6.3, 3.4, 2.9, 0.785, "", 5, False],
          ["lift", 50, 6.5, 3.8, 2.7, "", 0.01, 4, False]])
    _json(base / "size_sweep.json", {"thesis_ratio": {"period_75_over_50": 0.926}})
    # sim/size_sweep.py's figures: one per case and the size figure.
    for seed, name in enumerate(("rotate_50mm.png", "rotate_75mm.png", "size_rotation_period.png"), start=7):
        (derived / "size_sweep" / "figures").mkdir(parents=True, exist_ok=True)
        (derived / "size_sweep" / "figures" / name).write_bytes(_png(seed, 600, 300))


def build(tmp: Path, stages=("grasp", "contact", "cpg", "sim")) -> tuple[Path, Path]:
    """Write the raw study, run the real validate stage, add the chosen stages' outputs; return (raw, out)."""
    raw = write_raw(tmp / "raw")
    out = tmp / "out"
    assert fingergait(["stage", "validate", "--raw", str(raw), "--out", str(out)]) == 0
    writers = {"grasp": write_grasp, "contact": write_contact, "cpg": write_cpg, "sim": write_sim}
    for stage in stages:
        writers[stage](out / "derived")
    return raw, out


def report(raw: Path, out: Path, params_file: Path | None = None) -> int:
    args = ["stage", "report", "--raw", str(raw), "--out", str(out)]
    if params_file is not None:
        args += ["--params", str(params_file)]
    return fingergait(args)
