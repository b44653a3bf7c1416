"""Degenerate studies (issue 9 item 6): each gives a clear QC note, and the rest of the study is analysed.

One mixed study is built once (real MCAP runs: ``pipeline.demo_grasp`` /
``pipeline.demo_rotate`` writers, rewritten where a case needs it) and run
through the real stages with the installed command, as dvc.yaml calls them:

- grasp subject B: two runs, both 300 g: one mass only, no ANOVA possible;
- grasp subject C, run 1: grip force flat (no grasp detected); runs 2-3 normal;
- grasp subject D, run 2: AdP clipped at a rail (``np.clip``) so every pre-contact
  window has samples stuck at the channel's extreme: saturation;
- rotate subject D: every cycle 1.2 s against the accepted 0.7-0.8 s;
- rotate subject E: the ring FSR channel constant;
- subjects A (grasp and rotate) and rotate B are clean: their results must still be there.

A second pair of studies holds a single run each (one grasp run; one rotate run).
"""
from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from conftest import FSR_CHANNELS, T0_NS, _write_study_files, run_cli
from fingergait.stages import resolved_params, stage_module
from pipeline import demo_grasp, demo_rotate
from pipeline.layout import run_path
from pipeline.rawio import FORCE_CHANNELS, RunWriter, read_run
from pipeline.stage import StageContext

# A small CMA-ES budget: these tests are about what the stages do with degenerate input,
# not the quality of the fit (tests/test_cpg_fit.py checks that).
CPG_PARAMS = {"population": 8, "generations": 2, "initial_samples": 16, "check_starts": 2, "figures": False}
STAGES = ("validate", "grasp", "contact", "cpg", "report")
DEGENERATE_CYCLE_S = 1.2
CLIP_MV = 0.01


def _rewrite(path: Path, change) -> None:
    """Rewrite a run with ``change(topic, data) -> data`` applied to every sampled topic."""
    recording = read_run(path)
    signals = {topic: (signal, change(topic, signal.data.copy())) for topic, signal in recording.signals.items()}
    with RunWriter(path) as writer:
        writer.metadata(recording.metadata)
        for topic, (signal, data) in signals.items():
            writer.samples(topic, T0_NS + int(round(signal.start_s * 1e9)), signal.rate_hz, signal.channels,
                           signal.units, data)


def _flat_grasp_run(root: Path, subject: str, condition: str, run: int) -> Path:
    """A grasp run whose grip force never leaves its offset: the object was never grasped."""
    rng = np.random.default_rng(7)
    path = run_path(root, subject, "grasp", condition, run)
    force = np.zeros((10_000, 6))
    force[:, :3] = 1.5 + rng.normal(0.0, 0.02, (10_000, 3))
    emg = rng.normal(0.0, 0.01, (20_000, 2))
    with RunWriter(path) as writer:
        writer.metadata({"subject": subject, "task": "grasp", "condition": condition, "run": str(run),
                         "object_mass_g": "300", "grip_axis": "x", "load_axis": "z"})
        writer.samples("/force", T0_NS, 500.0, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, force)
        writer.samples("/emg", T0_NS, 1000.0, demo_grasp.MUSCLES, ("mV", "mV"), emg)
    return path


def _slow_rotate_run(root: Path, subject: str) -> Path:
    """Subject D's contact pattern with every cycle DEGENERATE_CYCLE_S long (all outside 0.7-0.8 s)."""
    rate = demo_rotate.RATE_HZ
    time = np.arange(int(40 * rate)) / rate
    phase = (time / DEGENERATE_CYCLE_S + 0.5) % 1.0
    columns = []
    for finger in FSR_CHANNELS:
        on, off = demo_rotate.PATTERNS["D"][finger]
        touching = (phase >= on) & (phase < off) if off > on else (phase >= on) | (phase < off)
        columns.append(0.2 + 1.5 * touching + 0.01 * np.sin(7 * time))
    path = run_path(root, subject, "rotate", demo_rotate.CONDITION, 1)
    with RunWriter(path) as writer:
        writer.metadata({"subject": subject, "task": "rotate", "condition": demo_rotate.CONDITION, "run": "1",
                         "object_diameter_mm": "65"})
        writer.samples("/fsr", T0_NS, rate, FSR_CHANNELS, ("V",) * 4, np.column_stack(columns))
    return path


