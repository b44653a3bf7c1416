"""params.yaml is the knob file DVC tracks; the stage dataclasses hold the documented defaults.
These tests keep the two equal and check that a bad params file is refused in one line."""
import subprocess
import sys
from pathlib import Path

import yaml

from fingergait.stages import STAGES, stage_module
from pipeline.params import to_mapping

REPO = Path(__file__).resolve().parents[1]


def test_params_yaml_equals_stage_defaults():
    on_disk = yaml.safe_load((REPO / "params.yaml").read_text())
    for name in STAGES:
        defaults = to_mapping(stage_module(name).Params())
        assert on_disk[name] == defaults, f"params.yaml section {name!r} differs from {STAGES[name]}.Params defaults"


def test_params_yaml_has_only_known_sections():
    on_disk = yaml.safe_load((REPO / "params.yaml").read_text())
    assert set(on_disk) == set(STAGES) | {"study"}


def _fingergait(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "fingergait.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_unknown_key_and_wrong_type_are_one_line_errors(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("grasp:\n  precontact_window_s: long\n  precontact_windw_s: 0.4\n")
    result = _fingergait("stage", "grasp", "--raw", str(tmp_path), "--out", str(tmp_path), "--params", str(params))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert any("grasp.precontact_window_s" in line and "'long'" in line for line in lines)
    assert any("grasp.precontact_windw_s" in line and "unknown parameter" in line for line in lines)
    assert "Traceback" not in result.stderr


def test_misspelt_section_is_refused(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("gasp:\n  precontact_window_s: 0.3\n")
    result = _fingergait("stage", "validate", "--raw", str(tmp_path), "--out", str(tmp_path), "--params", str(params))
    assert result.returncode == 2
    assert "gasp" in result.stderr and "unknown section" in result.stderr
    assert "Traceback" not in result.stderr


def test_collect_is_refused_for_unsplit_stages_and_with_only(tmp_path):
    result = _fingergait("stage", "fingertip", "--out", str(tmp_path), "--collect")
    assert result.returncode == 2 and "stage fingertip has no parts to collect" in result.stderr
    result = _fingergait("stage", "grasp", "--raw", str(tmp_path), "--out", str(tmp_path), "--collect", "--only", "A")
    assert result.returncode == 2 and "does not take --only" in result.stderr
    assert "Traceback" not in result.stderr
