"""EMG chains on analytic signals and real recordings.

References: the Butterworth magnitude response (zero-phase: |H(f)|^2, one half at the
cut-off), pyemgpipeline's envelope on the same signal and settings (a named second
implementation), and the real files tests/data/uci-emg-lower-limb (4 channels,
1 kHz, mV) and tests/data/biosppy-emg-example (1 kHz ADC counts).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pyemgpipeline.processors import (BandpassFilter, DCOffsetRemover, FullWaveRectifier, LinearEnvelope)

from pipeline.emg import EmgChain, finite_segments, process
from pipeline.errors import InputError

DATA = Path(__file__).parent / "data"  # copies of ../shared/data (tests/data/*/SOURCE.md)


def uci(name: str) -> np.ndarray:
    """The four EMG columns (RF, BF, VM, ST) of a UCI lower-limb file; ragged tail rows dropped."""
    table = np.genfromtxt(DATA / "uci-emg-lower-limb" / name, delimiter="\t", skip_header=7)
    emg = table[:, :4]
    return emg[np.isfinite(emg).all(axis=1)]


def biosppy() -> np.ndarray:
    return np.loadtxt(DATA / "biosppy-emg-example" / "emg_1.txt", comments="#")


def test_thesis_chain_passes_slow_and_halves_power_at_the_cutoff():
    rate = 1000.0
    t = np.arange(20000) / rate
    middle = slice(5000, 15000)
    chain = EmgChain("thesis", remove_dc=False)
    slow = process(np.sin(2 * np.pi * 3 * t), rate, chain)
    np.testing.assert_allclose(slow[middle], np.abs(np.sin(2 * np.pi * 3 * t))[middle], atol=1e-3)
    # Zero phase: forward-backward squares the magnitude, so the cut-off sine keeps amplitude 1/2.
    at_cutoff = process(np.sin(2 * np.pi * 30 * t), rate, chain)
    assert at_cutoff[middle].max() == pytest.approx(0.5, abs=0.01)
    fast = process(np.sin(2 * np.pi * 200 * t), rate, chain)
    # |H|^2 of a digital (bilinear) 4th-order Butterworth: 1 / (1 + (tan(pi f/fs) / tan(pi fc/fs))^(2N)).
    gain = 1 / (1 + (np.tan(np.pi * 200 / rate) / np.tan(np.pi * 30 / rate)) ** (2 * 4))
    assert fast[middle].max() == pytest.approx(gain, rel=0.05)


def test_dc_offset_is_removed_before_rectification():
    rate = 1000.0
    t = np.arange(5000) / rate
    x = 0.2 * np.sin(2 * np.pi * 5 * t)
    with_offset = process(x + 3.0, rate)
    np.testing.assert_allclose(with_offset, process(x, rate), atol=1e-9)


@pytest.mark.parametrize("name", ["5Nmar.txt", "5Nsen.txt"])
@pytest.mark.parametrize("chain", ["thesis", "seniam"])
def test_both_chains_run_multichannel_on_uci_lower_limb(name, chain):
    emg = uci(name)
    assert emg.shape[1] == 4
    out = process(emg, 1000.0, EmgChain(chain), source=name)
    assert out.shape == emg.shape and np.isfinite(out).all()
    assert (out >= 0).all() if chain == "thesis" else True
    # Channels are independent: each equals its own single-channel result.
    for c in range(4):
        np.testing.assert_allclose(out[:, c], process(emg[:, c], 1000.0, EmgChain(chain)), rtol=1e-12, atol=1e-15)


def _pyemgpipeline_envelope(x: np.ndarray, rate: float) -> np.ndarray:
    x = DCOffsetRemover().apply(x)
    x = BandpassFilter(rate, bf_order=4, bf_cutoff_fq_lo=20, bf_cutoff_fq_hi=450).apply(x)
    x = FullWaveRectifier().apply(x)
    return LinearEnvelope(rate, le_order=4, le_cutoff_fq=6).apply(x)


@pytest.mark.parametrize("source", ["uci", "biosppy"])
def test_seniam_envelope_agrees_with_pyemgpipeline(source):
    signal = uci("5Nsen.txt") if source == "uci" else biosppy()[:, None]
    # pyemgpipeline's order 4 is the effective (forward-backward) order: our design order 2.
    ours = process(signal, 1000.0, EmgChain("seniam", filter_order=2, seniam_band_hz=(20.0, 450.0),
                                            seniam_envelope_hz=6.0))
    theirs = _pyemgpipeline_envelope(signal, 1000.0)
    for c in range(signal.shape[1]):
        r = np.corrcoef(ours[:, c], theirs[:, c])[0, 1]
        assert r >= 0.99, (source, c, r)
        inner = slice(2000, -2000)  # away from the two padding conventions at the ends
        np.testing.assert_allclose(ours[inner, c], theirs[inner, c], rtol=1e-3, atol=1e-4 * theirs[:, c].max())


def test_both_chains_run_on_biosppy_counts_as_channels():
    counts = biosppy()
    two = np.column_stack([counts, counts[::-1]])  # the recording and its time reversal as two channels
    for chain in ("thesis", "seniam"):
        out = process(two, 1000.0, EmgChain(chain))
        assert out.shape == two.shape and np.isfinite(out).all()
        # Zero phase: reversing time commutes with forward-backward filtering (away from the padded ends).
        inner = slice(1000, -1000)
        np.testing.assert_allclose(out[::-1, 1][inner], out[inner, 0], rtol=1e-6, atol=1e-9 * out.max())
    envelope = process(counts, 1000.0, EmgChain("seniam"))
    # Clear bursts separated by rest (SOURCE.md): the busiest 1 % an order of magnitude above the median.
    assert np.percentile(envelope, 99) > 10 * np.median(envelope)


def test_nan_stretches_do_not_smear_into_neighbours():
    emg = uci("5Nsen.txt")[:, :2].copy()
    emg[6000:6200, 0] = np.nan
    out = process(emg, 1000.0)
    assert np.isnan(out[6000:6200, 0]).all()
    assert np.isfinite(out[:6000, 0]).all() and np.isfinite(out[6200:, 0]).all()
    # Each side equals that stretch processed alone; the other channel is untouched.
    np.testing.assert_allclose(out[:6000, 0], process(emg[:6000, 0], 1000.0), rtol=1e-12)
    np.testing.assert_allclose(out[6200:, 0], process(emg[6200:, 0], 1000.0), rtol=1e-12)
    np.testing.assert_allclose(out[:, 1], process(emg[:, 1], 1000.0), rtol=1e-12)


def test_a_stretch_too_short_to_filter_is_nan_not_an_error():
    x = np.sin(np.arange(3000) / 7.0)
    x[1000], x[1005] = np.nan, np.nan  # four finite samples between two NaNs
    out = process(x, 1000.0)
    assert np.isnan(out[1000:1006]).all() and np.isfinite(out[:1000]).all() and np.isfinite(out[1006:]).all()


def test_finite_segments():
    assert finite_segments(np.array([np.nan, 1, 2, np.nan, np.inf, 3])) == [(1, 3), (5, 6)]


def test_cutoff_at_or_above_nyquist_is_an_input_error_naming_the_file():
    x = np.random.default_rng(0).normal(size=4000)
    with pytest.raises(InputError) as caught:
        process(x, 800.0, EmgChain("seniam"), source="sub-A_run-01.mcap: /emg")
    message = str(caught.value)
    assert "sub-A_run-01.mcap" in message and "450 Hz" in message and "Nyquist frequency 400 Hz" in message
    with pytest.raises(InputError, match="Nyquist"):
        process(x, 60.0, EmgChain("thesis"))  # 30 Hz is exactly Nyquist at 60 Hz
    process(x, 61.0, EmgChain("thesis"))  # just below: fine


def test_too_short_signal_is_an_input_error_saying_what_was_expected():
    with pytest.raises(InputError) as caught:
        process(np.ones((10, 2)), 1000.0, source="short.mcap: /emg")
    message = str(caught.value)
    assert "short.mcap" in message and "too short" in message and "needs at least" in message


@pytest.mark.parametrize("bad", [dict(emg_chain="rms"), dict(filter_order=0), dict(seniam_band_hz=(450.0, 20.0)),
                                 dict(seniam_band_hz=(20.0, 20.0)), dict(seniam_band_hz=(0.0, 450.0)),
                                 dict(thesis_lowpass_hz=0.0), dict(seniam_envelope_hz=0.0)])
def test_invalid_chain_settings_are_refused(bad):
    with pytest.raises(ValueError):
        EmgChain(**bad)


@pytest.mark.parametrize("edge", [dict(filter_order=1), dict(seniam_band_hz=(1e-3, 2e-3)),
                                  dict(thesis_lowpass_hz=1e-3, seniam_envelope_hz=1e-3)])
def test_chain_settings_just_inside_their_limits_are_accepted(edge):
    assert EmgChain(**edge)


def test_describe_states_each_chains_steps_order_and_cutoffs():
    """The ISEK items, written out by hand for both chains (what the Methods paragraph prints)."""
    thesis = EmgChain("thesis").describe()
    assert thesis["steps"] == ["DC offset removal (segment mean)", "Butterworth low-pass 30 Hz",
                               "full-wave rectification"]
    assert (thesis["chain"], thesis["design_order"], thesis["effective_order"]) == ("thesis", 4, 8)
    assert thesis["cutoffs_hz"] == [30.0] and thesis["remove_dc"] is True
    seniam = EmgChain("seniam", filter_order=2, remove_dc=False).describe()
    assert seniam["steps"] == ["Butterworth band-pass 20-450 Hz", "full-wave rectification",
                               "Butterworth low-pass envelope 6 Hz"]
    assert (seniam["design_order"], seniam["effective_order"], seniam["cutoffs_hz"]) == (2, 4, [20.0, 450.0, 6.0])
    assert "sosfiltfilt" in seniam["filter"] and seniam["remove_dc"] is False


def test_any_rate_works():
    rng = np.random.default_rng(2)
    for rate in (100.0, 512.0, 2000.0):  # 100 Hz is the thesis' own sampling rate
        out = process(rng.normal(size=(int(5 * rate), 3)), rate, EmgChain("thesis"))
        assert out.shape == (int(5 * rate), 3) and np.isfinite(out).all()


def _sosfiltfilt_reference(data: np.ndarray, rate: float, chain: EmgChain) -> np.ndarray:
    """The chain written out with scipy's own design and ``sosfiltfilt``, one channel's finite stretch at a time."""
    from scipy import signal as sps

    order = chain.filter_order
    if chain.emg_chain == "thesis":
        first, envelope = sps.butter(order, chain.thesis_lowpass_hz, "lowpass", fs=rate, output="sos"), None
    else:
        first = sps.butter(order, chain.seniam_band_hz, "bandpass", fs=rate, output="sos")
        envelope = sps.butter(order, chain.seniam_envelope_hz, "lowpass", fs=rate, output="sos")
    out = np.full(data.shape, np.nan)
    for c in range(data.shape[1]):
        finite = np.isfinite(data[:, c])
        edges = np.flatnonzero(np.diff(np.concatenate([[False], finite, [False]]).astype(int)))
        for start, stop in zip(edges[::2], edges[1::2]):
            x = data[start:stop, c] - data[start:stop, c].mean()
            try:
                y = np.abs(sps.sosfiltfilt(first, x))
                out[start:stop, c] = sps.sosfiltfilt(envelope, y) if envelope is not None else y
            except ValueError:  # too short for sosfiltfilt's padding: NaN, as the chain promises
                pass
    return out


# Orders 1 and 3: an odd design has a first-order section, which changes sosfiltfilt's padding length.
@pytest.mark.parametrize("chain", [EmgChain("thesis"), EmgChain("seniam"), EmgChain("seniam", filter_order=2),
                                   EmgChain("thesis", filter_order=3), EmgChain("thesis", filter_order=1)],
                         ids=["thesis", "seniam", "seniam-order2", "thesis-order3", "thesis-order1"])
def test_chain_equals_scipy_sosfiltfilt_per_channel_and_stretch(chain):
    """Our zero-phase filter (design and initial states cached) against scipy.signal.sosfiltfilt itself,
    on the UCI recording with NaN stretches of several lengths cut into two of its channels."""
    emg = uci("5Nmar.txt")[:6000].copy()
    emg[1000:1010, 1] = np.nan          # a short gap
    emg[2000:2040, 2] = np.inf          # a non-finite stretch
    emg[2050:2070, 2] = np.nan          # leaves 10 finite samples between
    expected = _sosfiltfilt_reference(emg, 1000.0, chain)
    got = process(emg, 1000.0, chain)
    assert np.array_equal(np.isnan(got), np.isnan(expected))
    assert np.isfinite(got[:2000, 2]).all()
    # 10 samples: too short for every design here but order 1's (its padding is 6 samples).
    assert np.isnan(got[2040:2050, 2]).all() == (chain.filter_order > 1)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    # repeated calls reuse the cached design and must not change it
    np.testing.assert_allclose(process(emg, 1000.0, chain), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("chain", [EmgChain("thesis"), EmgChain("seniam", filter_order=3)], ids=["thesis", "seniam3"])
def test_shortest_filterable_stretch_is_scipys(chain):
    """A stretch is filtered exactly when scipy's sosfiltfilt accepts its length (longer than its padding)."""
    from scipy import signal as sps

    design = (sps.butter(chain.filter_order, chain.thesis_lowpass_hz, "lowpass", fs=1000.0, output="sos")
              if chain.emg_chain == "thesis" else
              sps.butter(chain.filter_order, chain.seniam_band_hz, "bandpass", fs=1000.0, output="sos"))
    accepted = []
    for length in range(5, 60):
        try:
            sps.sosfiltfilt(design, np.ones(length))
            accepted.append(length)
        except ValueError:
            pass
    shortest = accepted[0]
    x = np.random.default_rng(0).normal(size=400)
    x[100 + shortest:110 + shortest] = np.nan  # stretch 100 .. 100 + shortest - 1 is exactly the shortest
    x[99] = np.nan
    x[200 + shortest - 1:210 + shortest] = np.nan  # and one sample shorter
    x[199] = np.nan
    out = process(x, 1000.0, chain)
    assert np.isfinite(out[100:100 + shortest]).all()
    assert np.isnan(out[200:200 + shortest - 1]).all()


