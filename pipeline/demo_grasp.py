"""The grasp half of the demo study: grasp-and-lift runs as in the thesis' Ch. 3, with ground truth.

Six subjects (A-F), conditions ``rhythm`` and ``free``, masses 300/600/900 g,
two runs x 10 lifts per mass and condition.  Each run has a 6-axis force sensor
at 500 Hz and raw EMG of AbPB and AdP at 1 kHz (band-limited noise under an
envelope, a DC offset and mains hum).  The AbPB burst before contact grows with
mass in ``rhythm`` only (the thesis' Table 3.2 finding); in ``free`` it does not.

Made hard on purpose: sensor offsets and slow drift, quantisation at the
sensor's resolution (Table 3.1), grip/load axes and signs that differ between
subjects, touch bounce and chatter around the threshold at contact and release,
and designed QC exclusions (``QC_EXCLUSIONS``, plus ``DATA_DEFECT_EXCLUSIONS`` on request)
that the grasp stage must find.

Deterministic: every random draw comes from ``numpy.random.default_rng`` seeded
by (seed, subject, condition, run); times start at a fixed base, no wall clock.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal as sps

from .layout import run_path
from .rawio import FORCE_CHANNELS, RunWriter

SUBJECTS = ("A", "B", "C", "D", "E", "F")
CONDITIONS = ("rhythm", "free")
MASSES_G = (300, 600, 900)
RUNS_PER_MASS = 2
LIFTS_PER_RUN = 10
FORCE_RATE_HZ = 500.0
EMG_RATE_HZ = 1000.0
MUSCLES = ("AbPB", "AdP")
GRAVITY = 9.81
FRICTION_COEFFICIENT = 0.7  # cotton-covered grip surfaces (thesis Ch. 3.3.2)
T0_BASE_NS = 1_700_000_000_000_000_000
BLOCK_S = 0.1
# Sensor resolution per force axis (thesis Table 3.1), N.
RESOLUTION_N = {"x": 0.0323, "y": 0.0323, "z": 0.098}
EMG_STEP_MV = 0.0001
EMG_RAIL_MV = 2.5

# How each subject's sensor is mounted: (grip axis, its sign, load axis, its sign).
MOUNTING = {
    "A": ("x", 1, "z", 1), "B": ("y", -1, "z", 1), "C": ("x", -1, "y", 1),
    "D": ("z", 1, "x", -1), "E": ("y", 1, "x", 1), "F": ("x", 1, "z", -1),
}
# Pre-contact AbPB burst amplitude relative to 300 g, per subject, rhythm condition
# (patterned after Table 3.2: some adjacent pairs hardly differ, 300-900 always does).
RHYTHM_GAIN = {
    "A": (1.0, 1.05, 1.8), "B": (1.0, 1.3, 1.6), "C": (1.0, 1.6, 1.8),
    "D": (1.0, 1.5, 2.1), "E": (1.0, 1.4, 1.9), "F": (1.0, 1.1, 1.7),
}
# Subjects whose EMG recorder starts a little after the force sensor (s).
EMG_LAG_S = {"C": 0.002, "E": 0.003}


@dataclass(frozen=True)
class Exclusion:
    """A designed QC problem: which lift, which muscles, what the stage must call it."""

    subject: str
    condition: str
    run: int
    trial: int
    kind: str  # early_start | emg_gap | emg_null | emg_clip | force_gap
    muscles: tuple[str, ...]
    reason: str


# QC exclusions that are not defects of the raw data contract: the default demo validates clean.
QC_EXCLUSIONS = (
    Exclusion("B", "rhythm", 1, 1, "early_start", MUSCLES, "window before recording start"),
    Exclusion("E", "rhythm", 4, 3, "emg_clip", ("AdP",), "saturation"),
)
# Contract defects (lost blocks, null samples) that `fingergait run` tolerates by excluding the
# trials they touch; written only with data_defects=True, since `validate` rightly refuses them.
DATA_DEFECT_EXCLUSIONS = (
    Exclusion("C", "rhythm", 2, 5, "emg_gap", MUSCLES, "gap"),
    Exclusion("D", "free", 3, 7, "emg_null", ("AbPB",), "non-finite"),
    Exclusion("F", "rhythm", 5, 8, "force_gap", MUSCLES, "gap"),
)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _lift_profile(tau: np.ndarray, hold_load_n: float, ratio: float, bounce: bool, rng) -> tuple[np.ndarray, np.ndarray, float]:
    """Grip and load force of one lift, tau = time since first touch (s); also the release time."""
    grip = np.zeros_like(tau)
    start = 0.0
    if bounce:
        # The thumb touches, bounces off, and touches again 30-50 ms later.
        touch = (tau >= 0) & (tau < 0.02)
        grip[touch] = 0.35 * np.sin(np.pi * tau[touch] / 0.02)
        start = float(rng.uniform(0.05, 0.07))
    s = tau - start
    preload_n = float(rng.uniform(0.8, 1.4))
    hold_grip_n = ratio * hold_load_n
    load_start, load_rise = start + 0.12, float(rng.uniform(0.22, 0.3))
    unload_start = load_start + load_rise + float(rng.uniform(1.0, 1.2))
    release_start = unload_start + 0.3
    release_end = release_start + 0.15
    rising = s >= 0
    grip[rising] = preload_n * (1 - np.exp(-s[rising] / 0.03))
    loading = _smoothstep((tau - load_start) / load_rise)
    unloading = _smoothstep((tau - unload_start) / 0.3)
    load = hold_load_n * loading * (1 - unloading)
    # Grip follows load (with a peak at lift-off, as Johansson describes), then falls to a
    # light touch before the fingers open.
    overshoot = 0.15 * hold_grip_n * np.exp(-(((tau - load_start - load_rise) / 0.12) ** 2))
    grip = grip + (hold_grip_n - preload_n) * loading * (1 - unloading) + overshoot * (1 - unloading)
    grip = np.where(tau >= unload_start, grip - (preload_n - 0.5) * unloading, grip)
    opening = (tau >= release_start) & (tau < release_end)
    fraction = (tau[opening] - release_start) / (release_end - release_start)
    # Chatter: the fingers open unevenly, crossing the contact thresholds several times.
    grip[opening] = 0.5 * (1 - fraction) + 0.09 * np.sin(2 * np.pi * 40 * (tau[opening] - release_start))
    grip[tau >= release_end] = 0.0
    return np.clip(grip, 0.0, None), load, release_end


def _carrier(n: int, rng) -> np.ndarray:
    """Unit-RMS band-limited noise, the shape of surface EMG's spectrum."""
    sos = sps.butter(2, (15.0, 350.0), "bandpass", fs=EMG_RATE_HZ, output="sos")
    x = sps.sosfilt(sos, rng.standard_normal(n + 500))[500:]
    return x / x.std()


