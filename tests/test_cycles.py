"""Cycles, resampling, typical pattern, circular statistics, rules and switching pattern."""
import numpy as np
import pytest
from scipy import stats

from pipeline.cycles import (check_rules, circular_stats, cut_cycles, cycle_edges, pattern_edges, resample_cycle,
                             switching_pattern, touch_offsets, touch_onsets, typical_pattern)
from pipeline.pattern import ContactPattern, pattern_error


def touch_from_runs(n, spans):
    touch = np.zeros(n, dtype=bool)
    for a, b in spans:
        touch[a:b] = True
    return touch


def test_cycles_run_between_onsets_and_incomplete_ends_are_not_cycles():
    rate = 50.0
    # Touch onsets at samples 10, 48, 84, 124; the record starts and ends mid-cycle.
    touch = touch_from_runs(140, [(0, 4), (10, 30), (48, 60), (84, 100), (124, 140)])
    cycles = cut_cycles(touch, np.ones(140, bool), rate, start_s=0.0, min_cycle_s=0.7, max_cycle_s=0.76)
    assert [c.number for c in cycles] == [1, 2, 3]
    assert [c.duration_s for c in cycles] == pytest.approx([38 / 50, 36 / 50, 40 / 50])
    assert [c.kept for c in cycles] == [True, True, False]
    assert "outside" in cycles[2].reason
    # A cycle starts halfway between the last release sample and the first touch sample.
    assert cycles[0].start_s == pytest.approx(9.5 / 50)


def test_cycles_touching_a_gap_are_excluded():
    touch = touch_from_runs(240, [(10, 30), (50, 70), (90, 110), (130, 150), (170, 190), (210, 230)])
    valid = np.ones(240, bool)
    valid[75:80] = False        # inside the cycle 50-90
    valid[129] = False          # last sample of cycle 90-130, and just before the onset of cycle 130-170,
    #                             which may be a gap's edge rather than a landing
    cycles = cut_cycles(touch, valid, 50.0, 0.0, 0.1, 2.0)
    assert [(c.first, c.kept) for c in cycles] == [(10, True), (50, False), (90, False), (130, False), (170, True)]
    assert all("gap" in c.reason for c in cycles[1:4])


def test_resampling_places_edges_at_half_samples():
    # Reference onsets at samples 20, 60, 100 (40-sample cycles); the index touches samples 18-29 and 40-64,
    # so in the first cycle it releases at phase 10/40 and lands at 20/40, and stays on to the cycle's end.
    thumb = touch_from_runs(120, [(20, 22), (60, 62), (100, 102)])
    index = touch_from_runs(120, [(5, 6), (18, 30), (40, 65)])
    cycle = cut_cycles(thumb, np.ones(120, bool), 40.0, 0.0, 0.5, 2.0)[0]
    assert (cycle.first, cycle.end) == (20, 60)
    pattern = typical_pattern({"index": resample_cycle(index, cycle)}, 0.8, 1)
    assert pattern.intervals["index"] == ((0.0, 0.25), (0.5, 1.0))
    onsets, offsets = cycle_edges(index, cycle)
    assert onsets.tolist() == [0.5] and offsets.tolist() == [0.25]