@pytest.mark.parametrize("rate", [0.0, -1000.0, np.nan, np.inf])
def test_a_rate_that_is_not_a_positive_number_is_an_input_error(rate):
    with pytest.raises(InputError, match="sampling rate"):
        process(np.zeros(1000), rate, source="x.mcap: /emg")


def test_data_of_more_than_two_dimensions_is_an_input_error():
    with pytest.raises(InputError, match="expected samples or samples x channels"):
        process(np.zeros((100, 2, 2)), 1000.0)


def test_the_longest_stretch_exactly_long_enough_is_filtered_and_none_is_reported_as_zero():
    from scipy import signal as sps

    design = sps.butter(4, 30.0, "lowpass", fs=1000.0, output="sos")
    needed = 3 * (2 * len(design) + 1) + 1  # sosfiltfilt's padlen + 1 (no first-order section)
    x = np.full(needed + 20, np.nan)
    x[5:5 + needed] = np.random.default_rng(1).normal(size=needed)
    assert np.isfinite(process(x, 1000.0)[5:5 + needed]).all()
    with pytest.raises(InputError, match="has 0 samples"):
        process(np.full(100, np.nan), 1000.0)


def test_a_rate_below_one_hertz_works_with_cutoffs_below_its_nyquist():
    out = process(np.sin(np.arange(200) * 0.01), 0.9, EmgChain("thesis", thesis_lowpass_hz=0.1))
    assert np.isfinite(out).all()


def test_too_short_is_judged_on_the_stretch_not_on_where_it_lies():
    x = np.full(300, np.nan)
    x[200:210] = 1.0  # ten finite samples late in the record
    with pytest.raises(InputError, match="the longest finite stretch has 10 samples"):
        process(x, 1000.0)
