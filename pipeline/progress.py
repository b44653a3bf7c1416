"""Progress on long stages: a bar on a terminal, plain lines in logs and CI."""
from __future__ import annotations

import sys
from typing import Iterable, Iterator, TypeVar

T = TypeVar("T")


def progress(items: Iterable[T], desc: str, total: int | None = None, stream=None) -> Iterator[T]:
    """Yield ``items``; report progress on ``stream`` (default stderr).

    A terminal gets a tqdm bar; anything else (a log file, CI, DVC's captured
    output) gets plain lines.
    """
    stream = stream or sys.stderr
    items = list(items) if total is None else items
    total = len(items) if total is None else total
    if stream.isatty():
        from tqdm import tqdm

        yield from tqdm(items, desc=desc, total=total, file=stream, leave=False)
        return
    # About ten lines per loop, whatever its length, so logs stay short.
    step = max(1, total // 10)
    for done, item in enumerate(items, start=1):
        yield item
        if done % step == 0 or done == total:
            print(f"fingergait: {desc}: {done}/{total}", file=stream, flush=True)
