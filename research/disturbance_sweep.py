"""The disturbance stage's sweep_fraction: what it does to the push at 25.0 s, and to fitted networks.

Reproduces the numbers quoted in sim/disturbance.py's docstring (2026-12-13):
- the thesis' push (Table 5.1 network, 3 N, 25.0–26.5 s, with the feedback) at sweep fractions
  1, 0.5 and 0.25: the rotation rate during the push over the same window a cycle before
  (0.83, 0.65, 0.15) and the Fig. 5.8 verdict;
- with ``--derived DIR`` (a pipeline output folder), every fitted network in DIR/cpg undisturbed
  for 40 s at the same fractions: dropped, and the rotation per cycle (the five demo subjects:
  none dropped; 1.57–1.66 rad at 1, 2.57–3.17 rad at 0.25).

    .venv/bin/python research/disturbance_sweep.py [--derived out/derived]
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from sim import disturbance, disturbance_analysis
from sim.fingertip import Params as FingertipParams, read_network
from sim.fingertip_rotation import CpgDriver, rotation_metrics, simulate_rotation, thesis_chapter5_network

FRACTIONS = (1.0, 0.5, 0.25)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--derived", type=Path, help="a pipeline's derived/ folder, for its fitted networks")
    args = parser.parse_args()
    fingertip = FingertipParams()
    network = thesis_chapter5_network("5.1")
    for fraction in FRACTIONS:
        params = disturbance.Params(sweep_fraction=fraction, phase_map_onsets=1, figures=False)
        runs = disturbance.simulate_pair(network, params, fingertip)
        summary = disturbance_analysis.disturbance_summary(runs["with_feedback"], params, fingertip.drop_distance_m,
                                                  fingertip.gains().touch_threshold_n)
        ratio = summary["rotation_rate_during_rad_s"] / summary["rotation_rate_same_window_a_cycle_before_rad_s"]
        verdict = disturbance_analysis.thesis_fig_5_8(summary)
        print(f"push at 25.0 s, sweep_fraction {fraction:g}: during / same window a cycle before {ratio:.3f}; "
              f"commands kept {verdict['contact_commands_kept']}; Fig. 5.8 reproduced {verdict['reproduced']}")
    if args.derived is None:
        return
    for path in sorted((args.derived / "cpg").glob("*_*.json")):
        fitted = read_network(path)
        for fraction in FRACTIONS:
            hand = dataclasses.replace(fingertip, sweep_fraction=fraction)
            episode = simulate_rotation(CpgDriver(fitted, None, hand.control_dt_s), 40.0, hand.model_spec(),
                                        hand.gains(), hand.control_dt_s, hand.settle_s)
            metrics = rotation_metrics(episode, hand.drop_distance_m)
            print(f"{path.stem}, sweep_fraction {fraction:g}, undisturbed 40 s: dropped {metrics['dropped']}, "
                  f"rotation per cycle {metrics['rotation_rad_per_cycle']:.3f} rad")


if __name__ == "__main__":
    main()
