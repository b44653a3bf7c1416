"""Input defects and the one-line messages users see for them."""
from __future__ import annotations

from dataclasses import dataclass

# A defect line quotes text from the data (topics, labels, metadata values); a
# hostile or corrupt file must not be able to break the line or flood the terminal.
_MAX_FIELD_CHARS = 300


def printable(text: str, limit: int = _MAX_FIELD_CHARS) -> str:
    """``text`` with control and other non-printable characters escaped, cut to ``limit`` characters."""
    text = str(text)
    if not text.isprintable():
        text = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
    return text if len(text) <= limit else text[:limit] + f"… ({len(text)} characters)"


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
        where = f": {printable(self.where)}" if self.where else ""
        return f"{printable(self.file, 1000)}{where}: {printable(self.problem)}"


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