def _add_gaussian(envelope: np.ndarray, t: np.ndarray, amplitude: float, centre: float, width: float) -> None:
    """Add a Gaussian bump to ``envelope`` where it is not negligible (within 6 widths)."""
    lo, hi = np.searchsorted(t, [centre - 6 * width, centre + 6 * width])
    envelope[lo:hi] += amplitude * np.exp(-0.5 * ((t[lo:hi] - centre) / width) ** 2)


def _onsets(condition: str, first_onset_s: float, rng) -> np.ndarray:
    if condition == "rhythm":
        steps = 3.0 + rng.normal(0, 0.03, LIFTS_PER_RUN - 1)  # bell-paced
    else:
        steps = rng.uniform(2.8, 3.9, LIFTS_PER_RUN - 1)
    return first_onset_s + np.concatenate([[0.0], np.cumsum(steps)])


def _write_run(root: Path, subject: str, condition: str, run: int, mass_g: int, seed: int,
               exclusions: tuple[Exclusion, ...] = QC_EXCLUSIONS, encoding: str = "json") -> dict:
    s_index, c_index = SUBJECTS.index(subject), CONDITIONS.index(condition)
    rng = np.random.default_rng([seed, s_index, c_index, run])
    designed = [e for e in exclusions if (e.subject, e.condition, e.run) == (subject, condition, run)]
    kinds = {e.kind: e for e in designed}
    first_onset = 0.3 if "early_start" in kinds else float(rng.uniform(1.0, 1.4))
    onsets = _onsets(condition, first_onset, rng)
    duration = onsets[-1] + 2.9
    grip_axis, grip_sign, load_axis, load_sign = MOUNTING[subject]
    hold_load_n = mass_g / 1000 * GRAVITY / 2  # Eq. 3.1: each of two digits carries half the weight
    ratio = float(1.4 / FRICTION_COEFFICIENT * rng.uniform(0.95, 1.05))  # safety margin about 1.4

    # ---- force
    t_force = np.arange(int(duration * FORCE_RATE_HZ)) / FORCE_RATE_HZ
    grip = np.zeros_like(t_force)
    load = np.zeros_like(t_force)
    releases = []
    for onset in onsets:
        near = (t_force >= onset - 0.1) & (t_force < onset + 2.6)
        g, f, release = _lift_profile(t_force[near] - onset, hold_load_n, ratio, bool(rng.random() < 0.5), rng)
        grip[near] += g
        load[near] += f
        releases.append(onset + release)
    force = np.zeros((t_force.size, 6))
    axes = "xyz"
    force[:, axes.index(grip_axis)] = grip_sign * grip
    force[:, axes.index(load_axis)] = load_sign * load
    other = next(a for a in axes if a not in (grip_axis, load_axis))
    force[:, axes.index(other)] = 0.05 * grip  # cross-talk
    drift = rng.uniform(-0.05, 0.05, 3)[None, :] * t_force[:, None] / duration
    force[:, :3] += rng.uniform(-2.0, 2.0, 3)[None, :] + drift + rng.normal(0, 0.02, (t_force.size, 3))
    force[:, 3:] = 0.01 * force[:, [1, 2, 0]] + rng.normal(0, 0.0002, (t_force.size, 3))
    for i, a in enumerate(axes):
        force[:, i] = np.round(force[:, i] / RESOLUTION_N[a]) * RESOLUTION_N[a]
    force[:, 3:] = np.round(force[:, 3:], 5)

    # ---- EMG
    lag = EMG_LAG_S.get(subject, 0.0)
    t_emg = lag + np.arange(int((duration - lag) * EMG_RATE_HZ)) / EMG_RATE_HZ
    gains = RHYTHM_GAIN[subject] if condition == "rhythm" else (1.0, 1.0, 1.0)
    base_burst_mv = 0.12 * (1 + 0.1 * s_index)
    abpb_env = np.full(t_emg.size, 0.008)
    bursts = []
    for onset, release in zip(onsets, releases):
        amplitude = base_burst_mv * gains[MASSES_G.index(mass_g)] * float(rng.lognormal(0, 0.2))
        bursts.append(amplitude)
        _add_gaussian(abpb_env, t_emg, amplitude, onset - 0.18, 0.09)
        _add_gaussian(abpb_env, t_emg, 0.5 * base_burst_mv, release + 0.1, 0.08)  # re-opening (C in Fig. 3.8)
    # AdP presses: its activity follows grip force (B in Fig. 3.8).
    adp_env = 0.008 + 0.02 * np.interp(t_emg, t_force, grip)
    emg = np.column_stack([abpb_env * _carrier(t_emg.size, rng), adp_env * _carrier(t_emg.size, rng)])
    emg += rng.uniform(-0.03, 0.03, 2)[None, :]  # amplifier DC offset
    emg += 0.004 * np.sin(2 * np.pi * 50 * t_emg + rng.uniform(0, 2 * np.pi))[:, None]  # mains hum
    emg += rng.normal(0, 0.003, emg.shape)
    emg = np.round(emg / EMG_STEP_MV) * EMG_STEP_MV
    emg_keep = np.ones(t_emg.size, dtype=bool)
    force_keep = np.ones(t_force.size, dtype=bool)
    for kind, e in kinds.items():
        onset = onsets[e.trial - 1]
        if kind == "emg_null":
            emg[(t_emg >= onset - 0.22) & (t_emg < onset - 0.2), MUSCLES.index("AbPB")] = np.nan
        elif kind == "emg_clip":
            emg[(t_emg >= onset - 0.2) & (t_emg < onset - 0.19), MUSCLES.index("AdP")] = EMG_RAIL_MV
        elif kind == "emg_gap":
            emg_keep &= ~((t_emg >= onset - 0.25) & (t_emg < onset - 0.2))
        elif kind == "force_gap":
            force_keep &= ~((t_force >= onset - 0.1) & (t_force < onset - 0.06))

    t0 = T0_BASE_NS + (s_index * 100 + c_index * 10 + run) * 600 * 1_000_000_000
    path = run_path(root, subject, "grasp", condition, run)
    with RunWriter(path, encoding=encoding) as writer:
        writer.metadata({"subject": subject, "task": "grasp", "condition": condition, "run": str(run),
                         "object_mass_g": str(mass_g), "grip_axis": grip_axis, "load_axis": load_axis})
        _write_blocks(writer, "/force", t0, FORCE_RATE_HZ, FORCE_CHANNELS, ("N",) * 3 + ("N*m",) * 3, force, force_keep)
        _write_blocks(writer, "/emg", t0 + int(round(lag * 1e9)), EMG_RATE_HZ, MUSCLES, ("mV", "mV"), emg, emg_keep)
    return {
        "subject": subject, "condition": condition, "run": run, "object_mass_g": mass_g,
        "file": path.relative_to(root).as_posix(),
        "grip_axis": grip_axis, "grip_sign": grip_sign, "load_axis": load_axis, "load_sign": load_sign,
        "emg_start_s": lag,
        "onsets_s": [round(float(o), 6) for o in onsets],
        "releases_s": [round(float(r), 6) for r in releases],
        "abpb_burst_mv": [round(b, 6) for b in bursts],
        "hold_load_n": round(hold_load_n, 6),
        "grip_load_ratio": round(ratio, 6),
    }


