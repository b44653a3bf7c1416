"""The stages in pipeline order: one name across the CLI, dvc.yaml, params.yaml and the module.

Each module exposes ``Params`` (a dataclass of its knobs, the ``params.yaml``
section of the same name) and ``run(context, only=None)``.  The split stages
(``SPLIT``) also expose ``PARTS`` (pipeline.stage.Parts): ``run(context, only=[...])`` writes
per-item parts and ``PARTS.collect`` the stage's tables from them, in the module
``PARTS.collect_module`` (``<module>_collect``, dvc.yaml's ``<name>-collect``).
"""
from __future__ import annotations

import importlib

STAGES = {
    "validate": "pipeline.validate",
    "grasp": "pipeline.grasp",
    "contact": "pipeline.contact",
    "cpg": "sim.cpg",
    "fingertip": "sim.fingertip",
    "disturbance": "sim.disturbance",
    "size_sweep": "sim.size_sweep",
    "robot_hand": "sim.robot_hand",
    "report": "pipeline.report",
}


# What must be done before each stage starts, when ``fingergait run`` has more than one job
# (stages then run side by side and share the workers).  At least the stages whose outputs it
# reads (dvc.yaml's deps on derived/; tests/test_dvc.py checks), and validate before everything,
# since a study it refuses must stop the run.  grasp and size_sweep read nothing of contact's but
# wait for it on purpose: the chain contact -> cpg -> fingertip is the longest, so its items go
# first into the workers' queue, and the two shorter stages fill the gaps its last items leave.
AFTER = {
    "validate": (),
    "grasp": ("validate", "contact"),
    "contact": ("validate",),
    "cpg": ("contact",),
    "fingertip": ("contact", "cpg"),
    # And cpg when a network it fits drives the push (``waits_for``).
    "disturbance": ("validate",),
    "size_sweep": ("validate", "contact"),
    "robot_hand": ("contact", "cpg"),
    "report": ("validate", "grasp", "contact", "cpg", "fingertip", "disturbance", "size_sweep", "robot_hand"),
}


def waits_for(name: str, context) -> tuple[str, ...]:
    """``AFTER[name]``, with cpg for a disturbance whose ``network`` is one the cpg stage fits (the
    thesis' networks need nothing of it, so the push runs beside the contact → cpg chain)."""
    if name == "disturbance" and context.stage_params(name, stage_module(name).Params).network_is_fitted:
        return AFTER[name] + ("cpg",)
    return AFTER[name]


# Stages whose per-subject part and collect are separate DVC stages (``<name>`` and ``<name>-collect``).
SPLIT = ("validate", "grasp", "contact", "cpg")


def stage_module(name: str):
    return importlib.import_module(STAGES[name])


def resolved_params(context) -> dict:
    """Every stage's validated parameters: the params file over the stage's defaults."""
    from pipeline.params import to_mapping

    return {name: to_mapping(context.stage_params(name, stage_module(name).Params)) for name in STAGES}
