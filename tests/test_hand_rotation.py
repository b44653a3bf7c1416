"""The Ch. 5 rotation controller on the Allegro hand (sim.hands.rotation, sim.hands.scene).

The thesis' Table 5.1 network (no fit needed) drives the vendored Allegro under the fingertip
rig's 65 mm cylinder; research/allegro_rotation.py runs the demo subjects' fitted networks for
the full 60 s (every one turns the cylinder over 2π without a drop, its pattern error against the
subject's human pattern at most 0.30).
"""
from __future__ import annotations

import numpy as np
import pytest

from sim.fingertip_model import ControlGains, FeedbackLaw, ModelSpec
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
    assert abs(metrics["rotation_rad"]) > 1.0  # the 60 s run turns 7.2 rad (research/allegro_rotation.json)
    assert np.all(episode.touch.max(axis=0) > 0.1)  # every finger takes part
    # the rig, same network and feedback, turns the same way
    rig = simulate_rotation(CpgDriver(thesis_chapter5_network(), FeedbackLaw()), 12.0)
    assert np.sign(rotation_metrics(rig)["rotation_rad"]) == np.sign(metrics["rotation_rad"])


def test_each_finger_approaches_and_releases_with_its_own_radial_damping_times_the_speed(mount):
    """HandControl.free_speed_m_s: a finger's set approach (release) force is the speed times its tip's
    radial damping at its home point; the Allegro's thumb is the most damped (research/allegro_rotation.py)."""
    from sim.fingertip_model import APPROACH, BACK, RELEASE, ControlGains
    from sim.hands.rotation import HandRotationTask

    control = HandControl()
    physics = HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), SPEC, mount)
    task = HandRotationTask(CpgDriver(thesis_chapter5_network(), FeedbackLaw()), control.gains(ControlGains()),
                            control.control_dt_s, control=control)
    task.initialize_episode(physics)
    damping = task.radial_damping(physics)
    assert np.allclose(task.free_forces_n, control.free_speed_m_s * damping)
    assert np.argmax(damping) == 0 and damping[0] > 2 * damping[1:].max()
    task.mode = [APPROACH, RELEASE, BACK, BACK]
    rig = [0.0] * 12
    forces = np.array(task._free_motion_forces(rig)).reshape(4, 3)
    centre = physics.data.qpos[task._object_qpos:task._object_qpos + 2]
    radial = task.tip_points()[:, :2] - centre
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    gains = task.gains
    assert np.isclose(forces[0, :2] @ radial[0], -(task.free_forces_n[0] - gains.approach_force_n))
    assert np.isclose(forces[1, :2] @ radial[1], task.free_forces_n[1] - gains.release_force_n)
    assert not forces[2:].any()  # a finger on its way back keeps the rig's law
    rig_control = HandControl(free_speed_m_s=None)
    task = HandRotationTask(CpgDriver(thesis_chapter5_network(), FeedbackLaw()), rig_control.gains(ControlGains()),
                            rig_control.control_dt_s, control=rig_control)
    task.initialize_episode(HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), SPEC, mount))
    assert task.free_forces_n is None


def test_the_fast_loop_equals_a_dm_control_environment_on_the_hand(mount):
    """As tests/test_fingertip.py's rig test: dm_control's Environment steps the hand task one physics
    step at a time through before_step; the fast loop a control period per mj_step call (its sensors
    a step older): the two agree within that."""
    import functools

    from dm_control.rl import control

    from sim.fingertip_rotation import rotation_direction
    from sim.hands.rotation import HandRotationTask

    hand_control = HandControl()
    driver = CpgDriver(thesis_chapter5_network(), FeedbackLaw(), hand_control.control_dt_s)
    physics = HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), SPEC, mount)
    task = HandRotationTask(driver, hand_control.gains(ControlGains()), hand_control.control_dt_s, 0.5,
                            rotation_direction(driver.contact_durations_s, driver.onset_phases), None,
                            control=hand_control)
    env = control.Environment(physics, task, time_limit=6.0)
    step = env.reset()
    turned = 0.0
    while not step.last():
        step = env.step(np.zeros(0))
        turned += step.reward * physics.timestep()
    fast = simulate_hand_rotation(CpgDriver(thesis_chapter5_network(), FeedbackLaw(), hand_control.control_dt_s), 6.0,
                                  HandScenePhysics.of(described_hand(ALLEGRO_RIGHT), SPEC, mount))
    assert abs(fast.yaw[-1]) > 0.3
    assert turned == pytest.approx(fast.yaw[-1], abs=0.1 * abs(fast.yaw[-1]))
    np.testing.assert_allclose(physics.bind(physics.mjcf_model.find("joint", "object")).qpos[:3],
                               fast.object_position[-1], atol=2e-3)
