"""The thesis' Ch. 5.3 fingertip simulator, rebuilt in MuJoCo through dm_control.mjcf.

Model (``build_model``): a vertical cylinder (65 mm, 1.0 kg, gravity 0.1 m/s²,
so it weighs 0.1 N) held in the air by four force-controlled fingertips and
nothing else — the thesis' "hand model consists of only fingertips without
links".  Each fingertip is a sphere on three slide joints driven by three
force motors, starting at 0, 2π/3, π and 4π/3 rad around the object (thumb,
index, middle, ring).  Fingertip–object friction 1.0 with soft, elliptic-cone
contact and torsional friction (condim 6), since a two-finger grasp can only
resist pivoting about the line through its contacts through torsional friction.
Each fingertip carries a touch sensor (the contact log's FSR) and a force/torque sensor
(whose vertical force s_z feeds Eq. 5.4; ``build_model`` says where it departs from the thesis').
``FingertipPhysics`` is the compiled model (a dm_control ``mjcf.Physics``).

Controller (``FingertipTask``, a dm_control ``control.Task``): the four motions of Fig. 5.4
per finger — approach, rotate, release, back — started by the driver's motion triggers (a
contact command starts approach → rotate, a return command release → back), with the force
laws of Eqs. 5.5–5.8 and the object-position PD compensation the thesis adds to the rotating
fingers.  The rotating fingers hold the object by ``ControlGains.grip_law``: the thesis' Ch. 5
grip (Eq. 5.7, "eq_5_7") or the Ch. 6 force distribution (Eqs. 6.5–6.7, ``sim.grasp_force``)
at contacts sensed by Appendix B (``sim.contact_sensing``), "eqs_6_5_to_6_7".  ``FeedbackLaw``
is Eq. 5.4.

Where the force laws go beyond the thesis' text (which gives their form, not their targets
or gains) is listed, with the measurements behind each choice, in docs/fingertip_model.md.

All positions are in metres, forces in newtons, angles in radians.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

from . import physics_util  # noqa: F401  (selects the GL backend before dm_control loads)

import mujoco
import numpy as np
from dm_control import mjcf
from dm_control.rl import control
from dm_env import specs

from .contact_sensing import sphere_contact
from .grasp_force import distribute
from .matsuoka import motion_triggers
from .vec3 import cross
from pipeline.settings import FRACTION, NON_NEGATIVE, POSITIVE, Each, Interval, Options, Relation, Settings

FINGERS = ("thumb", "index", "middle", "ring")
HOME_ANGLES = (0.0, 2.0 * math.pi / 3.0, math.pi, 4.0 * math.pi / 3.0)

# Collision groups: fingertips touch only the object, the object also the floor.
_TIP_TYPE, _OBJECT_TYPE, _FLOOR_TYPE = 2, 1, 4
TIP_COLLISION_BITS = _TIP_TYPE  # a fingertip's (or a robot hand's geom's) contype and conaffinity


@dataclass(frozen=True)
class ModelSpec(Settings):
    """Physical constants of the fingertip simulator (thesis Ch. 5.3.1 where it gives them)."""

    object_diameter_mm: float = 65.0
    object_height_mm: float = 60.0
    object_mass_kg: float = 1.0
    gravity_m_s2: float = 0.1
    friction: float = 1.0
    # Torsional (spin) and rolling friction lengths [m] of the soft fingertip contact.
    torsional_friction_m: float = 0.02
    rolling_friction_m: float = 0.0001
    tip_radius_mm: float = 8.0
    tip_mass_kg: float = 0.05
    # Radial gap between a fingertip at its home point and the object surface.
    home_clearance_mm: float = 6.0
    # Desired object centre o_d (the thesis' (0, 0, 30) mm above its reference; here above the floor).
    center_height_m: float = 0.1
    timestep_s: float = 0.001
    impratio: float = 10.0
    max_tip_force_n: float = 20.0

    CONSTRAINTS = {**{name: POSITIVE for name in (
        "object_diameter_mm", "object_height_mm", "object_mass_kg", "gravity_m_s2", "friction", "tip_radius_mm",
        "tip_mass_kg", "home_clearance_mm", "center_height_m", "timestep_s", "impratio", "max_tip_force_n")},
        "torsional_friction_m": NON_NEGATIVE, "rolling_friction_m": NON_NEGATIVE}
    RELATIONS = (Relation(("center_height_m", "object_height_mm"), "center_height_m lifting the object clear of the floor",
                          lambda height, object_mm: height > object_mm / 2000.0),)

    @property
    def object_radius(self) -> float:
        return self.object_diameter_mm / 2000.0

    @property
    def tip_radius(self) -> float:
        return self.tip_radius_mm / 1000.0

    @property
    def contact_radius(self) -> float:
        """Distance from the object axis to a touching fingertip's centre."""
        return self.object_radius + self.tip_radius

    @property
    def home_radius(self) -> float:
        return self.contact_radius + self.home_clearance_mm / 1000.0

    @property
    def object_weight_n(self) -> float:
        return self.object_mass_kg * self.gravity_m_s2

    def home_points(self) -> np.ndarray:
        """(4, 3) home positions q_d of the fingertips (world frame)."""
        angles = np.asarray(HOME_ANGLES)
        return np.column_stack([self.home_radius * np.cos(angles), self.home_radius * np.sin(angles),
                                np.full(4, self.center_height_m)])


