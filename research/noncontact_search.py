"""Random search over the hand controller's own knobs: can the non-contact period stay while the
contact period falls with object size (thesis Fig. 6.13)?

Reproduces the measurement quoted in sim/size_sweep.py's docstring and
tests/test_hand.py::test_the_noncontact_period_falls_with_size_as_the_contact_period_does
(2026-12-13, the fixed-grip controller: seed 1, 120 settings, 62 held the object at every
size; the 75/50 mm ratios of non-contact and contact period correlated 0.89, non-contact −
contact −0.04 … +0.08.  2026-12-17, with the Eqs. 6.5–6.7 grasp forces at sensed contacts and
their two knobs added: seed 2, 16 settings, 10 held; correlation 0.87, non-contact − contact
−0.02 … +0.05, non-contact ratio at most 0.94; it fell with the normal-force margin (r = −0.82),
k_s and k_w (−0.57 each) and rose with the back duration (+0.54) and friction_safety (+0.49);
the settings nearest 1 were those whose contact ratio also rose to 0.92; the defaults scored best.)

    .venv/bin/python research/noncontact_search.py --seed 1 --settings 120 --out search.jsonl

Each setting runs the rotation at 50, 60 and 75 mm for 48 s (about 3 s CPU); one JSON line per
setting (its knobs, the cycle statistics per size, and the loss against Fig. 6.13's twelve numbers).
The first setting is the defaults.
"""
from __future__ import annotations

import argparse
import json
import math
import random
from multiprocessing import Pool

import numpy as np

from sim.hand_model import ControllerParams, ObjectSpec, simulate_hand
from sim.size_sweep import Params as SweepParams
from sim.size_sweep_analysis import THESIS_FIG_6_13, cycle_stats, dropped

DIAMETERS_MM = (50.0, 60.0, 75.0)
KEYS = ("cycle_period_s", "contact_period_s", "noncontact_period_s", "rotation_rad_per_cycle")
# Log-uniform ranges of the knobs the thesis does not give.
RANGES = {"feedback_gain": (8.0, 60.0), "velocity_gain": (0.01, 0.05), "back_duration_s": (0.8, 4.0),
          "release_clearance_m": (0.003, 0.02), "release_speed_m_s": (0.01, 0.1), "home_radius_m": (0.052, 0.07),
          "approach_speed_m_s": (0.03, 0.3), "min_normal_force_n": (0.7, 5.0), "friction_safety": (1.0, 2.0)}


def simulate(case: tuple[dict, float]) -> dict:
    knobs, diameter = case
    sweep = SweepParams()
    obj = ObjectSpec(diameter_mm=diameter, length_m=sweep.rotate_object_length_m, mass_kg=sweep.object_mass_kg)
    run = simulate_hand(obj, ControllerParams(**knobs), sweep.duration_s, timestep_s=sweep.timestep_s)
    stats = cycle_stats(run, sweep.settle_cycles)
    return {**{k: getattr(stats, k) for k in KEYS}, "n_cycles": stats.n_cycles,
            "dropped": dropped(run, sweep.drop_distance_m, sweep.max_tilt_rad)}


def loss(rows: list[dict]) -> float:
    """Squared relative errors against Fig. 6.13, the 75/50 ratios weighted 20 times (the trend is the
    claim); infinite for a setting that drops the object or gives fewer than two cycles."""
    if any(r["dropped"] or r["n_cycles"] < 2 or not all(math.isfinite(r[k]) for k in KEYS) for r in rows):
        return math.inf
    error = sum(((r[k] - THESIS_FIG_6_13[k][int(d)]) / THESIS_FIG_6_13[k][int(d)]) ** 2
                for r, d in zip(rows, DIAMETERS_MM) for k in KEYS)
    for k in KEYS:
        thesis = THESIS_FIG_6_13[k][75] / THESIS_FIG_6_13[k][50]
        error += 20 * (rows[2][k] / rows[0][k] / thesis - 1) ** 2
    return error


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--settings", type=int, default=120)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    defaults = {k: getattr(ControllerParams(), k) for k in RANGES}
    settings = [defaults] + [{k: math.exp(rng.uniform(math.log(a), math.log(b))) for k, (a, b) in RANGES.items()}
                             for _ in range(args.settings - 1)]
    with Pool() as pool:
        results = pool.map(simulate, [(s, d) for s in settings for d in DIAMETERS_MM])
    held, knobs_held = [], []
    with open(args.out, "w") as out:
        for i, knobs in enumerate(settings):
            rows = results[3 * i:3 * i + 3]
            score = loss(rows)
            out.write(json.dumps({"knobs": knobs, "rows": rows, "loss": None if math.isinf(score) else score}) + "\n")
            if math.isfinite(score):
                held.append([rows[2][k] / rows[0][k] for k in ("contact_period_s", "noncontact_period_s")])
                knobs_held.append([math.log(knobs[k]) for k in RANGES])
    contact, noncontact = np.array(held).T
    print(f"{len(held)} of {len(settings)} settings held the object at every size; 75/50 ratios: "
          f"correlation {np.corrcoef(contact, noncontact)[0, 1]:.2f}, non-contact − contact "
          f"{(noncontact - contact).min():+.3f} … {(noncontact - contact).max():+.3f}, "
          f"non-contact ratio at most {noncontact.max():.3f}")
    # What moves the non-contact ratio: its correlation with each knob (log scale) over the held settings.
    logs = np.array(knobs_held)
    print("correlation of the 75/50 non-contact ratio with each knob: " + ", ".join(
        f"{k} {np.corrcoef(logs[:, j], noncontact)[0, 1]:+.2f}" for j, k in enumerate(RANGES)))


if __name__ == "__main__":
    main()
