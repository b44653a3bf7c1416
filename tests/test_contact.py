"""Stage ``contact`` end to end: a held-out FSR study written differently from the demo, outputs, degenerate input.

The held-out generator shares nothing with ``demo_rotate``: three fingers (no middle) stored in another order,
the index as reference, 100 and 200 Hz, a first-order-lag force (tau 5 ms) instead of linear ramps, edge jitter in
seconds instead of phase, exponential drift, a lab threshold in newtons on one subject, another accepted range
(0.9-1.1 s, target 1.0 s), two runs per subject in separate conditions, uncompressed and lz4 chunks, and a dropped
block (a gap) in one run.
"""
import hashlib

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline import contact, contact_collect
from pipeline.atomic import write_json, write_text
from pipeline.contact_analysis import Params, analyse_recordings, recording_from_arrays, typical_pattern_of
from pipeline.contract import Files
from pipeline.errors import InputError
from pipeline.layout import run_path
from pipeline.pattern import ContactPattern, pattern_error, pattern_from_rows
from pipeline.rawio import RunWriter
from pipeline.stage import StageContext

TAU_S = 0.005
# The tolerance sits between the designed lags with their edge bias (see ``edge_delays_s``): 0.05 + 0.010 to
# 0.014 holds, 0.10 + 0.014 does not; at 0.06 the 0.05 lags' verdicts would hang on the bias alone.
HELD_OUT_PARAMS = {"reference_channel": "index", "min_cycle_s": 0.9, "max_cycle_s": 1.1, "target_period_s": 1.0,
                   "rules": ["index>ring", "thumb>index"], "rule_tolerance": 0.08}
# (onset, release) phases per finger; release < onset: the touch spans the cycle's end.
SUBJECTS = {
    "P1": {"rate": 100.0, "units": "a.u.", "threshold": None, "condition": "big",
           "pattern": {"index": (0.0, 0.45), "thumb": (0.40, 0.85), "ring": (0.80, 0.10)}},
    "P2": {"rate": 200.0, "units": "N", "threshold": 0.5, "condition": "small",
           "pattern": {"index": (0.0, 0.55), "thumb": (0.50, 0.93), "ring": (0.20, 0.05)}},
}
ORDER = ("ring", "thumb", "index")


def lag_force(time, onsets, releases, amplitudes):
    """First-order lag (tau) response to a rectangular contact command, summed over touches."""
    force = np.zeros_like(time)
    for a, b, amp in zip(onsets, releases, amplitudes):
        rise = (time >= a) & (time < b)
        force[rise] += amp * (1 - np.exp(-(time[rise] - a) / TAU_S))
        after = time >= b
        force[after] += amp * (1 - np.exp(-(b - a) / TAU_S)) * np.exp(-(time[after] - b) / TAU_S)
    return force


