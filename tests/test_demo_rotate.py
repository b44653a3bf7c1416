"""The demo's rotate half: deterministic files, a truth obeying the thesis, and the contact stage recovering it."""
import hashlib

import numpy as np
import pytest

from pipeline import demo_rotate
from pipeline.atomic import write_json, write_text
from pipeline.contact_analysis import analyse_recordings
from pipeline.cycles import THESIS_RULES, check_rules
from pipeline.layout import scan_study
from pipeline.pattern import ContactPattern, pattern_error
from pipeline.rawio import read_run
from pipeline.validate import validate_study


def digest(root):
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*.mcap"))}


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("rotate")
    truth = demo_rotate.write(root, seed=7)
    write_json(root / "dataset_description.json", {"Name": "rotate demo"})
    write_text(root / "participants.tsv", "participant_id\n" + "".join(f"sub-{s}\n" for s in truth["subjects"]))
    return root, truth


def truth_pattern(entry):
    return ContactPattern({f: tuple(tuple(s) for s in spans) for f, spans in entry["pattern"].items()})


def test_same_seed_gives_byte_identical_files_and_another_seed_does_not(demo, tmp_path):
    root, truth = demo
    again = tmp_path / "again"
    assert demo_rotate.write(again, seed=7) == truth
    assert digest(again) == digest(root)
    other = tmp_path / "other"
    demo_rotate.write(other, seed=8)
    assert digest(other).keys() == digest(root).keys() and digest(other) != digest(root)


def test_demo_is_in_the_contract_and_as_described(demo):
    root, truth = demo
    study, defects, index = validate_study(root)
    assert [d for d in defects if d.severity == "error"] == []
    assert truth["subjects"] == ["A", "B", "C", "D", "E"]
    assert len(study.runs_of("rotate")) == 5
    recording = read_run(study.runs[0].path, study.runs[0])
    fsr = recording.signals["/fsr"]
    assert fsr.rate_hz == 50.0 and fsr.channels == ("thumb", "index", "middle", "ring")
    assert fsr.n_samples == 3000 and recording.metadata["object_diameter_mm"] == "65"
    with_threshold = [s for s in truth["subjects"] if truth["per_subject"][s]["fsr_threshold"] is not None]
    assert with_threshold == ["C"]


def test_truth_patterns_obey_the_thesis_rules_and_a_quarter_of_cycles_fall_outside(demo):
    _, truth = demo
    kept = []
    for subject in truth["subjects"]:
        entry = truth["per_subject"][subject]
        rules = check_rules(truth_pattern(entry), THESIS_RULES, tolerance=0.05)
        assert all(r["holds"] for r in rules), (subject, rules)
        durations = np.array(entry["cycle_durations_s"])
        assert np.array_equal((durations >= 0.7) & (durations <= 0.8), np.array(entry["kept"]))
        # No true duration within 25 ms of a limit: a 50 Hz analysis cannot be off by one cycle.
        assert np.min(np.abs(durations[:, None] - np.array([0.7, 0.8]))) >= 0.025
        kept.extend(entry["kept"])
    assert 0.18 <= 1 - np.mean(kept) <= 0.35


def test_contact_analysis_recovers_the_demo_truth(demo):
    root, truth = demo
    study = scan_study(root)
    analysis = analyse_recordings(read_run(r.path, r) for r in study.runs_of("rotate"))
    assert analysis.qc == []
    for subject in truth["subjects"]:
        entry = truth["per_subject"][subject]
        group = analysis.groups[(subject, "d65")]
        assert group.n_cycles == entry["n_cycles"]
        assert group.n_kept == entry["n_kept"]
        measured = analysis.cycles[analysis.cycles.subject == subject].duration_s.to_numpy()
        assert np.abs(measured - entry["cycle_durations_s"]).max() <= 0.025
        reference = truth_pattern(entry)
        for finger in demo_rotate.FINGERS:
            one = ContactPattern({finger: reference.intervals[finger]})
            mine = ContactPattern({finger: group.pattern.intervals[finger]})
            assert pattern_error(one, mine) <= 0.06, (subject, finger)
        assert group.summary["rules_hold"] is True
