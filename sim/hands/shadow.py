"""The Shadow Dexterous Hand (right) of gymnasium-robotics, read from the installed package, fixed in place.

``reach.xml`` (the hand alone) includes ``shared.xml``, ``shared_asset.xml`` inside <asset> and
``robot.xml`` inside <worldbody>; dm_control's parser takes a top-level <include> only, so
``shadow_root`` splices them into reach.xml's text in memory and reads that with
``mjcf.from_xml_string``, model_dir the package's hand folder (meshes from its ../stls/hand): no
file is copied.  Changed in memory (``SHADOW_RIGHT.notes``): motors (ctrl = torque, N m, within
each servo's own force limit) in place of the position servos, the reach task's floor and target
sites removed, the mount placed so the palm's origin (on the WRJ0 axis) is the world's, fingers along
+x, palm normal +z.  qpos 0 is a limit of every J4, J2, J1, J0 and THJ3: its 0.01 rad margin pushes off.

Fingers: index (FF), middle (MF), ring (RF): J3 abduction, J2, J1, J0 flexion; thumb: THJ4 (rotation
towards the palm), THJ3, THJ2, THJ1, THJ0 (flexion negative), a motor each.  The little finger (LF:
J4 metacarpal, J3..J0) and the wrist (WRJ1, WRJ0) keep their motors but are the ring finger's
``held_joints``: a controller holds them still (e.g. a PD on ``HandPhysics.held_dofs``).

Coupling (FF, MF, RF, LF): J0 has no actuator.  The fixed tendon T_<F>J1c = 0.00705·J0 − 0.00805·J1,
limited to ±1 mm, ties it to J1: J0 = r·J1 (r = 0.00805/0.00705 = 1.142) within ±0.142 rad, inside
which J0 is passive; at either end the tendon's limit carries torque between the two.
Each finger's ``couplings`` says J0 = r·J1, so ``joint_torques_to_ctrl`` maps through the pair as one
coordinate: u = (τ3, τ2, τ1 + r·τ0), exact while the tendon is at a limit (mapping τ0 to nothing, the
raw joints' least squares, missed the tip force by 0.2–1.07 N of 1 N asked).

Tips: each distal body's one colliding capsule, ``C_ffdistal``, ``C_mfdistal``, ``C_rfdistal`` (radius
7.05 mm, half-length 12 mm), ``C_thdistal`` (9.18, 13 mm).  The hand's C_* geoms (capsules, palm
boxes, the forearm's convex mesh) have contype 1, conaffinity 0: they touch any geom of conaffinity 1
(an object) and one another only in the gym's 19 explicit pairs (the thumb against the others,
neighbouring links; condim 1).  The visual meshes and the 1 mm boxes V_thbase, V_thhub touch nothing
(each geom's contype, conaffinity written on it).  Ch. 5: SHADOW_MOUNT_M, SHADOW_CONTROL, SHADOW_START_POSE.
"""
from __future__ import annotations

import importlib.resources
import importlib.util
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from sim.hands import FingerDescription, Hand, HandDescription, HandError, load_hand
from sim.hands.rotation import HandControl

import mujoco  # noqa: E402  (after sim.hands, which selects the GL backend)
from dm_control import mjcf  # noqa: E402

PACKAGE = "gymnasium_robotics"
HAND_XML = "reach.xml"
# world <- palm: the palm's z (along the fingers) to +x, its -y (the side the fingers flex to) to +z
PALM_IN_WORLD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
PALM_IN_MOUNT = np.array([0.0, 0.01, 0.29])  # forearm (0, 0.01, 0) + wrist (0, 0, 0.256) + palm (0, 0, 0.034)
PREFIX = "robot0:"
# role -> the fixed tendon coupling its distal pair, J0 = COUPLING_RATIO * J1 within ±1 mm of tendon
COUPLING_TENDONS = {role: f"{PREFIX}T_{code}J1c" for role, code in
                    (("index", "FF"), ("middle", "MF"), ("ring", "RF"), ("little", "LF"))}
COUPLING_RATIO = 0.00805 / 0.00705


