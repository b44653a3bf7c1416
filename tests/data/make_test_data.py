"""Copy the public reference recordings the tests read from ../shared/data into tests/data, trimmed.

Run from the repository root when ../shared/data is beside it: ``python tests/data/make_test_data.py``.
Each folder keeps its SOURCE.md (origin, citation, licence) and licence file verbatim; TRIMMED.md
says what was cut and gives the sha256 of the original and of the copy.  way-eeg-gal is not
copied (its licence is unverified): its tests read ../shared/data and skip without it.
"""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
HERE = Path(__file__).resolve().parent

# folder -> {file: rows of data kept (None: the whole file)}; the header lines of a file are always kept.
KEEP = {
    "biosppy-emg-example": {"emg_1.txt": None, "LICENSE.BioSPPy.txt": None},
    "physionet-gaitndd": {f"{record}.{suffix}": None for record in ("control1", "park1")
                          for suffix in ("hea", "let", "rit", "ts")} | {"SHA256SUMS.physionet.txt": None},
    # GaCo01_01 whole: the typical-pattern test needs its 120 s of strides; the other two only
    # their format, so their first 20 s.
    "physionet-gaitpdb": {"GaCo01_01.txt": None, "GaCo02_01.txt": 2000, "GaPt03_01.csv": 2000},
    "r-airquality": {"airquality.csv": None},
    # 5Nsen: the NaN-stretch test cuts at 6000-6200 and keeps 2 s on either side of the comparison.
    "uci-emg-lower-limb": {"5Nmar.txt": None, "5Nsen.txt": 8000},
}
HEADER_LINES = {"GaPt03_01.csv": 1, "5Nsen.txt": 7}


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def main() -> None:
    for folder, files in KEEP.items():
        source, target = SHARED / folder, HERE / folder
        target.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source / "SOURCE.md", target / "SOURCE.md")
        notes = [f"# What tests/data/{folder} holds of ../shared/data/{folder}", "",
                 "Copied by tests/data/make_test_data.py; SOURCE.md is the original's, verbatim.", "",
                 "| file | kept | sha256 of the original | sha256 of this copy |", "|---|---|---|---|"]
        for name, rows in files.items():
            data = (source / name).read_bytes()
            kept = data
            if rows is not None:
                lines = data.splitlines(keepends=True)
                kept = b"".join(lines[:HEADER_LINES.get(name, 0) + rows])
            (target / name).write_bytes(kept)
            what = "whole" if rows is None else f"first {rows} data rows of {len(data.splitlines()) - HEADER_LINES.get(name, 0)}"
            notes.append(f"| {name} | {what} | {_sha256(data)} | {_sha256(kept)} |")
        (target / "TRIMMED.md").write_text("\n".join(notes) + "\n")


if __name__ == "__main__":
    main()
