"""pipeline.stage.Parts, the one --only/--collect machinery: which items a run does, when the
collect runs, and a part checked against the runs it was made from."""
from pathlib import Path

import pytest

from pipeline.contract import Files
from pipeline.errors import InputError
from pipeline.layout import RunFile
from pipeline.stage import Parts, StageContext


def _runs(root: Path, subject: str, count: int) -> list[RunFile]:
    return [RunFile(root / f"sub-{subject}_task-rotate_acq-d65_run-{n:02d}.mcap", subject, "rotate", "d65", n)
            for n in range(1, count + 1)]


def _parts(study: dict, written: list, collect_module=None) -> Parts:
    def write(context, items, whole):
        written.append((sorted(items), whole))
        for item, runs in items.items():
            parts.save(context, item, runs, {"value": len(runs)})

    parts = Parts("demo", "rotate runs", "study.subjects", lambda context: study, write, collect_module,
                  part=Files.validate_part)
    return parts


def test_only_selects_items_and_refuses_one_the_study_lacks(tmp_path):
    study = {"A": _runs(tmp_path, "A", 2), "B": _runs(tmp_path, "B", 1)}
    written = []
    parts = _parts(study, written)
    context = StageContext(raw=tmp_path, out=tmp_path)
    parts.run(context, only=["B"])
    assert written == [(["B"], False)]
    with pytest.raises(InputError, match=r"no rotate runs for Z \(have: A, B; study.subjects in params.yaml is stale"):
        parts.run(context, only=["Z", "A"])
    assert written == [(["B"], False)]  # refused before anything was analysed
    # The whole stage without a collect module: every item, nothing else.
    parts.run(context)
    assert written[-1] == (["A", "B"], True)
    assert [(item, part["value"]) for item, _, part in parts.read(context)] == [("A", 2), ("B", 1)]


def test_read_refuses_a_missing_part_or_one_made_from_other_runs(tmp_path):
    study = {"A": _runs(tmp_path, "A", 2)}
    context = StageContext(raw=tmp_path, out=tmp_path)
    parts = _parts(study, [])
    with pytest.raises(InputError, match="no demo part for A: run `fingergait stage demo --only A`"):
        list(parts.read(context))
    parts.run(context, only=["A"])
    study["A"] = study["A"][:1]  # a run of A removed from the study since its part was made
    with pytest.raises(InputError, match="but the study now has .*rerun `fingergait stage demo --only A`"):
        list(parts.read(context))


def test_the_whole_stage_runs_the_collect_module_after_every_part(tmp_path):
    # pipeline.validate's collect: it refuses a folder that is no study (naming its missing files),
    # which proves it ran, after the parts.
    written = []
    parts = _parts({}, written, collect_module="pipeline.validate")
    with pytest.raises(InputError, match="dataset_description.json: missing"):
        parts.run(StageContext(raw=tmp_path, out=tmp_path))
    assert written == [([], True)]
