"""What every stage is handed (``StageContext``: the raw data, where outputs go, the parameters)
and how a stage done item by item runs (``Parts``).

Stages are plain functions ``run(context, only=None)`` in their own module; the context is the
only thing they share, so a notebook can build one and call a stage directly.

Split stages (validate, grasp, contact, cpg) do their expensive work per item (a subject, or a
subject and condition): ``PARTS.run(context, only=[...])`` writes those items' parts and
``PARTS.collect(context)`` builds the stage's tables and figures from every part, so under DVC a
changed subject reruns its own part and the cheap collect only.  ``PARTS.run(context)`` does both.
The collect lives in a module of its own, imported only when it runs: the code that draws a
stage's figures is then no dependency of its per-item entries in dvc.yaml.
"""
from __future__ import annotations

import importlib
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, TypeVar

from .contract import Files, check_part_runs, read_part, write_part
from .errors import Defect, InputError
from .params import from_mapping, read_params_file

T = TypeVar("T")
R = TypeVar("R")

REPO_ROOT = Path(__file__).resolve().parents[1]
DEMO_RAW = REPO_ROOT / "raw"


@dataclass
class StageContext:
    raw: Path = DEMO_RAW
    out: Path = REPO_ROOT
    params: dict = field(default_factory=dict)
    params_source: str = "params.yaml"
    jobs: int = 1
    # Address of a Dask distributed scheduler; when set, map() runs there instead of locally.
    scheduler: str | None = None
    # Every stage's parameters after defaults, for the report's provenance (set by the CLI).
    resolved_params: dict | None = None
    # The local worker processes: started by the first map and kept for the next ones, so a
    # worker's imports and warm caches serve every stage of a run; close() ends them.
    _pool: object = field(default=None, repr=False, compare=False)
    # ``fingergait run --jobs N`` runs independent stages in threads that share the pool.
    _pool_lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)
    # Set by close(wait=False): a stage thread still running must not start a new pool.
    _stopped: bool = field(default=False, repr=False, compare=False)

    @classmethod
    def create(cls, raw=None, out=None, params_file=None, jobs: int = 1, scheduler: str | None = None) -> "StageContext":
        return cls(
            raw=Path(raw) if raw is not None else DEMO_RAW,
            out=Path(out) if out is not None else REPO_ROOT,
            params=read_params_file(params_file),
            params_source=str(params_file) if params_file else "defaults",
            jobs=jobs,
            scheduler=scheduler,
        )

    def map(self, function: Callable[[T], R], items: Iterable[T], desc: str | None = None) -> list[R]:
        """``[function(item) for item in items]``, in parallel where the context allows.

        The one place stages fan out: local processes for ``jobs`` > 1, a Dask
        cluster when ``scheduler`` is set.  Results come back in the items' order,
        so outputs are the same bytes whatever the number of workers.
        ``function`` must be a module-level function (it is pickled).  With
        ``desc``, progress is reported as results arrive.
        """
        from .progress import progress

        items = list(items)

        def collect(results):
            return list(progress(results, desc, total=len(items)) if desc else results)

        if self.scheduler:
            from distributed import Client

            with Client(self.scheduler, set_as_default=False) as client:
                return collect(future.result() for future in client.map(function, items, pure=False))
        if self.jobs <= 1 or len(items) <= 1:
            return collect(function(item) for item in items)
        return collect(self.start_workers().map(function, items))

    def start_workers(self):
        """The local worker pool, its processes started (forked) now if they are not yet.

        ``fingergait run`` calls this before its stage threads exist: a fork while another
        thread holds a lock (numba's compiler lock, say) gives workers that lock held forever.
        """
        with self._pool_lock:
            if self._stopped:
                raise RuntimeError("the run was stopped: no new work is started")
            if self._pool is None:
                from concurrent.futures import ProcessPoolExecutor

                # The workers are forked and inherit this process's modules. Every stage's workers
                # draw figures, so matplotlib is imported once here, not once in each worker.
                import matplotlib.figure  # noqa: F401

                self._pool = ProcessPoolExecutor(max_workers=self.jobs)
                # With fork, the first task starts every worker at once (they are never added later).
                self._pool.submit(int).result()
            return self._pool

    def close(self, wait: bool = True) -> None:
        """End the worker processes (the next map starts new ones); ``wait=False`` (a failed
        or interrupted run) drops the queued items and refuses any further map."""
        with self._pool_lock:
            self._stopped = self._stopped or not wait
            if self._pool is not None:
                self._pool.shutdown(wait=wait, cancel_futures=not wait)
                self._pool = None

    @property
    def files(self) -> Files:
        """The path of every derived file (pipeline.contract)."""
        return Files.of(self.out)

    @property
    def derived(self) -> Path:
        return self.files.root

    @property
    def reports(self) -> Path:
        return self.out / "reports"

    def stage_params(self, section: str, cls):
        """The validated parameters of one stage (defaults where the file is silent)."""
        return from_mapping(cls, self.params.get(section), self.params_source, section)