def _folder() -> Path | None:
    spec = importlib.util.find_spec(PACKAGE)
    if spec is None:
        return None
    return Path(str(importlib.resources.files(importlib.util.module_from_spec(spec)) / "envs" / "assets" / "hand"))


def hand_folder() -> Path:
    """The package's ``envs/assets/hand`` folder, by importlib.resources on the package's spec: the
    package's __init__ is not run (it imports gymnasium, registers every env and prints a notice)."""
    folder = _folder()
    if folder is None:
        raise HandError(PACKAGE, ["not installed: the Shadow hand's MJCF ships in it (uv sync)"])
    if not (folder / HAND_XML).is_file():
        raise HandError(folder / HAND_XML, ["missing from the installed package"])
    return folder


def _spliced(path: Path, folder: Path | None = None) -> ElementTree.Element:
    """``path``'s XML with every <include> replaced by the included file's children, recursively;
    a file is named relative to the main file's folder, as MuJoCo does."""
    folder = path.parent if folder is None else folder
    tree = ElementTree.fromstring(path.read_bytes())
    _expand(tree, folder)
    return tree


def _expand(element: ElementTree.Element, folder: Path) -> None:
    for at in reversed(range(len(element))):
        child = element[at]
        if child.tag == "include":
            element[at:at + 1] = list(_spliced(folder / child.get("file"), folder))
        else:
            _expand(child, folder)


def _motors(root: mjcf.RootElement) -> None:
    """Each position servo replaced, in place and by name, by a motor on its joint, ctrl = torque
    (N m) within the servo's own force limit."""
    for servo in list(root.actuator.position):
        name, joint, low_high = servo.name, servo.joint, tuple(servo.forcerange)
        servo.remove()
        root.actuator.add("motor", name=name, joint=joint, gear=(1,), ctrllimited="true", ctrlrange=low_high)


def shadow_root() -> mjcf.RootElement:
    """The gym's Shadow hand as an mjcf root, changed in memory as the module says."""
    folder = hand_folder()
    root = mjcf.from_xml_string(ElementTree.tostring(_spliced(folder / HAND_XML), encoding="unicode"),
                                model_dir=str(folder))
    root.model = "shadow_right"
    # The reach task's scene: its floor plane and the goal/finger marker sites.
    root.find("geom", "floor0").remove()
    root.find("body", "floor0").remove()
    mount = root.find("body", f"{PREFIX}hand mount")
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, PALM_IN_WORLD.ravel())
    mount.euler, mount.quat, mount.pos = None, quat, -PALM_IN_WORLD @ PALM_IN_MOUNT
    # Two 1 mm boxes holding the thumb's base and hub bodies, of class asset_class (contype and
    # conaffinity 1, so they would touch the hand's own geoms): made visual, as their V_ names say.
    for name in ("V_thbase", "V_thhub"):
        geom = root.find("geom", f"{PREFIX}{name}")
        geom.contype, geom.conaffinity = 0, 0
    _motors(root)
    _explicit_collision(root)
    return root


def _explicit_collision(root: mjcf.RootElement) -> None:
    """Each geom's contype and conaffinity, as compiled from its class, set on the geom itself: a
    reader of the element (``sim.hands.scene.rotation_scene``) sees an unset attribute as MuJoCo's
    default 1, which would make the 24 visual meshes (class D_Vizual: 0, 0) collide."""
    physics = mjcf.Physics.from_mjcf_model(root)
    for geom in root.find_all("geom"):
        bound = physics.bind(geom)
        geom.contype, geom.conaffinity = int(bound.contype), int(bound.conaffinity)


def _joints(finger: str, numbers) -> tuple[str, ...]:
    return tuple(f"{PREFIX}{finger}J{n}" for n in numbers)


def _finger(role: str, code: str, numbers, actuated, held: tuple[str, ...] = ()) -> FingerDescription:
    coupled = () if code == "TH" else ((f"{PREFIX}{code}J0", f"{PREFIX}{code}J1", COUPLING_RATIO),)
    return FingerDescription(role=role, tip_body=f"{PREFIX}{code.lower()}distal", joints=_joints(code, numbers),
                             actuators=tuple(f"{PREFIX}A_{j.removeprefix(PREFIX)}" for j in _joints(code, actuated)),
                             tip_geom=f"{PREFIX}C_{code.lower()}distal", held_joints=held, couplings=coupled)


