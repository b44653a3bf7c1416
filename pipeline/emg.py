"""Surface-EMG processing chains, any sampling rate, any number of channels.

Two chains, chosen by name:

``thesis``
    The chain of the thesis' Ch. 3.3.3: zero-phase Butterworth low-pass of the
    raw signal at 30 Hz, then full-wave rectification.
``seniam``
    The conventional SENIAM/pyemgpipeline chain: zero-phase Butterworth
    band-pass (20–450 Hz), full-wave rectification, zero-phase Butterworth
    low-pass envelope (6 Hz).

Both remove each segment's mean first (the DC offset of the amplifier), as
pyemgpipeline does.  ``filter_order`` is the order of the designed Butterworth
filter, which is run forward and backward (``scipy.signal.sosfiltfilt``): zero
phase, the magnitude response squared, so the effective order is doubled.
pyemgpipeline's ``bf_order``/``le_order`` count the effective order instead
(its 4 is our 2).

NaN samples (gaps, non-finite values) never smear into their neighbours: each
channel's finite stretches are filtered separately; a stretch too short to
filter comes out as NaN.  Channels are filtered one at a time even when they
have no NaN: one 2-D ``sosfiltfilt`` over all channels gives the same numbers
but measured 1.3x slower on bench/emg_bench.py's 4 channels x 60 s at 2 kHz
(likely cache: one channel's arrays stay in cache through the filter's passes).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from .errors import Defect, InputError
from .settings import EmgChain

def _check_cutoffs(chain: EmgChain, rate_hz: float, source: str) -> None:
    nyquist = rate_hz / 2
    too_high = [c for c in chain.cutoffs_hz() if c >= nyquist]
    if too_high:
        raise InputError(Defect(source, "EMG filter",
                                f"cut-off {too_high[0]:g} Hz of the {chain.emg_chain!r} chain is at or above the Nyquist "
                                f"frequency {nyquist:g} Hz of the {rate_hz:g} Hz signal: expected a cut-off below "
                                f"{nyquist:g} Hz (lower it in params or record at a higher rate)"))


@dataclass(frozen=True)
class _ZeroPhase:
    """One Butterworth filter, run forward and backward exactly as ``scipy.signal.sosfiltfilt``
    (odd extension of ``edge`` samples, initial states ``zi`` scaled by the first sample), with
    the design and ``sosfilt_zi`` done once instead of per call: sosfiltfilt's own checks and
    copies cost as much as the filtering on a run's channel (bench/emg_bench.py)."""

    sos: np.ndarray
    zi: np.ndarray
    edge: int

    def __call__(self, x: np.ndarray) -> np.ndarray:
        edge = self.edge
        extended = np.concatenate((2 * x[0] - x[edge:0:-1], x, 2 * x[-1] - x[-2:-(edge + 2):-1]))
        y, _ = sps.sosfilt(self.sos, extended, zi=self.zi * extended[0])
        y, _ = sps.sosfilt(self.sos, y[::-1], zi=self.zi * y[-1])
        return y[::-1][edge:-edge]

    @property
    def min_samples(self) -> int:
        """The shortest stretch it can filter (sosfiltfilt's default padding needs more than ``edge``)."""
        return self.edge + 1


@functools.lru_cache(maxsize=64)
def _butter(order: int, cutoff_hz: float | tuple[float, float], kind: str, rate_hz: float) -> _ZeroPhase:
    """A Butterworth design as second-order sections, once per (order, cut-off, kind, rate)."""
    sos = sps.butter(order, cutoff_hz, kind, fs=rate_hz, output="sos")
    taps = 2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    return _ZeroPhase(sos, sps.sosfilt_zi(sos), int(3 * taps))


def _filters(chain: EmgChain, rate_hz: float) -> tuple[_ZeroPhase, _ZeroPhase | None]:
    """The first filter (on the raw signal) and the envelope filter (after rectification), if any."""
    order, rate_hz = chain.filter_order, float(rate_hz)
    if chain.emg_chain == "thesis":
        return _butter(order, float(chain.thesis_lowpass_hz), "lowpass", rate_hz), None
    band = _butter(order, tuple(map(float, chain.seniam_band_hz)), "bandpass", rate_hz)
    envelope = _butter(order, float(chain.seniam_envelope_hz), "lowpass", rate_hz)
    return band, envelope


def finite_segments(column: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of finite samples."""
    finite = np.isfinite(column)
    if finite.all():  # the usual channel: no edge search over a copy of the whole run
        return [(0, finite.size)] if finite.size else []
    edges = np.diff(np.concatenate([[0], finite.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _process_segment(x: np.ndarray, chain: EmgChain, first: _ZeroPhase, envelope: _ZeroPhase | None) -> np.ndarray:
    if chain.remove_dc:
        x = x - x.mean()
    y = np.abs(first(x))
    if envelope is not None:
        y = envelope(y)
    return y


def process(data: np.ndarray, rate_hz: float, chain: EmgChain = EmgChain(), source: str = "EMG") -> np.ndarray:
    """Processed EMG, same shape as ``data`` ((samples,) or (samples, channels)).

    ``source`` names the file (and topic) in error messages.  Raises InputError
    for a cut-off at or above Nyquist, or when no channel has a finite stretch
    long enough to filter.
    """
    data = np.asarray(data, dtype=float)
    if data.ndim not in (1, 2):
        raise InputError(Defect(source, "EMG", f"expected samples or samples x channels, got shape {data.shape}"))
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(Defect(source, "EMG", f"sampling rate {rate_hz!r}: expected a positive number of Hz"))
    _check_cutoffs(chain, rate_hz, source)
    first, envelope = _filters(chain, rate_hz)
    needed = max(first.min_samples, envelope.min_samples if envelope is not None else 0)
    columns = data.reshape(data.shape[0], -1)
    out = np.full(columns.shape, np.nan)
    longest = 0
    for c in range(columns.shape[1]):
        for start, stop in finite_segments(columns[:, c]):
            longest = max(longest, stop - start)
            if stop - start >= needed:
                out[start:stop, c] = _process_segment(columns[start:stop, c], chain, first, envelope)
    if longest < needed:
        raise InputError(Defect(source, "EMG",
                                f"signal too short to filter: the longest finite stretch has {longest} samples "
                                f"({longest / rate_hz:.4f} s at {rate_hz:g} Hz), the {chain.emg_chain!r} chain "
                                f"(order {chain.filter_order}) needs at least {needed}"))
    return out.reshape(data.shape)