def write_held_out(root, seed=11):
    """Write the study; return the truth: kept count per (subject, condition) and the designed patterns."""
    truth = {}
    for s_index, (subject, spec) in enumerate(SUBJECTS.items()):
        kept_total = 0
        levels = []  # (finger, gain, offset) of every run
        for run in (1, 2):
            rng = np.random.default_rng([seed, s_index, run])
            rate, duration_s = spec["rate"], 45.0
            band = rng.choice(3, size=81, p=[0.15, 0.7, 0.15])
            durations = np.select([band == 0, band == 1, band == 2],
                                  [rng.uniform(0.78, 0.86, 81), rng.uniform(0.93, 1.07, 81), rng.uniform(1.14, 1.3, 81)])
            starts = np.concatenate([[0.0], np.cumsum(durations)]) + rng.uniform(0.3, 0.6)
            # End the record mid-cycle, so that no reference onset is ambiguously close to its end.
            last = np.flatnonzero(starts[:-1] + durations < duration_s)[-1]
            time = np.arange(int((starts[last] + 0.5 * durations[last]) * rate)) / rate
            gap = (20.0, 20.5) if (subject, run) == ("P2", 2) else None
            columns = {}
            for finger, (on, off) in spec["pattern"].items():
                jitter = rng.normal(0, 0.006, (2, 80))
                onsets = starts[:80] + on * durations[:80] + (0 if finger == "index" else jitter[0])
                if off > on:
                    releases = starts[:80] + off * durations[:80] + jitter[1]
                else:
                    releases = starts[1:81] + off * durations[1:81] + jitter[1]
                gain = rng.uniform(0.05, 40.0) if spec["threshold"] is None else rng.uniform(2.0, 4.0)
                offset = rng.uniform(-3.0, 30.0) if spec["threshold"] is None else rng.uniform(0.0, 0.1)
                drift = (0.3 * gain * (1 - np.exp(-time / 15.0))) if spec["threshold"] is None else 0.0
                levels.append((finger, gain, offset))
                force = lag_force(time, onsets, releases, rng.uniform(0.85, 1.15, 80))
                columns[finger] = offset + drift + gain * force + rng.normal(0, 0.03 * gain, time.size)
            data = np.column_stack([columns[f] for f in ORDER])
            complete = (starts[:-1] > 1 / rate) & (starts[1:] < time[-1])
            in_range = (durations >= 0.9) & (durations <= 1.1)
            clear = np.ones(81, bool) if gap is None else (starts[1:] + 1 / rate < gap[0]) | (starts[:-1] - 1 / rate > gap[1])
            kept_total += int(np.sum(complete & in_range & clear))
            metadata = {"subject": subject, "task": "rotate", "condition": spec["condition"], "run": str(run),
                        "object_diameter_mm": "50" if spec["condition"] == "small" else "80"}
            if spec["threshold"] is not None:
                metadata["fsr_threshold"] = str(spec["threshold"])
            path = run_path(root, subject, "rotate", spec["condition"], run)
            t0 = 1_650_000_000_000_000_000 + run * 10**12
            with RunWriter(path, compression="none" if run == 1 else "lz4") as writer:
                writer.metadata(metadata)
                if gap is None:
                    writer.samples("/fsr", t0, rate, ORDER, [spec["units"]] * 3, data, block_s=0.25)
                else:  # drop the blocks inside the gap, as a recorder losing packets would
                    cut = [int(gap[0] * rate), int(gap[1] * rate)]
                    writer.samples("/fsr", t0, rate, ORDER, [spec["units"]] * 3, data[:cut[0]], block_s=0.25)
                    writer.samples("/fsr", t0 + int(round(cut[1] * 1e9 / rate)), rate, ORDER, [spec["units"]] * 3,
                                   data[cut[1]:], block_s=0.25)
        pattern = {}
        for finger, (on, off) in spec["pattern"].items():
            pattern[finger] = ((on, off),) if off > on else ((0.0, off), (on, 1.0))
        truth[(subject, spec["condition"])] = {"n_kept": kept_total, "pattern": ContactPattern(pattern),
                                               "levels": levels}
    write_json(root / "dataset_description.json", {"Name": "held-out FSR study"})
    write_text(root / "participants.tsv", "participant_id\tsite\nsub-P1\tx\nsub-P2\ty\n")
    return truth


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    base = tmp_path_factory.mktemp("heldout")
    raw = base / "raw"
    truth = write_held_out(raw)
    params_file = base / "params.yaml"
    params_file.write_text(yaml.safe_dump({"contact": HELD_OUT_PARAMS}))
    context = StageContext.create(raw=raw, out=base / "out", params_file=params_file)
    contact.run(context)
    return context, truth


def test_held_out_study_kept_cycles_and_typical_patterns_match_its_truth(held_out):
    context, truth = held_out
    out = context.derived / "contact"
    cycles = pd.read_csv(out / "cycles.csv")
    assert list(cycles.columns) == ["subject", "condition", "run", "cycle", "start_s", "duration_s", "kept", "exclusion_reason"]
    patterns = pd.read_csv(out / "typical_patterns.csv")
    assert list(patterns.columns) == ["subject", "condition", "finger", "onset_phase", "offset_phase", "n_cycles"]
    for (subject, condition), expected in truth.items():
        mine = cycles[(cycles.subject == subject) & (cycles.condition == condition)]
        assert int(mine.kept.sum()) == expected["n_kept"], subject
        rows = patterns[(patterns.subject == subject) & (patterns.condition == condition)].to_dict("records")
        measured = pattern_from_rows(rows)
        assert measured.n_cycles == expected["n_kept"]
        assert set(measured.fingers) == set(ORDER)  # the intervals: see the edge-bias test below