def _run_stages(raw: Path, out: Path, params: Path) -> dict[str, object]:
    """Every stage with the installed command, as dvc.yaml runs them: {stage: CompletedProcess}."""
    return {stage: run_cli("stage", stage, "--raw", raw, "--out", out, "--params", params) for stage in STAGES}


def _run_in_process(raw: Path, out: Path, params: Path, stages=STAGES) -> None:
    """The same stages through their run(context) (no interpreter start-up per stage); an
    InputError, which the CLI turns into exit status 2, fails the test with its defects."""
    context = StageContext.create(raw, out, params)
    context.resolved_params = resolved_params(context)
    for stage in stages:
        stage_module(stage).run(context)


def _params_file(tmp: Path, **sections) -> Path:
    path = tmp / "params.yaml"
    path.write_text(yaml.safe_dump({"cpg": CPG_PARAMS, **sections}))
    return path


def _text(fragment: str) -> str:
    """HTML as plain text: tags dropped, entities decoded, whitespace collapsed."""
    return re.sub(r"\s+", " ", html.unescape(re.sub(r"<[^>]+>", " ", fragment))).strip()


def _qc_lines(out: Path) -> list[str]:
    """The items of the quality-control section of reports/index.html, one line each."""
    page = (out / "reports" / "index.html").read_text(encoding="utf-8")
    start = page.index('<h2 id="qc">')
    end = page.find("<h2", start + 1)
    section = page[start:end if end >= 0 else None]
    return [_text(item) for item in re.findall(r"<li\b.*?</li>", section, flags=re.S)]


def _in_qc(out: Path, note: str) -> bool:
    return any(note in line for line in _qc_lines(out))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("degenerate")
    raw = tmp / "raw"
    grasp_runs = [("A", 1, 300), ("A", 2, 600), ("A", 3, 900), ("B", 1, 300), ("B", 2, 300),
                  ("C", 2, 600), ("C", 3, 900), ("D", 1, 300), ("D", 2, 600), ("D", 3, 900)]
    for subject, run, mass in grasp_runs:
        demo_grasp._write_run(raw, subject, "rhythm", run, mass, seed=0, exclusions=())
    _flat_grasp_run(raw, "C", "rhythm", 1)
    muscle = demo_grasp.MUSCLES.index("AdP")
    clipped = run_path(raw, "D", "grasp", "rhythm", 2)

    def clip(topic, data):
        if topic == "/emg":
            data[:, muscle] = np.clip(data[:, muscle], -CLIP_MV, CLIP_MV)
        return data
    _rewrite(clipped, clip)

    demo_rotate.write(raw, seed=0)
    run_path(raw, "C", "rotate", demo_rotate.CONDITION, 1).unlink()  # fewer fits to run
    _slow_rotate_run(raw, "D")
    ring = FSR_CHANNELS.index("ring")
    constant = run_path(raw, "E", "rotate", demo_rotate.CONDITION, 1)

    def flatten(topic, data):
        data[:, ring] = 0.42
        return data
    _rewrite(constant, flatten)
    _write_study_files(raw, ["A", "B", "C", "D", "E"], "degenerate study")

    out = tmp / "out"
    results = _run_stages(raw, out, _params_file(tmp))
    return {"raw": raw, "out": out, "results": results, "clipped": clipped, "constant": constant}


def _completed(study, *stages):
    for stage in stages:
        result = study["results"][stage]
        assert result.returncode == 0, f"stage {stage} exited {result.returncode}: {result.stderr[-2000:]}"


