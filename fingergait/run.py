"""``fingergait run``: every stage on one study, each after the stages whose outputs it reads."""
from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import Future
from pathlib import Path

from pipeline import output_lock
from pipeline.atomic import previous_outputs_kept, remove_stale_temporaries
from pipeline.stage import StageContext

from .stages import STAGES, stage_module, waits_for


def run_all(context: StageContext, stream=None) -> Path:
    """Run every stage; return the path of the report's index page.

    With one job the stages run one after another in pipeline order.  With more, each
    stage runs in its own thread as soon as the stages it reads (``stages.waits_for``) are
    done, and all of them share the context's workers: the last fits of one stage then
    share the cores with the next stages' first items instead of leaving a core idle.
    Outputs are the same bytes either way; the first failing stage's error is raised
    once the running stages are done, and stages that read its outputs never start.
    Another process writing the same output folder makes this an ``OutputError`` at once;
    a run that fails leaves the previous complete run's outputs (``previous_outputs_kept``).
    """
    stream = stream or sys.stderr
    with output_lock.hold(context.out, stream):
        # A run killed earlier may have left temporary files (never a half-written output).
        for folder in (context.derived, context.reports):
            remove_stale_temporaries(folder)
        with previous_outputs_kept(context.out, (context.derived.name, context.reports.name), stream):
            _run_all_stages(context, stream)
    return context.reports / "index.html"


def _run_all_stages(context: StageContext, stream) -> None:
    try:
        if context.jobs > 1 or context.scheduler:
            _run_concurrently(context, stream)
        else:
            for name in STAGES:
                _run_stage(context, name, stream)
    except BaseException:
        # Interrupted (a failed stage's error comes once the others are done): queued items are dropped.
        context.close(wait=False)
        raise
    context.close()  # the workers every stage's map shared


def _run_stage(context: StageContext, name: str, stream) -> None:
    number = list(STAGES).index(name) + 1
    print(f"fingergait: stage {number}/{len(STAGES)} {name} ...", file=stream, flush=True)
    start = time.perf_counter()
    stage_module(name).run(context)
    print(f"fingergait: stage {name} done in {time.perf_counter() - start:.1f} s", file=stream, flush=True)


class _Skipped(Exception):
    """A stage not started because a stage it waits for failed."""


def _run_concurrently(context: StageContext, stream) -> None:
    if not context.scheduler:
        context.start_workers()  # forked now, while this is the only thread
    finished = {name: Future() for name in STAGES}

    def work(name: str) -> None:
        try:
            for before in waits_for(name, context):
                if finished[before].exception() is not None:
                    raise _Skipped(before)
            _run_stage(context, name, stream)
        except BaseException as error:  # handed to the main thread, which raises it
            finished[name].set_exception(error)
        else:
            finished[name].set_result(None)

    # Daemon threads: an interrupted run does not wait for them (every output is written atomically).
    for name in STAGES:
        threading.Thread(target=work, args=(name,), name=f"stage {name}", daemon=True).start()
    failed = [(name, finished[name].exception()) for name in STAGES]
    failed = [(name, error) for name, error in failed if error is not None and not isinstance(error, _Skipped)]
    # The first failure in pipeline order is raised; any other is named here, so none goes unsaid.
    for name, error in failed[1:]:
        print(f"fingergait: stage {name} failed too: {type(error).__name__}: {error}", file=stream, flush=True)
    if failed:
        raise failed[0][1]