def edge_delays_s(subject: str, finger: str, levels) -> tuple[float, float]:
    """Seconds from a designed touch onset / release to where the binarizer sees it, mean over the runs.

    The lag force A(1 - exp(-t/tau)) after an onset and A exp(-t/tau) after a release (A = gain, the
    mean touch amplitude 1) crosses the rule's thresholds (contact.Params: level_fraction 0.1 and
    hysteresis 0.05 of the span; the span is A): two-level, on at 0.15 A and off at 0.05 A above the
    release level; the lab threshold th, on at th + 0.05 A and off at th - 0.05 A above the offset.
    """
    threshold = SUBJECTS[subject]["threshold"]
    delays = []
    for name, gain, offset in levels:
        if name != finger:
            continue
        if threshold is None:
            on, off = 0.15, 0.05
        else:
            on, off = (threshold + 0.05 * gain - offset) / gain, (threshold - 0.05 * gain - offset) / gain
        delays.append((-TAU_S * np.log(1 - on), TAU_S * np.log(1 / off)))
    return tuple(np.mean(delays, axis=0))


def biased_truth(subject: str, truth: dict) -> dict[str, tuple[float, float]]:
    """The designed (onset, release) phases moved by the edge delays (cycles are cut at the index's seen onset;
    the cycles last 1.0 s on average, so seconds are phases)."""
    reference_delay = edge_delays_s(subject, "index", truth["levels"])[0]
    moved = {}
    for finger, (on, off) in SUBJECTS[subject]["pattern"].items():
        delay_on, delay_off = edge_delays_s(subject, finger, truth["levels"])
        moved[finger] = (on + delay_on - reference_delay, off + delay_off - reference_delay)
    return moved


def test_typical_patterns_match_the_truth_moved_by_the_threshold_edge_bias(held_out):
    context, truth = held_out
    patterns = pd.read_csv(context.derived / "contact" / "typical_patterns.csv")
    for (subject, condition), expected in truth.items():
        rows = patterns[(patterns.subject == subject) & (patterns.condition == condition)].to_dict("records")
        measured = pattern_from_rows(rows)
        for finger, (on, off) in biased_truth(subject, expected).items():
            spans = ((on % 1, off % 1),) if off % 1 > on % 1 else ((0.0, off % 1), (on % 1, 1.0))
            error = pattern_error(ContactPattern({finger: spans}), ContactPattern({finger: measured.intervals[finger]}))
            # Measured 0.000-0.004 (0.007-0.015 against the unmoved truth); 0.006 lets no edge drift 6 ms.
            assert error <= 0.006, (subject, finger, error)


def test_rule_verdicts_follow_the_designed_lags_with_their_edge_bias(held_out):
    import json
    context, truth = held_out
    summary = json.loads((context.derived / "contact" / "summary.json").read_text())
    for (subject, condition), expected in truth.items():
        moved = biased_truth(subject, expected)
        group = next(g for g in summary["groups"] if g["subject"] == subject)
        for rule in group["rules"]:
            designed = SUBJECTS[subject]["pattern"][rule["release"]][1] - SUBJECTS[subject]["pattern"][rule["touch"]][0]
            lag = moved[rule["release"]][1] - moved[rule["touch"]][0]
            assert designed == pytest.approx(0.10 if (subject, rule["rule"]) == ("P1", "index>ring") else 0.05)
            # Measured within 0.0031 of the moved lag (typical patterns keep 0.001 of the cycle).
            assert rule["release_lag_phase"] == pytest.approx(lag, abs=0.004), (subject, rule)
            assert rule["holds"] == (abs(lag) <= HELD_OUT_PARAMS["rule_tolerance"]), (subject, rule)
        assert [r["holds"] for r in group["rules"]] == ([False, True] if subject == "P1" else [True, True])


