"""A described hand under the Ch. 5 cylinder: the fingertip rig's world with the hand in place of
its four free fingertips.

``rotation_scene`` builds the world of ``sim.fingertip_model.build_world`` (the same cylinder,
gravity, contact options and floor) and attaches the hand turned palm up by its description's
``palm_up_euler``, at the mount ``place_hand`` finds: the palm position from which every finger's
tip point reaches its Ch. 5 home point and the arcs a third of a turn either side of it on the
contact circle, with the least worst residual of damped least-squares inverse kinematics
(``reach``).  The search is deterministic: one hand and spec give one mount.

``HandScenePhysics`` is the compiled scene: ``HandPhysics``' readers plus what the rig's
physics offers the rotation experiment (``spec``, ``mjcf_model``).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
from dm_control import mjcf

from sim.fingertip_model import FINGERS, HOME_ANGLES, TIP_COLLISION_BITS, ModelSpec, build_world
from sim.hands import Hand, HandError, HandPhysics, load_hand

# Candidate mounts (m): along x, offsets of the tips' mid-pose centroid from the object's axis; the
# object's centre this far above the hand's root frame.
MOUNT_X_M = tuple(np.round(np.arange(-0.04, 0.0401, 0.01), 3))
MOUNT_DEPTH_M = tuple(np.round(np.arange(0.0, 0.1201, 0.015), 3))
# The arcs each tip point must reach either side of its home angle.
REACH_ARC_RAD = 0.3
IK_ITERATIONS = 200
# The worst reach residual a placement may leave (m).
PLACEMENT_TOLERANCE_M = 0.002
IK_DAMPING = 1e-4


class HandScenePhysics(HandPhysics):
    """The compiled rotation scene of one hand."""

    spec: ModelSpec
    mjcf_model: mjcf.RootElement
    mount: tuple[float, float, float]

    @classmethod
    def of(cls, hand_factory, spec: ModelSpec, mount=None) -> "HandScenePhysics":
        """``hand_factory()`` gives a fresh ``Hand`` (attaching consumes its root); ``mount`` None: placed."""
        if mount is None:
            mount = place_hand(hand_factory, spec)
        hand = hand_factory()
        root = rotation_scene(hand, spec, mount)
        physics = cls.from_hand(hand, root)
        physics.spec, physics.mjcf_model, physics.mount = spec, root, tuple(mount)
        return physics


def rotation_scene(hand: Hand, spec: ModelSpec, mount) -> mjcf.RootElement:
    """The rig's world with ``hand`` attached palm up, its root frame at ``mount`` (world, m)."""
    root = build_world(spec, f"{hand.description.name}_rotation")
    # The hand's colliding geoms touch the object, never the floor it stands in, and one another
    # unless the hand's model says not (conaffinity 0: only its explicit <pair>s).  load_hand wrote
    # every geom's compiled bits on it.
    for geom in hand.root.find_all("geom"):
        if geom.contype or geom.conaffinity:
            geom.contype = TIP_COLLISION_BITS
            geom.conaffinity = 0 if geom.conaffinity == 0 else TIP_COLLISION_BITS
    frame = root.attach(hand.root)
    frame.pos, frame.euler = tuple(float(v) for v in mount), hand.description.palm_up_euler
    return root


def home_targets(spec: ModelSpec, offset_rad: float = 0.0) -> np.ndarray:
    """(4, 3) points on the contact circle at the Ch. 5 home angles (+ ``offset_rad``), FINGERS order."""
    angles = np.asarray(HOME_ANGLES) + offset_rad
    r = spec.contact_radius
    return np.column_stack([r * np.cos(angles), r * np.sin(angles), np.full(4, spec.center_height_m)])


