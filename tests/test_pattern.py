"""``pipeline.pattern`` on hand-computed cases: masks, intervals and ``pattern_error``.

Every expected number here is worked out by hand from the definitions (the
fraction of the cycle, summed over fingers, where two patterns differ; a finger
missing from a pattern never touches there), not from the module's own output.
"""
import numpy as np
import pytest

from pipeline.pattern import ContactPattern, pattern_error, pattern_from_masks, pattern_from_rows

RIGHT = ContactPattern({"thumb": ((0.0, 0.5),), "index": ((0.5, 0.9),)})


def test_one_interval_shifted_by_a_tenth_of_the_cycle_differs_over_two_tenths():
    # thumb (0, 0.5) against (0.1, 0.6): they differ on [0, 0.1) and [0.5, 0.6).
    shifted = ContactPattern({"thumb": ((0.1, 0.6),), "index": ((0.5, 0.9),)})
    assert pattern_error(RIGHT, shifted) == pytest.approx(0.2, abs=1e-12)
    assert pattern_error(shifted, RIGHT) == pytest.approx(0.2, abs=1e-12)


def test_errors_of_several_fingers_add_up():
    # thumb shifted as above (0.2) and index ending at 0.8 instead of 0.9 (0.1).
    wrong = ContactPattern({"thumb": ((0.1, 0.6),), "index": ((0.5, 0.8),)})
    assert pattern_error(RIGHT, wrong) == pytest.approx(0.3, abs=1e-12)


def test_a_missing_finger_counts_as_never_touching():
    # index missing from one pattern: it differs wherever the other touches (0.4 of the cycle).
    thumb_only = ContactPattern({"thumb": ((0.0, 0.5),)})
    assert pattern_error(RIGHT, thumb_only) == pytest.approx(0.4, abs=1e-12)
    assert pattern_error(thumb_only, RIGHT) == pytest.approx(0.4, abs=1e-12)
    # A finger listed without intervals is the same as one missing.
    listed = ContactPattern({"thumb": ((0.0, 0.5),), "index": ()})
    assert pattern_error(listed, thumb_only) == 0.0
    assert pattern_error(RIGHT, listed) == pytest.approx(0.4, abs=1e-12)


def test_identical_and_complementary_patterns():
    assert pattern_error(RIGHT, RIGHT) == 0.0
    opposite = ContactPattern({"thumb": ((0.5, 1.0),), "index": ((0.0, 0.5), (0.9, 1.0))})
    assert pattern_error(RIGHT, opposite) == pytest.approx(2.0, abs=1e-12)  # every phase, both fingers


def test_mask_samples_phase_centres_and_intervals_are_half_open():
    # Phases (k + 0.5) / 10: 0.05, 0.15, ...; (0.1, 0.3) holds 0.15 and 0.25 only.
    pattern = ContactPattern({"thumb": ((0.1, 0.3),), "index": ((0.0, 0.05), (0.95, 1.0))})
    assert pattern.mask("thumb", 10).tolist() == [False, True, True] + [False] * 7
    # 0.05 is the first centre: excluded from [0, 0.05), included in [0.05, ...).
    assert pattern.mask("index", 10).tolist() == [False] * 9 + [True]
    assert ContactPattern({"thumb": ((0.05, 0.15),)}).mask("thumb", 10).tolist() == [True] + [False] * 9
    assert pattern.mask("ring", 10).tolist() == [False] * 10
    assert pattern.duty_factor("thumb") == pytest.approx(0.2)
    assert pattern.duty_factor("index") == pytest.approx(0.1)  # the two pieces of a wrapped touch
    assert pattern.duty_factor("ring") == 0.0


def test_intervals_outside_the_cycle_or_reversed_are_refused():
    for bad in ((-0.1, 0.5), (0.6, 0.5), (0.5, 1.1)):
        with pytest.raises(ValueError, match="not inside"):
            ContactPattern({"thumb": (bad,)})
    ContactPattern({"thumb": ((0.0, 1.0), (0.3, 0.3))})  # the whole cycle and an empty one are fine


def test_fingers_default_to_the_interval_keys_in_order():
    assert ContactPattern({"b": ((0.1, 0.2),), "a": ()}).fingers == ("b", "a")
    assert ContactPattern({"b": ()}, fingers=("a", "b")).fingers == ("a", "b")


def test_masks_round_trip_to_the_intervals_they_sample():
    # 8 samples: touch at samples 1-2 (phases 1/8-3/8) and at 7 (7/8-1).
    masks = {"thumb": np.array([0, 1, 1, 0, 0, 0, 0, 1], bool), "index": np.zeros(8, bool)}
    pattern = pattern_from_masks(masks, period_s=0.8, n_cycles=3)
    assert pattern.intervals == {"thumb": ((0.125, 0.375), (0.875, 1.0)), "index": ()}
    assert pattern.period_s == 0.8 and pattern.n_cycles == 3 and pattern.fingers == ("thumb", "index")
    # Rounded to 6 decimals, the precision typical_patterns.csv keeps: 1/3 -> 0.333333.
    third = pattern_from_masks({"thumb": np.array([1, 0, 0], bool), "index": np.array([0, 1, 1], bool)})
    assert third.intervals == {"thumb": ((0.0, 0.333333),), "index": ((0.333333, 1.0),)}


def test_rows_round_trip():
    rows = RIGHT.rows(subject="A", condition="d65")
    assert rows[0] == {"subject": "A", "condition": "d65", "finger": "thumb", "onset_phase": 0.0,
                       "offset_phase": 0.5, "n_cycles": 0}
    back = pattern_from_rows(reversed([{**r, "n_cycles": 7} for r in rows]), fingers=("thumb", "index", "ring"))
    assert back.intervals == {"thumb": ((0.0, 0.5),), "index": ((0.5, 0.9),), "ring": ()}
    assert back.n_cycles == 7 and back.fingers == ("thumb", "index", "ring")
    assert pattern_from_rows([]).n_cycles == 0
    assert RIGHT.to_json() == {"thumb": [[0.0, 0.5]], "index": [[0.5, 0.9]]}