def build_world(spec: ModelSpec, name: str) -> mjcf.RootElement:
    """The rig's world without fingers: options, light, camera, floor and the free cylinder (whose
    geom touches the floor and geoms of conaffinity ``_TIP_TYPE``)."""
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.option.timestep = spec.timestep_s
    root.option.gravity = (0.0, 0.0, -spec.gravity_m_s2)
    root.option.cone = "elliptic"
    root.option.impratio = spec.impratio
    root.option.integrator = "implicitfast"
    getattr(root.visual, "global").offwidth = 640
    getattr(root.visual, "global").offheight = 480
    root.asset.add("texture", name="grid", type="2d", builtin="checker", rgb1=(0.82, 0.84, 0.86),
                   rgb2=(0.72, 0.74, 0.77), width=256, height=256)
    root.asset.add("material", name="grid", texture="grid", texrepeat=(8, 8))
    root.worldbody.add("light", pos=(0.0, -0.3, 0.6), dir=(0.0, 0.5, -1.0), diffuse=(0.8, 0.8, 0.8))
    root.worldbody.add("camera", name="oblique", pos=(0.0, -0.085, 0.245), xyaxes=(1, 0, 0, 0, 0.87, 0.5))
    root.worldbody.add("geom", name="floor", type="plane", size=(0.3, 0.3, 0.01), material="grid",
                       contype=_FLOOR_TYPE, conaffinity=_OBJECT_TYPE)

    friction = (spec.friction, spec.torsional_friction_m, spec.rolling_friction_m)
    cylinder = root.worldbody.add("body", name="object", pos=(0.0, 0.0, spec.center_height_m))
    cylinder.add("freejoint", name="object")
    cylinder.add("geom", name="object", type="cylinder", size=(spec.object_radius, spec.object_height_mm / 2000.0),
                 mass=spec.object_mass_kg, rgba=(0.85, 0.55, 0.2, 1.0), friction=friction, condim=6,
                 contype=_OBJECT_TYPE, conaffinity=_TIP_TYPE | _FLOOR_TYPE)
    # A stripe on the top face makes the rotation visible in the filmstrip.
    cylinder.add("geom", name="object_mark", type="box", pos=(spec.object_radius / 2, 0.0, spec.object_height_mm / 2000.0),
                 size=(spec.object_radius / 2, 0.003, 0.0005), mass=0.0, rgba=(0.2, 0.2, 0.25, 1.0),
                 contype=0, conaffinity=0)
    return root


def build_model(spec: ModelSpec = ModelSpec()) -> mjcf.RootElement:
    """The MJCF model: floor, free cylinder, four fingertips with motors and sensors."""
    root = build_world(spec, "fingertip_rotation")
    friction = (spec.friction, spec.torsional_friction_m, spec.rolling_friction_m)
    pad_mass = spec.tip_mass_kg * 0.02
    for finger, home in zip(FINGERS, spec.home_points()):
        tip = root.worldbody.add("body", name=finger, pos=tuple(home), gravcomp=1.0)
        for axis, direction in zip("xyz", np.eye(3)):
            tip.add("joint", name=f"{finger}_{axis}", type="slide", axis=tuple(direction), damping=0.0)
        tip.add("inertial", pos=(0, 0, 0), mass=spec.tip_mass_kg - pad_mass,
                diaginertia=(1e-6, 1e-6, 1e-6))
        # The elastic pad is a light child body welded to the tip: MuJoCo's force sensor
        # reports the force between a body and its parent, so the sensor sits on the pad
        # and reads (almost exactly, the pad weighing 2 % of the tip) the contact force.
        pad = tip.add("body", name=f"{finger}_pad", gravcomp=1.0)
        pad.add("geom", name=finger, type="sphere", size=(spec.tip_radius,), mass=pad_mass,
                rgba=(0.3, 0.45, 0.8, 1.0), friction=friction, condim=6, contype=_TIP_TYPE, conaffinity=0)
        # The touch site must enclose the geom: touch sums normal forces of contacts inside it.
        pad.add("site", name=f"{finger}_touch", type="sphere", size=(spec.tip_radius * 1.15,), rgba=(0, 0, 0, 0))
        pad.add("site", name=f"{finger}_force", type="sphere", size=(spec.tip_radius * 0.2,), rgba=(0, 0, 0, 0))
        for axis in "xyz":
            root.actuator.add("motor", name=f"{finger}_{axis}", joint=f"{finger}_{axis}", gear=(1.0,),
                              ctrllimited=True, ctrlrange=(-spec.max_tip_force_n, spec.max_tip_force_n))
        root.sensor.add("touch", name=f"{finger}_touch", site=f"{finger}_touch")
        # A 6-axis force/torque sensor at the fingertip's centre.  The thesis' rig senses force
        # only (3 axes); the torque is this simulation's addition, so that the contact point and
        # normal can be sensed as Appendix B does (sim.contact_sensing.sphere_contact).
        root.sensor.add("force", name=f"{finger}_force", site=f"{finger}_force")
        root.sensor.add("torque", name=f"{finger}_torque", site=f"{finger}_force")
    return root


