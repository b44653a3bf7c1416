"""Our EMG chain (``pipeline.emg.process``) against NeuroKit2 and pyemgpipeline on the same channels.

    .venv/bin/python bench/emg_bench.py [--quick] [--seconds S]

The signal: ``channels`` channels of surface-EMG-like noise (white noise under a
slowly bursting envelope, a DC offset and 50 Hz hum) at 2 kHz — the grasp
study's recorder rate.  Throughput is samples processed (all channels) per
second of CPU time of this process (all three are single-threaded here; CPU
time, not wall time, since the machine is shared), the best of several
alternating repeats.

- ``emg_vs_pyemgpipeline``: the SENIAM chain (DC removal, band-pass 20–450 Hz,
  rectification, 6 Hz envelope) in both, with equal filters: pyemgpipeline's
  order 4 counts forward-backward passes, so it is our design order 2.  The two
  outputs agree (checked below, as tests/test_emg.py does), so this is the
  same work done two ways.  pyemgpipeline takes all channels at once too.
- ``emg_vs_neurokit2``: ``nk.emg_process`` (its default clean: 100 Hz
  high-pass + powerline filter, amplitude envelope, onset detection) one
  channel at a time — NeuroKit2 takes one signal per call — against our
  SENIAM chain on the whole samples x channels array.  The chains are not
  identical (NeuroKit2 also detects activations), which is the comparison a
  user choosing between the two makes.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
from pyemgpipeline.processors import BandpassFilter, DCOffsetRemover, FullWaveRectifier, LinearEnvelope

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import best_of  # noqa: E402

from pipeline.emg import EmgChain, process  # noqa: E402

RATE_HZ = 2000.0
# pyemgpipeline's order 4 (effective, forward-backward) is our design order 2.
CHAIN = EmgChain("seniam", filter_order=2, seniam_band_hz=(20.0, 450.0), seniam_envelope_hz=6.0)


def synthetic_emg(seconds: float, channels: int, seed: int = 0) -> np.ndarray:
    """samples x channels of bursting EMG-like noise, in mV."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    envelope = 0.01 + 0.2 * np.clip(np.sin(2 * np.pi * 0.3 * t[:, None] + rng.uniform(0, 6, channels)), 0, None)
    emg = envelope * rng.normal(size=(t.size, channels))
    return emg + rng.uniform(-0.03, 0.03, channels) + 0.004 * np.sin(2 * np.pi * 50 * t)[:, None]


def ours(emg: np.ndarray) -> np.ndarray:
    return process(emg, RATE_HZ, CHAIN)


def pyemgpipeline_chain(emg: np.ndarray) -> np.ndarray:
    x = DCOffsetRemover().apply(emg)
    x = BandpassFilter(RATE_HZ, bf_order=4, bf_cutoff_fq_lo=20, bf_cutoff_fq_hi=450).apply(x)
    x = FullWaveRectifier().apply(x)
    return LinearEnvelope(RATE_HZ, le_order=4, le_cutoff_fq=6).apply(x)


def neurokit2_per_channel(emg: np.ndarray) -> None:
    import neurokit2 as nk  # imported here: it takes seconds, and only this entry needs it

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # nk warns about short activations on noise
        for c in range(emg.shape[1]):
            nk.emg_process(emg[:, c], sampling_rate=int(RATE_HZ))


def entry(name: str, samples: int, ours, baseline: str, theirs) -> dict:
    value, baseline_value = samples / ours.cpu_s / 1e6, samples / theirs.cpu_s / 1e6
    return {"name": name, "value": value, "unit": "M samples/s", "baseline": baseline,
            "baseline_value": baseline_value, "ratio": value / baseline_value}


def measure_pyemgpipeline(seconds: float, channels: int = 4, repeats: int = 5) -> dict:
    if seconds < 6:
        raise ValueError(f"the pyemgpipeline comparison needs at least 6 s of signal, got {seconds:g}")
    emg = synthetic_emg(seconds, channels)
    inner = slice(4000, -4000)  # 2 s away from the two padding conventions at the ends
    difference = np.max(np.abs(ours(emg)[inner] - pyemgpipeline_chain(emg)[inner])) / np.max(np.abs(ours(emg)))
    if difference > 1e-3:
        raise AssertionError(f"our SENIAM envelope differs from pyemgpipeline's by {difference:.2e} of its peak")
    mine, theirs = best_of([lambda: ours(emg), lambda: pyemgpipeline_chain(emg)], repeats)
    return entry("emg_vs_pyemgpipeline", emg.size, mine,
                 f"pyemgpipeline processors, same SENIAM chain ({channels} ch x {seconds:g} s at 2 kHz)", theirs)


def measure_neurokit2(seconds: float, channels: int = 4, repeats: int = 3) -> dict:
    emg = synthetic_emg(seconds, channels)
    neurokit2_per_channel(emg[:4000])  # the import and first-call set-up, not timed
    mine, theirs = best_of([lambda: ours(emg), lambda: neurokit2_per_channel(emg)], repeats)
    return entry("emg_vs_neurokit2", emg.size, mine,
                 f"neurokit2 emg_process per channel ({channels} ch x {seconds:g} s at 2 kHz)", theirs)


def measure(quick: bool = False, seconds: float | None = None) -> list[dict]:
    seconds = seconds or (60.0 if quick else 300.0)
    return [measure_neurokit2(seconds), measure_pyemgpipeline(seconds)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="60 s of signal instead of 300 s")
    parser.add_argument("--seconds", type=float, default=None, help="seconds of 2 kHz signal per channel")
    args = parser.parse_args()
    for e in measure(args.quick, args.seconds):
        print(f"{e['name']:24s} ours {e['value']:8.2f} {e['unit']}  baseline {e['baseline_value']:8.2f}  "
              f"ratio {e['ratio']:.2f}  ({e['baseline']})")


if __name__ == "__main__":
    main()
