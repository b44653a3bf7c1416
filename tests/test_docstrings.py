"""Module docstrings say what the code does and why in at most 30 lines; measured results and
their history live in docs/ and research/ (the working rules of the project)."""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_no_module_docstring_is_over_30_lines():
    long = {}
    for path in sorted(p for folder in ("pipeline", "sim", "fingergait", "bench", "research", "tests")
                       for p in (REPO / folder).rglob("*.py")):
        text = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")), clean=False)
        if text and text.count("\n") + 1 > 30:
            long[path.relative_to(REPO).as_posix()] = text.count("\n") + 1
    assert long == {}