class FingertipPhysics(mjcf.Physics):
    """The compiled rig (dm_control's ``mjcf.Physics``), its named elements read through ``bind``.

    Built with ``FingertipPhysics.of(spec)``.  These readers are for tests and analysis; the
    control loop (``FingertipTask``) resolves the same elements' addresses once, since a bind
    per element and step would cost more than the physics step.
    """

    spec: ModelSpec
    mjcf_model: mjcf.RootElement

    @classmethod
    def of(cls, spec: ModelSpec = ModelSpec()) -> "FingertipPhysics":
        model = build_model(spec)
        physics = cls.from_mjcf_model(model)
        physics.spec, physics.mjcf_model = spec, model
        return physics

    def elements(self, kind: str, names) -> list:
        """The model's elements of ``kind`` with these names, in their order."""
        return [self.mjcf_model.find(kind, name) for name in names]

    def tip_joints(self) -> list:
        """The 12 fingertip slide joints (x, y, z per finger, in FINGERS order); motors alike."""
        return self.elements("joint", [f"{f}_{a}" for f in FINGERS for a in "xyz"])

    def tip_positions(self) -> np.ndarray:
        """(4, 3) world positions of the fingertip centres."""
        return np.array(self.bind(self.elements("body", FINGERS)).xpos)

    def tip_velocities(self) -> np.ndarray:
        return np.array(self.bind(self.tip_joints()).qvel).reshape(4, 3)

    def object_position(self) -> np.ndarray:
        return np.array(self.bind(self.mjcf_model.find("joint", "object")).qpos[:3])

    def object_quaternion(self) -> np.ndarray:
        return np.array(self.bind(self.mjcf_model.find("joint", "object")).qpos[3:])

    def object_velocity(self) -> np.ndarray:
        """Linear velocity of the object centre (world frame)."""
        return np.array(self.bind(self.mjcf_model.find("joint", "object")).qvel[:3])

    def touch(self) -> np.ndarray:
        """(4,) normal contact force on each fingertip [N] (the simulated FSR)."""
        return np.array(self.bind(self.elements("sensor", [f"{f}_touch" for f in FINGERS])).sensordata)

    def tip_sensor_forces(self) -> np.ndarray:
        """(4, 3) fingertip force sensor readings: the force the object exerts on each fingertip.

        MuJoCo's force sensor reports the force the pad exerts on its parent,
        i.e. minus the contact force on the pad; the sign is flipped so that a
        fingertip pressed upward by the object reads +z, as in the thesis' Fig. 5.9.
        """
        return -np.array(self.bind(self.elements("sensor", [f"{f}_force" for f in FINGERS])).sensordata).reshape(4, 3)

    def tip_contact_forces(self) -> np.ndarray:
        """(4, 3) force the object exerts on each fingertip, world frame, summed over the fingertip's
        contacts with ``mj_contactForce`` (which returns the force in the contact frame acting on
        the contact's second geom): the independent reference for the force sensors."""
        tip_geoms = np.array(self.bind(self.elements("geom", FINGERS)).element_id)
        object_geom = int(self.bind(self.mjcf_model.find("geom", "object")).element_id)
        forces, wrench = np.zeros((4, 3)), np.zeros(6)
        for k, contact in enumerate(self.data.contact):
            g1, g2 = contact.geom1, contact.geom2
            tip = np.flatnonzero(tip_geoms == (g2 if g1 == object_geom else g1))
            if object_geom not in (g1, g2) or tip.size == 0:
                continue
            mujoco.mj_contactForce(self.model.ptr, self.data.ptr, k, wrench)
            world = contact.frame.reshape(3, 3).T @ wrench[:3]
            # contact.frame's normal points from geom1 to geom2; the force acts on geom2.
            forces[tip[0]] += world if g2 != object_geom else -world
        return forces

    def set_tip_forces(self, forces) -> None:
        """Set the 12 fingertip motor forces (x, y, z per finger, in FINGERS order)."""
        self.bind(self.elements("actuator", [f"{f}_{a}" for f in FINGERS for a in "xyz"])).ctrl = forces


# --------------------------------------------------------------------------- controller

APPROACH, ROTATE, RELEASE, BACK = 0, 1, 2, 3
GRIP_LAWS = ("eq_5_7", "eqs_6_5_to_6_7")
MOTION_NAMES = ("approach", "rotate", "release", "back")