HELD = _joints("LF", (4, 3, 2, 1, 0)) + _joints("WR", (1, 0))

SHADOW_RIGHT = HandDescription(
    name="shadow_right",
    # Palm up, fingers along -x (the thumb at the Ch. 5 thumb's +x) and pitched 0.3 rad about y: flat
    # (0, 0, π), no mount lets the thumb and ring reach their home points within 7 mm with no link
    # inside the object; pitched, all four reach them within 0.6 mm (research/shadow_rotation.py).
    palm_up_euler=(0.0, 0.3, float(np.pi)),
    mjcf=(_folder() or Path(PACKAGE, "envs", "assets", "hand")) / HAND_XML,
    fingers=(_finger("thumb", "TH", (4, 3, 2, 1, 0), (4, 3, 2, 1, 0)),
             _finger("index", "FF", (3, 2, 1, 0), (3, 2, 1)),
             _finger("middle", "MF", (3, 2, 1, 0), (3, 2, 1)),
             _finger("ring", "RF", (3, 2, 1, 0), (3, 2, 1), held=HELD)),
    notes=("read only through load_shadow/shadow_root: dm_control cannot read reach.xml's nested <include>s itself",
           "torque motors (ctrl in N m) in place of the gym's position servos, on the same joints; each ctrlrange "
           "is that servo's forcerange: FF/MF/RF/LF J3, J2 and LFJ4 ±0.9, J1 ±0.7245, THJ4 ±2.3722, THJ3 ±1.45, "
           "THJ2 and THJ1 ±0.99, THJ0 ±0.81, WRJ1 ±4.785, WRJ0 ±2.175",
           "J0 of each finger but the thumb has no actuator: it follows J1 through the gym's coupling tendon "
           "T_<F>J1c (±1 mm of slack), described as the coupling J0 = 1.142 J1, so J1's motor takes τ1 + 1.142 τ0",
           "the little finger and the wrist are held (the ring finger's held_joints), their motors kept",
           "removed: the reach task's floor plane and target/finger marker sites",
           "the mount moved and turned: the palm's origin at the world's origin, fingers +x, palm normal +z",
           "V_thbase and V_thhub (1 mm boxes) made non-colliding; the gym's jointpos and touch sensors kept"))


# The hand's root frame (world, m) under the 65 mm cylinder for SHADOW_RIGHT and SHADOW_START_POSE:
# of a 1 cm grid, the mount whose home poses put no link more than 1.5 mm into the object with the
# least worst home residual (0.6 mm, the ring).  sim.hands.scene.place_hand, blind to the links,
# takes (0.146, 0, 0.07) at (0, 0, π): the middle finger's links 30 mm inside the object.
SHADOW_MOUNT_M = (0.10, -0.01, 0.01)

# The Shadow's HandControl: the Allegro's period, damping compensation and sweep, but Eq. 5.7's grip
# bound 5.5 N (Allegro 2.5): the 0.72–0.9 N m J1/J2 motors over the 70–100 mm levers are 7–10 N at
# the tip; at 4 N the cylinder sinks onto the middle links and subjects A, B, C drop (5.5: C alone);
# and the rig's approach and release forces (free_speed_m_s None): at the Allegro's 0.12 m/s the
# Shadow turns A 1.16 rad, C 0.38 in 30 s, no more than with them.
SHADOW_CONTROL = HandControl(grip_max_n=5.5, free_speed_m_s=None)
# Where the inverse kinematics to the home points starts (``simulate_hand_rotation``'s start_pose):
# J1 0.8, J0 0.9 rad (index, middle, ring).  From qpos 0 it straightens the middle finger through
# the object's lower half; curled, it wraps under and up the far side.
SHADOW_START_POSE = tuple((f"{PREFIX}{code}J{n}", angle) for code in ("FF", "MF", "RF")
                          for n, angle in ((1, 0.8), (0, 0.9)))


def load_shadow() -> Hand:
    """The Shadow hand loaded and checked (``load_hand``) with its tip sites and sensors."""
    return load_hand(SHADOW_RIGHT, root=shadow_root())