def _grasp_qc(study) -> list[str]:
    summary = json.loads((study["out"] / "derived" / "grasp" / "summary.json").read_text())
    return [f"{n['file']} · {n['where']}: {n['problem']}" for n in summary.get("qc", [])]


def _bonferroni(study) -> pd.DataFrame:
    return pd.read_csv(study["out"] / "derived" / "grasp" / "bonferroni.csv", dtype={"subject": str})


def test_one_mass_subject_is_reported_and_others_are_tested(study):
    _completed(study, "grasp", "report")
    table = _bonferroni(study)
    # Three masses give three pairs per muscle (A); D's AdP lost its 600 g run to saturation.
    assert len(table[(table.subject == "A")]) == 2 * 3
    assert set(table.subject) == {"A", "C", "D"}
    notes = [n for n in _grasp_qc(study) if "sub-B/" in n]
    assert len(notes) == 2, notes  # one per muscle
    assert all("one mass only (300 g)" in n and "no ANOVA" in n for n in notes), notes
    assert all(_in_qc(study["out"], n) for n in notes), _qc_lines(study["out"])


def test_run_without_grasps_is_reported_and_its_subject_keeps_its_other_runs(study):
    _completed(study, "grasp", "report")
    notes = [n for n in _grasp_qc(study) if "sub-C/" in n and "run-01" in n]
    assert len(notes) == 1, _grasp_qc(study)
    assert "no grasp detected" in notes[0], notes
    assert all(_in_qc(study["out"], n) for n in notes), _qc_lines(study["out"])
    precontact = pd.read_csv(study["out"] / "derived" / "grasp" / "precontact.csv", dtype={"subject": str})
    c_runs = set(precontact.loc[precontact.subject == "C", "run"])
    assert c_runs == {2, 3}
    table = _bonferroni(study)
    assert set(zip(table[table.subject == "C"].mass_a_g, table[table.subject == "C"].mass_b_g)) == {(600, 900)}


def test_saturated_emg_is_excluded_with_reason_saturation(study):
    _completed(study, "grasp", "report")
    precontact = pd.read_csv(study["out"] / "derived" / "grasp" / "precontact.csv", dtype={"subject": str})
    run = precontact[(precontact.subject == "D") & (precontact.run == 2)]
    adp, abpb = run[run.muscle == "AdP"], run[run.muscle == "AbPB"]
    assert len(adp) == demo_grasp.LIFTS_PER_RUN
    assert adp.excluded.all() and (adp.exclusion_reason == "saturation").all()
    assert not abpb.excluded.any()  # the other muscle of the same run is untouched
    # Independent of the stage's rule: every window [onset - 0.4 s, onset) of the raw AdP has a
    # stretch of >= 3 samples stuck at the rail (read straight from the file, counted with numpy).
    emg = read_run(study["clipped"]).signals["/emg"]
    at_rail = np.abs(emg.channel("AdP")) == CLIP_MV
    for onset in adp.contact_onset_s:
        window = at_rail[(emg.time >= onset - 0.4) & (emg.time < onset)].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], window, [0]])))
        assert np.diff(edges)[::2].max() >= 3
    notes = [n for n in _grasp_qc(study) if "sub-D/" in n and "AdP" in n and "saturation" in n]
    assert len(notes) == 1, _grasp_qc(study)
    assert all(_in_qc(study["out"], n) for n in notes), _qc_lines(study["out"])
    # D's AdP is still tested on its two clean masses.
    table = _bonferroni(study)
    d_adp = table[(table.subject == "D") & (table.muscle == "AdP")]
    assert list(zip(d_adp.mass_a_g, d_adp.mass_b_g)) == [(300, 900)]


