"""The thesis' Ch. 6 four-finger hand (3 DOF per finger) in MuJoCo, and its CPG controller.

Model (``hand_mjcf``, dm_control.mjcf): a palm fixed facing down above a cylinder
with a vertical axis.  Finger i's base sits at angle (i − 1)·π/2 on a circle of
radius ``base_radius_m`` around the hand axis; its joints are

* joint 1, abduction about the vertical (Table 6.2: ±π/9); positive turns the
  fingertip counter-clockwise (seen from above) around the object, so a
  counter-clockwise rotation of the object raises it, as in Fig. 6.10(b);
* joint 2, flexion of the proximal link, which hangs straight down at 0 and
  swings the fingertip towards the hand axis for positive angles (−π/2 … 4π/9);
* joint 3, flexion of the distal link relative to the proximal one (0 … π/2).

Each fingertip is its own body (a sphere); each joint has a position servo (the hardware's
3 ms servo loop).  ``build_hand`` loads it as a robot hand (``sim.hands``, ``KURITA_HAND``):
``load_hand`` adds each fingertip's touch and force/torque (6-axis) sensors, ``HandPhysics`` reads them.

Controller (``HandTask``): the two-neuron CPG of Table 6.2 (``sim.matsuoka``)
drives two sets of fingers, facing pairs (1, 3) and (2, 4) for rotating and
lifting, adjacent pairs (1, 2) and (3, 4) for sliding.  Each neuron's motion
triggers start approach → manipulation (contact command) and release → back
(return command).  The joint-margin feedback S (Eqs. 6.1–6.4) closes the loop;
while a set manipulates, the object velocity is set from the neural output of
the grasping set (ω_oz = k_w·y_g, Eq. 6.9; v_oz = k_v·y_g, Eq. 6.10;
v_ox = k_v·y_g, Eq. 6.11), turned into fingertip velocities by Eq. 6.8 at the
contacts sensed from the force/torque sensors (Appendix B, ``sim.contact_sensing``,
which also gives the object centre) and into servo targets by inverse kinematics;
the grasping fingers press with the forces of Eqs. 6.5–6.7 (``sim.grasp_force``).
The object's size is not used: the first grasp closes until contact is sensed.
"""
from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from sim.physics_util import yaw_and_tilt  # (chooses the GL backend before dm_control loads)
from dm_control import mjcf  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_env import specs  # noqa: E402
import mujoco  # noqa: E402

from pipeline.settings import AT_LEAST_ONE, NON_NEGATIVE, POSITIVE, Each, Interval, Options, Pair, Relation, Settings  # noqa: E402
from sim import physics_clock  # noqa: E402
from sim.contact_sensing import object_centre, sphere_contact  # noqa: E402
from sim.grasp_force import distribute  # noqa: E402
from sim.hands import FingerDescription, Hand, HandDescription, HandPhysics, load_hand  # noqa: E402
from sim.matsuoka import MatsuokaNetwork, NetworkStepper, motion_triggers, output, thesis_chapter6_network  # noqa: E402

N_FINGERS = 4
# Table 6.2: the preset movable range of joints 1, 2, 3 (rad), rows = joint.  The abduction range
# ±π/9 = ±0.35 rad is a little narrower than MuJoCo Menagerie's Allegro hand (±0.47 rad).
THESIS_JOINT_RANGES = ((-np.pi / 9, np.pi / 9), (-np.pi / 2, 4 * np.pi / 9), (0.0, np.pi / 2))
# Which neuron drives which finger (index 0 → N1, 1 → N2), thesis Ch. 6.
FACING_PAIRS = (0, 1, 0, 1)  # fingers 1, 3 ↔ N1; 2, 4 ↔ N2 (rotate, lift)
ADJACENT_PAIRS = (0, 0, 1, 1)  # fingers 1, 2 ↔ N1; 3, 4 ↔ N2 (slide, Fig. 6.17)

Motion = Literal["rotate", "lift", "slide"]


# ---------------------------------------------------------------- geometry and kinematics
@dataclass(frozen=True)
class HandGeometry(Settings):
    """Dimensions of the hand (m).  The thesis gives no link lengths; these are chosen so that
    every object of 50–80 mm is reachable with all joints inside Table 6.2's ranges."""

    base_radius_m: float = 0.09  # hand axis → finger base (joint 1, 2 axes)
    finger_depth_m: float = 0.09  # finger base height above the grasp height
    proximal_m: float = 0.06
    distal_m: float = 0.06  # joint 3 → fingertip centre
    fingertip_radius_m: float = 0.01
    joint_ranges: tuple = THESIS_JOINT_RANGES  # (min, max) of joints 1, 2, 3

    CONSTRAINTS = {**{name: POSITIVE for name in ("base_radius_m", "finger_depth_m", "proximal_m", "distal_m",
                                                  "fingertip_radius_m")},
                   "joint_ranges": Each(Pair(), 3)}

    @property
    def limits(self) -> np.ndarray:
        return np.asarray(self.joint_ranges, dtype=float)

    def base_angle(self, finger: int) -> float:
        return finger * np.pi / 2

    def base_position(self, finger: int, grasp_height_m: float) -> np.ndarray:
        a = self.base_angle(finger)
        return np.array([self.base_radius_m * np.cos(a), self.base_radius_m * np.sin(a),
                         grasp_height_m + self.finger_depth_m])


def forward_kinematics(geometry: HandGeometry, finger: int, q, grasp_height_m: float) -> np.ndarray:
    """Fingertip centre (world, m) of ``finger`` (0-based) at joint angles q = (θ1, θ2, θ3)."""
    q1, q2, q3 = q
    reach = geometry.proximal_m * np.sin(q2) + geometry.distal_m * np.sin(q2 + q3)  # towards the hand axis
    drop = geometry.proximal_m * np.cos(q2) + geometry.distal_m * np.cos(q2 + q3)  # below the base
    heading = geometry.base_angle(finger) + np.pi - q1  # inward direction turned by joint 1 (axis −z)
    base = geometry.base_position(finger, grasp_height_m)
    return base + np.array([reach * np.cos(heading), reach * np.sin(heading), -drop])