@dataclass(frozen=True)
class ControlGains(Settings):
    """Force laws of Eqs. 5.5–5.8 and the timing of the four motions.

    Gains are per fingertip; motion durations are fractions of the driving
    CPG's period so the controller works at any rhythm (the thesis' networks
    run at 1.2–4 s, human rotation at about 0.8 s).
    """

    kp_rotate: float = 60.0  # k_p1 [N/m], Eq. 5.6
    kv_rotate: float = 2.0  # k_v1 [N s/m]
    # Vertical part of Eq. 5.6: stiffer, since the contact heights also hold the object level.
    kp_vertical: float = 600.0
    kv_vertical: float = 10.0
    kp_back: float = 30.0  # k_p2 [N/m], Eq. 5.8
    kv_back: float = 2.0  # k_v2 [N s/m]
    approach_force_n: float = 0.4  # |f_appr|, inward
    release_force_n: float = 0.4  # |f_rele|, outward
    # Eq. 5.7: f_c is the least grip that carries the load through friction, times this margin.
    grip_safety: float = 1.3
    grip_min_n: float = 0.3
    grip_max_n: float = 8.0
    # How the rotating fingers hold the object: "eq_5_7", the thesis' Ch. 5 grip above (one
    # squeeze f_c for all); or "eqs_6_5_to_6_7", the Ch. 6 distribution (sim.grasp_force): the
    # touching rotating fingers' forces give the object the net wrench of their Eq. 5.6 PD forces,
    # inside the friction cones of μ / grip_safety (μ where that has no solution), each normal
    # force at least grip_min_n, at the contacts sensed by Appendix B; forces only (the slide-joint
    # fingertips exert no moment, so Eq. 6.6's soft-finger term is 0).  Where fewer than two
    # fingers touch, or no forces in the cones balance, Eq. 5.7 holds the object.
    grip_law: str = "eq_5_7"
    # PD compensation of the object position, shared among the rotating fingers.
    kp_object: float = 1000.0
    kv_object: float = 30.0
    # The finger that touches longest sweeps this far per contact; all fingers move
    # the object at the same angular rate, so the others sweep in proportion.
    finger_sweep_rad: float = math.pi / 3
    # Fraction of its planned contact time in which a touching finger's target p_d sweeps
    # to its terminal position; it holds there until the return command.  Below 1 a
    # contact held longer than planned (no return command) stands every touching finger
    # still at its desired position, so the rotation halts (thesis Fig. 5.8, line 882).
    sweep_fraction: float = 1.0
    # Upper bound of each finger's sweep from its home angle (thesis: π for thumb,
    # index and ring, π/12 for the middle finger; see the module notes).
    max_sweep_rad: tuple[float, float, float, float] = (math.pi, math.pi, math.pi, math.pi)
    # Release ends when the fingertip is this fraction of the home clearance off the
    # surface, or after this fraction of the period at the latest.
    release_fraction_of_period: float = 0.1
    touch_threshold_n: float = 0.01

    CONSTRAINTS = {**{name: POSITIVE for name in (
        "kp_rotate", "kv_rotate", "kp_vertical", "kv_vertical", "kp_back", "kv_back", "approach_force_n",
        "release_force_n", "grip_safety", "grip_max_n", "finger_sweep_rad", "release_fraction_of_period",
        "touch_threshold_n")},
        **{name: NON_NEGATIVE for name in ("grip_min_n", "kp_object", "kv_object")},
        "sweep_fraction": FRACTION, "grip_law": Options(GRIP_LAWS),
        # thumb, index, middle, ring
        "max_sweep_rad": Each(POSITIVE, 4)}


@dataclass(frozen=True)
class FeedbackLaw(Settings):
    """Eq. 5.4: S_i = −k_s · max(0, s_zi + s_min), s_zi the fingertip sensor's vertical value.

    s_zi is the vertical (+z, against gravity) force the object exerts on
    fingertip i, as the force sensor reads it: about −0.03 N while the
    fingertips carry the object's 0.1 N weight, 0 off the object, and strongly
    positive while a disturbance pushes the object — and the fingertips holding
    it — upward (thesis Fig. 5.9).  s_min is the detection threshold, negative:
    the feedback inhibits a contact finger's neuron once the upward force
    exceeds −s_min.
    """

    gain: float = 2.0  # k_s [1/N]
    s_min_n: float = -0.3

    # k_s > 0; s_min is minus the detection threshold, so <= 0.
    CONSTRAINTS = {"gain": POSITIVE, "s_min_n": Interval(None, 0)}

    def __call__(self, s_z: np.ndarray) -> np.ndarray:
        return -self.gain * np.maximum(0.0, np.asarray(s_z, dtype=float) + self.s_min_n)


