"""What every stage is handed: where the raw data is, where outputs go, the parameters.

Stages are plain functions ``run(context, only=None)`` in their own module; this
object is the only thing they share, so a notebook can build one and call a
stage directly.

Split stages (validate, grasp, contact) do their expensive work per subject:
``run(context, only=[...])`` writes one *part* per subject (or subject and
condition) under ``derived/<stage>/parts/``, and ``collect(context)`` builds the
stage's tables and figures from the parts, so under DVC a changed subject
reruns its own part and the cheap collect only.  ``run(context)`` does both.
"""
from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, TypeVar

from .atomic import write_text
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
    def derived(self) -> Path:
        return self.out / "derived"

    @property
    def reports(self) -> Path:
        return self.out / "reports"

    def stage_params(self, section: str, cls):
        """The validated parameters of one stage (defaults where the file is silent)."""
        return from_mapping(cls, self.params.get(section), self.params_source, section)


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


# --------------------------------------------------------------------------- parts of split stages


def _plain(value):
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot store {type(value).__name__} in a part file")


def write_part(path: Path, obj) -> None:
    """One subject's intermediate result of a split stage, as JSON that keeps every value
    exactly (floats round-trip through repr; NaN and Infinity are allowed because these
    files are read back only by the stage's own collect, never by users)."""
    write_text(path, json.dumps(obj, default=_plain, allow_nan=True, separators=(",", ":")) + "\n")


def read_part(path: Path, stage: str, item: str):
    """A part written by ``write_part``; a missing one is an InputError naming the command that writes it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(Defect(str(path), item, f"no {stage} part for {item}: run `fingergait stage {stage} --only {item}` "
                                                 f"(under DVC: run `fingergait study` to list it in params.yaml's study section, then `dvc repro`)")) from None


def defects_to_part(defects: Iterable[Defect]) -> list[list]:
    return [[d.file, d.where, d.problem, d.fatal] for d in defects]


def defects_from_part(rows: list[list]) -> list[Defect]:
    return [Defect(*row) for row in rows]


def check_part_runs(path: Path, stage: str, item: str, stored: list[str], current: list[str]) -> None:
    """A part is stale when the study's runs of its subject are no longer the ones it was made from."""
    if stored != current:
        raise InputError(Defect(str(path), item, f"made from runs {stored or 'none'} but the study now has "
                                                 f"{current or 'none'}: rerun `fingergait stage {stage} --only {item}`"))
