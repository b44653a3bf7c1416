"""``fingergait study``: params.yaml's study section written from the study folder, the rest of the
file (comments, key order, every other section) byte for byte as it was; ``--check``."""
import shutil
from pathlib import Path

import pytest
import yaml

from fingergait.cli import main
from pipeline import validate
from pipeline.errors import InputError
from pipeline.stage import StageContext
from small_study import cut_study, demo_study

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Rotate runs of A and B, grasp runs of A only."""
    return cut_study(tmp_path_factory.mktemp("study") / "raw", demo_study(tmp_path_factory, 3), grasp_runs="*run-01")


def _params(tmp_path: Path) -> Path:
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    return tmp_path / "params.yaml"


def test_check_names_the_stale_lists_then_study_writes_them_and_nothing_else(study, tmp_path, capsys):
    params = _params(tmp_path)
    shutil.copytree(study, tmp_path / "raw")
    before = params.read_text()
    assert main(["study", "--params", str(params), "--check"]) == 1
    errors = capsys.readouterr().err.splitlines()
    assert [line.split(": ")[2] for line in errors] == ["study.subjects", "study.grasp_subjects", "study.items"]
    assert all(line.endswith("run `fingergait study`") for line in errors)
    assert params.read_text() == before  # --check changes nothing

    assert main(["study", "--params", str(params)]) == 0
    # The three lines of the lists changed; every comment and every other line is as it was.
    expected = (before.replace("  subjects: [A, B, C, D, E, F]\n", "  subjects: [A, B]\n")
                .replace("  grasp_subjects: [A, B, C, D, E, F]\n", "  grasp_subjects: [A]\n")
                .replace("  items: {A_d65: A, B_d65: B, C_d65: C, D_d65: D, E_d65: E}\n", "  items: {A_d65: A, B_d65: B}\n"))
    assert expected != before
    assert params.read_text() == expected
    assert main(["study", "--params", str(params), "--check"]) == 0
    assert main(["study", "--params", str(params)]) == 0
    assert "already up to date" in capsys.readouterr().out
    assert params.read_text() == expected


def test_a_study_elsewhere_is_written_as_study_raw_too(study, tmp_path):
    params = _params(tmp_path)
    inside = tmp_path / "data" / "lab"
    shutil.copytree(study, inside)
    assert main(["study", str(inside), "--params", str(params)]) == 0
    section = yaml.safe_load(params.read_text())["study"]
    assert section["raw"] == "data/lab"  # relative to the params file, where DVC runs
    assert section["items"] == {"A_d65": "A", "B_d65": "B"}
    assert main(["study", "--params", str(params), "--check"]) == 0  # its own study.raw from now on
    assert main(["study", str(study), "--params", str(params), "--check"]) == 1  # another folder: raw is stale


def test_a_missing_study_folder_is_one_line(tmp_path, capsys):
    params = _params(tmp_path)
    assert main(["study", str(tmp_path / "nowhere"), "--params", str(params)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere" in err[0] and "not a folder" in err[0]


def test_the_collect_refuses_an_unlisted_subject_saying_to_run_study(study, tmp_path):
    """Under DVC a subject missing from the lists has no part: the collect says what to run."""
    context = StageContext.create(study, tmp_path, None)
    validate.run(context, only=["A"])
    with pytest.raises(InputError) as refused:
        validate.collect(context)
    assert "no validate part for B" in str(refused.value) and "`fingergait study`" in str(refused.value)
