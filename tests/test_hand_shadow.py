"""The Shadow hand from gymnasium-robotics (sim.hands.shadow): it loads with every named part, a
misspelt part is refused in one line naming the file, its motors and coupled distal joints map
torques as least squares says, each driven tip pressed on a fixed rod or plate is located by
``sensed_contact`` within 2 mm of MuJoCo's contact point, and a PD holds the little finger and
the wrist within 3 mrad meanwhile.

Every press starts from ``rest_pose`` (each joint at 0 moved two limit margins inside its range:
0 is the lower limit of 13 joints, whose 0.01 rad margin would push them off it) and holds the
held joints there by a PD with gravity compensation through ``qfrc_applied``.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from sim.hands import HandError, HandPhysics, load_hand
from sim.hands.shadow import COUPLING_RATIO, SHADOW_RIGHT, load_shadow, shadow_root

HELD_KP = {"wrist": 200.0, "little": 20.0}  # N m/rad
HELD_INERTIA = {"wrist": 0.008, "little": 0.001}  # kg m², about the joint (critical damping)
HELD_BOUND_RAD = 0.003
STILL_RAD_S = 1e-3
SENSED_WITHIN_M = 0.002


@pytest.fixture(scope="module")
def shadow():
    return HandPhysics.from_hand(load_shadow())


def test_the_description_loads_with_every_part(shadow):
    model, hand = shadow.model, shadow.hand
    assert shadow.roles == ("thumb", "index", "middle", "ring")
    for finger, body, geom, joints, actuators in zip(SHADOW_RIGHT.fingers, hand.tip_bodies, hand.tip_geoms,
                                                     hand.joints, hand.actuators):
        assert body.name == finger.tip_body and geom.name == finger.tip_geom
        assert [j.name for j in joints] == list(finger.joints)
        assert [a.name for a in actuators] == list(finger.actuators)
        g = int(shadow.bind(geom).element_id)
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
        assert model.geom_bodyid[g] == int(shadow.bind(body).element_id)
    radii = [shadow.tip_radius(role) for role in shadow.roles]
    assert radii == pytest.approx([0.00918, 0.00705, 0.00705, 0.00705])
    held = [j.name for j in hand.held_joints]
    assert held == [f"robot0:LFJ{n}" for n in (4, 3, 2, 1, 0)] + ["robot0:WRJ1", "robot0:WRJ0"]
    # every actuator a motor on its joint: ctrl is the torque (N m), no servo left
    assert model.nu == 20 and (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT).all()
    assert (model.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE).all()
    assert (model.actuator_gainprm[:, 0] == 1).all() and (model.actuator_gear[:, 0] == 1).all()
    ranges = {model.actuator(a).name: tuple(model.actuator_ctrlrange[a]) for a in range(model.nu)}
    assert ranges["robot0:A_FFJ1"] == pytest.approx((-0.7245, 0.7245))
    assert ranges["robot0:A_THJ4"] == pytest.approx((-2.3722, 2.3722))
    # the reach task's scene is gone; the palm's origin is the world's, fingers +x, palm normal +z
    assert all(not model.body(b).name.startswith("floor") for b in range(model.nbody))
    assert np.allclose(shadow.named.data.xpos["robot0:palm"], 0, atol=1e-9)
    assert shadow.tip_points()[1:, 0].min() > 0.18
    assert model.geom_contype[model.geom("robot0:V_thhub").id] == 0


def test_a_misspelt_joint_is_refused_in_one_line_naming_the_file_and_the_joint():
    index = SHADOW_RIGHT.finger("index")
    broken = dataclasses.replace(index, joints=("robot0:FFJ3", "robot0:FFJl", "robot0:FFJ1", "robot0:FFJ0"))
    description = dataclasses.replace(SHADOW_RIGHT, fingers=tuple(broken if f is index else f
                                                                  for f in SHADOW_RIGHT.fingers))
    with pytest.raises(HandError) as refused:
        load_hand(description, root=shadow_root())
    message = str(refused.value)
    assert "\n" not in message
    assert message.startswith(str(SHADOW_RIGHT.mjcf)) and SHADOW_RIGHT.mjcf.name == "reach.xml"
    assert "'robot0:FFJl'" in message and "index" in message


def test_torques_to_ctrl_maps_the_coupled_distal_pair_as_one_coordinate(shadow):
    torques = np.array([0.01, 0.2, 0.05, 0.03])  # J3, J2, J1, J0
    for role in ("index", "middle", "ring"):
        ctrl = shadow.joint_torques_to_ctrl(role, torques)
        # J0 = r J1: the pair's generalised force is τ1 + r τ0, J1's motor takes it all
        assert ctrl == pytest.approx([0.01, 0.2, 0.05 + COUPLING_RATIO * 0.03])
    assert shadow.joint_torques_to_ctrl("thumb", [0.1, 0.2, 0.3, 0.4, 0.5]) == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])


def test_the_distal_joint_follows_its_middle_joint_within_the_tendons_slack(shadow):
    model, data = shadow.model, shadow.data
    mujoco.mj_resetData(model.ptr, data.ptr)
    data.qpos[:] = rest_pose(model)
    i = shadow.roles.index("index")
    data.ctrl[shadow.actuator_ids[i]] = shadow.joint_torques_to_ctrl("index", [0, 0, 0.1, 0])
    for _ in range(1000):
        mujoco.mj_step(model.ptr, data.ptr)
    j1, j0 = data.qpos[shadow.qpos_adr[i][2:]]
    assert j1 > 0.5 and j0 == pytest.approx(j1 * 0.00805 / 0.00705, abs=0.001 / 0.00705 + 0.01)
    tendon = data.ten_length[model.tendon("robot0:T_FFJ1c").id]
    assert abs(tendon) == pytest.approx(0.001, abs=5e-5)  # J1 drags J0 at the end of the slack


def rest_pose(model) -> np.ndarray:
    return np.clip(0.0, model.jnt_range[:, 0] + 2 * model.jnt_margin, model.jnt_range[:, 1] - 2 * model.jnt_margin)


def _scene(obstacles) -> HandPhysics:
    hand = load_shadow()
    for name, kind, where in obstacles:
        hand.root.worldbody.add("geom", name=name, type=kind, **where)
    return HandPhysics.from_hand(hand)


THUMB_ROD = np.array([0.085, -0.09, 0.045]), np.array([0.71, 0.71, 0.0]) * 0.03
RODS = (("rod", "capsule", dict(size=(0.006,), fromto=(0.17, -0.045, 0.04, 0.17, 0.02, 0.04))),
        ("thumb_rod", "capsule", dict(size=(0.006,), fromto=(*(THUMB_ROD[0] - THUMB_ROD[1]),
                                                             *(THUMB_ROD[0] + THUMB_ROD[1])))))
PLATES = (("plate", "box", dict(size=(0.04, 0.035, 0.003), pos=(0.17, -0.011, 0.05))),
          ("thumb_plate", "box", dict(size=(0.02, 0.02, 0.003), pos=(0.1, -0.105, 0.04))))
# (scene, role, constant joint torques base to tip (N m), where on the tip capsule it touches)
PRESSES = [("rods", role, (0, 0.1, 0.05, 0), "cylinder") for role in ("index", "middle", "ring")] + \
          [("rods", role, (0, 0.05, 0.2, 0), "cap") for role in ("index", "middle", "ring")] + \
          [("rods", "thumb", (0, 0.3, 0, 0, 0), "cylinder")] + \
          [("plates", role, (0, 0.1, 0.05, 0), "cap") for role in ("index", "middle", "ring")] + \
          [("plates", "thumb", (0, 0.2, 0, 0, 0), "cap")]


@pytest.fixture(scope="module")
def scenes():
    return {"rods": _scene(RODS), "plates": _scene(PLATES)}


def _press(physics: HandPhysics, role: str, torques, steps: int = 5000):
    """Press ``role`` by constant torques until every joint is still, holding the held joints
    by a PD; returns the steps taken and the held joints' largest excursion (rad)."""
    model, data = physics.model, physics.data
    held = physics.held_dofs
    qadr = model.jnt_qposadr[model.dof_jntid[held]]
    wrist = np.isin(held, [model.joint(name).dofadr[0] for name in ("robot0:WRJ1", "robot0:WRJ0")])
    kp = np.where(wrist, HELD_KP["wrist"], HELD_KP["little"])
    kd = 2 * np.sqrt(kp * np.where(wrist, HELD_INERTIA["wrist"], HELD_INERTIA["little"]))
    mujoco.mj_resetData(model.ptr, data.ptr)
    data.qpos[:] = rest_pose(model)
    target = data.qpos[qadr].copy()
    data.ctrl[physics.actuator_ids[physics.roles.index(role)]] = physics.joint_torques_to_ctrl(role, torques)
    excursion = 0.0
    for step in range(steps):
        data.qfrc_applied[held] = data.qfrc_bias[held] + kp * (target - data.qpos[qadr]) - kd * data.qvel[held]
        mujoco.mj_step(model.ptr, data.ptr)
        excursion = max(excursion, float(np.abs(data.qpos[qadr] - target).max()))
        if step > 100 and np.abs(data.qvel).max() < STILL_RAD_S:
            return step, excursion
    raise AssertionError(f"{role} still moving after {steps} steps (|qvel| {np.abs(data.qvel).max():.3g} rad/s)")