def test_saturation_with_a_configured_level(tmp_path, study):
    """The same clipped run with saturation_level set to the rail: every AdP window excluded."""
    raw = tmp_path / "raw"
    target = run_path(raw, "D", "grasp", "rhythm", 2)
    target.parent.mkdir(parents=True)
    target.write_bytes(study["clipped"].read_bytes())
    _write_study_files(raw, ["D"])
    out = tmp_path / "out"
    _run_in_process(raw, out, _params_file(tmp_path, grasp={"saturation_level": CLIP_MV}), ["grasp"])
    precontact = pd.read_csv(out / "derived" / "grasp" / "precontact.csv")
    adp = precontact[precontact.muscle == "AdP"]
    assert len(adp) == demo_grasp.LIFTS_PER_RUN and (adp.exclusion_reason == "saturation").all()


def test_every_cycle_rejected_is_reported_and_cpg_skips_the_subject(study):
    _completed(study, "contact", "cpg", "report")
    derived = study["out"] / "derived"
    contact = json.loads((derived / "contact" / "summary.json").read_text())
    notes = [f"{n['file']} · {n['where']}: {n['problem']}" for n in contact["qc"] if n["file"].startswith("sub-D/")]
    assert len(notes) == 1 and "every cycle rejected" in notes[0], notes
    cycles = pd.read_csv(derived / "contact" / "cycles.csv", dtype={"subject": str})
    d = cycles[cycles.subject == "D"]
    assert len(d) > 20 and not d.kept.any()
    assert np.allclose(d.duration_s, DEGENERATE_CYCLE_S, atol=1.5 / demo_rotate.RATE_HZ)
    cpg = json.loads((derived / "cpg_fits" / "summary.json").read_text())
    skipped = [n["text"] for n in cpg["qc"] if n["subject"] == "D"]
    assert len(skipped) == 1 and "no typical pattern" in skipped[0], cpg
    # D's cpg file says why it has no network (the same file under DVC, one item at a time).
    assert json.loads((derived / "cpg" / "D_d65.json").read_text()) == {
        "no_network": "no typical pattern (the contact stage kept no cycle)", "subject": "D", "condition": "d65"}
    assert not (derived / "cpg_fits" / "figures" / "D_d65.png").exists()
    assert (derived / "cpg" / "A_d65.json").is_file() and (derived / "cpg" / "B_d65.json").is_file()
    assert _in_qc(study["out"], notes[0]) and _in_qc(study["out"], skipped[0]), _qc_lines(study["out"])


def test_cpg_of_a_subject_without_pattern_alone_as_dvc_runs_it(study, tmp_path):
    """cpg@D_d65 (`--only D_d65`) exits 0 with its declared output, a placeholder that says why,
    and cpg-collect's summary is the whole stage's, byte for byte."""
    _completed(study, "cpg")
    out = tmp_path / "out"
    shutil.copytree(study["out"] / "derived", out / "derived")
    result = run_cli("stage", "cpg", "--raw", study["raw"], "--out", out, "--params", study["raw"].parent / "params.yaml",
                     "--only", "D_d65")
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "derived" / "cpg" / "D_d65.json").read_text()) == {
        "no_network": "no typical pattern (the contact stage kept no cycle)", "subject": "D", "condition": "d65"}
    result = run_cli("stage", "cpg", "--out", out, "--params", study["raw"].parent / "params.yaml", "--collect")
    assert result.returncode == 0, result.stderr
    summary = "derived/cpg_fits/summary.json"
    assert (out / summary).read_bytes() == (study["out"] / summary).read_bytes()

    # fingertip@D_d65 next, as DVC runs it: its two declared files say why, nothing is simulated,
    # and the report still builds without a run for D.
    sim = out / "derived" / "sim" / "D_d65"
    (sim / "figures").mkdir(parents=True)
    (sim / "fsr.mcap").write_bytes(b"an earlier simulation")
    (sim / "figures" / "rotation.png").write_bytes(b"an earlier figure")
    params = study["raw"].parent / "params.yaml"
    result = run_cli("stage", "fingertip", "--out", out, "--params", params, "--only", "D_d65")
    assert result.returncode == 0, result.stderr
    assert "D_d65: not simulated: no typical pattern" in result.stderr
    expected = {"no_network": "no typical pattern (the contact stage kept no cycle)", "subject": "D",
                "condition": "d65"}
    assert json.loads((sim / "metrics.json").read_text()) == expected
    assert json.loads((sim / "details.json").read_text()) == expected
    assert not (sim / "fsr.mcap").exists() and not list((sim / "figures").glob("*.png"))
    result = run_cli("stage", "report", "--raw", study["raw"], "--out", out, "--params", params)
    assert result.returncode == 0, result.stderr
    assert "missing keys" not in (out / "reports" / "index.html").read_text(encoding="utf-8")


