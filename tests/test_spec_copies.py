"""docs/raw-data.md and docs/results.md are the repository's copies of the contracts in
../shared/spec/: a clone alone carries them, and a copy that drifts (an edit here, a section
pasted twice) would tell users a format we do not promise."""
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
SPEC = Path(__file__).resolve().parents[2] / "shared" / "spec"


@pytest.mark.parametrize("name", ["raw-data.md", "results.md"])
def test_docs_copy_equals_the_shared_contract(name):
    if not (SPEC / name).is_file():
        pytest.skip(f"{SPEC / name} is not beside this clone (the copy in docs/ is all a clone has)")
    assert (DOCS / name).read_text() == (SPEC / name).read_text()
