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


# How bad a finding is (docs/raw-data.md): an ``error`` breaks the contract; a ``warning`` is a
# data-quality problem the pipeline handles (a gap, a stretch of non-finite samples: the trials
# or cycles it touches are excluded, or the run refused under ``strict``); a ``note`` is
# information (an unknown topic, ignored).
ERROR, WARNING, NOTE = "error", "warning", "note"
SEVERITIES = (ERROR, WARNING, NOTE)


@dataclass(frozen=True)
class Defect:
    """One finding about the input, located as precisely as we can.

    ``where`` names the record inside the file (a topic and time, a metadata key);
    ``severity`` is one of ``SEVERITIES``.
    """

    file: str
    where: str
    problem: str
    severity: str = ERROR

    def __post_init__(self):
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity {self.severity!r}: expected one of {', '.join(SEVERITIES)}")

    def __str__(self) -> str:
        where = f": {printable(self.where)}" if self.where else ""
        return f"{printable(self.file, 1000)}{where}: {printable(self.problem)}"

    def refuses(self, strict: bool) -> bool:
        """Whether this finding stops a run: an error always, a warning under ``strict``."""
        return self.severity == ERROR or (strict and self.severity == WARNING)


def count_severities(defects) -> dict[str, int]:
    """How many findings of each severity, in ``SEVERITIES`` order (the summaries' counts)."""
    return {level: sum(d.severity == level for d in defects) for level in SEVERITIES}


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
