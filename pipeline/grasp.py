"""Stage ``grasp``, per subject: every grasp-and-lift run of one subject analysed
(``pipeline.grasp_trials``) into its part, ``derived/grasp/parts/<subject>.json``: the pre-contact
and force rows, the runs' QC notes and the sums of the traces time-locked to contact onset.

``pipeline.grasp_collect`` makes the stage's tables, statistics and figures from the parts.
"""
from __future__ import annotations

import functools

import numpy as np

from .errors import NOTE, Defect, InputError
from .grasp_trials import TimeLocked, analyse_run, timelock_grid
from .layout import RunFile, scan_study
from .contract import Files, defects_to_part
from .rawio import Recording, read_run
from .settings import GraspParams as Params, ValidateParams
from .stage import Parts


def _check_recording(recording: Recording, strict: bool) -> list[Defect]:
    # Warnings (gaps, non-finite stretches) are handled by excluding the trials they touch, unless strict.
    problems = [d for d in recording.defects if d.refuses(strict)]
    for topic in ("/force", "/emg"):
        if topic not in recording.signals and not any(d.where.startswith(topic) for d in problems):
            problems.append(Defect(str(recording.path), topic, f"missing required topic {topic} for task 'grasp'"))
    return problems


def _analysed(recording: Recording, params: Params, grid: np.ndarray, strict: bool):
    """(subject, condition, mass), the run's problems, and its RunResult (None if it has problems)."""
    found = _check_recording(recording, strict)
    if found:
        return None, found, None
    key = (recording.subject, recording.condition, recording.number("object_mass_g"))
    try:
        return key, [], analyse_run(recording, params, grid)
    except InputError as error:  # e.g. a cut-off above this run's Nyquist: report every such run
        return key, error.defects, None


def _analyse_file(run_file: RunFile, params: Params, grid: np.ndarray, strict: bool):
    return _analysed(read_run(run_file.path, run_file), params, grid, strict)


def study_problems(study, strict: bool) -> list[Defect]:
    """The study's own defects that refuse the stage (only under ``strict``)."""
    return [d for d in study.defects if strict and d.severity != NOTE]


def _subjects(context) -> dict[str, list[RunFile]]:
    runs: dict[str, list[RunFile]] = {}
    for run in scan_study(context.raw).runs_of("grasp"):
        runs.setdefault(run.subject, []).append(run)
    return runs


def write_parts(context, subjects: dict[str, list[RunFile]], whole: bool) -> None:
    """Analyse the grasp runs of ``subjects`` and write one part per subject: its runs' rows and
    QC, and its time-locked sums.

    Every bad run of every subject is reported (with the study's own problems, for the ``whole``
    study) and no part is written then.  Runs fan out through ``context.map``; each worker reads
    its own run, so memory stays bounded by one run per worker."""
    params = context.stage_params("grasp", Params)
    strict = context.stage_params("validate", ValidateParams).strict
    runs = [run for group in subjects.values() for run in group]
    grid = timelock_grid(params)
    analysed = context.map(functools.partial(_analyse_file, params=params, grid=grid, strict=strict), runs,
                           desc="grasp runs")
    problems = study_problems(scan_study(context.raw), strict) if whole else []
    problems += [d for _, found, _ in analysed for d in found]
    if problems:
        raise InputError(problems)
    results = iter(zip(runs, analysed))
    for subject, group in subjects.items():
        entries, locked = [], {}
        for run_file, (key, _, result) in (next(results) for _ in group):
            entries.append({"file": run_file.path.name, "precontact": result.precontact, "grasps": result.grasps,
                            "qc": defects_to_part(result.qc)})
            # The time-locked sums are per subject, condition and mass: summed here, in run order,
            # they are the very sums the collect would make from the traces.
            for grip_trace, emg_trace, unit in result.traces:
                locked.setdefault(key, TimeLocked(*(np.zeros(grid.size) for _ in range(4)), unit)).add(grip_trace, emg_trace)
        PARTS.save(context, subject, group, {"subject": subject, "runs": entries, "locked": [
            [*key, sums.emg_unit, sums.grip_sum, sums.grip_count, sums.emg_sum, sums.emg_count]
            for key, sums in locked.items()]})


PARTS = Parts("grasp", "grasp runs", "study.grasp_subjects", _subjects, write_parts, "pipeline.grasp_collect",
              part=Files.grasp_part)
run = PARTS.run
