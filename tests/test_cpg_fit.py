"""Fitting Matsuoka networks to contact patterns, and the stage ``cpg``.

References: the closed loop (a pattern made by a known network must be found again), a
second integration path (``simulate``, single network, 5× finer step, outputs thresholded
directly) for what the stage writes, pipeline.pattern.pattern_error for the error key, and
the thesis' Ch. 4 rules and demo subjects for the slow fits.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.atomic import write_csv
from pipeline.contract import TYPICAL_PATTERNS, Files, frame, write_table
from pipeline.errors import InputError
from pipeline.params import from_mapping
from pipeline.pattern import ContactPattern, pattern_error, pattern_from_masks, pattern_from_rows
from pipeline.stage import StageContext
from sim import cpg, cpg_fit
from sim.matsuoka import MatsuokaNetwork, NetworkBatch, integrate_batch, simulate, thesis_chapter5_network

FINGERS = ("thumb", "index", "middle", "ring")
# Thesis Ch. 4.2.3 / Fig. 5.2: thumb touch ⇒ ring release, ring touch ⇒ index release, index touch ⇒
# thumb release, two of the three always touching; the middle finger supports while the ring is away.
RULE_PATTERN = ContactPattern({"thumb": ((0.0, 2 / 3),), "index": ((0.0, 1 / 3), (2 / 3, 1.0)),
                               "middle": ((0.0, 0.3),), "ring": ((1 / 3, 1.0),)}, 0.8, fingers=FINGERS)
QUICK = dict(population=16, generations=30, initial_samples=72, check_starts=4)


def _steady(nets, starts=None, horizon_tau=200.0):
    tau = nets[0].tau
    return integrate_batch(NetworkBatch.of(nets), horizon_tau * tau, tau / 10, initial_u=starts)


def _resimulated_pattern(network: MatsuokaNetwork) -> tuple[ContactPattern, float]:
    """Second path: one network with simulate() at τ/100, masks of y > 0 over the last full thumb cycle.

    Its edges sit on the step grid, so two such patterns can differ by up to ~8 dt / period.
    """
    dt = network.tau / 100
    trajectory = simulate(network, 200 * network.tau, dt)
    thumb = trajectory.u[:, 0]
    onsets = np.flatnonzero((thumb[:-1] <= 0) & (thumb[1:] > 0)) + 1
    start, end = onsets[-2], onsets[-1]
    # Period from linearly interpolated crossings (O(dt²)); masks on the step grid (O(dt / period)).
    crossing = onsets - thumb[onsets] / (thumb[onsets] - thumb[onsets - 1])
    period = (crossing[-1] - crossing[-2]) * dt
    phase = (np.arange(1000) + 0.5) / 1000
    index = start + np.floor(phase * (end - start)).astype(int)
    masks = {f: trajectory.y[index, i] > 0 for i, f in enumerate(network.neuron_fingers)}
    return pattern_from_masks(masks, period), period


def test_uniform_ring_settles_into_two_anti_phase_pairs():
    """The known trap: a uniform 4-ring gives (0, ½, 0, ½), not a four-phase sequence."""
    ring = np.zeros((4, 4))
    for i in range(4):
        ring[i, (i + 1) % 4] = ring[i, (i - 1) % 4] = 1.2
    net = MatsuokaNetwork(0.1, 0.6, 2.5, 1.0, ring, FINGERS)
    pattern = _steady([net]).patterns[0]
    assert pattern_error(ContactPattern({"thumb": pattern.intervals["thumb"]}),
                         ContactPattern({"thumb": pattern.intervals["middle"]})) < 0.01
    assert pattern_error(ContactPattern({"x": pattern.intervals["index"]}),
                         ContactPattern({"x": pattern.intervals["ring"]})) < 0.01
    index_onset = [on for on, off in pattern.intervals["index"] if on > 0][0]
    assert index_onset == pytest.approx(0.5, abs=0.01)


def test_uniform_all_to_all_inhibition_is_start_dependent():
    """The other trap: with uniform all-to-all inhibition the firing order depends on the start."""
    net = MatsuokaNetwork(0.1, 0.6, 2.5, 1.0, 1.5 * (1 - np.eye(4)), FINGERS)
    starts = np.array([[0.5, 0.375, 0.25, 0.125], [0.5, 0.125, 0.25, 0.375]])
    first, second = _steady([net, net], starts).patterns
    assert pattern_error(first, second) > 0.3


def test_closed_loop_pattern_of_a_known_network_is_recovered():
    """The Ch. 5 network's own pattern is found again (quick settings; the slow test uses the defaults)."""
    known = thesis_chapter5_network()
    truth = _steady([known])
    target, period = truth.patterns[0], float(truth.period_s[0])
    result = cpg_fit.fit_network(target, period, FINGERS, cpg_fit.FitSettings(**QUICK))
    assert result.pattern_error <= 0.11  # measured 0.099 (the seeded fit is deterministic); was 0.15
    assert max(result.start_pattern_errors) <= result.pattern_error + 0.05
    assert result.period_s == pytest.approx(period, rel=1e-3)
    again, again_period = _resimulated_pattern(result.network)
    assert again_period == pytest.approx(period, rel=2e-3)
    assert pattern_error(again, result.pattern) < 0.02
    assert pattern_error(again, target) == pytest.approx(result.pattern_error, abs=0.01)