@dataclass(frozen=True)
class Parts:
    """A stage done item by item: what its items are, how a set of them is analysed and where an
    item's part is; ``collect_module`` names the module whose ``collect(context)`` builds the
    stage's outputs from every part (imported by name, only when the collect runs; None for a
    stage whose per-item outputs are all it writes, e.g. the fingertip simulations)."""

    stage: str
    # What an item is made from, and the params.yaml list that names the items (for messages).
    inputs: str
    listed_in: str
    # Every item of the study -> what it is made from (the runs of the study: layout.RunFile), in
    # study order.
    items: Callable[["StageContext"], dict[str, list]]
    # Analyse these items and write their parts; ``whole``: every item of the study, as one run.
    write: Callable[["StageContext", dict[str, list], bool], None]
    collect_module: str | None = None
    # Where an item's part is (None: the stage's per-item outputs are the parts, none is read back).
    part: Callable[[Files, str], Path] | None = None
    # Where the items come from, for messages: the study folder unless said otherwise.
    source: Callable[["StageContext"], Path] = lambda context: context.raw

    def select(self, context: "StageContext", only=None) -> dict[str, list]:
        """The items of ``only`` (None: all), refusing one the study does not have."""
        items = self.items(context)
        if only is None:
            return items
        unknown = sorted(set(only) - set(items))
        if unknown:
            have = ", ".join(items) or "none"
            raise InputError([Defect(str(self.source(context)), item,
                                     f"no {self.inputs} for {item} (have: {have}; {self.listed_in} in params.yaml "
                                     "is stale: run `fingergait study`)") for item in unknown])
        return {item: inputs for item, inputs in items.items() if item in set(only)}

    def run(self, context: "StageContext", only=None) -> None:
        """The parts of the items in ``only``; with None, every item's and then the collect."""
        self.write(context, self.select(context, only), only is None)
        if only is None and self.collect_module is not None:
            self.collect(context)

    def collect(self, context: "StageContext") -> None:
        importlib.import_module(self.collect_module).collect(context)

    def save(self, context: "StageContext", item: str, runs: list, part: dict) -> None:
        """An item's part, with the names of the run files it was made from (``read`` checks them)."""
        write_part(self.part(context.files, item), {"files": [r.path.name for r in runs], **part})

    def read(self, context: "StageContext") -> Iterator[tuple[str, list, dict]]:
        """(item, its inputs, its part) of every item in study order; a missing part, or one made
        from other files than the study now has, is an InputError naming the command to rerun."""
        for item, inputs in self.items(context).items():
            path = self.part(context.files, item)
            part = read_part(path, self.stage, item)
            check_part_runs(path, self.stage, item, part["files"], [r.path.name for r in inputs])
            yield item, inputs, part


def figure_png(figure, dpi: int = 100) -> bytes:
    """A matplotlib Figure as PNG bytes; no "Software" stamp, so reruns are byte-identical
    whatever matplotlib version drew them."""
    import io

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})
    return buffer.getvalue()


def _call(function: Callable[[], R]) -> R:
    return function()


def draw_figures(figures: dict[str, Callable[[], bytes]], map_function=map) -> dict[str, bytes]:
    """Each figure's PNG bytes by name.

    A figure is a no-argument callable that pickles (a ``functools.partial`` of a
    module-level function), so ``map_function`` may be a context's ``map``: a stage's
    figures are then drawn side by side in the workers instead of one after another
    in the main process, where they were the larger part of a collect's time.
    """
    return dict(zip(figures, map_function(_call, list(figures.values()))))
