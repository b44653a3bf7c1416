"""Robot hands as data: a hand description, and the compiled hand with named readers.

A ``HandDescription`` is an MJCF file and, per finger role (thumb, index, middle, ring, little),
a ``FingerDescription``: the fingertip body, the finger's joints (base to tip), the actuators
that drive them, the joints held still (a finger the task does not use), and the tip geom on
which Appendix B locates contacts (``sim.contact_sensing``: a sphere, or a capsule as most
robot fingertips are).  The tip geom's shape is read from the compiled model, never declared
twice.  The *tip point* a controller moves is the tip geom's centre (a sphere) or the centre
of its end cap farther from the finger's first joint (a capsule).

``load_hand`` reads the MJCF with dm_control.mjcf, checks every named part (``HandError``: one
line per problem) and adds per finger a site at the tip geom's centre carrying force and torque
sensors (Appendix B's 6-axis sensor) and a touch sensor on a site of the tip geom's shape grown
by ``TOUCH_MARGIN_M``.  A force/torque sensor reads the wrench its body's parent exerts on its
body, so the contacts' wrench is its negative less the weight of the tip body and all below it.

``HandPhysics`` is a compiled model holding the hand (alone, or attached to a scene) with named
readers in ``description.fingers`` order: tip points, touch, each tip's contact wrench, the
contact located from it, the finger Jacobians, and ``joint_torques_to_ctrl`` (through MuJoCo's
actuator moments, so joint, gear and tendon transmissions alike).  Addresses are looked up once.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from sim import physics_util  # noqa: F401  (selects the GL backend before dm_control loads)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from dm_control import mjcf  # noqa: E402

from sim.contact_sensing import capsule_contact, sphere_contact  # noqa: E402

ROLES = ("thumb", "index", "middle", "ring", "little")
# The touch site is the tip geom grown by this much: MuJoCo puts a contact's point midway into the
# penetration, inside the geom, and a margin keeps it inside the site however the tip is pressed.
TOUCH_MARGIN_M = 0.002
TIP_SHAPES = ("sphere", "capsule")


class HandError(ValueError):
    """A hand description that does not match its MJCF: one line per problem, naming the file."""

    def __init__(self, source, problems: list[str]):
        self.source, self.problems = str(source), list(problems)
        super().__init__("\n".join(f"{self.source}: {problem}" for problem in self.problems))


@dataclass(frozen=True)
class FingerDescription:
    """One finger.  ``actuators`` drive ``joints`` (any transmission MuJoCo has); ``held_joints``
    are joints of the hand outside ``joints`` that a controller holds still (a little finger
    the task does not use); ``tip_geom`` None: the tip body's only colliding geom."""

    role: str
    tip_body: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    tip_geom: str | None = None
    held_joints: tuple[str, ...] = ()
    # (follower, leader, ratio): joints of ``joints`` that move as ratio x another (a tendon-coupled
    # distal pair); a controller's torques are then mapped through the pair as one coordinate.
    couplings: tuple[tuple[str, str, float], ...] = ()

    def problems(self) -> list[str]:
        found = []
        if self.role not in ROLES:
            found.append(f"finger role {self.role!r}: expected one of {', '.join(ROLES)}")
        if not self.joints:
            found.append(f"{self.role}: no joints: a finger needs at least one")
        if len(set(self.joints)) != len(self.joints):
            found.append(f"{self.role}: a joint named twice in {list(self.joints)}")
        if not self.actuators:
            found.append(f"{self.role}: no actuators: a finger needs at least one")
        for follower, leader, ratio in self.couplings:
            if follower not in self.joints or leader not in self.joints or follower == leader:
                found.append(f"{self.role}: coupling {follower} = {ratio} x {leader}: expected two different joints "
                             "of the finger's joints")
        followers = [follower for follower, _, _ in self.couplings]
        if len(set(followers)) != len(followers):
            found.append(f"{self.role}: a joint follows two couplings")
        for _, leader, _ in self.couplings:
            if leader in followers:
                found.append(f"{self.role}: coupling leader {leader} follows another joint: couple each "
                             "follower to a free joint")
        overlap = sorted(set(self.held_joints) & set(self.joints))
        if overlap:
            found.append(f"{self.role}: {', '.join(overlap)} both driven (joints) and held (held_joints)")
        return found

    def coupling_matrix(self) -> np.ndarray:
        """(joints, free joints) C with q = C z: the identity's columns, a follower's row its ratio at
        its leader's column."""
        followers = {follower: (leader, ratio) for follower, leader, ratio in self.couplings}
        free = [j for j in self.joints if j not in followers]
        matrix = np.zeros((len(self.joints), len(free)))
        for row, joint in enumerate(self.joints):
            leader, ratio = followers.get(joint, (joint, 1.0))
            matrix[row, free.index(leader)] = ratio
        return matrix


