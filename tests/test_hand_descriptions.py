"""Robot hands as data (sim.hands): the vendored Allegro, its readers, and Appendix B on capsule tips.

References: MuJoCo's own contact points (``data.contact.pos``) for the sensed contacts, finite
differences of the tip points for the Jacobians, and an exact synthetic wrench for the capsule
solution (a point on the surface, a force into it inside a friction cone, a torsional moment).
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.contact_sensing import capsule_contact
from sim.hands import HandError, HandPhysics, load_hand
from sim.hands.allegro import ALLEGRO_RIGHT
from sim.hands.description_file import read_hand_description

# Fixed balls where the flexed fingertips meet them (the palm faces +z, fingers along +x).
OBSTACLES = ((0.04, (0.10, 0.0, 0.075)), (0.03, (0.02, -0.12, 0.03)))
# Joint torques (N m, base to tip) that press the fingertips on them: per trial, the thumb's j0 at 0.3.
PRESSES = ((0.0, 0.05, 0.05, 0.05), (0.1, 0.1, 0.02, 0.1), (-0.05, 0.08, 0.08, 0.0))


def test_capsule_contact_recovers_an_exact_contact_on_every_part():
    rng = np.random.default_rng(0)
    radius, half_length = 0.012, 0.01
    worst = 0.0
    for _ in range(500):
        if rng.random() < 0.5:  # on the cylinder
            a = rng.uniform(0, 2 * np.pi)
            normal = np.array([np.cos(a), np.sin(a), 0.0])
            point = radius * normal + [0.0, 0.0, rng.uniform(-half_length, half_length)]
        else:  # on a cap
            side = rng.choice([-1.0, 1.0])
            normal = rng.normal(size=3)
            normal[2] = side * abs(normal[2])
            normal /= np.linalg.norm(normal)
            point = np.array([0.0, 0.0, side * half_length]) + radius * normal
        tangent = np.cross(normal, rng.normal(size=3))
        tangent /= np.linalg.norm(tangent)
        force = -rng.uniform(0.5, 3.0) * normal + rng.uniform(0.0, 0.8) * tangent
        moment = np.cross(point, force) + rng.uniform(-1e-3, 1e-3) * normal
        worst = max(worst, float(np.linalg.norm(capsule_contact(force, moment, radius, half_length) - point)))
    assert worst < 1e-9


@pytest.fixture(scope="module")
def pressed():
    """The Allegro hand with its tips pressed on fixed balls, per trial: (physics, tip geom ids)."""
    hand = load_hand(ALLEGRO_RIGHT)
    for i, (radius, position) in enumerate(OBSTACLES):
        hand.root.worldbody.add("geom", name=f"ball{i}", type="sphere", size=(radius,), pos=position)
    hand.root.option.gravity = (0.0, 0.0, -9.81)
    physics = HandPhysics.from_hand(hand)
    tips = np.array(physics.bind(hand.tip_geoms).element_id)
    return physics, tips


def test_sensed_contacts_on_the_allegro_tips_are_within_2_mm_of_mujocos(pressed):
    physics, tips = pressed
    model, data = physics.model.ptr, physics.data.ptr
    errors = {}
    for trial, torques in enumerate(PRESSES):
        mujoco.mj_resetData(model, data)
        for i, role in enumerate(physics.roles):
            data.ctrl[physics.actuator_ids[i]] = physics.joint_torques_to_ctrl(role, torques)
            if role == "thumb":
                data.ctrl[physics.actuator_ids[i][0]] = 0.3
        mujoco.mj_step(model, data, 1500)
        for i, role in enumerate(physics.roles):
            points = [c.pos for c in data.contact[:data.ncon] if tips[i] in (c.geom1, c.geom2)]
            sensed = physics.sensed_contact(role)
            assert (sensed is None) == (not points), (trial, role)
            if points:
                errors[(trial, role)] = float(np.linalg.norm(sensed[0] - np.mean(points, axis=0)))
    assert {role for _, role in errors} == set(physics.roles) and len(errors) == 7  # each finger, three twice
    assert max(errors.values()) < 0.002, errors


def test_tip_jacobians_match_finite_differences(pressed):
    physics, _ = pressed
    model, data = physics.model.ptr, physics.data.ptr
    mujoco.mj_resetData(model, data)
    data.qpos[:] = np.clip(0.5, *physics.model.jnt_range.T)
    mujoco.mj_forward(model, data)
    for i, role in enumerate(physics.roles):
        jacobian = physics.tip_jacobian(role)
        numeric = np.zeros_like(jacobian)
        for column, adr in enumerate(physics.qpos_adr[i]):
            for sign in (1.0, -1.0):
                data.qpos[adr] += sign * 1e-6
                mujoco.mj_kinematics(model, data)
                numeric[:, column] += sign * physics.tip_points()[i] / 2e-6
                data.qpos[adr] -= sign * 1e-6
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_torque_motors_take_the_joint_torques_as_they_are(pressed):
    physics, _ = pressed
    for role in physics.roles:
        np.testing.assert_allclose(physics.joint_torques_to_ctrl(role, [0.1, -0.2, 0.3, 0.05]), [0.1, -0.2, 0.3, 0.05])


def test_the_yaml_description_is_the_hand():
    assert ALLEGRO_RIGHT == read_hand_description(ALLEGRO_RIGHT.mjcf.with_name("hand.yaml"))
    assert ALLEGRO_RIGHT.roles == ("thumb", "index", "middle", "ring")


def test_a_part_missing_from_the_mjcf_is_one_line_naming_the_file_and_the_part():
    import dataclasses

    finger = dataclasses.replace(ALLEGRO_RIGHT.fingers[1], joints=("ffj0", "ffj1", "ffj9", "ffj3"))
    broken = dataclasses.replace(ALLEGRO_RIGHT, fingers=(ALLEGRO_RIGHT.fingers[0], finger))
    with pytest.raises(HandError) as refused:
        load_hand(broken)
    assert str(refused.value) == f"{ALLEGRO_RIGHT.mjcf}: index: no joint named 'ffj9' in the MJCF"


def test_descriptions_a_controller_could_not_drive_are_refused_one_line_each():
    import dataclasses

    from dm_control import mjcf

    thumb, index = ALLEGRO_RIGHT.fingers[:2]
    chained = dataclasses.replace(index, couplings=(("ffj3", "ffj2", 1.0), ("ffj2", "ffj1", 1.0)))
    assert chained.problems() == ["index: coupling leader ffj2 follows another joint: couple each follower to a "
                                  "free joint"]
    held = dataclasses.replace(index, held_joints=("ffj3",))
    assert held.problems() == ["index: ffj3 both driven (joints) and held (held_joints)"]
    shared = dataclasses.replace(ALLEGRO_RIGHT, fingers=(thumb, dataclasses.replace(index, held_joints=("thj0",))))
    assert shared.problems() == ["joints named in two fingers: thj0"]
    root = mjcf.from_path(str(ALLEGRO_RIGHT.mjcf))
    root.find("body", "th_tip").add("site", name="thumb_tip")
    with pytest.raises(HandError) as refused:
        load_hand(ALLEGRO_RIGHT, root=root)
    assert str(refused.value) == (f"{ALLEGRO_RIGHT.mjcf}: thumb: the MJCF has a site named 'thumb_tip': load_hand "
                                  "adds its own by that name (rename it)")


def test_a_visual_geom_set_by_its_class_stays_out_of_collisions():
    """A class default turning a geom's collisions off (Menagerie's visual class) is written on the geom,
    so a scene that changes the colliding geoms' bits leaves it alone."""
    from dm_control import mjcf

    root = mjcf.from_path(str(ALLEGRO_RIGHT.mjcf))
    root.default.add("default", dclass="viz").geom.set_attributes(contype=0, conaffinity=0)
    root.find("body", "ff_distal").add("geom", name="ff_visual", dclass="viz", type="sphere", size=(0.01,))
    hand = load_hand(ALLEGRO_RIGHT, root=root)
    visual = hand.root.find("geom", "ff_visual")
    assert (visual.contype, visual.conaffinity) == (0, 0)