def test_constant_fsr_channel_is_reported_and_the_other_fingers_analysed(study):
    _completed(study, "contact", "cpg", "report")
    derived = study["out"] / "derived"
    contact = json.loads((derived / "contact" / "summary.json").read_text())
    notes = [f"{n['file']} · {n['where']}: {n['problem']}" for n in contact["qc"] if n["file"].startswith("sub-E/")]
    assert len(notes) == 1 and "ring" in notes[0] and "constant at 0.42 over the whole run" in notes[0], notes
    assert all(_in_qc(study["out"], n) for n in notes), _qc_lines(study["out"])
    pattern = pd.read_csv(derived / "contact" / "patterns" / "E_d65.csv")
    assert set(pattern.finger) == {"thumb", "index", "middle"}
    fit = json.loads((derived / "cpg" / "E_d65.json").read_text())
    assert fit["neuron_fingers"] == ["thumb", "index", "middle"]


def test_clean_subjects_are_analysed_in_full(study):
    _completed(study, *STAGES)
    derived = study["out"] / "derived"
    patterns = pd.read_csv(derived / "contact" / "typical_patterns.csv", dtype={"subject": str})
    assert set(patterns.subject) == {"A", "B", "E"}
    fitted = {p.stem for p in (derived / "cpg").glob("*_d65.json") if "no_network" not in json.loads(p.read_text())}
    assert fitted == {"A_d65", "B_d65", "E_d65"}
    table = _bonferroni(study)
    assert (table[table.subject == "A"].groupby("muscle").size() == 3).all()


@pytest.mark.parametrize("task", ["grasp", "rotate"])
def test_single_run_study(tmp_path, task):
    raw = tmp_path / "raw"
    if task == "grasp":
        demo_grasp._write_run(raw, "A", "rhythm", 1, 300, seed=0, exclusions=())
    else:
        demo_rotate.write(raw, seed=0)
        for subject in "BCDE":
            run_path(raw, subject, "rotate", demo_rotate.CONDITION, 1).unlink()
    _write_study_files(raw, ["A"])
    out = tmp_path / "out"
    _run_in_process(raw, out, _params_file(tmp_path))
    derived = out / "derived"
    if task == "grasp":
        notes = [n for n in _grasp_qc({"out": out}) if n.startswith("sub-A/")]
        assert len(notes) == 2 and all("one mass only" in n for n in notes), notes
        assert len(pd.read_csv(derived / "grasp" / "precontact.csv")) == 2 * demo_grasp.LIFTS_PER_RUN
        assert _in_qc(out, notes[0]) and _in_qc(out, "no rotate runs: nothing to analyse"), _qc_lines(out)
        assert _in_qc(out, "no typical patterns"), _qc_lines(out)
        assert _in_qc(out, "mixed model not fitted: 1 subject(s) with kept trials"), _qc_lines(out)
    else:
        assert (derived / "cpg" / "A_d65.json").is_file()
        cpg = json.loads((derived / "cpg_fits" / "summary.json").read_text())
        assert cpg["n_fits"] == 1
        assert _in_qc(out, "no grasp runs: nothing to analyse"), _qc_lines(out)