@dataclass(frozen=True)
class HandDescription:
    """A hand: its MJCF file and its fingers, in reader order; ``notes``: what differs from its source."""

    name: str
    mjcf: Path
    fingers: tuple[FingerDescription, ...]
    notes: tuple[str, ...] = field(default=())
    # xyz Euler angles (rad) that turn the MJCF's frame palm up, the thumb towards +x and the other
    # fingers towards -x: how the rotation scene (sim.hands.scene) mounts the hand under the object.
    palm_up_euler: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(f.role for f in self.fingers)

    def finger(self, role: str) -> FingerDescription:
        for finger in self.fingers:
            if finger.role == role:
                return finger
        raise KeyError(f"hand {self.name!r} has no {role!r} finger (it has {', '.join(self.roles)})")

    def problems(self) -> list[str]:
        found = [problem for finger in self.fingers for problem in finger.problems()]
        if not self.fingers:
            found.append("no fingers")
        if len(set(self.roles)) != len(self.roles):
            found.append(f"a finger role named twice in {list(self.roles)}")
        named = [j for finger in self.fingers for j in finger.joints + finger.held_joints]
        twice = sorted({j for j in named if named.count(j) > 1})
        if twice:
            found.append(f"joints named in two fingers: {', '.join(twice)}")
        return found


@dataclass(frozen=True)
class Hand:
    """A loaded hand: its mjcf root with the added sites and sensors; per finger (tuples in
    ``description.fingers`` order) its elements."""

    description: HandDescription
    root: mjcf.RootElement
    tip_bodies: tuple
    tip_geoms: tuple
    tip_sites: tuple
    touch_sensors: tuple
    force_sensors: tuple
    torque_sensors: tuple
    joints: tuple  # per finger, a tuple of joint elements, base to tip
    actuators: tuple  # per finger, a tuple of actuator elements
    held_joints: tuple  # joint elements held still


def _element(root, kind: str, name: str, problems: list, who: str):
    element = root.find(kind, name)
    if element is None:
        problems.append(f"{who}: no {kind} named {name!r} in the MJCF")
    return element


def _tip_geom(root, bare: mjcf.Physics, finger: FingerDescription, problems: list):
    """The finger's tip geom element: named, or the tip body's only colliding geom."""
    if finger.tip_geom is not None:
        return _element(root, "geom", finger.tip_geom, problems, finger.role)
    model, body = bare.model, int(bare.bind(root.find("body", finger.tip_body)).element_id)
    ids = [g for g in np.flatnonzero(model.geom_bodyid == body) if model.geom_contype[g] or model.geom_conaffinity[g]]
    if len(ids) != 1:
        problems.append(f"{finger.role}: tip body {finger.tip_body!r} has {len(ids)} colliding geoms: "
                        "name the tip_geom")
        return None
    return next(g for g in root.find("body", finger.tip_body).geom if int(bare.bind(g).element_id) == ids[0])


