"""Benchmark: ``fingergait import`` table parsing, pandas fast path vs the checked cell-by-cell path.

Run: ``.venv/bin/python bench/bench_import_table.py [ROWS]``.  Prints both times and their ratio,
measured in the same run on the same generated CSV (time + 8 channels at 2 kHz).
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.importers import read_table


def main(rows: int = 200_000) -> None:
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "emg.csv"
        values = np.column_stack([np.arange(rows) / 2000, rng.normal(size=(rows, 8))])
        np.savetxt(path, values, delimiter=",", header="t," + ",".join(f"c{i}" for i in range(8)), comments="",
                   fmt="%.17g")
        read_table(path)  # warm the imports (pandas) so they are not timed
        timings = {}
        for name, fast in (("fast", True), ("checked", False)):
            start = time.perf_counter()
            table = read_table(path, fast=fast)
            timings[name] = time.perf_counter() - start
            assert np.array_equal(table.values, values)
    print(f"{rows} rows x 9 columns: fast {timings['fast']:.2f} s, checked {timings['checked']:.2f} s, "
          f"ratio checked/fast {timings['checked'] / timings['fast']:.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
