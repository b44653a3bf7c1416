"""Small studies cut from the demo, and stage settings small enough for end-to-end tests.

Shared by the end-to-end tests (run, kill, dvc, scale-out) so they exercise the same study
shape and the same tiny settings."""
from __future__ import annotations

import shutil
from pathlib import Path

from pipeline.demo import write_demo_study

# Every simulation and fit stage cut to seconds; the analysis stages keep their defaults.
TINY_PARAMS = {
    "cpg": {"population": 8, "generations": 3, "initial_samples": 32, "check_starts": 2, "figure_cycles": 1},
    "fingertip": {"duration_s": 6.0, "filmstrip_frames": 2, "figure_window_s": [2.0, 6.0]},
    "disturbance": {"start_s": 3.0, "end_s": 4.0, "duration_s": 6.0, "before_window_s": 2.0,
                    "figure_window_s": [1.0, 6.0], "phase_map_onsets": 2},
    "size_sweep": {"rotate_diameters_mm": [50.0], "lift_diameters_mm": [50.0], "duration_s": 23.0,
                   "settle_cycles": 0},
    "robot_hand": {"duration_s": 3.0, "filmstrip_frames": 2},
}


def cut_study(dest: Path, seed: int, rotate_subjects=("A", "B"), grasp_subjects=("A",),
              grasp_runs: str = "*", demo: Path | None = None) -> Path:
    """A study at ``dest`` with the demo's rotate runs of ``rotate_subjects`` and the grasp runs
    (file-name glob ``grasp_runs``, e.g. ``*run-01*``) of ``grasp_subjects``."""
    demo = demo or dest.with_name(dest.name + "-demo")
    write_demo_study(demo, seed=seed)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(demo / "dataset_description.json", dest)
    subjects = sorted(set(rotate_subjects) | set(grasp_subjects))
    (dest / "participants.tsv").write_text("participant_id\n" + "".join(f"sub-{s}\n" for s in subjects))
    for subject in subjects:
        folder = dest / f"sub-{subject}"
        folder.mkdir()
        files = []
        if subject in rotate_subjects:
            files += (demo / f"sub-{subject}").glob("*_task-rotate_*.mcap")
        if subject in grasp_subjects:
            files += (demo / f"sub-{subject}").glob(f"*_task-grasp_{grasp_runs}.mcap")
        for run in sorted(files):
            shutil.copy(run, folder)
    return dest