def _write_blocks(writer: RunWriter, topic: str, t0_ns: int, rate_hz: float, channels, units,
                  data: np.ndarray, keep: np.ndarray) -> None:
    """Consecutive blocks; a block with any sample not kept is dropped (a recorder's lost packet)."""
    per_block = int(round(BLOCK_S * rate_hz))
    for start in range(0, data.shape[0], per_block):
        if keep[start:start + per_block].all():
            writer.sample_block(topic, t0_ns + int(round(start * 1e9 / rate_hz)), rate_hz, channels, units,
                                data[start:start + per_block])


def _run_masses(subject: str, condition: str, seed: int) -> list[int]:
    """The order of masses over a condition's runs (each mass twice), shuffled per subject."""
    rng = np.random.default_rng([seed, SUBJECTS.index(subject), CONDITIONS.index(condition), 0])
    return [int(m) for m in rng.permutation(np.repeat(MASSES_G, RUNS_PER_MASS))]


def write(root: Path, seed: int, data_defects: bool = False, encoding: str = "json") -> dict:
    """Write every grasp run under ``root``; return the ground truth (JSON-serialisable).

    ``data_defects`` adds a lost EMG block, a null stretch and a lost force block,
    each inside one pre-contact window (contract defects the grasp stage must exclude).
    """
    root = Path(root)
    exclusions = QC_EXCLUSIONS + (DATA_DEFECT_EXCLUSIONS if data_defects else ())
    runs = []
    for subject in SUBJECTS:
        for condition in CONDITIONS:
            for run, mass in enumerate(_run_masses(subject, condition, seed), start=1):
                runs.append(_write_run(root, subject, condition, run, mass, seed, exclusions, encoding))
    return {
        "subjects": list(SUBJECTS),
        "conditions": list(CONDITIONS),
        "masses_g": list(MASSES_G),
        "muscles": list(MUSCLES),
        "force_rate_hz": FORCE_RATE_HZ,
        "emg_rate_hz": EMG_RATE_HZ,
        "emg_unit": "mV",
        "friction_coefficient": FRICTION_COEFFICIENT,
        "gravity_m_s2": GRAVITY,
        "burst_gain": {"rhythm": {s: list(g) for s, g in RHYTHM_GAIN.items()},
                       "free": {s: [1.0, 1.0, 1.0] for s in SUBJECTS}},
        "exclusions": [{"subject": e.subject, "condition": e.condition, "run": e.run, "trial": e.trial,
                        "muscle": m, "reason": e.reason, "kind": e.kind}
                       for e in exclusions for m in e.muscles],
        "runs": runs,
    }