def test_fit_is_deterministic_given_the_seed():
    tiny = cpg_fit.FitSettings(population=8, generations=3, initial_samples=40, check_starts=2)
    first = cpg_fit.fit_network(RULE_PATTERN, 0.8, FINGERS, tiny)
    second = cpg_fit.fit_network(RULE_PATTERN, 0.8, FINGERS, tiny)
    assert first.network == second.network and first.pattern == second.pattern


def _write_patterns(root: Path, patterns: dict[str, ContactPattern], condition="d65") -> Path:
    """The per-subject pattern files as the contact stage writes them; returns the last one."""
    for subject, pattern in patterns.items():
        path = Files(root / "derived").pattern(f"{subject}_{condition}")
        write_table(path, frame(pattern.rows(subject=subject, condition=condition), TYPICAL_PATTERNS), TYPICAL_PATTERNS)
    return path


TINY_STAGE = {"population": 8, "generations": 4, "initial_samples": 40, "check_starts": 3, "figure_cycles": 2}


def test_stage_writes_the_results_contract(tmp_path):
    _write_patterns(tmp_path, {"A": RULE_PATTERN, "B": RULE_PATTERN})
    context = StageContext(out=tmp_path, params={"cpg": TINY_STAGE})
    cpg.run(context, only=["A_d65"])
    out = tmp_path / "derived" / "cpg"
    assert not (out / "B_d65.json").exists()
    data = json.loads((out / "A_d65.json").read_text())
    assert {"tau", "tau_prime", "beta", "u0", "weights", "neuron_fingers", "period_s", "pattern",
            "pattern_error"} <= set(data)
    assert data["neuron_fingers"] == list(FINGERS) and np.array(data["weights"]).shape == (4, 4)
    assert min(min(row) for row in data["weights"]) >= 0 and data["u0"] == 7.0
    fitted = pattern_from_rows(data["pattern"], FINGERS)
    assert data["pattern_error"] == pytest.approx(pattern_error(fitted, RULE_PATTERN), abs=1e-9)
    # What was written is what the network does (second integration path).
    network = MatsuokaNetwork.from_json(data)
    again, period = _resimulated_pattern(network)
    assert data["period_s"] == pytest.approx(0.8, rel=1e-3) and period == pytest.approx(0.8, rel=2e-3)
    assert pattern_error(again, fitted) < 0.02
    # cpg-collect: the summary and figures of the fits written so far.
    cpg.PARTS.collect(context)
    summary = json.loads(context.files.cpg_summary.read_text())
    assert summary["n_fits"] == 1 and summary["max_pattern_error"] == data["pattern_error"]
    assert (context.files.cpg_figures / "A_d65.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Reruns are byte-identical.
    before = (out / "A_d65.json").read_bytes()
    cpg.run(context, only=["A_d65"])
    assert (out / "A_d65.json").read_bytes() == before


def test_an_item_fitted_alone_writes_the_bytes_of_the_whole_stage(tmp_path):
    """dvc.yaml fits one item per process (``--only KEY``); ``fingergait run`` fits them all,
    in workers: every item's file is the same bytes either way."""
    from pipeline.demo_rotate import PATTERNS, pattern_of

    patterns = {"A": RULE_PATTERN, "B": pattern_of(PATTERNS["B"]), "C": pattern_of(PATTERNS["C"])}
    written = {}
    for name, jobs, only in (("alone", 1, "each"), ("together", 1, None), ("workers", 2, None)):
        root = tmp_path / name
        _write_patterns(root, patterns)
        context = StageContext(out=root, params={"cpg": {**TINY_STAGE, "figures": False}}, jobs=jobs)
        try:
            for items in ([[f"{s}_d65"] for s in patterns] if only else [None]):
                cpg.run(context, only=items)
        finally:
            context.close()
        written[name] = {s: (root / "derived" / "cpg" / f"{s}_d65.json").read_bytes() for s in patterns}
    assert written["alone"] == written["together"] == written["workers"]
    assert len(set(written["alone"].values())) == 3


def test_stage_refuses_bad_input_naming_file_and_record(tmp_path):
    context = StageContext(out=tmp_path, params={"cpg": TINY_STAGE})
    with pytest.raises(InputError, match="patterns.*contact stage"):
        cpg.run(context)
    path = _write_patterns(tmp_path, {"A": RULE_PATTERN})
    with pytest.raises(InputError, match="no typical pattern for Z_d65"):
        cpg.run(context, only=["Z_d65"])
    table = pd.read_csv(path)
    table.loc[2, "offset_phase"] = 1.4
    write_csv(path, table)
    with pytest.raises(InputError, match="line 4.*0 <= onset <= offset <= 1"):
        cpg.run(context)
    write_csv(path, table.drop(columns=["onset_phase"]))
    with pytest.raises(InputError, match="missing columns onset_phase"):
        cpg.run(context)
    write_csv(path, table[table.finger != "thumb"].assign(onset_phase=0.1, offset_phase=0.5))
    with pytest.raises(InputError, match="reference finger 'thumb' never touches"):
        cpg.run(context)
    assert not (tmp_path / "derived" / "cpg").exists()


@pytest.mark.parametrize("bad", [{"population": 2}, {"beta_range": [3.0, 1.0]}, {"record_tau": 500.0},
                                 {"target_period_s": 0.0}, {"weight_max": "big"}])
def test_params_are_validated(bad):
    with pytest.raises(InputError):
        from_mapping(cpg.Params, bad, "params.yaml", "cpg")


# ---------------------------------------------------------------- full fits (default settings)
@pytest.mark.slow
def test_closed_loop_recovery_with_default_settings():
    known = thesis_chapter5_network()
    truth = _steady([known])
    result = cpg_fit.fit_network(truth.patterns[0], float(truth.period_s[0]), FINGERS, cpg.Params())
    assert result.pattern_error <= 0.06
    assert max(result.start_pattern_errors) <= result.pattern_error + 0.05


@pytest.mark.slow
def test_fits_the_thesis_rule_pattern():
    result = cpg_fit.fit_network(RULE_PATTERN, 0.8, FINGERS, cpg.Params())
    assert result.pattern_error <= 0.1
    assert max(result.start_pattern_errors) <= result.pattern_error + 0.05
    assert result.period_s == pytest.approx(0.8, rel=1e-3)


@pytest.mark.slow
def test_fits_every_demo_subject_from_the_contact_stage(tmp_path):
    """Demo study → contact stage → cpg stage: every subject's typical pattern within 0.2."""
    from pipeline import contact
    from pipeline.demo import write_demo_study
    raw = tmp_path / "raw"
    truth = write_demo_study(raw, seed=0)
    context = StageContext(raw=raw, out=tmp_path, jobs=2)
    contact.run(context)
    cpg.run(context)
    summary = json.loads((tmp_path / "derived" / "cpg_fits" / "summary.json").read_text())
    assert summary["n_fits"] == len(truth["rotate"]["subjects"])
    for fit in summary["fits"]:
        assert fit["pattern_error"] <= 0.2, fit
        assert fit["reached_from_all_starts"], fit
