"""Touch/release per channel: Schmitt trigger, debounce, the two-level rule, QC of unusable channels."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.binarize import BinarizeSettings, binarize_channel, debounce, hysteresis_state, sample_noise


def schmitt_loop(values, on, off):
    """Reference: the textbook sample-by-sample Schmitt trigger."""
    state, out = False, []
    for v in values:
        if v > on:
            state = True
        elif v < off:
            state = False
        out.append(state)
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2, 2, allow_nan=False), min_size=2, max_size=200), st.floats(0, 1), st.floats(0, 1))
def test_vectorised_hysteresis_equals_the_sample_loop(values, a, b):
    on, off = max(a, b), min(a, b)
    values = np.array(values)
    assert np.array_equal(hysteresis_state(values, on, off), schmitt_loop(values, on, off))


def test_debounce_bridges_bounce_and_drops_blips_but_not_the_record_ends():
    touch = np.array([1, 1, 0, 0, 0, 0, 0, 1, 0, 1, 1, 1, 1, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1], dtype=bool)
    out = debounce(touch, min_touch=3, min_release=3)
    # Samples 7-13: a touch with a 1-sample bounce -> one touch from 7; the 1-sample touch at 18 is dropped;
    # the runs at both ends are incomplete and are kept as they are.
    expected = np.array([1, 1, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1], dtype=bool)
    assert np.array_equal(out, expected)


def square_contact(rate, n_cycles=40, period=0.75, duty=0.4, seed=0):
    """Rectangular force (1 in touch) with known onset/offset sample indices."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(n_cycles * period * rate)) / rate
    phase = (t / period) % 1.0
    force = (phase < duty).astype(float) * rng.uniform(0.8, 1.2)
    return t, force, rng


def edges(mask):
    d = np.diff(mask.astype(int))
    return np.flatnonzero(d == 1) + 1, np.flatnonzero(d == -1) + 1


def test_two_level_rule_is_invariant_to_offset_and_gain():
    # Reference property: the rule is defined on levels and spans, so a*x + b (a > 0) binarizes identically.
    t, force, rng = square_contact(100.0)
    x = force + rng.normal(0, 0.02, t.size)
    base = binarize_channel(x, 100.0, "thumb")
    for gain, offset in ((0.003, -5.0), (40.0, 1200.0)):
        other = binarize_channel(gain * x + offset, 100.0, "thumb")
        assert np.array_equal(base.touch, other.touch)
    assert base.rule == "two-level" and base.problem == ""


def test_two_level_rule_follows_drift_and_ignores_noise():
    rate = 100.0
    t, force, rng = square_contact(rate, n_cycles=80)
    truth_on, truth_off = edges(force > 0.5)
    drift = 0.6 * t / t[-1] + 0.2 * np.sin(2 * np.pi * t / 30.0)   # drift larger than a third of the span
    x = 2.0 + drift + 1.5 * force + rng.normal(0, 0.04, t.size)
    contact = binarize_channel(x, rate, "ring")
    on, off = edges(contact.touch)
    assert len(on) == len(truth_on) and len(off) == len(truth_off)   # no extra or missing touch
    assert np.abs(on - truth_on).max() <= 1 and np.abs(off - truth_off).max() <= 1
    # A fixed global threshold at the midpoint fails on the same signal: the drift matters.
    fixed = x > np.percentile(x, 50)
    assert len(edges(fixed)[0]) != len(truth_on) or np.abs(edges(fixed)[0] - truth_on).max() > 1


def test_contact_bounce_never_creates_extra_touches():
    rate = 200.0
    t, force, rng = square_contact(rate, n_cycles=30)
    truth_on, _ = edges(force > 0.5)
    bounced = force.copy()
    for on in truth_on:                       # 25 ms of lost contact 10 ms after each landing
        bounced[on + 2:on + 7] = 0.0
    contact = binarize_channel(bounced + rng.normal(0, 0.02, t.size), rate, "index")
    on, _ = edges(contact.touch)
    assert len(on) == len(truth_on)
    assert np.abs(on - truth_on).max() <= 1


def test_fsr_threshold_is_used_when_given():
    rate = 50.0
    t = np.arange(500) / rate
    x = 10 + 90 * np.clip(np.sin(2 * np.pi * t / 0.8), 0, None)     # kPa, half-sine touches
    contact = binarize_channel(x, rate, "thumb", threshold=55.0)
    assert contact.rule == "fsr_threshold"
    # Levels by hand: over half the cycle the force is at 10 (release level, the median of the rest);
    # the provisional touch samples (above 55) are 10 + 90 sin(9k deg), k = 4 ... 16, median at k = 7.
    assert contact.release_level == 10.0
    assert contact.touch_level == pytest.approx(10 + 90 * np.sin(np.radians(63)), abs=1e-9)
    half_band = 0.05 * 90 * np.sin(np.radians(63))  # hysteresis 0.05 of the span
    assert (contact.on_threshold, contact.off_threshold) == (pytest.approx(55.0 + half_band), pytest.approx(55.0 - half_band))
    # Reference: the sample-loop Schmitt trigger at the same thresholds (nothing here is short enough to debounce).
    assert np.array_equal(contact.touch, schmitt_loop(x, 55.0 + half_band, 55.0 - half_band))


@pytest.mark.parametrize("values, expected", [
    (np.full(1000, 3.3), "no touch/release contrast"),
    (np.random.default_rng(1).normal(1.0, 0.1, 1000), "no touch/release contrast"),
    (np.full(1000, np.nan), "no finite samples"),
])
def test_unusable_channels_are_reported_not_binarized(values, expected):
    contact = binarize_channel(values, 50.0, "middle")
    assert expected in contact.problem
    assert not contact.touch.any()