def inverse_kinematics(geometry: HandGeometry, finger: int, target, grasp_height_m: float) -> np.ndarray:
    """Joint angles placing the fingertip centre at ``target`` (the flexed-inward branch, θ3 ≥ 0).

    Unreachable targets are pulled onto the workspace boundary (θ3 = 0); the result is
    not clipped to the joint ranges (the servos' joint limits do that in the physics).
    Scalar ``math`` throughout: it runs four times every control period.
    """
    a = finger * math.pi / 2  # geometry.base_angle, inlined: this runs four times every control period
    x, y, z = target
    dx = x - geometry.base_radius_m * math.cos(a)
    dy = y - geometry.base_radius_m * math.sin(a)
    drop = grasp_height_m + geometry.finger_depth_m - z
    q1 = math.remainder(a + math.pi - math.atan2(dy, dx), 2 * math.pi)
    reach = math.hypot(dx, dy)
    if abs(q1) > math.pi / 2:
        # The tip is beyond the base, on the outer side: keep joint 1 near 0 and reach backwards.
        q1 = math.remainder(q1 + math.pi, 2 * math.pi)
        reach = -reach
    l1, l2 = geometry.proximal_m, geometry.distal_m
    cos_q3 = (reach * reach + drop * drop - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    q3 = math.acos(min(1.0, max(-1.0, cos_q3)))
    q2 = math.atan2(reach, drop) - math.atan2(l2 * math.sin(q3), l1 + l2 * math.cos(q3))
    return np.array([q1, q2, q3])


# ---------------------------------------------------------------- the thesis' control laws
def joint_margins(q, limits) -> np.ndarray:
    """Eq. 6.1: m_ij = min(|C_ij,min − θ_ij|, |C_ij,max − θ_ij|); q (..., joints), limits (joints, 2)."""
    q = np.asarray(q, dtype=float)
    limits = np.asarray(limits, dtype=float)
    return np.minimum(np.abs(limits[:, 0] - q), np.abs(limits[:, 1] - q))


def finger_margins(q, limits) -> np.ndarray:
    """Eq. 6.2: n_i = min_j m_ij, the joint of finger i closest to its limit; q (fingers, joints)."""
    return joint_margins(q, limits).min(axis=-1)


def neuron_selection(assignment, n_neurons: int = 2) -> np.ndarray:
    """Eqs. 6.3–6.4's A_ki (neurons × fingers): true where finger i belongs to neuron k."""
    return np.asarray(assignment)[None, :] == np.arange(n_neurons)[:, None]


def margin_feedback(margins, selection, gain: float) -> np.ndarray:
    """Eqs. 6.3–6.4: S_k = k_s · min over the fingers i with A_ki of n_i (``selection`` = A)."""
    return gain * np.where(selection, margins, np.inf).min(axis=1)


def finger_velocities(object_velocity, object_angular_velocity, contact_offsets) -> np.ndarray:
    """Eq. 6.8: v_i = v_o − r_i × ω_o (= v_o + ω_o × r_i) for contact offsets r_i from the object centre."""
    wx, wy, wz = (float(w) for w in object_angular_velocity)
    # ω × r as one product with ω's cross-product matrix (np.cross costs more than a control step).
    cross = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    return np.asarray(object_velocity, dtype=float) + np.asarray(contact_offsets, dtype=float) @ cross.T


# ---------------------------------------------------------------- the MuJoCo model
@dataclass(frozen=True)
class ObjectSpec(Settings):
    diameter_mm: float = 50.0
    length_m: float = 0.08
    mass_kg: float = 0.05
    friction: float = 1.0  # fingertip–object sliding friction (the Ch. 5 value)
    spin_friction_m: float = 0.005  # soft-finger torsional friction (condim 4)
    # Height of the first grasp above the object's centre (against gravity).  Lifting
    # regrasps ever lower on the object; starting above the centre keeps the centre of mass
    # below the contacts, where a two-finger grasp about one contact axis is stable.
    grasp_offset_m: float = 0.0

    CONSTRAINTS = {"diameter_mm": Interval(10.0, 150.0), "length_m": POSITIVE, "mass_kg": POSITIVE,
                   "friction": POSITIVE, "spin_friction_m": NON_NEGATIVE, "grasp_offset_m": Interval()}
    RELATIONS = (Relation(("grasp_offset_m", "length_m"), "|grasp_offset_m| <= length_m / 2 (on the object)",
                          lambda offset, length: abs(offset) <= length / 2),)

    @property
    def radius_m(self) -> float:
        return self.diameter_mm / 2000.0


# The generic hand layer's roles for fingers 1-4.  The Ch. 6 hand's four fingers are alike; the
# roles only name them in that layer (its sensors are "<role>_touch", ...), as the Allegro's four.
FINGER_ROLES = ("thumb", "index", "middle", "ring")


def _finger_description(finger: int) -> FingerDescription:
    name = f"f{finger + 1}"
    return FingerDescription(role=FINGER_ROLES[finger], tip_body=f"{name}_tip",
                             joints=tuple(f"{name}_j{j}" for j in (1, 2, 3)),
                             actuators=tuple(f"{name}_servo{j}" for j in (1, 2, 3)), tip_geom=f"{name}_tip")


# The hand as sim.hands describes a robot hand.  Its MJCF is no file: hand_mjcf writes it for each
# object and geometry and build_hand hands the root to load_hand; ``mjcf`` names the module that writes it.
KURITA_HAND = HandDescription(
    name="kurita_hand", mjcf=Path(__file__), fingers=tuple(_finger_description(f) for f in range(N_FINGERS)),
    notes=("the MJCF built in code (sim.hand_model.hand_mjcf) for each object and hand geometry",))


@dataclass(frozen=True)
class HandModel:
    """The built hand: its MJCF root, the hand as ``load_hand`` read it (per finger its joints,
    servos, tip site and sensors, in ``KURITA_HAND`` order) and the object's own elements."""

    root: mjcf.RootElement
    hand: Hand
    geometry: HandGeometry
    object: ObjectSpec
    grasp_height_m: float
    object_joint: object
    hold: object  # weld of the object to the world until the first grasp is sensed
    up: float = 1.0  # world up along z: +1 with the hand facing down, −1 facing up
    table: bool = False  # a table carries the object's weight (sliding)


# Which way the palm faces for each motion.  Lifting (Eq. 6.10) moves the object away from the
# palm: the thesis' lift drives joint 3 to its limit 0 (extension), reached first by the smaller
# object (Sec. 6.3.3), and a fingertip only extends its distal joint when it moves away from the
# finger base.  With the palm facing down that would push the object down, so the hand lifts
# facing up (modelled as gravity along +z: the same physics as the hand turned over).
HAND_FACING = {"rotate": "down", "lift": "up", "slide": "down"}
# Sliding (Eq. 6.11) shifts the object along a table.  Its grasping sets are adjacent fingers,
# 90° apart around the cylinder, and two such fingertips cannot hold it in the air at μ = 1:
# balancing their normal forces takes a tangential force equal to the normal one at each,
# the edge of the cone, and nothing is left to carry the weight.
SUPPORTED = {"rotate": False, "lift": False, "slide": True}
TABLE_FRICTION = 0.3


NOSLIP_ITERATIONS = 0
GRASP_HEIGHT_M = 0.25  # object centre height at the start; the floor (z = 0) catches a dropped object
SERVO_GAIN_NM_PER_RAD = 4.0
SERVO_FORCE_LIMIT_NM = 3.0  # the actuator's 0.3 N m rating × harmonic gear, derated (Table 6.1)
# Re-solve the grasp forces once a contact has moved this far or its normal turned this much.
GRASP_RESOLVE_M = 0.0005
GRASP_RESOLVE_RAD = 0.01
TIP_MASS_KG = 0.01  # the fingertip body below the force/torque sensor (its weight is tared off the reading)


# World up along z for each way the palm faces (HandModel.up).
UP = {"down": 1.0, "up": -1.0}


def hand_mjcf(obj: ObjectSpec = ObjectSpec(), geometry: HandGeometry = HandGeometry(),
              timestep_s: float = 0.001, facing: str = "down", table: bool = False) -> mjcf.RootElement:
    """The MJCF of the hand above (``facing`` "down") or below ("up") the cylinder, the object's
    free joint "object" and its weld "hold"; ``table``: a table top under the object's lower end
    (sliding).  ``KURITA_HAND`` names the hand's parts in it."""
    if facing not in UP:
        raise ValueError(f"facing must be 'down' or 'up', got {facing!r}")
    up = UP[facing]
    root = mjcf.RootElement(model="kurita_hand")
    root.option.timestep = timestep_s
    root.option.gravity = (0, 0, -9.81 * up)
    # Elliptic cones with a high impratio stop the slow creep of held soft contacts (field notes).
    root.option.cone = "elliptic"
    root.option.impratio = 10
    root.option.noslip_iterations = NOSLIP_ITERATIONS
    root.compiler.angle = "radian"
    root.default.geom.solref = (0.01, 1)
    root.worldbody.add("light", pos=(0, 0, 1.0), dir=(0, 0, -1))
    root.worldbody.add("geom", name="floor", type="plane", size=(0.5, 0.5, 0.01), rgba=(0.8, 0.8, 0.8, 1))
    z_grasp = GRASP_HEIGHT_M
    palm_z = z_grasp + geometry.finger_depth_m
    root.worldbody.add("geom", name="palm", type="cylinder", contype=0, conaffinity=0,
                       size=(geometry.base_radius_m + 0.015, 0.01), pos=(0, 0, palm_z + 0.025),
                       rgba=(0.3, 0.3, 0.35, 1))
    for finger in range(N_FINGERS):
        name = f"f{finger + 1}"
        base = geometry.base_position(finger, z_grasp)
        inward = geometry.base_angle(finger) + np.pi
        # Body frame: x towards the hand axis, z up; joint 1 turns about −z, joints 2, 3 about −y.
        quat = (np.cos(inward / 2), 0, 0, np.sin(inward / 2))
        b0 = root.worldbody.add("body", name=f"{name}_base", pos=base, quat=quat)
        b0.add("inertial", pos=(0, 0, 0), mass=0.02, diaginertia=(1e-6, 1e-6, 1e-6))
        finger_joints = [b0.add("joint", name=f"{name}_j1", type="hinge", axis=(0, 0, -1))]
        b1 = b0.add("body", name=f"{name}_proximal")
        finger_joints.append(b1.add("joint", name=f"{name}_j2", type="hinge", axis=(0, -1, 0)))
        b1.add("geom", name=f"{name}_proximal", type="capsule", size=(0.008,),
               fromto=(0, 0, 0, 0, 0, -geometry.proximal_m), contype=0, conaffinity=0, rgba=(0.5, 0.5, 0.6, 1))
        b2 = b1.add("body", name=f"{name}_distal", pos=(0, 0, -geometry.proximal_m))
        finger_joints.append(b2.add("joint", name=f"{name}_j3", type="hinge", axis=(0, -1, 0)))
        # Links do not collide (the fingertips do the manipulating, as in the thesis' hand).
        b2.add("geom", name=f"{name}_distal", type="capsule", size=(0.007,),
               fromto=(0, 0, 0, 0, 0, -geometry.distal_m + geometry.fingertip_radius_m),
               contype=0, conaffinity=0, rgba=(0.5, 0.5, 0.6, 1))
        tip = b2.add("body", name=f"{name}_tip", pos=(0, 0, -geometry.distal_m))
        tip.add("geom", name=f"{name}_tip", type="sphere", size=(geometry.fingertip_radius_m,), mass=TIP_MASS_KG,
                condim=4, friction=(obj.friction, obj.spin_friction_m, 0.0001), rgba=(0.9, 0.5, 0.2, 1))
        for j, joint in enumerate(finger_joints):
            joint.range = geometry.joint_ranges[j]
            joint.limited = True
            joint.damping = 0.05
            joint.armature = 0.0001
            root.actuator.add("position", name=f"{name}_servo{j + 1}", joint=joint, kp=SERVO_GAIN_NM_PER_RAD,
                              ctrlrange=geometry.joint_ranges[j],
                              forcerange=(-SERVO_FORCE_LIMIT_NM, SERVO_FORCE_LIMIT_NM))
    object_z = z_grasp - up * obj.grasp_offset_m
    if table:
        root.worldbody.add("geom", name="table", type="box", size=(0.3, 0.3, 0.01),
                           pos=(0, 0, object_z - up * (obj.length_m / 2 + 0.01)),
                           friction=(TABLE_FRICTION, obj.spin_friction_m, 0.0001), rgba=(0.6, 0.5, 0.4, 1))
    body = root.worldbody.add("body", name="object", pos=(0, 0, object_z))
    body.add("freejoint", name="object")
    body.add("geom", name="object", type="cylinder", size=(obj.radius_m, obj.length_m / 2), mass=obj.mass_kg,
             condim=4, friction=(obj.friction, obj.spin_friction_m, 0.0001), rgba=(0.2, 0.5, 0.8, 1))
    body.add("site", name="object_mark", pos=(obj.radius_m * 0.8, 0, obj.length_m / 2), size=(0.004,))
    # The object is handed in: held where it is until the fingertips have closed on it (HandTask).
    root.equality.add("weld", name="hold", body1="object")
    return root


def build_hand(obj: ObjectSpec = ObjectSpec(), geometry: HandGeometry = HandGeometry(),
               timestep_s: float = 0.001, facing: str = "down", table: bool = False) -> HandModel:
    """``hand_mjcf``'s hand loaded as ``KURITA_HAND`` (``load_hand`` adds the fingertips' sensors)."""
    root = hand_mjcf(obj, geometry, timestep_s, facing, table)
    return HandModel(root, load_hand(KURITA_HAND, root=root), geometry, obj, GRASP_HEIGHT_M,
                     root.find("joint", "object"), root.find("equality", "hold"), UP[facing], table)


def physics_for(model: HandModel) -> HandPhysics:
    return HandPhysics.from_hand(model.hand)


def set_joint_angles(physics: HandPhysics, q) -> None:
    """Put every finger at q (fingers × 3) and its servo targets there too; recompute kinematics."""
    q = np.asarray(q, dtype=float)
    for finger in range(N_FINGERS):
        physics.data.qpos[physics.qpos_adr[finger]] = q[finger]
        physics.data.ctrl[physics.actuator_ids[finger]] = q[finger]
    physics.forward()


# ---------------------------------------------------------------- the controller
@dataclass(frozen=True)
class ControllerParams(Settings):
    """The CPG controller's knobs.  Gains the thesis gives are its values; the rest are ours.

    ``feedback_gain`` (k_s) and ``velocity_gain`` (k_w) are ours: the thesis gives no k_s, and
    prints k_w = 0.0004 without a unit.  Our k_w = 0.031 rad/s per unit of output is 77.5× the
    printed number (read as rad/s, the printed one would command a 77.5 times slower turn).  Both are set so that the 50 mm object turns about π/3 per cycle
    with a contact period near 4.0 s, the thesis' 50 mm point; the other sizes are then
    predictions of the model.

    ``back_duration_s``: the release (≈ 0.3 s) and the back motion together fill the thesis'
    non-contact period (2.8–2.9 s, Fig. 6.13), so the fingers reach the preset initial
    position just before the next contact command at every size.  The slow return matters
    for the non-contact period: a finger released near its joint limit (the larger object)
    recovers its margin, and with it the feedback S of its neuron, later, which holds that
    neuron off longer.  It offsets part of the shortening of the non-contact period that the
    other neuron's feedback causes (its contact ends sooner on a larger object), see
    sim/size_sweep.py.
    """

    motion: Motion = "rotate"
    feedback_gain: float = 28.0  # k_s (Eqs. 6.3–6.4), per rad of joint margin
    velocity_gain: float = 0.031  # k_w (Eq. 6.9), rad/s per unit of neural output
    lift_gain: float = 0.0006  # k_v (Eqs. 6.10, 6.11), m/s per unit of neural output
    feedback: bool = True
    # The object-level loop (CPG, Eq. 6.8, inverse kinematics) runs every control period;
    # MuJoCo's position servos track the targets every physics step.  The hardware ran the
    # object loop at 60 ms and its finger servos at 3 ms.  24 ms (24 physics steps, one
    # mj_step call) gives the cycle, contact and non-contact periods of a 12 ms loop within
    # 0.3 % and the rotation per cycle within 0.7 % (50 and 75 mm), at half the controller's cost.
    control_period_s: float = 0.024
    approach_speed_m_s: float = 0.1
    touch_threshold_n: float = 0.05
    # Eqs. 6.5–6.7 (sim.grasp_force): each grasping fingertip presses with at least this normal
    # force, inside friction cones of μ / friction_safety (μ: ObjectSpec.friction).  The thesis
    # gives neither; 1.4 is Johansson and Westling's human grip margin (Ch. 3.3.1).
    min_normal_force_n: float = 2.0
    friction_safety: float = 1.4
    # The first grasp: all four fingertips close from the preset initial position until their
    # sensors respond; the object is released this long after the last one touched.
    grasp_settle_s: float = 0.2
    release_clearance_m: float = 0.008
    release_speed_m_s: float = 0.03
    back_duration_s: float = 2.5
    home_radius_m: float = 0.058  # preset initial position, outside every object up to 80 mm

    CONSTRAINTS = {"motion": Options(("rotate", "lift", "slide")), "feedback_gain": NON_NEGATIVE,
                   "friction_safety": AT_LEAST_ONE,
                   **{name: POSITIVE for name in ("control_period_s", "approach_speed_m_s", "touch_threshold_n",
                                                  "release_clearance_m", "release_speed_m_s", "back_duration_s",
                                                  "home_radius_m", "min_normal_force_n", "grasp_settle_s")}}

    @property
    def assignment(self) -> tuple:
        return ADJACENT_PAIRS if self.motion == "slide" else FACING_PAIRS


PHASES = ("approach", "manipulate", "release", "back", "idle")
# Phases in which a fingertip on the object moves with it (Eq. 6.8).
_FOLLOWING = ("approach", "manipulate", "release")


@dataclass
class FingerState:
    """One finger's motion.  Points are (x, y, z) lists of floats: the controller's arithmetic on
    them is scalar, since numpy's per-call cost on 3-vectors would exceed the physics step."""

    phase: str
    target: list  # commanded fingertip centre (world)
    phase_start: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    contact_radius: float = math.nan
    phase_elapsed: float = 0.0


class HandTask(control.Task):
    """dm_control task: the CPG controller acting on the hand every control period.

    ``before_step`` (dm_control's hook, once per physics step) runs ``control_step`` every
    ``control_period_s``; ``simulate_hand`` calls ``control_step`` directly and then advances
    MuJoCo by the whole control period in one ``mujoco.mj_step(..., nstep)``.
    """

    def __init__(self, model: HandModel, params: ControllerParams = ControllerParams(),
                 network: MatsuokaNetwork | None = None):
        self.model = model
        self.params = params
        self.network = network or thesis_chapter6_network()
        self.assignment = tuple(params.assignment)
        self.selection = neuron_selection(self.assignment)
        self.limits = model.geometry.limits
        self.cpg: NetworkStepper | None = None
        self._steps_since_control = 0
        self.fingers: list[FingerState] = []
        self.feedback = np.zeros(2)
        self.y = np.zeros(2)
        self.object_velocity = np.zeros(3)
        self.object_angular_velocity = np.zeros(3)
        self.center = [0.0, 0.0, 0.0]

    @property
    def u(self) -> np.ndarray:
        return self.cpg.u

    @property
    def v(self) -> np.ndarray:
        return self.cpg.v

    # -- helpers
    def home(self, finger: int) -> list:
        a = self.model.geometry.base_angle(finger)
        r = self.params.home_radius_m
        return [r * math.cos(a), r * math.sin(a), self.model.grasp_height_m]

    def _radial(self, finger: int, point) -> tuple[float, float, float]:
        """Horizontal distance from the object centre (estimate) to ``point`` and its unit direction."""
        dx, dy = point[0] - self.center[0], point[1] - self.center[1]
        norm = math.hypot(dx, dy)
        if norm < 1e-9:
            a = self.model.geometry.base_angle(finger)
            return 0.0, math.cos(a), math.sin(a)
        return norm, dx / norm, dy / norm

    def _bind_addresses(self, physics: HandPhysics):
        """The hand's addresses from ``physics``'s readers (the joints' and servos' flattened in
        finger order), the object's weld through ``physics.bind``, and MuJoCo's arrays: the control
        loop indexes them directly (a bind per element and step costs several times the physics step)."""
        self._physics = physics
        self._qpos = np.concatenate(physics.qpos_adr)
        self._dof = np.array(physics.dof_adr)
        self._ctrl = np.concatenate(physics.actuator_ids)
        self._hold = int(physics.bind(self.model.hold).element_id)
        # Each fingertip body's weight (the sensor reads it with the contacts').
        self._tip_weight = physics.model.body_subtreemass[physics.body_ids, None] * physics.model.opt.gravity
        # The external force of Eq. 6.5: the weight, unless a table carries it.
        self._object_weight = (0.0 if self.model.table else self.model.object.mass_kg) * np.array(
            physics.model.opt.gravity)
        self._model, self._data = physics.model.ptr, physics.data.ptr
        self._jacp = np.zeros((3, self._model.nv))
        self._ctrl_low = np.tile(self.limits[:, 0], N_FINGERS).tolist()
        self._ctrl_high = np.tile(self.limits[:, 1], N_FINGERS).tolist()

    def joint_angles(self, physics=None) -> np.ndarray:
        """(fingers, 3) measured joint angles."""
        return self._data.qpos[self._qpos].reshape(N_FINGERS, 3)

    def touch_forces(self, physics=None) -> np.ndarray:
        return self._data.sensordata[self._physics.touch_adr]

    # -- dm_control Task interface
    def initialize_episode(self, physics):
        """All four fingertips close from the preset initial position until each senses the object
        (held in the hand by a weld meanwhile); ``grasp_settle_s`` after the last touch the weld lets
        go, the CPG starts (N1 leading) and the inactive set releases."""
        geometry = self.model.geometry
        self._bind_addresses(physics)
        # The object is handed in on the hand's axis: the centre estimate starts there and is
        # corrected from the sensed contacts (``sensed_contacts``).
        self.center = [0.0, 0.0, self.model.grasp_height_m]
        self.fingers = [FingerState("approach", self.home(f), self.home(f)) for f in range(N_FINGERS)]
        q = [inverse_kinematics(geometry, f, state.target, self.model.grasp_height_m)
             for f, state in enumerate(self.fingers)]
        set_joint_angles(physics, np.clip(q, geometry.limits[:, 0], geometry.limits[:, 1]))
        self._data.eq_active[self._hold] = 1
        self.grasped_for_s = math.nan  # time since all four fingertips sensed the object (NaN: not yet)
        self.cpg = NetworkStepper(self.network, np.array([0.5 * self.network.u0, 0.0]), np.zeros(2))
        self.y = np.zeros(2)
        self.contacts = [None] * N_FINGERS
        self.grasp_forces = np.zeros((N_FINGERS, 3))
        self._solved_grasp = None  # (grasping fingers, points, normals) the grasp forces were solved for
        self._steps_since_control = 0
        self.control_step()

    def _start_cpg(self):
        """The first grasp is made: let the object go and hand the fingers to the CPG."""
        self._data.eq_active[self._hold] = 0
        self.y = output(self.cpg.u)
        for finger in range(N_FINGERS):
            if self.y[self.assignment[finger]] <= 0:
                self._start(finger, "release")

    def sensed_contacts(self) -> list:
        """Per finger: (contact point, unit normal into the object), world frame, from its force/torque
        sensor by intrinsic contact sensing (Appendix B, ``sim.contact_sensing``); None where the
        touch sensor does not respond.  The sensor reads the force the finger exerts on the
        fingertip body: the contact's wrench is its negative less the fingertip's own weight."""
        data, physics, radius = self._data, self._physics, self.model.geometry.fingertip_radius_m
        sensors, threshold = data.sensordata, self.params.touch_threshold_n
        out = []
        for finger in range(N_FINGERS):
            if sensors[physics.touch_adr[finger]] <= threshold:
                out.append(None)
                continue
            site = physics.site_ids[finger]
            rotation = data.site_xmat[site].reshape(3, 3)
            force = -(rotation @ sensors[physics.force_adr[finger]]) - self._tip_weight[finger]
            moment = -(rotation @ sensors[physics.torque_adr[finger]])
            offset = sphere_contact(force, moment, radius)
            out.append((data.site_xpos[site] + offset, offset / radius))
        return out

    def _grasp_forces(self, grasping: list) -> np.ndarray:
        """Eqs. 6.5–6.7 for the grasping fingers at their sensed contacts (the object's weight is the
        external force; the manipulation fingers touch nothing).  One fingertip alone cannot
        balance it: it presses with the margin force.  The LP is solved again once the grasping set
        changes or a contact has moved ``GRASP_RESOLVE_M`` or turned ``GRASP_RESOLVE_RAD`` since
        the last solution (a solve costs several physics steps); otherwise that solution stands."""
        p, forces = self.params, np.zeros((N_FINGERS, 3))
        if not grasping:
            self._solved_grasp = None
            return forces
        points = np.array([self.contacts[f][0] for f in grasping]) - np.asarray(self.center)
        normals = np.array([self.contacts[f][1] for f in grasping])
        solved = self._solved_grasp
        if (solved is not None and solved[0] == grasping
                and np.abs(points - solved[1]).max() < GRASP_RESOLVE_M
                and np.abs(normals - solved[2]).max() < GRASP_RESOLVE_RAD):
            return self.grasp_forces
        self._solved_grasp = (grasping, points, normals)
        # Inside the cones of μ / friction_safety where that balances, else of μ itself (two adjacent
        # fingertips, 90° apart, need μ ≥ 1), else the margin force along each normal.
        for friction in (self.model.object.friction / p.friction_safety, self.model.object.friction):
            if len(grasping) < 2:
                break
            try:
                forces[grasping] = distribute(points, normals, self._object_weight, np.zeros(3), friction,
                                              self.model.object.spin_friction_m, p.min_normal_force_n).forces
                return forces
            except ValueError:
                continue
        forces[grasping] = p.min_normal_force_n * normals
        return forces

    def before_step(self, action, physics):
        self._steps_since_control += 1
        if self._steps_since_control >= self.substeps(physics.timestep()):
            self._steps_since_control = 0
            self.control_step()

    def substeps(self, timestep_s: float) -> int:
        """Physics steps per control period (the control period is a whole number of them)."""
        return max(1, int(round(self.params.control_period_s / timestep_s)))

    def action_spec(self, physics):
        # The CPG is the whole controller: the task takes no external action.
        return specs.BoundedArray((0,), float, (), (), name="none")

    def get_observation(self, physics):
        return collections.OrderedDict(y=self.y.copy(), feedback=self.feedback.copy(),
                                       joint_angles=self.joint_angles(physics))

    def get_reward(self, physics):
        return float(self.object_angular_velocity[2])

    # -- the control law
    def _start(self, finger: int, phase: str):
        state = self.fingers[finger]
        state.phase = phase
        state.phase_start = list(state.target)
        state.phase_elapsed = 0.0

    def control_step(self):
        """One control period: feedback (Eqs. 6.1–6.4), CPG, motion triggers, Eqs. 6.8–6.11, servo targets.

        Written for speed (it runs every control period): array work once for all fingers,
        scalar float arithmetic per finger.
        """
        p = self.params
        dt = p.control_period_s
        data = self._data
        self.contacts = self.sensed_contacts()
        sensed = [c for c in self.contacts if c is not None]
        if len(sensed) >= 2:  # the object state from the sensed contacts (horizontal position)
            cx, cy, _ = object_centre([c[0] for c in sensed], [c[1] for c in sensed])
            self.center = [float(cx), float(cy), self.center[2]]
        margins = finger_margins(self.joint_angles(), self.limits)
        self.feedback = margin_feedback(margins, self.selection, p.feedback_gain) if p.feedback else np.zeros(2)
        if math.isnan(self.grasped_for_s) or self.grasped_for_s < p.grasp_settle_s:
            self._first_grasp(dt, len(sensed) == N_FINGERS)
            return
        y_before = self.y
        self.y = self.cpg.step(dt, self.feedback)
        contact_cmd, return_cmd = motion_triggers(y_before, self.y)
        contact_cmd, return_cmd, y = contact_cmd.tolist(), return_cmd.tolist(), self.y.tolist()
        for finger, k in enumerate(self.assignment):
            if contact_cmd[k]:
                self._start(finger, "approach")
            elif return_cmd[k]:
                self._start(finger, "release")
        # y_g: the output of the grasping set.  The object has one velocity, so while both sets
        # grasp (the hand-over) the larger output sets it and both sets follow it through Eq. 6.8.
        y_g = max((y[k] for k, f in zip(self.assignment, self.fingers) if f.phase == "manipulate"), default=0.0)
        velocity, angular_velocity = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        if p.motion == "rotate":
            angular_velocity[2] = p.velocity_gain * y_g  # Eq. 6.9
        elif p.motion == "lift":
            velocity[2] = self.model.up * p.lift_gain * y_g  # Eq. 6.10, away from the palm
        else:
            velocity[0] = p.lift_gain * y_g  # Eq. 6.11
        self.object_velocity, self.object_angular_velocity = np.array(velocity), np.array(angular_velocity)
        # Eq. 6.8 for every finger at once (only the followers use theirs): r_i is the sensed
        # contact where there is one, else the fingertip target.
        offsets = np.array([c[0] if c is not None else f.target for c, f in zip(self.contacts, self.fingers)]) \
            - self.center
        steps = (finger_velocities(velocity, angular_velocity, offsets) * dt).tolist()
        tips = data.site_xpos[self._physics.site_ids].tolist()
        touch = data.sensordata[self._physics.touch_adr].tolist()
        touching = [t > p.touch_threshold_n for t in touch]
        for finger in range(N_FINGERS):
            # The other set holds the object: at least one of its fingertips senses it.
            held = any(touching[f] for f, k in enumerate(self.assignment) if k != self.assignment[finger])
            self._advance(finger, tips[finger], touch[finger], steps[finger], dt, held)
        self.center = [c + v * dt for c, v in zip(self.center, velocity)]
        self._command_servos()

    def _first_grasp(self, dt: float, all_touching: bool):
        """Close every fingertip until it senses the object; count the time all four have."""
        p, physics = self.params, self._physics
        for finger, state in enumerate(self.fingers):
            if state.phase == "approach":
                self._advance(finger, self._data.site_xpos[physics.site_ids[finger]].tolist(),
                              float(self._data.sensordata[physics.touch_adr[finger]]), [0.0, 0.0, 0.0], dt)
        if all_touching:
            self.grasped_for_s = (0.0 if math.isnan(self.grasped_for_s) else self.grasped_for_s) + dt
        self._command_servos()
        if self.grasped_for_s >= p.grasp_settle_s:
            self._start_cpg()

    def _command_servos(self):
        """Servo targets: inverse kinematics of each target plus, for the grasping fingers, the joint
        offset Jᵀ f / K that makes the servo press with the grasp force f (Eqs. 6.5–6.7).  Grip by
        force, not by a target inside the object: a joint-space squeeze would push along
        J⁻ᵀ K J⁻¹ Δx, which has a vertical part that works the object down the fingers."""
        geometry, height = self.model.geometry, self.model.grasp_height_m
        grasping = [f for f, (state, contact) in enumerate(zip(self.fingers, self.contacts)) if contact is not None
                    and (state.phase == "manipulate" or (state.phase == "approach"
                                                         and not math.isnan(state.contact_radius)))]
        self.grasp_forces = self._grasp_forces(grasping)
        ctrl = []
        for finger, state in enumerate(self.fingers):
            q = inverse_kinematics(geometry, finger, state.target, height)
            if finger in grasping:
                q = q + self._jacobian(finger).T @ self.grasp_forces[finger] / SERVO_GAIN_NM_PER_RAD
            ctrl.extend(q.tolist())
        self._data.ctrl[self._ctrl] = [min(max(c, lo), hi) for c, lo, hi in zip(ctrl, self._ctrl_low, self._ctrl_high)]

    def _jacobian(self, finger: int) -> np.ndarray:
        """3×3 translational Jacobian of the fingertip centre with respect to this finger's joints."""
        mujoco.mj_jacSite(self._model, self._data, self._jacp, None, int(self._physics.site_ids[finger]))
        return self._jacp[:, self._dof[finger]]

    def _advance(self, finger: int, tip, touch_n: float, step, dt: float, held_by_others: bool = True):
        """Move one finger's target by its phase; ``step`` is its Eq. 6.8 displacement this period."""
        p = self.params
        state = self.fingers[finger]
        touching = touch_n > p.touch_threshold_n
        if touching and state.phase in _FOLLOWING:
            # A fingertip on the object moves with it (Eq. 6.8), also while it closes or opens:
            # a fingertip held still on a turning object would slip, and under the cone's budget
            # the tangential slip leaves no friction to carry the weight.
            state.target = [t + s for t, s in zip(state.target, step)]
        cx, cy, cz = self.center
        radius, ux, uy = self._radial(finger, state.target)
        height = state.target[2] - cz
        if state.phase == "approach":
            # Inward until the fingertip sensor responds (the object's size is not used); the grasp
            # force then presses the fingertip on (see _command_servos).
            if math.isnan(state.contact_radius) and touching:
                state.contact_radius = math.hypot(tip[0] - cx, tip[1] - cy)
            radius -= p.approach_speed_m_s * dt
            goal = 0.0 if math.isnan(state.contact_radius) else state.contact_radius
            if radius <= goal:
                radius = goal
                state.phase = "manipulate"
            state.target = [cx + ux * radius, cy + uy * radius, cz + height]
        elif state.phase == "release":
            state.contact_radius = math.nan
            # Open only once the other set has the object (the hand-over's four-finger grasp, Sec.
            # 6.3.3): a return command that comes before the other set's fingertips arrive would
            # otherwise leave the object to fall for the length of their approach.
            if held_by_others or not touching:
                radius += p.release_speed_m_s * dt
            goal = self._radial(finger, state.phase_start)[0] + p.release_clearance_m
            state.target = [cx + ux * min(radius, goal), cy + uy * min(radius, goal), cz + height]
            if radius >= goal:
                self._start(finger, "back")
        elif state.phase == "back":
            # A smooth (cosine) move to the preset initial position in back_duration_s.
            state.phase_elapsed += dt
            s = min(state.phase_elapsed / p.back_duration_s, 1.0)
            blend = 0.5 - 0.5 * math.cos(math.pi * s)
            state.target = [(1 - blend) * a + blend * b for a, b in zip(state.phase_start, self.home(finger))]
            if s >= 1.0:
                state.phase = "idle"


# ---------------------------------------------------------------- one run
@dataclass(frozen=True)
class HandRun:
    """Time series of one run, sampled every control period."""

    t: np.ndarray  # (samples,) s
    y: np.ndarray  # (samples, 2) neural outputs y1, y2
    feedback: np.ndarray  # (samples, 2) S1, S2
    angular_velocity_cmd: np.ndarray  # (samples,) ω_oz commanded (rad/s)
    velocity_cmd: np.ndarray  # (samples, 3) v_o commanded (m/s, world)
    joint_angles: np.ndarray  # (samples, fingers, 3) measured
    joint_targets: np.ndarray  # (samples, fingers, 3) servo targets from inverse kinematics
    object_yaw: np.ndarray  # (samples,) unwrapped rotation about the vertical (rad)
    object_position: np.ndarray  # (samples, 3)
    object_tilt: np.ndarray  # (samples,) angle between the object axis and the vertical (rad)
    touch: np.ndarray  # (samples, fingers) touch sensor (N)
    phase: np.ndarray  # (samples, fingers) index into PHASES
    grasp_height_m: float
    realtime_factor: float
    up: float = 1.0  # the world's up along z: +1 with the hand facing down, −1 facing up (lifting)

    @property
    def object_height(self) -> np.ndarray:
        """(samples,) object centre height against gravity (m)."""
        return self.up * self.object_position[:, 2]


def simulate_hand(obj: ObjectSpec, params: ControllerParams, duration_s: float,
                  geometry: HandGeometry = HandGeometry(), timestep_s: float = 0.001,
                  table: bool | None = None) -> HandRun:
    """Run the CPG-controlled hand on the cylinder ``obj`` for ``duration_s`` of simulated time.

    ``table``: a table under the object (default: for sliding only, see ``SUPPORTED``).

    The controller runs every control period; between runs MuJoCo advances the whole
    period in one ``mj_step(..., nstep)`` (the position servos track the targets at
    every physics step inside it).  The touch sensors and fingertip positions the
    controller then reads are those of the last physics step's start, 1 ms old (the
    hardware sampled its force sensors every 2 ms); a dm_control ``Environment`` on the
    same ``HandTask`` reads them current and agrees within that (tests/test_hand.py).
    """
    model = build_hand(obj, geometry, timestep_s, facing=HAND_FACING[params.motion],
                       table=SUPPORTED[params.motion] if table is None else table)
    physics = physics_for(model)
    task = HandTask(model, params)
    task.initialize_episode(physics)
    substeps = task.substeps(timestep_s)
    n = int(round(duration_s / (substeps * timestep_s)))
    raw_model, data = physics.model.ptr, physics.data.ptr
    object_qpos = int(physics.bind(model.object_joint).qposadr) + np.arange(7)
    phase_index = {name: i for i, name in enumerate(PHASES)}
    # Whole rows of MuJoCo's arrays per control period (plain copies); the columns are picked after.
    qpos, ctrl, sensors = np.empty((n, raw_model.nq)), np.empty((n, raw_model.nu)), np.empty((n, raw_model.nsensordata))
    t, y, feedback = np.empty(n), np.empty((n, 2)), np.empty((n, 2))
    velocity_cmd, angular_velocity_cmd = np.empty((n, 3)), np.empty((n, 3))
    phase = np.empty((n, N_FINGERS), dtype=int)
    wall = time.perf_counter()
    for i in range(n):
        if i:
            task.control_step()
        physics_clock.step(raw_model, data, substeps)
        t[i] = data.time
        qpos[i], ctrl[i], sensors[i] = data.qpos, data.ctrl, data.sensordata
        y[i], feedback[i] = task.y, task.feedback
        velocity_cmd[i], angular_velocity_cmd[i] = task.object_velocity, task.object_angular_velocity
        phase[i] = [phase_index[f.phase] for f in task.fingers]
    wall = time.perf_counter() - wall
    pose = qpos[:, object_qpos]
    yaw, tilt = yaw_and_tilt(pose[:, 3:])  # the object turns far less than π per control period
    joint_angles = qpos[:, np.concatenate(physics.qpos_adr)].reshape(n, N_FINGERS, 3)
    joint_targets = ctrl[:, np.concatenate(physics.actuator_ids)].reshape(n, N_FINGERS, 3)
    return HandRun(t=t, y=y, feedback=feedback, angular_velocity_cmd=angular_velocity_cmd[:, 2],
                   velocity_cmd=velocity_cmd, joint_angles=joint_angles, joint_targets=joint_targets, object_yaw=yaw,
                   object_position=pose[:, :3], object_tilt=tilt, touch=sensors[:, physics.touch_adr], phase=phase,
                   grasp_height_m=model.grasp_height_m,
                   realtime_factor=float(n * substeps * timestep_s / wall) if wall > 0 else float("inf"),
                   up=model.up)
