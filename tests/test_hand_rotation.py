"""The Ch. 5 rotation controller on the Allegro hand (sim.hands.rotation, sim.hands.scene).

The thesis' Table 5.1 network (no fit needed) drives the vendored Allegro under the fingertip
rig's 65 mm cylinder; research/allegro_rotation.py runs the demo subjects' fitted networks for
the full 60 s (every one turns the cylinder over 16 rad without a drop).
"""
from __future__ import annotations

import numpy as np
import pytest

from sim.fingertip_model import FeedbackLaw, ModelSpec
from sim.fingertip_rotation import CpgDriver, rotation_metrics, simulate_rotation, thesis_chapter5_network
from sim.hands.allegro import ALLEGRO_RIGHT
from sim.hands.rotation import HandControl, simulate_hand_rotation
from sim.hands.scene import HandScenePhysics, described_hand, home_targets, place_hand, reach

SPEC = ModelSpec(tip_radius_mm=12.0)  # the Allegro's capsules


@pytest.fixture(scope="module")
def mount():
    return place_hand(described_hand(ALLEGRO_RIGHT), SPEC)


def test_the_mount_lets_every_tip_reach_its_home_and_its_sweep(mount):
    physics = HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), SPEC, mount)
    for role, home in zip(("thumb", "index", "middle", "ring"), SPEC.home_points()):
        assert reach(physics, role, home) < 1e-3
    sweep = HandControl().finger_sweep_rad
    for offset in (-sweep, sweep):
        for role, target in zip(("thumb", "index", "middle", "ring"), home_targets(SPEC, offset)):
            assert reach(physics, role, target) < 2e-3, (role, offset)


def test_the_allegro_holds_and_turns_the_cylinder(mount):
    physics = HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), SPEC, mount)
    episode = simulate_hand_rotation(CpgDriver(thesis_chapter5_network(), FeedbackLaw()), 12.0, physics)
    metrics = rotation_metrics(episode)
    assert not metrics["dropped"] and metrics["max_tilt_rad"] < 0.35
    assert abs(metrics["rotation_rad"]) > 1.0  # the 60 s run turns 9.4 rad (research/allegro_rotation.json)
    assert np.all(episode.touch.max(axis=0) > 0.1)  # every finger takes part
    # the rig, same network and feedback, turns the same way
    rig = simulate_rotation(CpgDriver(thesis_chapter5_network(), FeedbackLaw()), 12.0)
    assert np.sign(rotation_metrics(rig)["rotation_rad"]) == np.sign(metrics["rotation_rad"])