def test_nan_samples_are_invalid_release():
    t, force, _ = square_contact(100.0, n_cycles=10)
    x = force.copy()
    x[100:130] = np.nan
    contact = binarize_channel(x, 100.0, "thumb")
    assert not contact.valid[100:130].any() and contact.valid[:100].all()
    assert not contact.touch[100:130].any()


def test_sample_noise_matches_the_white_noise_sd():
    rng = np.random.default_rng(3)
    assert sample_noise(rng.normal(0, 0.5, 20000)) == pytest.approx(0.5, rel=0.05)
    # A ramp steeper than the noise (steps of 0.25) does not count as noise.
    ramp = np.linspace(0, 5000, 20000) + rng.normal(0, 0.05, 20000)
    assert sample_noise(ramp) == pytest.approx(0.05, rel=0.05)


@pytest.mark.parametrize("kwargs", [dict(level_fraction=0.02, hysteresis=0.05), dict(level_window_s=0),
                                    dict(min_touch_s=-1), dict(level_fraction=0.99)])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        BinarizeSettings(**kwargs)


def test_a_touch_cut_by_a_gap_is_incomplete_not_short():
    # 100 Hz, touches of 0.4 s; a gap starts 50 ms after a landing: the 5 samples before it stay a touch.
    t, force, _ = square_contact(100.0, n_cycles=20, period=1.0, duty=0.4)
    on = edges(force > 0.5)[0][5]
    x = force.copy()
    x[on + 5:on + 60] = np.nan
    contact = binarize_channel(x, 100.0, "index", BinarizeSettings(min_touch_s=0.08))
    assert contact.touch[on:on + 5].all()
    assert np.array_equal(edges(contact.touch)[0], edges(force > 0.5)[0])


def test_settings_at_their_limits():
    BinarizeSettings(level_fraction=0.1, hysteresis=0.0, min_touch_s=0.0, min_release_s=0.0)
    BinarizeSettings(level_window_s=0.5, min_contrast=0.5)  # positive, not at least 1
    for bad in (dict(hysteresis=0.1), dict(level_fraction=0.95), dict(hysteresis=-0.01), dict(min_contrast=0.0),
                dict(level_window_s=-1.0), dict(min_release_s=-0.01)):
        with pytest.raises(ValueError):
            BinarizeSettings(**{"level_fraction": 0.1, "hysteresis": 0.05, **bad})


def test_debounce_limits_by_hand():
    # Inner release of exactly min_release samples is kept, one shorter is bridged; likewise touches.
    touch = np.array([1, 1, 0, 0, 1, 1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1], bool)
    out = debounce(touch, min_touch=2, min_release=2)
    assert out.astype(int).tolist() == [1, 1, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1]
    assert debounce(touch, 0, 0).tolist() == touch.tolist()
    # Short runs second from either end are inner too: bridged / dropped.
    touch = np.array([1, 1, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1], bool)
    assert debounce(touch, 2, 2).astype(int).tolist() == [1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1]


def test_hysteresis_state_by_hand():
    values = np.array([0.0, 0.6, 0.5, 0.45, 0.3, 0.2, 0.5, 0.7, 0.4, 0.5])
    # on above 0.55, off below 0.35 (at a threshold: no change).
    assert hysteresis_state(values, 0.55, 0.35).astype(int).tolist() == [0, 1, 1, 1, 0, 0, 0, 1, 1, 1]
    assert hysteresis_state(np.array([0.55, 0.35]), 0.55, 0.35).tolist() == [False, False]


def test_level_and_noise_of_degenerate_input():
    from pipeline.binarize import _level

    assert sample_noise(np.array([1.0])) == 0.0 and np.isnan(_level(np.full(3, np.nan)))
    assert _level(np.array([np.nan, 1.0, 3.0, 2.0])) == 2.0


def test_two_level_hysteresis_holds_a_touch_through_a_dip_and_drops_a_blip():
    # Release 0, touch 1 at 100 Hz: off at 0.05, on at 0.15 of the span. A dip to 0.1 inside a touch
    # (between the thresholds) does not release; a 3-sample blip to 1 inside a release (< 8 samples) is no touch.
    rng = np.random.default_rng(4)
    x = np.tile(np.r_[np.zeros(40), np.ones(40)], 10)
    x[80 + 40 + 10:80 + 40 + 30] = 0.1        # a 20-sample dip inside the second touch (120-160)
    x[40 * 6 + 10:40 * 6 + 13] = 1.0          # a blip inside the fourth release
    x = x + rng.normal(0, 0.005, x.size)
    contact = binarize_channel(x, 100.0, "thumb")
    on, off = edges(contact.touch)
    assert on.tolist() == [40 + 80 * k for k in range(10)] and off.tolist() == [80 + 80 * k for k in range(9)]
    assert contact.noise == pytest.approx(0.005, rel=0.2)


def test_constant_and_nearly_empty_channels():
    constant = binarize_channel(np.full(50, 2.0), 50.0, "x")
    assert constant.noise == 0.0 and constant.release_level == 2.0 and "constant at 2" in constant.problem
    two = binarize_channel(np.array([np.nan, 1.0, 2.0, np.nan]), 50.0, "x")
    assert two.problem != "no finite samples" and two.valid.tolist() == [False, True, True, False]
    assert binarize_channel(np.array([np.nan, 1.0, np.nan]), 50.0, "x").problem == "no finite samples"
