"""The Ch. 5 rotation on the Shadow hand: every fitted network in DERIVED/cpg and the thesis'
Table 5.1 network for 60 s.

Run as research/allegro_rotation.py runs the Allegro (``sim.fingertip.Params`` defaults, the Eq. 5.4
feedback on), with ``sim.hands.shadow.SHADOW_CONTROL``, the hand at ``SHADOW_MOUNT_M`` turned by
``SHADOW_RIGHT.palm_up_euler``, the inverse kinematics from ``SHADOW_START_POSE``, the spec's tip
radius the index, middle and ring capsules' 7.05 mm.
Writes research/shadow_rotation.json: per network the rotation (rad), its rate (rad/s, over the run
after the initial grasp), dropped (the stage's 20 mm) and the largest tilt (rad); the same bytes on
every run.  CPU seconds per run are printed, not written.

    .venv/bin/python research/shadow_rotation.py --derived out/derived
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from sim.fingertip import Params as FingertipParams, read_network
from sim.fingertip_rotation import CpgDriver, rotation_metrics, thesis_chapter5_network
from sim.hands.rotation import simulate_hand_rotation
from sim.hands.scene import HandScenePhysics
from sim.hands.shadow import SHADOW_CONTROL, SHADOW_MOUNT_M, SHADOW_START_POSE, SHADOW_RIGHT, load_shadow

OUTPUT = Path(__file__).with_name("shadow_rotation.json")
TIP_RADIUS_MM = 7.05


def summary(episode, drop_distance_m: float) -> dict:
    metrics = rotation_metrics(episode, drop_distance_m)
    rate = metrics["rotation_rad"] / (episode.duration_s - episode.settle_s)
    return {"rotation_rad": round(metrics["rotation_rad"], 4), "rate_rad_s": round(rate, 4),
            "dropped": metrics["dropped"], "max_tilt_rad": round(metrics["max_tilt_rad"], 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--derived", type=Path, required=True, help="a pipeline's derived/ folder (its cpg/*.json)")
    args = parser.parse_args()
    params, control = FingertipParams(), SHADOW_CONTROL
    hand_spec = dataclasses.replace(params.model_spec(), tip_radius_mm=TIP_RADIUS_MM)
    networks = {path.stem: read_network(path) for path in sorted((args.derived / "cpg").glob("*.json"))}
    networks["thesis_table_5_1"] = thesis_chapter5_network("5.1")
    results = {}
    for name, network in networks.items():
        physics = HandScenePhysics.of(load_shadow, hand_spec, SHADOW_MOUNT_M)
        driver = CpgDriver(network, params.feedback_law(), params.control_dt_s)
        episode = simulate_hand_rotation(driver, params.duration_s, physics, control, params.gains(),
                                         start_pose=SHADOW_START_POSE, settle_s=params.settle_s)
        results[name] = {"period_s": round(driver.period_s, 4),
                         "shadow": summary(episode, params.drop_distance_m)}
        print(f"{name}: shadow {results[name]['shadow']} (CPU {episode.cpu_s:.1f} s)", flush=True)
    document = {"duration_s": params.duration_s, "hand": SHADOW_RIGHT.name,
                "palm_up_euler": list(SHADOW_RIGHT.palm_up_euler), "mount_m": list(SHADOW_MOUNT_M), "tip_radius_mm": TIP_RADIUS_MM,
                "hand_control": dataclasses.asdict(control),
                "start_pose": [list(pair) for pair in SHADOW_START_POSE], "networks": results}
    OUTPUT.write_text(json.dumps(document, indent=2) + "\n")


if __name__ == "__main__":
    main()