def test_held_out_outputs_cover_the_summary_and_methods(held_out):
    import json
    context, _ = held_out
    out = context.derived / "contact"
    summary = json.loads((out / "summary.json").read_text())
    group = next(g for g in summary["groups"] if g["subject"] == "P2")
    assert group["reference_channel"] == "index" and group["runs"] == [1, 2]
    assert set(group["duty_factor"]) == set(ORDER)
    # Duty of the typical pattern against the designed one (P2: index 0.55, thumb 0.43, ring 0.85).
    assert group["duty_factor"]["index"]["typical"] == pytest.approx(0.55, abs=0.03)
    assert group["duty_factor"]["ring"]["typical"] == pytest.approx(0.85, abs=0.03)
    assert group["onset_phase"]["thumb"]["mean_phase"] == pytest.approx(0.50, abs=0.02)
    assert group["onset_phase"]["thumb"]["resultant_length"] > 0.95
    assert {r["rule"] for r in group["rules"]} == {"index>ring", "thumb>index"}
    assert group["switching"]["time_in_grasp"]["3"]["fraction"] > 0
    # The metric DVC compares: kept and cut cycles per item, counted again from cycles.csv.
    cycles = pd.read_csv(out / "cycles.csv", dtype={"subject": str, "condition": str})
    assert summary["cycles_kept"] == {f"{s}_{c}": {"kept": int(rows.kept.sum()), "cut": len(rows)}
                                      for (s, c), rows in cycles.groupby(["subject", "condition"])}
    # The gap of P2 run 2 is no crash but QC-visible as excluded cycles.
    methods = json.loads((out / "methods.json").read_text())
    # The settings applied, which the report's Methods paragraph is written from (pipeline.methods).
    from pipeline.methods import contact_text
    assert methods["settings"]["reference_channel"] == "index"
    assert "cycles lasting 0.9–1.1 s were kept" in " ".join(contact_text(methods["settings"], {}))
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "typical_patterns.png" in figures and "cycle_durations.png" in figures
    assert "switching_P1_big.png" in figures and "raster_P2_small_run-02.png" in figures


def test_rerun_is_byte_identical(held_out, tmp_path):
    context, _ = held_out
    again = StageContext(raw=context.raw, out=tmp_path, params=context.params, params_source="again")
    contact.run(again)
    for path in sorted((context.derived / "contact").rglob("*.*")):
        twin = tmp_path / "derived" / "contact" / path.relative_to(context.derived / "contact")
        assert hashlib.sha256(path.read_bytes()).digest() == hashlib.sha256(twin.read_bytes()).digest(), path.name


# --------------------------------------------------------------------------- degenerate input


def rhythmic(rate=50.0, seconds=30.0, period=0.75):
    t = np.arange(int(seconds * rate)) / rate
    phase = (t / period) % 1.0
    thumb = (phase < 0.5).astype(float)
    index = ((phase + 0.5) % 1.0 < 0.6).astype(float)
    return t, np.column_stack([thumb, index])


def test_constant_channel_is_reported_and_the_rest_analysed():
    t, data = rhythmic()
    data = np.column_stack([data, np.full(t.size, 0.7)])
    recording = recording_from_arrays(data, ["thumb", "index", "middle"], 50.0)
    analysis = analyse_recordings([recording], Params(rules=()))
    messages = [str(d) for d in analysis.qc]
    assert len(messages) == 1 and "middle" in messages[0] and "constant" in messages[0]
    pattern = analysis.pattern("sim", "sim")
    assert pattern.intervals["middle"] == () and pattern.duty_factor("thumb") == pytest.approx(0.5, abs=0.02)


def test_every_cycle_rejected_gives_qc_and_empty_pattern_tables(tmp_path):
    t, data = rhythmic(period=1.5)
    recording = recording_from_arrays(data, ["thumb", "index"], 50.0, subject="S1", condition="c1")
    analysis = analyse_recordings([recording], Params())
    assert any("every cycle rejected" in d.problem and "1.500" in d.problem for d in analysis.qc)
    assert analysis.groups[("S1", "c1")].pattern is None
    contact_collect.write_outputs(analysis, tmp_path)
    files = Files(tmp_path)
    assert files.contact("typical_patterns.csv").read_text().strip() == \
        "subject,condition,finger,onset_phase,offset_phase,n_cycles"
    assert len(pd.read_csv(files.contact("cycles.csv"))) == len(analysis.cycles) > 10
    with pytest.raises(InputError, match="no kept cycle"):
        typical_pattern_of([recording])


