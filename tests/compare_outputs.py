"""Compare two runs' derived tables and JSON: a refactor must leave them the same bytes.

    python tests/compare_outputs.py REFERENCE NEW

REFERENCE and NEW are output folders (each holding ``derived/``).  Every CSV and JSON file of
REFERENCE must exist in NEW with the same bytes, or differ only by added columns (CSV) or
added keys (JSON), whose values are not compared; ``WALL_CLOCK_KEYS`` are left out (measurements
of the machine that results.md asks for, never the same twice).  Files only in NEW are listed.  Exit
status 1 on any other difference, each named on one line.
"""
from __future__ import annotations

import csv
import io
import json
import math
import sys
from pathlib import Path

WALL_CLOCK_KEYS = {"realtime_factor"}


def _csv_difference(old: str, new: str) -> str | None:
    old_rows = list(csv.reader(io.StringIO(old)))
    new_rows = list(csv.reader(io.StringIO(new)))
    if not old_rows or not new_rows:
        return "one of the two is empty"
    missing = [c for c in old_rows[0] if c not in new_rows[0]]
    if missing:
        return f"columns {missing} are gone"
    if len(old_rows) != len(new_rows):
        return f"{len(old_rows) - 1} rows before, {len(new_rows) - 1} now"
    where = [new_rows[0].index(c) for c in old_rows[0]]
    for number, (a, b) in enumerate(zip(old_rows[1:], new_rows[1:]), start=2):
        if a != [b[i] for i in where]:
            return f"line {number} differs"
    return None


def _json_difference(old, new, where: str = "") -> str | None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in set(old) - WALL_CLOCK_KEYS:
            if key not in new:
                return f"key {where}{key} is gone"
            found = _json_difference(old[key], new[key], f"{where}{key}.")
            if found:
                return found
        return None
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for index, (a, b) in enumerate(zip(old, new)):
            found = _json_difference(a, b, f"{where}{index}.")
            if found:
                return found
        return None
    same = old == new or (isinstance(old, float) and isinstance(new, float) and math.isnan(old) and math.isnan(new))
    return None if same else f"{where.rstrip('.') or 'value'} differs"


def compare(reference: Path, new: Path) -> list[str]:
    """One line per difference that is not an addition."""
    problems = []
    old_files = {p.relative_to(reference) for p in (reference / "derived").rglob("*") if p.suffix in (".csv", ".json")}
    new_files = {p.relative_to(new) for p in (new / "derived").rglob("*") if p.suffix in (".csv", ".json")}
    for name in sorted(old_files):
        if name not in new_files:
            problems.append(f"{name}: missing")
            continue
        old_bytes, new_bytes = (reference / name).read_bytes(), (new / name).read_bytes()
        if old_bytes == new_bytes:
            continue
        if name.suffix == ".csv":
            found = _csv_difference(old_bytes.decode(), new_bytes.decode())
        else:
            found = _json_difference(json.loads(old_bytes), json.loads(new_bytes))
        if found:
            problems.append(f"{name}: {found}")
    for name in sorted(new_files - old_files):
        print(f"new file: {name}")
    return problems


if __name__ == "__main__":
    found = compare(Path(sys.argv[1]), Path(sys.argv[2]))
    print("\n".join(found) or "same (additions aside)")
    sys.exit(1 if found else 0)
