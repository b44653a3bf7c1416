"""The Ch. 5 rotation on the Allegro hand: every fitted network in DERIVED/cpg and the thesis'
Table 5.1 network for 60 s, beside the same networks on the idealised fingertip rig.

Both run as the fingertip stage runs a subject (``sim.fingertip.Params`` defaults: the Eq. 5.4
feedback on, FeedbackLaw's k_s and s_min); the hand with ``sim.hands.rotation.HandControl``'s
Allegro defaults, its tip radius the capsules' 12 mm, mounted by ``sim.hands.scene.place_hand``.
The hand's driver runs at its HandControl period, as the robot_hand stage runs it.
Writes research/allegro_rotation.json: per network, on each plant, the rotation (rad), its rate
(rad/s, over the run after the initial grasp), dropped (the stage's 20 mm), the largest tilt (rad)
and, for a fitted network whose subject has a human typical pattern in DERIVED/contact/patterns,
the pattern error against it by the stages' own analysis (``sim.fingertip.compare_with_human`` on
the touch log written as each stage writes it: the hand's with ``sim.robot_hand.Params``'
fsr_threshold_n, None, so the contact stage's two-level rule; the rig's with the fingertip
stage's 0.1 N), with the simulated pattern's touch intervals per finger; the same bytes on every
run.  CPU seconds per run are printed, not written.

    .venv/bin/python research/allegro_rotation.py --derived out/derived
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

from pipeline.contract import read_pattern_rows
from pipeline.pattern import pattern_from_rows
from pipeline.settings import ContactParams
from sim import physics_util
from sim.fingertip import Params as FingertipParams, compare_with_human, read_network
from sim.fingertip_model import FINGERS
from sim.fingertip_rotation import CpgDriver, rotation_metrics, simulate_rotation, thesis_chapter5_network
from sim.hands import HandPhysics, load_hand
from sim.hands.allegro import ALLEGRO_RIGHT
from sim.hands.rotation import HandControl, simulate_hand_rotation
from sim.hands.scene import HandScenePhysics, described_hand, place_hand
from sim.robot_hand import Params as RobotHandParams

OUTPUT = Path(__file__).with_name("allegro_rotation.json")


def summary(episode, drop_distance_m: float) -> dict:
    metrics = rotation_metrics(episode, drop_distance_m)
    rate = metrics["rotation_rad"] / (episode.duration_s - episode.settle_s)
    return {"rotation_rad": round(metrics["rotation_rad"], 4), "rate_rad_s": round(rate, 4),
            "dropped": metrics["dropped"], "max_tilt_rad": round(metrics["max_tilt_rad"], 4)}


def pattern_summary(episode, name: str, period_s: float, human, rate_hz: float, threshold_n, params) -> dict:
    """The pattern error of ``episode``'s touch log against ``human`` and the simulated pattern, as the
    stages compute them (the log written to a temporary folder)."""
    subject, condition = name.split("_", 1)
    with tempfile.TemporaryDirectory() as folder:
        run_file = physics_util.write_contact_log(Path(folder) / "fsr.mcap", subject, condition, episode.touch, rate_hz,
                                                  FINGERS, params.object_diameter_mm, threshold_n,
                                                  {"source": "research/allegro_rotation.py"},
                                                  encoding=params.log_encoding)
        simulated, error, reason = compare_with_human(run_file, period_s, human, params, ContactParams())
    return {"pattern_error_vs_human": None if error is None else round(error, 4),
            "simulated_pattern": simulated.to_json() if simulated is not None else reason}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--derived", type=Path, required=True, help="a pipeline's derived/ folder (its cpg/*.json)")
    args = parser.parse_args()
    params, control = FingertipParams(), HandControl()
    radius = HandPhysics.from_hand(load_hand(ALLEGRO_RIGHT)).tip_radius("thumb")
    hand_spec = dataclasses.replace(params.model_spec(), tip_radius_mm=round(radius * 1000.0, 6))
    mount = place_hand(described_hand(ALLEGRO_RIGHT), hand_spec)
    networks = {path.stem: read_network(path) for path in sorted((args.derived / "cpg").glob("*.json"))}
    networks["thesis_table_5_1"] = thesis_chapter5_network("5.1")
    patterns = args.derived / "contact" / "patterns"
    results = {}
    for name, network in networks.items():
        physics = HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), hand_spec, mount)
        hand_driver = CpgDriver(network, params.feedback_law(), control.control_dt_s)
        hand = simulate_hand_rotation(hand_driver, params.duration_s, physics, control, params.gains(),
                                      settle_s=params.settle_s)
        driver = CpgDriver(network, params.feedback_law(), params.control_dt_s)
        rig = simulate_rotation(driver, params.duration_s, params.model_spec(), params.gains(), params.control_dt_s,
                                params.settle_s)
        results[name] = {"period_s": round(driver.period_s, 4), "allegro": summary(hand, params.drop_distance_m),
                         "rig": summary(rig, params.drop_distance_m)}
        if (patterns / f"{name}.csv").is_file():
            human = pattern_from_rows(read_pattern_rows(patterns / f"{name}.csv").to_dict("records"))
            results[name]["allegro"].update(pattern_summary(hand, name, hand_driver.period_s, human,
                                                            1.0 / control.control_dt_s,
                                                            RobotHandParams().fsr_threshold_n, params))
            results[name]["rig"].update(pattern_summary(rig, name, driver.period_s, human, 1.0 / params.control_dt_s,
                                                        params.fsr_threshold_n, params))
            results[name]["human_pattern"] = human.to_json()
        print(f"{name}: allegro {results[name]['allegro']} (CPU {hand.cpu_s:.1f} s); rig {results[name]['rig']} "
              f"(CPU {rig.cpu_s:.1f} s)", flush=True)
    document = {"duration_s": params.duration_s, "hand": ALLEGRO_RIGHT.name, "mount_m": list(mount),
                "hand_control": dataclasses.asdict(control), "networks": results}
    OUTPUT.write_text(json.dumps(document, indent=2) + "\n")


if __name__ == "__main__":
    main()
