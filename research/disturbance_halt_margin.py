"""How far the short disturbance test's halt is from the "halted" criterion, and how firmly.

tests/test_disturbance.py's short test pushes (Table 5.1 network, feedback on, 3 N for 1.5 s) about
0.5 s after the thumb's contact command in a 24 s run; sim.disturbance_analysis.HALT_FRACTION (0.2) calls
the rotation halted below that fraction of the same window a cycle before.  This prints that
ratio and the Fig. 5.8 verdict for onsets a few control steps apart and for ±0.2 N, so the test's
push can sit where the verdict does not hang on a hundredth of a second.  Measured 2026-12-17: the
ratio 0.31, 0.24, 0.19, 0.15, 0.09, 0.05, 0.02, 0.005 for onsets 8.95–9.12 s (reproduced from 9.00
to 9.12 s; at 9.15 s the object is dropped); at 9.02 s 0.15 for 2.8 and 3.2 N too (reproduced), at
9.05 s a 2.8 N push loses a contact command.

    nice -n 5 .venv/bin/python research/disturbance_halt_margin.py
"""
from __future__ import annotations

from dataclasses import replace

from sim import disturbance, disturbance_analysis
from sim.fingertip import Params as FingertipParams
from sim.fingertip_rotation import thesis_chapter5_network

SHORT = disturbance.Params(start_s=9.02, end_s=10.52, duration_s=24.0, before_window_s=5.0, phase_map_onsets=1,
                           figures=False)
VARIANTS = [(f"onset {start:.2f} s", {"start_s": start, "end_s": start + 1.5})
            for start in (8.95, 8.98, 9.0, 9.02, 9.05, 9.08, 9.1, 9.12, 9.15)] + [
    (f"onset {start:.2f} s, force {force:.1f} N", {"start_s": start, "end_s": start + 1.5, "force_n": force})
    for start in (9.0, 9.02, 9.05) for force in (2.8, 3.2)]


def main() -> None:
    fingertip = FingertipParams()
    network = thesis_chapter5_network("5.1")
    for name, change in VARIANTS:
        params = replace(SHORT, **change)
        hand = params.fingertip_for_disturbance(fingertip)
        episode = disturbance._simulate((network, params.feedback(), params, hand))
        run = disturbance_analysis.disturbance_summary(episode, params, hand.drop_distance_m, hand.gains().touch_threshold_n)
        ratio = abs(run["rotation_rate_during_rad_s"]) / run["rotation_rate_same_window_a_cycle_before_rad_s"]
        verdict = disturbance_analysis.thesis_fig_5_8(run)
        failed = [criterion for criterion, held in verdict.items() if not held and criterion != "reproduced"]
        print(f"{name}: during / same window a cycle before {ratio:.3f}; Fig. 5.8 "
              + ("reproduced" if verdict["reproduced"] else "not reproduced: " + ", ".join(failed)))


if __name__ == "__main__":
    main()