def test_averaging_recovers_the_median_edge_of_jittered_cycles():
    rng = np.random.default_rng(0)
    rate, n = 200.0, 160
    spans, onset_times = [], []
    start = 5
    for k in range(25):
        onset = start + int(round(rng.normal(0.3, 0.02) * n))
        spans.append((onset, onset + n // 2))
        onset_times.append(start)
        start += n
    ring = touch_from_runs(start + 10, spans)
    thumb = touch_from_runs(start + 10, [(s, s + 10) for s in onset_times] + [(start, start + 5)])
    cycles = cut_cycles(thumb, np.ones(start + 10, bool), rate, 0.0, 0.5, 1.0)
    mean = sum(resample_cycle(ring, c) for c in cycles) / len(cycles)
    pattern = typical_pattern({"ring": mean}, 0.8, len(cycles))
    reference = ContactPattern({"ring": ((0.3, 0.8),)})
    assert pattern_error(pattern, reference) < 0.02


def test_circular_statistics_match_scipy():
    rng = np.random.default_rng(2)
    phases = (rng.vonmises(1.0, 4.0, 300) / (2 * np.pi)) % 1.0
    result = circular_stats(phases)
    angles = 2 * np.pi * phases
    assert result["mean_phase"] == pytest.approx(stats.circmean(angles) / (2 * np.pi), abs=1e-6)
    assert result["circular_sd_phase"] == pytest.approx(stats.circstd(angles) / (2 * np.pi), abs=1e-6)
    # Phases straddling the cycle's end average to the end, not to the middle.
    assert circular_stats([0.98, 0.02])["mean_phase"] in (pytest.approx(0.0, abs=1e-6), pytest.approx(1.0, abs=1e-6))
    assert circular_stats([])["n"] == 0


# The thesis' pattern (Ch. 4.2.3): thumb touch -> ring release, ring touch -> index release, index touch -> thumb release.
THESIS_LIKE = ContactPattern({
    "thumb": ((0.0, 0.62),),
    "index": ((0.0, 0.32), (0.60, 1.0)),
    "middle": ((0.0, 0.25), (0.85, 1.0)),
    "ring": ((0.0, 0.02), (0.30, 1.0)),
}, period_s=0.8, n_cycles=10)


def test_wrapping_intervals_are_one_touch():
    assert pattern_edges(THESIS_LIKE, "index") == ([0.60], [0.32])
    assert pattern_edges(THESIS_LIKE, "thumb") == ([0.0], [0.62])
    assert pattern_edges(ContactPattern({"x": ((0.0, 1.0),)}), "x") == ([], [])


def test_thesis_rules_hold_on_the_thesis_pattern_and_fail_when_reversed():
    rules = check_rules(THESIS_LIKE, ("thumb>ring", "ring>index", "index>thumb"), tolerance=0.05)
    assert [r["holds"] for r in rules] == [True, True, True]
    assert [r["release_lag_phase"] for r in rules] == pytest.approx([0.02, 0.02, 0.02])
    reversed_rules = check_rules(THESIS_LIKE, ("ring>thumb", "index>ring", "thumb>index"), tolerance=0.05)
    assert not any(r["holds"] for r in reversed_rules)
    missing = check_rules(THESIS_LIKE, ("pinky>thumb",), tolerance=0.05)
    assert missing[0]["holds"] is None and "not recorded" in missing[0]["note"]


def test_switching_sequence_and_time_in_grasps():
    result = switching_pattern(THESIS_LIKE)
    sets = [tuple(s["fingers"]) for s in result["sequence"]]
    # Hand-derived from the intervals above.
    assert sets == [("thumb", "index", "middle", "ring"), ("thumb", "index", "middle"), ("thumb", "index"),
                    ("thumb", "index", "ring"), ("thumb", "ring"), ("thumb", "index", "ring"), ("index", "ring"),
                    ("index", "middle", "ring")]
    boundaries = [s["onset_phase"] for s in result["sequence"]]
    assert boundaries == pytest.approx([0.0, 0.02, 0.25, 0.30, 0.32, 0.60, 0.62, 0.85])
    time_in = result["time_in_grasp"]
    assert time_in["2"]["fraction"] == pytest.approx(0.05 + 0.28 + 0.23)
    assert time_in["3"]["fraction"] == pytest.approx(0.23 + 0.02 + 0.02 + 0.15)
    assert time_in["4"]["fraction"] == pytest.approx(0.02)
    assert sum(v["fraction"] for v in time_in.values()) == pytest.approx(1.0)
    assert time_in["2"]["seconds"] == pytest.approx(0.56 * 0.8)


# --------------------------------------------------------------------------- rule verdicts on designed patterns
def test_rule_lag_is_the_nearest_release_minus_the_touch_with_its_sign():
    # thumb lands at 0.40; the index lets go at 0.45 (after) and at 0.90; the ring at 0.37 (before).
    pattern = ContactPattern({"thumb": ((0.40, 0.80),), "index": ((0.0, 0.45), (0.60, 0.90)),
                              "ring": ((0.0, 0.37),)})
    index, ring = check_rules(pattern, ("thumb>index", "thumb>ring"), tolerance=0.05)
    assert index["release_lag_phase"] == pytest.approx(0.05) and index["holds"] is True
    assert ring["release_lag_phase"] == pytest.approx(-0.03) and ring["holds"] is True
    assert (index["touch"], index["release"]) == ("thumb", "index")
    # The verdict is |lag| <= tolerance for the lag as reported (6 decimals), at the boundary included.
    assert check_rules(pattern, ("thumb>ring",), tolerance=0.03)[0]["holds"] is True
    assert check_rules(pattern, ("thumb>ring",), tolerance=0.029)[0]["holds"] is False
    assert check_rules(pattern, ("thumb>index",), tolerance=0.049)[0]["holds"] is False
    # Reported to 6 decimals: a lag of 0.0499996 is 0.05.
    later = ContactPattern({"thumb": ((0.4000004, 0.8),), "index": ((0.0, 0.45),)})
    assert check_rules(later, ("thumb>index",), tolerance=0.05)[0]["release_lag_phase"] == 0.05


def test_rule_lag_wraps_around_the_cycle_end():
    # The ring lands at 0.95; the index releases at 0.02 of the next cycle: 0.07 later, not 0.93 earlier.
    pattern = ContactPattern({"ring": ((0.0, 0.30), (0.95, 1.0)), "index": ((0.0, 0.02), (0.50, 1.0))})
    (rule,) = check_rules(pattern, ("ring>index",), tolerance=0.1)
    assert rule["release_lag_phase"] == pytest.approx(0.07) and rule["holds"] is True
    (rule,) = check_rules(pattern, ("ring>index",), tolerance=0.06)
    assert rule["holds"] is False


def test_a_finger_that_never_releases_breaks_its_rule():
    pattern = ContactPattern({"thumb": ((0.2, 0.6),), "index": ((0.0, 1.0),)})
    (rule,) = check_rules(pattern, ("thumb>index",), tolerance=0.4)
    assert rule["holds"] is False and rule["release_lag_phase"] is None and "no release" in rule["note"]


# --------------------------------------------------------------------------- edges and circular statistics
def test_onsets_offsets_and_cycle_edges_by_hand():
    touch = touch_from_runs(12, [(0, 2), (4, 7), (9, 12)])
    assert touch_onsets(touch).tolist() == [4, 9]  # a touch at sample 0 has no onset
    assert touch_offsets(touch).tolist() == [2, 7]  # nor has one lasting to the end an offset
    cycle = cut_cycles(touch, np.ones(12, bool), 10.0, 0.0, 0.1, 1.0)[0]
    assert (cycle.first, cycle.end, cycle.duration_s) == (4, 9, pytest.approx(0.5))
    onsets, offsets = cycle_edges(touch, cycle)
    assert onsets.tolist() == [0.0] and offsets.tolist() == [pytest.approx(3 / 5)]
    # Durations exactly at the range's ends are kept.
    assert [c.kept for c in cut_cycles(touch, np.ones(12, bool), 10.0, 0.0, 0.5, 0.6)] == [True]
    assert [c.kept for c in cut_cycles(touch, np.ones(12, bool), 10.0, 0.0, 0.3, 0.5)] == [True]
    assert [c.kept for c in cut_cycles(touch, np.ones(12, bool), 10.0, 0.0, 0.51, 0.6)] == [False]
    assert cut_cycles(touch, np.ones(12, bool), 10.0, 2.0, 0.1, 1.0)[0].start_s == pytest.approx(2.35)


def test_circular_statistics_by_hand():
    # Two phases a quarter cycle apart: mean halfway, R = cos(pi / 4), SD sqrt(-2 ln R) / 2 pi.
    result = circular_stats([0.1, 0.35])
    assert result["n"] == 2 and result["mean_phase"] == pytest.approx(0.225)
    assert result["resultant_length"] == pytest.approx(np.cos(np.pi / 4), abs=1e-6)
    assert result["circular_sd_phase"] == pytest.approx(np.sqrt(-2 * np.log(np.cos(np.pi / 4))) / (2 * np.pi), abs=1e-6)
    same = circular_stats([0.3, 0.3, 0.3])
    assert same["resultant_length"] == 1.0 and same["circular_sd_phase"] == 0.0 and same["mean_phase"] == 0.3
    assert circular_stats([0.0, 0.5])["resultant_length"] == pytest.approx(0.0, abs=1e-12)  # no preferred phase
    assert circular_stats([0.9])["mean_phase"] == pytest.approx(0.9)  # in [0, 1), not -0.1
    # Rounded to 6 decimals (cos(pi/4) = 0.70710678...); eleven equal phases sum to a length of 1 + 2e-16,
    # clamped to 1 so the SD is 0, not NaN.
    assert result["resultant_length"] == 0.707107 and circular_stats([0.1234567])["mean_phase"] == 0.123457
    assert result["circular_sd_phase"] == round(np.sqrt(-2 * np.log(np.cos(np.pi / 4))) / (2 * np.pi), 6)
    eleven = circular_stats([0.1] * 11)
    assert eleven["resultant_length"] == 1.0 and eleven["circular_sd_phase"] == 0.0


def test_switching_pattern_seconds_need_a_period():
    pattern = ContactPattern({"thumb": ((0.0, 0.5),), "index": ((0.25, 1.0),)})
    result = switching_pattern(pattern, resolution=4)
    assert [(s["fingers"], s["onset_phase"], s["offset_phase"]) for s in result["sequence"]] == [
        (["thumb"], 0.0, 0.25), (["thumb", "index"], 0.25, 0.5), (["index"], 0.5, 1.0)]
    assert result["time_in_grasp"]["1"] == {"fraction": 0.75, "seconds": None}
    assert result["time_in_grasp"]["0"]["fraction"] == 0.0
    assert switching_pattern(ContactPattern({}))["time_in_grasp"] == {"0": {"fraction": 1.0, "seconds": None}}
    # Thirds, rounded to 6 decimals: phases, fractions and seconds alike.
    thirds = switching_pattern(ContactPattern({"thumb": ((0.0, 0.5),)}, period_s=0.7), resolution=3)
    assert [(s["onset_phase"], s["offset_phase"]) for s in thirds["sequence"]] == [(0.0, 0.333333), (0.333333, 1.0)]
    assert thirds["time_in_grasp"]["1"] == {"fraction": 0.333333, "seconds": 0.233333}


def test_gap_guard_covers_exactly_the_sample_before_the_onset_through_the_next_onset():
    touch = touch_from_runs(60, [(10, 15), (20, 25), (30, 35), (40, 45)])
    for bad in (8, 31):  # two samples before an onset; just after the next onset: no gap of those cycles
        valid = np.ones(60, bool)
        valid[bad] = False
        kept = [c.kept for c in cut_cycles(touch, valid, 10.0, 0.0, 0.5, 1.5)]
        assert kept == ([True, True, True] if bad == 8 else [True, True, False]), bad
    valid = np.ones(60, bool)
    valid[20] = False  # the onset of cycle 2 ends cycle 1 too
    assert [c.kept for c in cut_cycles(touch, valid, 10.0, 0.0, 0.5, 1.5)] == [False, False, True]


def test_resampling_interpolates_half_a_sample_beyond_both_ends():
    # Cycle samples 20..59 (n = 40) on an 80-point grid: the first grid phase 1/160 lies a quarter of
    # the way from sample 19 (phase -1/80, released) to sample 20 (phase 1/80, touching): 0.75;
    # the last, 159/160, a quarter of the way from sample 59 (released) to 60 (touching): 0.25.
    thumb = touch_from_runs(120, [(20, 30), (60, 70), (100, 110)])
    cycle = cut_cycles(thumb, np.ones(120, bool), 40.0, 0.0, 0.5, 2.0)[0]
    resampled = resample_cycle(thumb, cycle, resolution=80)
    assert resampled[0] == pytest.approx(0.75) and resampled[-1] == pytest.approx(0.25)
    assert resampled[1:19].tolist() == [1.0] * 18 and resampled[21:78].tolist() == [0.0] * 57


def test_cycle_edges_keep_phases_in_zero_to_one():
    thumb = touch_from_runs(40, [(10, 12), (20, 22)])
    cycle = cut_cycles(thumb, np.ones(40, bool), 10.0, 0.0, 0.5, 1.5)[0]
    assert (cycle.first, cycle.end) == (10, 20)
    ring = touch_from_runs(40, [(10, 15), (19, 25)])  # lands at 0 and at 0.9, releases at 0.5
    onsets, offsets = cycle_edges(ring, cycle)
    assert onsets.tolist() == [0.0, 0.9] and offsets.tolist() == [0.5]
    index = touch_from_runs(40, [(9, 20)])  # landed before the cycle, releases at its end (phase 1 = next 0)
    onsets, offsets = cycle_edges(index, cycle)
    assert onsets.tolist() == [] and offsets.tolist() == []
    middle = touch_from_runs(40, [(5, 10)])  # releases at the cycle's first sample: phase 0
    assert cycle_edges(middle, cycle)[1].tolist() == [0.0]


def test_typical_pattern_counts_an_even_vote_as_touch():
    pattern = typical_pattern({"x": np.array([0.5, 0.49, 0.51])}, 0.8, 2)
    assert pattern.intervals["x"] == ((0.0, 0.333333), (0.666667, 1.0)) and pattern.n_cycles == 2