def test_missing_reference_channel_and_missing_topic_are_reported():
    t, data = rhythmic()
    recordings = [recording_from_arrays(data, ["index", "ring"], 50.0, path="a.mcap"),
                  recording_from_arrays(data, ["thumb", "index"], 50.0, topic="/other", path="b.mcap")]
    analysis = analyse_recordings(recordings, Params())
    messages = [str(d) for d in analysis.qc]
    assert messages == ["a.mcap: /fsr: missing reference channel 'thumb' (channels: index, ring): run not analysed",
                        "b.mcap: /fsr: no /fsr topic: run not analysed"]
    assert analysis.groups == {} and len(analysis.cycles) == 0


def test_any_reference_channel_and_pooled_pattern_for_simulated_logs():
    t, data = rhythmic()
    # Simulated fingertip forces in newtons: binary-ish contact, reference = index.
    recording = recording_from_arrays(3.0 * data, ["thumb", "index"], 50.0, units=["N", "N"])
    pattern = typical_pattern_of([recording, recording], Params(reference_channel="index", rules=()))
    assert pattern.n_cycles > 60
    # The index lands at thumb phase 0.5 and stays 0.6 of the cycle, so in index phase the thumb is on 0.5-1.
    expected = ContactPattern({"index": ((0.0, 0.6),), "thumb": ((0.5, 1.0),)})
    assert pattern_error(pattern, expected) < 0.03


def test_stage_without_rotate_runs_writes_empty_tables_with_a_note(tmp_path):
    raw = tmp_path / "raw"
    (raw / "sub-A").mkdir(parents=True)
    write_json(raw / "dataset_description.json", {"Name": "empty"})
    write_text(raw / "participants.tsv", "participant_id\nsub-A\n")
    context = StageContext.create(raw=raw, out=tmp_path / "out")
    contact.run(context)
    import json
    summary = json.loads((context.derived / "contact" / "summary.json").read_text())
    assert summary["groups"] == [] and "no rotate runs" in summary["qc"][0]["problem"]


def test_bad_parameters_are_refused_with_the_key_named(tmp_path):
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump({"contact": {"min_cycle_s": 0.9, "max_cycle_s": 0.8}}))
    context = StageContext.create(raw=tmp_path, out=tmp_path, params_file=params_file)
    with pytest.raises(InputError, match="min_cycle_s < max_cycle_s"):
        contact.run(context)
    params_file.write_text(yaml.safe_dump({"contact": {"rules": ["thumb-ring"]}}))
    with pytest.raises(InputError, match="thumb-ring"):
        contact.run(StageContext.create(raw=tmp_path, out=tmp_path, params_file=params_file))


def test_a_lab_threshold_outside_the_signal_levels_is_reported():
    t, data = rhythmic()
    recording = recording_from_arrays(2.0 * data + 1.0, ["thumb", "index"], 50.0, metadata={"fsr_threshold": "5"})
    analysis = analyse_recordings([recording], Params(rules=()))
    assert [d.where for d in analysis.qc] == ["/fsr thumb", "/fsr index", "/fsr thumb"]
    assert "fsr_threshold 5 is not between" in analysis.qc[0].problem
    assert "no cycles" in analysis.qc[2].problem


def test_parts_per_subject_and_condition_then_collect_equal_the_whole_stage(held_out, tmp_path):
    """What dvc.yaml runs (`contact@<item>` then `contact-collect`): a part writes that item's
    pattern file and never the study's tables; all parts then the collect give the whole stage's bytes."""
    context, truth = held_out
    subset = StageContext(raw=context.raw, out=tmp_path, params=context.params, params_source=context.params_source)
    items = [f"{s}_{c}" for s, c in sorted(truth)]
    contact.run(subset, only=items[:1])
    out, whole = tmp_path / "derived" / "contact", context.derived / "contact"
    assert sorted(p.name for p in out.iterdir()) == ["parts", "patterns"]
    assert (out / "patterns" / f"{items[0]}.csv").read_bytes() == (whole / "patterns" / f"{items[0]}.csv").read_bytes()
    for item in items[1:]:
        contact.run(subset, only=[item])
    contact.PARTS.collect(subset)
    for path in sorted(p.relative_to(whole) for p in whole.rglob("*") if p.is_file() and "parts" not in p.parts):
        assert (out / path).read_bytes() == (whole / path).read_bytes(), path
    with pytest.raises(InputError, match="no rotate runs for P9_big"):
        contact.run(subset, only=["P9_big"])