def load_hand(description: HandDescription, root: mjcf.RootElement | None = None) -> Hand:
    """The description's hand (its MJCF, or ``root`` already read) with per finger a tip site, a
    touch site and touch, force and torque sensors ("<role>_touch", "<role>_force", "<role>_torque").
    Raises ``HandError`` listing every problem found."""
    source = description.mjcf
    problems = description.problems()
    if root is None:
        try:
            root = mjcf.from_path(str(source))
        except Exception as exc:  # noqa: BLE001 - dm_control raises many kinds on bad MJCF
            raise HandError(source, [f"not a readable MJCF file ({type(exc).__name__}: "
                                     f"{(str(exc).splitlines() or [''])[0][:200]})"]) from None
    for f in description.fingers:
        _element(root, "body", f.tip_body, problems, f.role)
        for joint in f.joints + f.held_joints:
            _element(root, "joint", joint, problems, f.role)
        for actuator in f.actuators:
            _element(root, "actuator", actuator, problems, f.role)
    if problems:
        raise HandError(source, problems)
    try:
        bare = mjcf.Physics.from_mjcf_model(root)
    except Exception as exc:  # noqa: BLE001
        raise HandError(source, [f"does not compile ({_mujoco_message(exc)})"]) from None
    # Each geom's collision bits as compiled (a default class may set them: the element alone does not
    # say), so that a scene that changes them (sim.hands.scene) sees which geoms collide.
    for geom in root.find_all("geom"):
        g = int(bare.bind(geom).element_id)
        geom.contype, geom.conaffinity = int(bare.model.geom_contype[g]), int(bare.model.geom_conaffinity[g])
    for f in description.fingers:
        for kind, name in (("site", f"{f.role}_tip"), ("site", f"{f.role}_touch_zone"), ("sensor", f"{f.role}_touch"),
                           ("sensor", f"{f.role}_force"), ("sensor", f"{f.role}_torque")):
            if root.find(kind, name) is not None:
                problems.append(f"{f.role}: the MJCF has a {kind} named {name!r}: load_hand adds its own by that "
                                "name (rename it)")
    geoms = [_tip_geom(root, bare, f, problems) for f in description.fingers]
    for f, geom in zip(description.fingers, geoms):
        if geom is None:
            continue
        shape = mujoco.mjtGeom(int(bare.model.geom_type[bare.bind(geom).element_id])).name.removeprefix("mjGEOM_")
        if shape.lower() not in TIP_SHAPES:
            problems.append(f"{f.role}: {_geom_name(geom)} is a {shape.lower()}: Appendix B's contact sensing "
                            f"needs a {' or a '.join(TIP_SHAPES)}")
        if geom.parent is not root.find("body", f.tip_body):
            problems.append(f"{f.role}: {_geom_name(geom)} is not on the tip body {f.tip_body!r}")
        _check_chain(root, bare, f, problems)
    if problems:
        raise HandError(source, problems)
    sites, touch, force, torque = [], [], [], []
    for f, geom in zip(description.fingers, geoms):
        body, g = root.find("body", f.tip_body), int(bare.bind(geom).element_id)
        model = bare.model
        common = dict(pos=model.geom_pos[g], quat=model.geom_quat[g], rgba=(0, 0, 0, 0), group=5)
        site = body.add("site", name=f"{f.role}_tip", type="sphere", size=(0.001,), **common)
        shape = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
        touch_site = body.add("site", name=f"{f.role}_touch_zone", type=shape,
                              size=model.geom_size[g] + TOUCH_MARGIN_M, **common)
        sites.append(site)
        touch.append(root.sensor.add("touch", name=f"{f.role}_touch", site=touch_site))
        force.append(root.sensor.add("force", name=f"{f.role}_force", site=site))
        torque.append(root.sensor.add("torque", name=f"{f.role}_torque", site=site))
    fingers = description.fingers
    return Hand(description, root, tip_bodies=tuple(root.find("body", f.tip_body) for f in fingers),
                tip_geoms=tuple(geoms), tip_sites=tuple(sites), touch_sensors=tuple(touch),
                force_sensors=tuple(force), torque_sensors=tuple(torque),
                joints=tuple(tuple(root.find("joint", j) for j in f.joints) for f in fingers),
                actuators=tuple(tuple(root.find("actuator", a) for a in f.actuators) for f in fingers),
                held_joints=tuple(root.find("joint", j) for f in fingers for j in f.held_joints))


