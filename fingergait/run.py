"""``fingergait run``: every stage in pipeline order on one study."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from pipeline.atomic import remove_stale_temporaries
from pipeline.stage import StageContext

from .stages import STAGES, stage_module


def run_all(context: StageContext, stream=None) -> Path:
    """Run every stage; return the path of the report's index page."""
    stream = stream or sys.stderr
    # A run killed earlier may have left temporary files (never a half-written output).
    for folder in (context.derived, context.reports):
        remove_stale_temporaries(folder)
    try:
        for number, name in enumerate(STAGES, start=1):
            print(f"fingergait: stage {number}/{len(STAGES)} {name} ...", file=stream, flush=True)
            start = time.perf_counter()
            stage_module(name).run(context)
            print(f"fingergait: stage {name} done in {time.perf_counter() - start:.1f} s", file=stream, flush=True)
    finally:
        context.close()  # the workers every stage's map shared
    return context.reports / "index.html"
