"""What every stage is handed: where the raw data is, where outputs go, the parameters.

Stages are plain functions ``run(context, only=None)`` in their own module; this
object is the only thing they share, so a notebook can build one and call a
stage directly.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .params import from_mapping, read_params_file

REPO_ROOT = Path(__file__).resolve().parents[1]
DEMO_RAW = REPO_ROOT / "raw"


@dataclass
class StageContext:
    raw: Path = DEMO_RAW
    out: Path = REPO_ROOT
    params: dict = field(default_factory=dict)
    params_source: str = "params.yaml"
    jobs: int = 1

    @classmethod
    def create(cls, raw=None, out=None, params_file=None, jobs: int = 1) -> "StageContext":
        return cls(
            raw=Path(raw) if raw is not None else DEMO_RAW,
            out=Path(out) if out is not None else REPO_ROOT,
            params=read_params_file(params_file),
            params_source=str(params_file) if params_file else "defaults",
            jobs=jobs,
        )

    @property
    def derived(self) -> Path:
        return self.out / "derived"

    @property
    def reports(self) -> Path:
        return self.out / "reports"

    def stage_params(self, section: str, cls):
        """The validated parameters of one stage (defaults where the file is silent)."""
        return from_mapping(cls, self.params.get(section), self.params_source, section)
