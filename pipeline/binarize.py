"""Touch / release per FSR channel (thesis Ch. 4.2.3: "binarizing at a certain threshold").

The recording's ``fsr_threshold`` is used where given.  Otherwise each channel
gets its own data-driven two-level rule, because the raw signals differ per
finger in offset, gain, noise and slow drift:

1. Provisional split: within a sliding window of ``level_window_s`` (several
   cycles), the 5th and 95th percentiles bracket the two levels; samples above
   their midpoint are provisionally "touch".
2. Levels: the release level is the sliding median of the provisional release
   samples, the touch level the sliding median of the provisional touch
   samples.  Medians of each state, not extremes, so a peaky force profile or
   a sloping swing level does not move them; sliding, so drift is followed.
3. Thresholds: touch begins above ``release + (level_fraction + hysteresis) x span``
   and ends below ``release + (level_fraction - hysteresis) x span``, span =
   touch level - release level.  The default fraction sits just above the
   release level: contact is force leaving the unloaded baseline, the
   footswitch convention (it reproduces PhysioNet gaitndd's stance times).
4. Debounce: releases shorter than ``min_release_s`` inside a touch are bridged
   (contact bounce), then touches shorter than ``min_touch_s`` are dropped, so
   neither bounce nor noise creates extra touches.  Touches and releases cut
   by the record's ends or by a gap are incomplete and kept as they are.

A window holding only one state (a finger resting for seconds) would see its
noise as two levels; the span is therefore floored at half the channel's
median span.  A channel whose span is not clearly above its noise is reported
as unusable (never touching) rather than binarized into noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .settings import BinarizeSettings


@dataclass(frozen=True)
class ChannelContact:
    """One channel binarized: ``touch`` per sample, ``valid`` where the sample was finite."""

    channel: str
    touch: np.ndarray
    valid: np.ndarray
    rule: str                     # "fsr_threshold" or "two-level"
    on_threshold: float           # median over the record (thresholds slide with drift)
    off_threshold: float
    release_level: float
    touch_level: float
    noise: float
    problem: str = ""             # non-empty where the channel could not be binarized


def _rolling(values: np.ndarray, window: int, how: str, q: float = 0.5) -> np.ndarray:
    rolling = pd.Series(values).rolling(window, center=True, min_periods=1)
    result = rolling.quantile(q) if how == "quantile" else rolling.median()
    # Stretches without a sample of one state take the nearest estimate.
    return result.interpolate(limit_direction="both").to_numpy()


def _level(values: np.ndarray) -> float:
    """Median over the record of a sliding level (NaN where the state never occurs)."""
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else float("nan")


def sample_noise(values: np.ndarray) -> float:
    """Robust noise SD from successive differences (MAD / 0.6745 / sqrt 2); steps barely move it."""
    diffs = np.diff(values[np.isfinite(values)])
    if diffs.size == 0:
        return 0.0
    return float(np.median(np.abs(diffs - np.median(diffs))) / 0.6745 / np.sqrt(2.0))


def hysteresis_state(values: np.ndarray, on: np.ndarray | float, off: np.ndarray | float) -> np.ndarray:
    """Touch after a sample above ``on`` until a sample below ``off`` (vectorised Schmitt trigger)."""
    above, below = values > on, values < off
    last = np.where(above | below, np.arange(values.size), -1)
    last = np.maximum.accumulate(last)
    return np.where(last >= 0, above[np.maximum(last, 0)], False)


def _runs(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start index, length and value of each run of equal values."""
    change = np.flatnonzero(np.diff(state.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [state.size]]))
    return starts, lengths, state[starts]


def debounce(touch: np.ndarray, min_touch: int, min_release: int) -> np.ndarray:
    """Bridge releases shorter than ``min_release`` samples inside a touch, then drop short touches.

    Runs at the record's ends are left alone: they are incomplete, not short.
    """
    touch = touch.copy()
    for value, shortest in ((False, min_release), (True, min_touch)):
        starts, lengths, values = _runs(touch)
        inner = (np.arange(starts.size) > 0) & (np.arange(starts.size) < starts.size - 1)
        short = inner & (values == value) & (lengths < shortest)
        for start, length in zip(starts[short], lengths[short]):
            touch[start:start + length] = not value
    return touch


def binarize_channel(values: np.ndarray, rate_hz: float, channel: str,
                     settings: BinarizeSettings = BinarizeSettings(),
                     threshold: float | None = None) -> ChannelContact:
    """Touch/release of one channel; NaN samples are release and not ``valid``."""
    values = np.asarray(values, dtype=float)
    valid = np.isfinite(values)
    empty = np.zeros(values.size, dtype=bool)
    if valid.sum() < 2:
        return ChannelContact(channel, empty, valid, "none", np.nan, np.nan, np.nan, np.nan, np.nan,
                              "no finite samples")
    if np.nanmin(values) == np.nanmax(values):
        # Said plainly: the level rule below would report a span of NaN (no sample above the release level).
        return ChannelContact(channel, empty, valid, "none", np.nan, np.nan, float(np.nanmin(values)), np.nan, 0.0,
                              f"no touch/release contrast: constant at {np.nanmin(values):.4g} over the whole run (a stuck or "
                              "disconnected sensor?), treated as never touching")
    filled = pd.Series(values).interpolate(limit_direction="both").to_numpy()
    noise = sample_noise(values)
    window = max(3, int(round(settings.level_window_s * rate_hz)) | 1)
    low = _rolling(filled, window, "quantile", 0.05)
    high = _rolling(filled, window, "quantile", 0.95)
    band = np.maximum(high - low, 0.5 * np.median(high - low))
    provisional = filled > low + 0.5 * band
    release_level = _rolling(np.where(provisional, np.nan, filled), window, "median")
    touch_level = _rolling(np.where(provisional, filled, np.nan), window, "median")
    span = touch_level - release_level
    median_span = _level(span)

    if not median_span > settings.min_contrast * noise:
        return ChannelContact(channel, empty, valid, "none", np.nan, np.nan,
                              _level(release_level), _level(touch_level), noise,
                              f"no touch/release contrast (span {median_span:.4g} vs noise {noise:.4g}): "
                              "constant or noise-only channel, treated as never touching")
    if threshold is not None:
        # The lab's threshold; the hysteresis band scales with the channel's span.
        rule = "fsr_threshold"
        on, off = threshold + settings.hysteresis * median_span, threshold - settings.hysteresis * median_span
    else:
        rule = "two-level"
        span = np.maximum(span, 0.5 * median_span)
        on = release_level + (settings.level_fraction + settings.hysteresis) * span
        off = release_level + (settings.level_fraction - settings.hysteresis) * span
    touch = hysteresis_state(filled, on, off) & valid
    # Debounce each stretch of finite samples on its own: a touch cut by a gap is incomplete, not short.
    min_touch, min_release = int(round(settings.min_touch_s * rate_hz)), int(round(settings.min_release_s * rate_hz))
    starts, lengths, finite = _runs(valid)
    for start, length in zip(starts[finite], lengths[finite]):
        touch[start:start + length] = debounce(touch[start:start + length], min_touch, min_release)
    return ChannelContact(channel, touch, valid, rule, float(np.median(on)), float(np.median(off)),
                          _level(release_level), _level(touch_level), noise)