class FingertipTask(control.Task):
    """dm_control task: the driver's motion triggers start the four motions of each finger, whose
    force laws drive the fingertip motors, every ``control_dt`` (``control_step``).

    The ``driver`` (``sim.fingertip_rotation.CpgDriver`` or ``PatternDriver``) gives each finger's
    neural output; ``contact_durations_s`` (per finger, NaN for a finger it never moves)
    and ``period_s`` come from its steady rhythm and set the common angular rate of the
    object (``rotation_rate``) and each finger's sweep.  Every touching finger sweeps in
    ``direction`` (+1 counter-clockwise seen from above), ``1 / sweep_fraction`` times faster
    than the object's mean rate, and holds still at the end of its planned sweep until its
    return command, so a contact held longer than the rhythm planned stops the finger
    (thesis line 882).  The fingertips first grasp the object together for ``settle_s``; the
    driver is stepped from the control step that ends then.  ``disturbance`` (an object with
    ``force_n``, ``start_s``, ``end_s``) pushes the object.

    ``before_step`` (dm_control's hook, once per physics step) runs ``control_step`` every
    ``control_dt``; ``sim.fingertip_rotation.simulate_rotation`` calls ``control_step`` itself and
    advances MuJoCo the whole control period in one ``mujoco.mj_step(..., nstep)``.
    """

    def __init__(self, driver, gains: ControlGains = ControlGains(), control_dt: float = 0.01,
                 settle_s: float = 0.5, direction: int = 1, disturbance=None):
        super().__init__()
        self.driver, self.gains, self.control_dt, self.settle_s = driver, gains, float(control_dt), float(settle_s)
        self.disturbance = disturbance
        self.period_s = float(driver.period_s)
        durations = np.asarray(driver.contact_durations_s, dtype=float)
        longest = np.nanmax(durations) if np.isfinite(durations).any() else self.period_s
        self.rotation_rate = gains.finger_sweep_rad / longest
        # The target moves faster than the mean rate so it arrives after sweep_fraction of the contact.
        self.sweep_speed = self.rotation_rate / gains.sweep_fraction
        planned = np.where(np.isfinite(durations), self.rotation_rate * durations, 0.0)
        # Python lists: the control loop reads them element by element.
        self.sweep_limit = np.minimum(planned, np.asarray(gains.max_sweep_rad)).tolist()
        if direction not in (1, -1):
            raise ValueError("direction must be +1 (counter-clockwise seen from above) or -1")
        self.direction = direction
        self.driven = np.zeros(4, dtype=bool)
        self.driven[driver.finger_of_neuron] = True
        # The control step that ends at settle_s (an index, not a float comparison of times).
        self.handover_step = max(0, int(round(settle_s / control_dt)) - 1)
        # Before this time rotating fingers only hold (the initial grasp).
        self.hold_until_s = self.settle_s

    def initialize_episode(self, physics: FingertipPhysics):
        """Resolve the named elements' addresses once (``_bind_addresses``); every driven finger
        approaches the object (the initial grasp), the rest stay back."""
        self._bind_addresses(physics)
        self.home_angle = list(HOME_ANGLES)
        self.mode = [BACK] * 4
        self.mode_start = [0.0] * 4
        self.touch_angle = list(HOME_ANGLES)
        self.hold_angle = list(HOME_ANGLES)
        self.o_d = np.array([0.0, 0.0, physics.spec.center_height_m])
        self._o_z, self._contact_radius = float(self.o_d[2]), physics.spec.contact_radius
        self._home_radius, self._clearance = physics.spec.home_radius, physics.spec.home_clearance_mm / 1000.0
        self.y, self.s = self.driver.output, self.driver.s
        self._finger_y = np.zeros(4)
        self._was_active = b""  # which outputs were > 0 at the last step, as bytes (cheap to compare)
        self._started, self._push_on = False, False
        self.grasp = None  # the last Eqs. 6.5–6.7 solution (GraspSolution), None where Eq. 5.7 held
        self._step, self._steps_since_control = 0, 0
        self.command(0.0, self.driven, np.zeros(4, dtype=bool))

    def _bind_addresses(self, physics: FingertipPhysics):
        """Addresses into MuJoCo's flat arrays through ``physics.bind``, as Python numbers for ``control``."""
        self.spec = spec = physics.spec
        joints = physics.bind(physics.tip_joints())
        self._tip_qpos = np.asarray(joints.qposadr, dtype=int).reshape(4, 3).tolist()
        self._tip_qvel = np.asarray(joints.dofadr, dtype=int).reshape(4, 3).tolist()
        self._ctrl = np.asarray(physics.bind(physics.elements(
            "actuator", [f"{f}_{a}" for f in FINGERS for a in "xyz"])).element_id, dtype=int)
        self._touch_adr = np.asarray(physics.bind(physics.elements(
            "sensor", [f"{f}_touch" for f in FINGERS])).adr, dtype=int).tolist()
        force = np.asarray(physics.bind(physics.elements("sensor", [f"{f}_force" for f in FINGERS])).adr, dtype=int)
        self._force_z = force + 2  # the vertical component of each fingertip's force sensor
        torque = np.asarray(physics.bind(physics.elements("sensor", [f"{f}_torque" for f in FINGERS])).adr, dtype=int)
        self._force_adr, self._torque_adr = force.tolist(), torque.tolist()
        self._sensor_sites = np.asarray(physics.bind(physics.elements(
            "site", [f"{f}_force" for f in FINGERS])).element_id, dtype=int).tolist()
        free = physics.bind(physics.mjcf_model.find("joint", "object"))
        self._object_qpos, self._object_qvel = int(free.qposadr), int(free.dofadr)
        self._object_body = int(physics.bind(physics.mjcf_model.find("body", "object")).element_id)
        self._home_xyz = spec.home_points().tolist()
        self._data = physics.data.ptr

    def sensed_contact(self, finger: int) -> tuple[np.ndarray, np.ndarray]:
        """(contact point, unit normal into the object), world frame, from the fingertip's
        force/torque sensor by intrinsic contact sensing (Appendix B).  The sensor reads minus the
        wrench the object exerts on the fingertip, about its centre (FingertipPhysics.tip_sensor_forces)."""
        data, radius = self._data, self.spec.tip_radius
        site, f, m = self._sensor_sites[finger], self._force_adr[finger], self._torque_adr[finger]
        rotation = data.site_xmat[site].reshape(3, 3)
        offset = sphere_contact(-(rotation @ data.sensordata[f:f + 3]), -(rotation @ data.sensordata[m:m + 3]), radius)
        return data.site_xpos[site] + offset, offset / radius

    # ---- the plant: what the force laws read and drive (a subclass drives another one)
    def tip_states(self, qpos: list, qvel: list) -> list[tuple]:
        """Per finger (x, y, z, vx, vy, vz) of its centre, world frame: home plus its slide joints."""
        states = []
        for (ax, ay, az), (bx, by, bz), (hx, hy, hz) in zip(self._tip_qpos, self._tip_qvel, self._home_xyz):
            states.append((hx + qpos[ax], hy + qpos[ay], hz + qpos[az], qvel[bx], qvel[by], qvel[bz]))
        return states

    def vertical_tip_forces(self) -> np.ndarray:
        """(4,) s_z of Eq. 5.4: the vertical force the object exerts on each fingertip, +z up (as
        FingertipPhysics.tip_sensor_forces)."""
        return -self._data.sensordata[self._force_z]

    def actuate(self, forces: list[float]) -> None:
        """The 12 fingertip forces (x, y, z per finger) to the motors."""
        self._data.ctrl[self._ctrl] = forces

    def tip_touch(self) -> np.ndarray:
        """(4,) the fingertips' touch sensors (N)."""
        return self._data.sensordata[self._touch_adr]

    # ---- dm_control Task interface
    def before_step(self, action, physics):
        if self._steps_since_control == 0:
            self.control_step()
        self._steps_since_control = (self._steps_since_control + 1) % self.substeps(physics.timestep())

    def substeps(self, timestep_s: float) -> int:
        """Physics steps per control step (``control_dt`` is a whole number of them)."""
        substeps = int(round(self.control_dt / timestep_s))
        if substeps < 1 or abs(substeps * timestep_s - self.control_dt) > 1e-9:
            raise ValueError(f"control_dt={self.control_dt} must be a whole multiple of the physics timestep {timestep_s}")
        return substeps

    def action_spec(self, physics):
        # The driver is the whole controller: the task takes no external action.
        return specs.BoundedArray((0,), float, (), (), name="none")

    def get_observation(self, physics):
        return collections.OrderedDict(y=np.array(self.y, dtype=float), feedback=np.array(self.s, dtype=float),
                                       touch=physics.touch())

    def get_reward(self, physics):
        return float(self._data.qvel[self._object_qvel + 5])  # the object's rate of turn about the vertical

    # ---- one control step
    def control_step(self) -> None:
        """Sensors → driver (from the hand-over on) → motion triggers → force laws → motors; the push."""
        k, dt, driver, data = self._step, self.control_dt, self.driver, self._data
        self._step += 1
        now = k * dt
        if k >= self.handover_step:
            y = driver.step(dt, self.vertical_tip_forces())
        else:
            y = driver.output
        self.y, self.s = y, driver.s
        if np.array_equal(driver.finger_of_neuron, np.arange(4)):
            finger_y = y
        else:
            finger_y = self._finger_y.copy()
            finger_y[driver.finger_of_neuron] = y
        if k >= self.handover_step:
            if not self._started:
                # Hand over to the driver: fingers whose neuron is silent let go.
                self.command(now, np.zeros(4, dtype=bool), self.driven & (finger_y <= 0))
                self._started, self._was_active = True, (finger_y > 0).tobytes()
            else:
                active = (finger_y > 0).tobytes()
                if active != self._was_active:  # some output crossed 0: a motion trigger
                    contact, release = motion_triggers(self._finger_y, finger_y)
                    self.command(now, contact & self.driven, release & self.driven)
                self._was_active = active
        self._finger_y = finger_y
        self.actuate(self.control(now))
        push = self.disturbance
        if push is not None:
            pushing = push.start_s <= now < push.end_s
            if pushing != self._push_on:
                data.xfrc_applied[self._object_body, :3] = push.force_n if pushing else (0.0, 0.0, 0.0)
                self._push_on = pushing

    # ---- motion triggers
    def command(self, t: float, contact: np.ndarray, release: np.ndarray) -> None:
        """Apply the CPG's contact / return commands (boolean per finger)."""
        for i in np.flatnonzero(contact):
            self.mode[i], self.mode_start[i] = APPROACH, t
            self.hold_angle[i] = np.nan  # set from the fingertip's angle at the next control step
        for i in np.flatnonzero(release):
            self.mode[i], self.mode_start[i] = RELEASE, t

    # ---- force laws
    def control(self, t: float) -> list[float]:
        """Fingertip forces (12 floats: x, y, z per finger); also advances approach→rotate, release→back.

        Plain Python floats on purpose: with four fingers, numpy's per-call cost
        would make the controller dearer than the physics it drives.  MuJoCo's
        state is read as three lists (one conversion each) and indexed with the
        addresses resolved in ``_bind_addresses``.
        """
        g = self.gains
        data = self._data
        qpos, qvel, sensors = data.qpos.tolist(), data.qvel.tolist(), data.sensordata.tolist()
        oq, ov = self._object_qpos, self._object_qvel
        cx, cy, cz = qpos[oq], qpos[oq + 1], qpos[oq + 2]
        cvx, cvy, cvz = qvel[ov], qvel[ov + 1], qvel[ov + 2]
        o_z, r_contact, home_r, clearance = self._o_z, self._contact_radius, self._home_radius, self._clearance
        mode, start, home = self.mode, self.mode_start, self.home_angle
        geometry = []
        for i, (px, py, pz, vx, vy, vz) in enumerate(self.tip_states(qpos, qvel)):
            rx, ry = px - cx, py - cy
            rho = math.hypot(rx, ry)
            erx, ery = rx / rho, ry / rho
            # The angle unwrapped around the finger's home, so sweeps compare with it.
            angle = home[i] + math.remainder(math.atan2(ry, rx) - home[i], 2.0 * math.pi)
            v_r, v_t = vx * erx + vy * ery, -vx * ery + vy * erx
            geometry.append((erx, ery, rho, angle, v_r, v_t, pz, vz))
            if mode[i] == APPROACH:
                if math.isnan(self.hold_angle[i]):
                    self.hold_angle[i] = angle
                if sensors[self._touch_adr[i]] > g.touch_threshold_n:
                    mode[i], start[i], self.touch_angle[i] = ROTATE, t, angle
            elif mode[i] == RELEASE:
                if (rho - r_contact > 0.5 * clearance and not sensors[self._touch_adr[i]] > g.touch_threshold_n) or \
                        t - start[i] > g.release_fraction_of_period * self.period_s:
                    mode[i], start[i] = BACK, t

        forces = [0.0] * 12
        rotating = [i for i in range(4) if mode[i] == ROTATE]
        if rotating:
            self._rotating_forces(t, rotating, geometry, forces, cx, cy, cz, cvx, cvy, cvz)
        for i in range(4):
            if mode[i] == ROTATE:
                continue
            erx, ery, rho, angle, v_r, v_t, pz, vz = geometry[i]
            f_z = g.kp_back * (o_z - pz) - g.kv_back * vz
            if mode[i] == APPROACH:
                # f_appr: a set inward force, holding the angle the approach started at.
                f_r = -g.approach_force_n - g.kv_back * v_r
                f_t = g.kp_back * rho * (self.hold_angle[i] - angle) - g.kv_back * v_t
            elif mode[i] == RELEASE:
                # f_rele: a set outward force.
                f_r = g.release_force_n - g.kv_back * v_r
                f_t = -g.kv_back * v_t
            else:
                # Eq. 5.8 in cylindrical coordinates about the object, so the way home
                # follows the arc around the object instead of a chord through it.
                f_r = g.kp_back * (home_r - rho) - g.kv_back * v_r
                f_t = g.kp_back * rho * (home[i] - angle) - g.kv_back * v_t
            forces[3 * i:3 * i + 3] = (f_r * erx - f_t * ery, f_r * ery + f_t * erx, f_z)
        return forces

    def _rotating_forces(self, t, rotating, geometry, forces, cx, cy, cz, cvx, cvy, cvz) -> None:
        """Eqs. 5.5–5.7 for the rotating fingers (written into ``forces``).

        Conditional expressions rather than min/max calls: this runs every control step.
        """
        g, home, start, limits = self.gains, self.home_angle, self.mode_start, self.sweep_limit
        o_z, r_contact, direction, hold_until = self._o_z, self._contact_radius, self.direction, self.hold_until_s
        n = len(rotating)
        # Object-position PD compensation, shared by the rotating fingers.
        share_x = (g.kp_object * (0.0 - cx) - g.kv_object * cvx) / n
        share_y = (g.kp_object * (0.0 - cy) - g.kv_object * cvy) / n
        share_z = (g.kp_object * (o_z - cz) - g.kv_object * cvz) / n
        carried = []  # (i, e_r x, e_r y, force before the grip) per rotating finger
        mean_x = mean_y = 0.0
        for i in rotating:
            erx, ery, rho, angle, v_r, v_t, pz, vz = geometry[i]
            # Progress along the sweep from home, in the direction of rotation, up to its limit.
            elapsed = t - (hold_until if hold_until > start[i] else start[i])
            swept = self.sweep_speed * (0.0 if 0.0 > elapsed else elapsed)
            touched = direction * (self.touch_angle[i] - home[i])
            limit = limits[i]
            ahead = limit if limit < touched + swept else touched + swept
            floor = limit if limit < touched else touched
            theta_d = home[i] + direction * (floor if floor > ahead else ahead)
            # Eq. 5.6 in cylindrical coordinates about the object axis: tangential and
            # vertical PD to the target p_d on the contact circle (radial is the grip's).
            f_t = g.kp_rotate * r_contact * (theta_d - angle) - g.kv_rotate * v_t
            f_z = g.kp_vertical * (o_z - pz) - g.kv_vertical * vz
            carried.append((i, erx, ery, -f_t * ery + share_x, f_t * erx + share_y, f_z + share_z))
            mean_x += -erx
            mean_y += -ery
        if g.grip_law == "eqs_6_5_to_6_7" and self._distributed_forces(carried, (cx, cy, cz), forces):
            return
        self.grasp = None
        mean_x, mean_y = mean_x / n, mean_y / n
        # Grip directions: squeeze towards the other rotating fingers (inward normals minus
        # their mean, which sum to zero, so the grip forces cancel on the object) — for two
        # fingers along the line between them, the only direction two contacts can hold an
        # object in.  Scaled so the strongest squeeze is 1; alone, a finger pushes inward.
        raw = [(-erx - mean_x, -ery - mean_y) for _, erx, ery, _, _, _ in carried]
        largest = max(math.hypot(rx, ry) for rx, ry in raw)
        if largest > 0.3:
            squeeze = [(rx / largest, ry / largest) for rx, ry in raw]
        else:
            squeeze = [(-erx, -ery) for _, erx, ery, _, _, _ in carried]
        cone = self.spec.friction / g.grip_safety
        load = self.spec.object_weight_n / n
        grip = g.grip_min_n
        for (i, erx, ery, fx, fy, fz), (sx, sy) in zip(carried, squeeze):
            inx, iny = -erx, -ery
            c_n, c_t = sx * inx + sy * iny, -sx * ery + sy * erx
            if c_n < 0.5:
                continue  # a finger squeezed only lightly supports; it does not set the grip
            # Eq. 5.7: the least grip f_c that keeps this finger's total force inside the
            # friction cone shrunk by the safety margin, counting what it pushes along
            # the surface and its share of the weight.
            along = math.hypot(-fx * ery + fy * erx, abs(fz) + load)
            margin = cone * c_n - abs(c_t)
            needed = (along - cone * (fx * inx + fy * iny)) / (0.05 if 0.05 > margin else margin)
            grip = needed if needed > grip else grip
        grip = g.grip_max_n if g.grip_max_n < grip else grip
        for (i, _, _, fx, fy, fz), (sx, sy) in zip(carried, squeeze):
            forces[3 * i:3 * i + 3] = (fx + grip * sx, fy + grip * sy, fz)

    def _distributed_forces(self, carried, centre, forces) -> bool:
        """Eqs. 6.5–6.7 for the touching rotating fingers (written into ``forces``; False where fewer
        than two touch or no forces in the cones balance: then Eq. 5.7 holds the object).

        ``carried``: (finger, e_r x, e_r y, force before the grip) per rotating finger; the object
        is to receive the net wrench of those forces at the sensed contacts.  A rotating finger
        off the object presses inward with grip_min_n to regain it."""
        g, spec, sensors = self.gains, self.spec, self._data.sensordata
        touching = [c for c in carried if sensors[self._touch_adr[c[0]]] > g.touch_threshold_n]
        if len(touching) < 2:
            return False
        contacts = [self.sensed_contact(c[0]) for c in touching]
        points = np.array([point for point, _ in contacts]) - np.asarray(centre)
        normals = np.array([normal for _, normal in contacts])
        motion = np.array([c[3:] for c in touching])
        required_force, required_moment = motion.sum(axis=0), cross(points, motion).sum(axis=0)
        for friction in (spec.friction / g.grip_safety, spec.friction):
            try:
                # No soft-finger moment in the balance (torsion 0): these fingertips, on slide joints,
                # cannot exert one; their torsional friction still resists a twist of the object.
                solution = distribute(points, normals, -required_force, -required_moment, friction, 0.0,
                                      g.grip_min_n)
                break
            except ValueError:
                continue
        else:
            return False
        self.grasp = GraspSolution(tuple(c[0] for c in touching), points, normals, required_force, required_moment,
                                   solution.forces, solution.torsion)
        for (i, *_), force in zip(touching, solution.forces.tolist()):
            forces[3 * i:3 * i + 3] = force
        for i, erx, ery, fx, fy, fz in carried:
            if all(i != c[0] for c in touching):
                forces[3 * i:3 * i + 3] = (fx - g.grip_min_n * erx, fy - g.grip_min_n * ery, fz)
        return True


@dataclass(frozen=True)
class GraspSolution:
    """One control step's Eqs. 6.5–6.7 solution: contacts relative to the object centre (world axes)."""

    fingers: tuple[int, ...]
    points: np.ndarray  # (contacts, 3) sensed contact points − object centre
    normals: np.ndarray  # (contacts, 3) sensed unit normals into the object
    required_force: np.ndarray  # net force the fingers are to exert on the object
    required_moment: np.ndarray  # and moment about its centre
    forces: np.ndarray  # (contacts, 3) the distributed fingertip forces
    torsion: np.ndarray  # (contacts,) their soft-finger moments along the normals
