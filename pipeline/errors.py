"""Input defects and the one-line messages users see for them."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Defect:
    """One thing wrong with the raw data, located as precisely as we can.

    ``where`` names the record inside the file (a topic, a time, a metadata key);
    ``fatal`` is false for findings that are reported but do not stop a run
    (an unknown topic, say).
    """

    file: str
    where: str
    problem: str
    fatal: bool = True

    def __str__(self) -> str:
        where = f": {self.where}" if self.where else ""
        return f"{self.file}{where}: {self.problem}"


class InputError(Exception):
    """Bad input that the user must fix; the CLI prints it as one line and exits 2.

    Carries every defect found, not only the first, so one run of ``validate``
    tells the user everything.
    """

    def __init__(self, defects: list[Defect] | Defect | str):
        if isinstance(defects, str):
            defects = [Defect("", "", defects)]
        elif isinstance(defects, Defect):
            defects = [defects]
        self.defects = list(defects)
        super().__init__("\n".join(str(d) for d in self.defects))