def _mujoco_message(exc: Exception) -> str:
    """MuJoCo's own sentence from a dm_control compile error (its first line only says that one
    happened; the line numbers that follow are of dm_control's regenerated XML, not the file's)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    said = next((line for line in lines if line.startswith("Error")), lines[0] if lines else type(exc).__name__)
    return said.removeprefix("Error: ")[:200]


def _geom_name(geom) -> str:
    return f"tip geom {geom.name!r}" if geom.name else f"the tip body's geom (unnamed, class {geom.dclass.dclass!r})"


def _check_chain(root, bare, finger: FingerDescription, problems: list) -> None:
    """The finger's joints move its tip body, each one hinge or slide, and its actuators act on them."""
    model = bare.model
    body = int(bare.bind(root.find("body", finger.tip_body)).element_id)
    ancestors = set()
    while body > 0:
        ancestors.add(body)
        body = int(model.body_parentid[body])
    for name in finger.joints:
        j = int(bare.bind(root.find("joint", name)).element_id)
        if int(model.jnt_bodyid[j]) not in ancestors:
            problems.append(f"{finger.role}: joint {name!r} does not move the tip body {finger.tip_body!r}")
        if int(model.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            problems.append(f"{finger.role}: joint {name!r} is not a hinge or a slide")
    dofs = {int(model.jnt_dofadr[bare.bind(root.find("joint", j)).element_id]) for j in finger.joints}
    mujoco.mj_forward(model.ptr, bare.data.ptr)
    moments = _actuator_moments(bare)
    for name in finger.actuators:
        a = int(bare.bind(root.find("actuator", name)).element_id)
        if not dofs & set(np.flatnonzero(np.abs(moments[a]) > 1e-12).tolist()):
            problems.append(f"{finger.role}: actuator {name!r} moves none of the finger's joints")


def _actuator_moments(physics) -> np.ndarray:
    """(nu, nv) MuJoCo's actuator moment arms, dense (mj_forward must have run)."""
    model, data = physics.model.ptr, physics.data.ptr
    dense = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(dense, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    return dense


def check_lines(description: HandDescription, root: mjcf.RootElement | None = None) -> list[str]:
    """What ``fingergait check-hand`` prints of a hand that loads: a summary, one line per finger (its
    tip geom's shape and size as compiled) and a note per actuator ``joint_torques_to_ctrl`` cannot
    drive exactly (not force = ctrl).  ``root``: the MJCF already read or built in code, as for
    ``load_hand``.  Raises ``HandError`` as ``load_hand``."""
    hand = load_hand(description, root)
    physics = HandPhysics.from_hand(hand)
    model = physics.model

    def count(items, word):
        return f"{len(items)} {word}{'' if len(items) == 1 else 's'}"

    lines = [f"hand {description.name}, MJCF {description.mjcf}: {count(description.fingers, 'finger')}, "
             "every named part found"]
    for finger, geom, actuators in zip(description.fingers, hand.tip_geoms, hand.actuators):
        g = int(physics.bind(geom).element_id)
        shape = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
        radius, half_length = model.geom_size[g, :2] * 1e3
        size = f"radius {radius:.3g} mm" + (f", half-length {half_length:.3g} mm" if shape == "capsule" else "")
        held = f", {count(finger.held_joints, 'held joint')}" if finger.held_joints else ""
        tip_geom = f"tip geom {geom.name}" if geom.name else "tip geom"
        lines.append(f"{finger.role}: tip body {finger.tip_body}, {count(finger.joints, 'joint')}, "
                     f"{count(finger.actuators, 'actuator')}{held}, {tip_geom}: {shape}, {size}")
        for actuator in actuators:
            a = int(physics.bind(actuator).element_id)
            if (model.actuator_dyntype[a] or model.actuator_gaintype[a] or model.actuator_biastype[a]
                    or model.actuator_gainprm[a, 0] != 1):
                lines.append(f"note: {finger.role}: actuator {actuator.name!r} is not a motor (force = ctrl: it has "
                             "a bias, a gain other than 1 or dynamics): joint_torques_to_ctrl's controls would not "
                             "exert the torques asked")
    return lines


class HandPhysics(mjcf.Physics):
    """A compiled model holding ``hand`` (``from_hand``); arrays in ``description.fingers`` order."""

    @classmethod
    def from_hand(cls, hand: Hand, model: mjcf.RootElement | None = None) -> "HandPhysics":
        """Compile ``model`` (default: the hand's own root; else a scene the hand is attached to)."""
        physics = cls.from_mjcf_model(hand.root if model is None else model)
        physics._bind_hand(hand)
        return physics

    def _bind_hand(self, hand: Hand) -> None:
        """Addresses, per finger in description order (public for controllers that index MuJoCo's
        arrays themselves): ``body_ids``/``site_ids`` (tip body, tip site), ``touch_adr``,
        ``force_adr``/``torque_adr`` ((fingers, 3) sensordata), ``tip_offsets`` (tip point along the
        site's z), ``qpos_adr``/``dof_adr``/``actuator_ids`` (lists of arrays), ``torque_to_ctrl``
        (matrices: controls from joint torques) and ``held_dofs``."""
        self.hand = hand
        model = self.model
        self._index = {role: i for i, role in enumerate(hand.description.roles)}
        self.body_ids = np.array(self.bind(hand.tip_bodies).element_id)
        self.site_ids = np.array(self.bind(hand.tip_sites).element_id)
        geoms = np.array(self.bind(hand.tip_geoms).element_id)
        self._radius = model.geom_size[geoms, 0].copy()
        self._half_length = np.where(model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_CAPSULE,
                                     model.geom_size[geoms, 1], 0.0)
        self.touch_adr = np.array(self.bind(hand.touch_sensors).adr)
        self.force_adr = np.array(self.bind(hand.force_sensors).adr)[:, None] + np.arange(3)
        self.torque_adr = np.array(self.bind(hand.torque_sensors).adr)[:, None] + np.arange(3)
        self.qpos_adr = [np.array(self.bind(joints).qposadr) for joints in hand.joints]
        self.dof_adr = [np.array(self.bind(joints).dofadr) for joints in hand.joints]
        self.actuator_ids = [np.array(self.bind(actuators).element_id) for actuators in hand.actuators]
        self.held_dofs = np.array(self.bind(list(hand.held_joints)).dofadr if hand.held_joints else [], dtype=int)
        # The tip point along the capsule axis (site frame z): the end cap farther from the first joint.
        mujoco.mj_forward(model.ptr, self.data.ptr)
        self.tip_offsets = np.zeros(len(geoms))
        for i, joints in enumerate(hand.joints):
            if self._half_length[i]:
                anchor = self.data.xanchor[int(self.bind(joints[0]).element_id)]
                axis = self.data.site_xmat[self.site_ids[i]].reshape(3, 3)[:, 2]
                centre = self.data.site_xpos[self.site_ids[i]]
                far = np.sign((centre - anchor) @ axis) or 1.0
                self.tip_offsets[i] = far * self._half_length[i]
        moments = _actuator_moments(self)
        # ctrl from joint torques τ: in the finger's free coordinates z (q = C z) the torques are Cᵀτ and
        # the actuators' moments M C, so ctrl = pinv((M C)ᵀ) Cᵀ τ (C = I without couplings).
        self.torque_to_ctrl = []
        for finger, ids, dofs in zip(hand.description.fingers, self.actuator_ids, self.dof_adr):
            coupling = finger.coupling_matrix()
            self.torque_to_ctrl.append(np.linalg.pinv((moments[np.ix_(ids, dofs)] @ coupling).T) @ coupling.T)
        self._jacp = np.zeros((3, model.nv))

    @property
    def roles(self) -> tuple[str, ...]:
        return self.hand.description.roles

    def tip_radius(self, role: str) -> float:
        return float(self._radius[self._index[role]])

    def tip_points(self) -> np.ndarray:
        """(fingers, 3) the tip points (world, m): sphere centres or far end-cap centres."""
        data = self.data
        axes = data.site_xmat[self.site_ids].reshape(-1, 3, 3)[:, :, 2]
        return data.site_xpos[self.site_ids] + self.tip_offsets[:, None] * axes

    def touch(self) -> np.ndarray:
        """(fingers,) normal force inside each tip's touch zone (N)."""
        return np.array(self.data.sensordata[self.touch_adr])

    def joint_angles(self, role: str) -> np.ndarray:
        return np.array(self.data.qpos[self.qpos_adr[self._index[role]]])

    def tip_jacobian(self, role: str) -> np.ndarray:
        """(3, finger joints) translational Jacobian of the tip point."""
        i = self._index[role]
        mujoco.mj_jac(self.model.ptr, self.data.ptr, self._jacp, None, self.tip_points()[i], int(self.body_ids[i]))
        return self._jacp[:, self.dof_adr[i]].copy()

    def joint_torques_to_ctrl(self, role: str, torques) -> np.ndarray:
        """The finger's actuator controls that exert these joint torques (least squares through the
        actuator moments in the finger's free coordinates, a coupled pair's torques summed along its
        coupling; exact for one motor per free joint)."""
        i = self._index[role]
        return self.torque_to_ctrl[i] @ np.asarray(torques, float)

    def wrench(self, role: str) -> tuple[np.ndarray, np.ndarray]:
        """(force, moment) of the contacts on the tip, world frame, the moment about the tip geom's
        centre.  The contacts' wrench is minus the sensor's less the weight of the tip body and
        all below it; the tip's inertia is not subtracted (exact while it does not accelerate)."""
        i, data, model = self._index[role], self.data, self.model
        site, body = self.site_ids[i], self.body_ids[i]
        rotation = data.site_xmat[site].reshape(3, 3)
        weight = model.body_subtreemass[body] * model.opt.gravity
        force = -(rotation @ data.sensordata[self.force_adr[i]]) - weight
        moment = -(rotation @ data.sensordata[self.torque_adr[i]]) - np.cross(data.subtree_com[body] - data.site_xpos[site],
                                                                           weight)
        return force, moment

    def sensed_contact(self, role: str, touch_threshold_n: float = 0.05):
        """(contact point, unit normal into the object), world frame, located on the tip geom from
        the force/torque reading (Appendix B); None while the touch reading is at most the threshold."""
        i = self._index[role]
        if self.data.sensordata[self.touch_adr[i]] <= touch_threshold_n:
            return None
        force, moment = self.wrench(role)
        rotation = self.data.site_xmat[self.site_ids[i]].reshape(3, 3)
        f, m = rotation.T @ force, rotation.T @ moment
        if self._half_length[i]:
            local = capsule_contact(f, m, self._radius[i], self._half_length[i])
            axis_point = np.array([0.0, 0.0, np.clip(local[2], -self._half_length[i], self._half_length[i])])
        else:
            local, axis_point = sphere_contact(f, m, self._radius[i]), np.zeros(3)
        normal = (local - axis_point) / self._radius[i]
        return self.data.site_xpos[self.site_ids[i]] + rotation @ local, rotation @ normal
