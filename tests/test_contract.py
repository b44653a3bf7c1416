"""Every derived file has one owner: pipeline/contract.py builds every path under derived/ and
holds each table's columns; no other module names a derived file or joins a path onto
``derived``.  Checked on the source (AST), so a new reader elsewhere fails here."""
import ast
from pathlib import Path

import pandas as pd
import pytest

from pipeline import contract
from pipeline.errors import InputError

REPO = Path(__file__).resolve().parents[1]
# The names of the files and folders the contract places under derived/.
DERIVED_NAMES = {"derived", "parts", "patterns", "part.json", "fsr.mcap", "recordings.csv", "qc.json", "precontact.csv",
                 "bonferroni.csv", "grasps.csv", "mixed_model.csv", "significance_grid.csv", "summary.json",
                 "methods.json", "cycles.csv", "typical_patterns.csv", "metrics.json", "details.json",
                 "disturbance.json", "size_sweep.csv", "size_sweep.json"}


def _derived_paths(path: Path, root: Path = REPO) -> list[str]:
    """Where ``path`` joins a derived file name onto a path, or a path onto ``.derived``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div)):
            continue
        names = [n.value for n in (node.left, node.right) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
        onto_derived = isinstance(node.left, ast.Attribute) and node.left.attr == "derived"
        if onto_derived or any(name in DERIVED_NAMES for name in names):
            found.append(f"{path.relative_to(root)}:{node.lineno}")
    return found


def test_no_module_but_the_contract_builds_a_derived_path():
    modules = [p for folder in ("pipeline", "sim", "fingergait", "bench") for p in sorted((REPO / folder).rglob("*.py"))]
    found = [hit for p in modules if p.name != "contract.py" for hit in _derived_paths(p)]
    assert found == []


def test_the_check_finds_a_derived_path(tmp_path):
    """The scan above is not blind: a reader written the old way is found."""
    module = tmp_path / "reader.py"
    module.write_text("def read(context):\n    return (context.derived / 'contact' / 'cycles.csv').read_text()\n")
    assert _derived_paths(module, tmp_path) == ["reader.py:2", "reader.py:2"]


def test_tables_round_trip_and_a_missing_column_names_the_file(tmp_path):
    path = contract.Files(tmp_path).contact("cycles.csv")
    rows = [{"subject": "07", "condition": "d65", "run": 1, "cycle": 1, "start_s": 0.5, "duration_s": 0.9,
             "kept": False, "exclusion_reason": "duration 0.900 s outside [0.7, 0.8] s", "duty_thumb": 0.5}]
    contract.write_table(path, pd.DataFrame(rows), contract.CYCLES)
    assert path.read_text().splitlines()[0] == ",".join(contract.CYCLES.columns)  # duty_thumb is not a column
    back = contract.read_table(path, contract.CYCLES)
    assert back.loc[0, "subject"] == "07" and back["kept"].dtype == bool and not back.loc[0, "kept"]
    assert back.loc[0, "exclusion_reason"] == rows[0]["exclusion_reason"]
    path.write_text("subject,condition\n07,d65\n")
    with pytest.raises(InputError, match="cycles.csv: header: missing columns run"):
        contract.read_table(path, contract.CYCLES)


def test_the_no_network_placeholder_is_written_and_recognised_in_one_place(tmp_path):
    path = contract.Files(tmp_path).network("B_d65")
    contract.write_no_network(path, "B_d65", "fit failed: no oscillation")
    data = contract.read_json(path)
    assert data == {"no_network": "fit failed: no oscillation", "subject": "B", "condition": "d65"}
    assert contract.no_network_reason(data) == "fit failed: no oscillation"
    assert contract.no_network_reason({"tau": 0.1}) is None