@pytest.mark.parametrize("scene, role, torques, where", PRESSES,
                         ids=[f"{s}-{r}-{w}-{i}" for i, (s, r, _, w) in enumerate(PRESSES)])
def test_a_pressed_tip_is_sensed_within_2_mm_and_the_held_joints_stay(scenes, scene, role, torques, where):
    physics = scenes[scene]
    _, excursion = _press(physics, role, torques)
    data, i = physics.data, physics.roles.index(role)
    tip = int(physics.bind(physics.hand.tip_geoms[i]).element_id)
    contacts = [c for c in data.contact[:data.ncon] if tip in (c.geom1, c.geom2)]
    assert len(contacts) == 1, "one point contact, on an obstacle"
    other = contacts[0].geom2 if contacts[0].geom1 == tip else contacts[0].geom1
    assert physics.model.geom(other).name in {name for name, _, _ in RODS + PLATES}
    body = int(physics.bind(physics.hand.tip_bodies[i]).element_id)
    on_tip_body = [c for c in data.contact[:data.ncon] if body in physics.model.geom_bodyid[[c.geom1, c.geom2]]]
    assert len(on_tip_body) == 1  # the wrench sensor sees this contact alone
    point = np.mean([c.pos for c in contacts], axis=0)
    sensed = physics.sensed_contact(role)
    assert sensed is not None
    assert np.linalg.norm(sensed[0] - point) < SENSED_WITHIN_M
    site = physics.hand.tip_sites[i]
    along = (data.site_xmat[physics.bind(site).element_id].reshape(3, 3).T
             @ (point - data.site_xpos[physics.bind(site).element_id]))[2]
    half_length = physics.model.geom_size[tip, 1]
    assert (abs(along) <= half_length) == (where == "cylinder")
    assert excursion < HELD_BOUND_RAD


