"""The stages in pipeline order: one name across the CLI, dvc.yaml, params.yaml and the module.

Each module exposes ``Params`` (a dataclass of its knobs, the ``params.yaml``
section of the same name) and ``run(context, only=None)``.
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
    "report": "pipeline.report",
}


def stage_module(name: str):
    return importlib.import_module(STAGES[name])


def available_stages() -> list[str]:
    """Stages whose module exists (later issues add the rest)."""
    names = []
    for name, module in STAGES.items():
        if importlib.util.find_spec(module) is not None:
            names.append(name)
    return names
