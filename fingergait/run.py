"""``fingergait run``: every stage in pipeline order on one study."""
from __future__ import annotations

from pathlib import Path

from pipeline.stage import StageContext

from .stages import available_stages, stage_module


def run_all(context: StageContext) -> Path:
    """Run every stage; return the path of the report's index page."""
    for name in available_stages():
        stage_module(name).run(context)
    return context.reports / "index.html"