HOLD_S = 3.0
HOLD_DISPLACEMENT_M = 0.005
HOLD_TILT_RAD = 0.3


def test_the_shadow_holds_the_cylinder_with_the_thesis_network():
    """The thesis' Table 5.1 network on the Shadow for 3 s (as research/shadow_rotation.py runs it):
    the cylinder stays within 5 mm of its start and 0.3 rad of upright, every tip touching it."""
    from sim.fingertip import Params
    from sim.fingertip_rotation import CpgDriver, thesis_chapter5_network
    from sim.hands.rotation import simulate_hand_rotation
    from sim.hands.scene import HandScenePhysics
    from sim.hands.shadow import SHADOW_CONTROL, SHADOW_MOUNT_M, SHADOW_START_POSE

    params = Params()
    spec = dataclasses.replace(params.model_spec(), tip_radius_mm=7.05)
    physics = HandScenePhysics.of(load_shadow, spec, SHADOW_MOUNT_M)
    driver = CpgDriver(thesis_chapter5_network("5.1"), params.feedback_law(), params.control_dt_s)
    episode = simulate_hand_rotation(driver, HOLD_S, physics, SHADOW_CONTROL, params.gains(),
                                     start_pose=SHADOW_START_POSE, settle_s=params.settle_s)
    assert episode.displacement.max() < HOLD_DISPLACEMENT_M
    assert episode.tilt.max() < HOLD_TILT_RAD
    assert (episode.touch[episode.t >= params.settle_s] > 0).any(axis=0).all()