def reach(physics: HandPhysics, role: str, target, iterations: int = IK_ITERATIONS) -> float:
    """Move the finger's joints (within their ranges) so its tip point approaches ``target`` by damped
    least squares from the current pose; the residual distance (m).  Kinematics only."""
    i = physics.roles.index(role)
    model, data = physics.model.ptr, physics.data.ptr
    adr = physics.qpos_adr[i]
    joints = np.array(physics.bind(physics.hand.joints[i]).element_id)
    limited = physics.model.jnt_limited[joints].astype(bool)  # an unlimited joint's range reads [0, 0]
    low = np.where(limited, physics.model.jnt_range[joints, 0], -np.inf)
    high = np.where(limited, physics.model.jnt_range[joints, 1], np.inf)
    target = np.asarray(target, float)
    for _ in range(iterations):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        error = target - physics.tip_points()[i]
        if error @ error < 1e-12:
            break
        jacobian = physics.tip_jacobian(role)
        step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + IK_DAMPING * np.eye(3), error)
        moved = np.clip(data.qpos[adr] + step, low, high)
        if np.array_equal(moved, data.qpos[adr]):  # at its limits or too small a step: so is every further one
            break
        data.qpos[adr] = moved
    mujoco.mj_kinematics(model, data)
    return float(np.linalg.norm(target - physics.tip_points()[i]))


def _worst_residual(physics: HandPhysics, spec: ModelSpec, arc_rad: float = REACH_ARC_RAD,
                    enough: float = np.inf) -> float:
    """The worst reach residual over the home points and the contact circle's arcs (from each home
    point, in turn, as a finger moves in the rotation); returned as soon as it reaches ``enough``
    (the search's best so far: the rest cannot make it smaller)."""
    worst = 0.0
    mujoco.mj_resetData(physics.model.ptr, physics.data.ptr)
    for role, home in zip(FINGERS, spec.home_points()):
        worst = max(worst, reach(physics, role, home))
        if worst >= enough:
            return worst
    for offset in (0.0, -arc_rad, arc_rad):
        for role, target in zip(FINGERS, home_targets(spec, offset)):
            worst = max(worst, reach(physics, role, target))
            if worst >= enough:
                return worst
        for role, home in zip(FINGERS, spec.home_points()):
            reach(physics, role, home)
    return worst


def place_hand(hand_factory, spec: ModelSpec, arc_rad: float = REACH_ARC_RAD) -> tuple[float, float, float]:
    """The mount (world position of the hand's root frame) of least worst reach residual (over the
    home points and ``arc_rad`` either side on the contact circle), searched around the point that
    puts the object's axis over the tips' centroid in the hand's mid pose."""
    hand = hand_factory()
    root = rotation_scene(hand, spec, (0.0, 0.0, 0.0))
    physics = HandPhysics.from_hand(hand, root)
    frame = physics.bind(root.find("attachment_frame", hand.root.model))
    model, data = physics.model, physics.data
    limited = model.jnt_limited.astype(bool)
    data.qpos[model.jnt_qposadr[limited]] = model.jnt_range[limited].mean(axis=1)
    mujoco.mj_kinematics(model.ptr, data.ptr)
    centre_x, centre_y, top = physics.tip_points().mean(axis=0)
    best = None
    for x in MOUNT_X_M:
        for depth in MOUNT_DEPTH_M:
            mount = (round(x - centre_x, 6), round(-centre_y, 6), round(spec.center_height_m - depth, 6))
            frame.pos = mount
            residual = _worst_residual(physics, spec, arc_rad, np.inf if best is None else best[0] - 1e-9)
            if best is None or residual < best[0] - 1e-9:
                best = (residual, mount)
    if best[0] > PLACEMENT_TOLERANCE_M:
        raise HandError(hand.description.mjcf, [
            f"no mount under the {spec.object_diameter_mm:g} mm cylinder lets every tip reach its home point and "
            f"{arc_rad:g} rad of the contact circle either side (best: {best[0] * 1e3:.1f} mm short at {best[1]})"])
    return best[1]


def described_hand(description):
    """A factory of fresh ``Hand``s of ``description`` (for ``HandScenePhysics.of``)."""
    return lambda: load_hand(description)
