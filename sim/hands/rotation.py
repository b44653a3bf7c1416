"""The Ch. 5 rotation controller (``sim.fingertip_model.FingertipTask``) on a described robot hand.

The force laws, motion triggers and Eq. 5.4 feedback are the fingertip rig's, unchanged: they
give each fingertip a force.  Here the plant is the hand of a ``HandScenePhysics``: a tip's
state is its tip point and J·q̇, Eq. 5.4's s_z the vertical force of its contacts (sensed by
its 6-axis sensor, weight removed), contacts are located by Appendix B on its tip geom, and a
force f becomes joint torques

    τ = Jᵀ f + c(q, q̇) + α D q̇ + (I − Jᵀ J⁺ᵀ) (k_q (q_home − q) − d_q q̇)

with J the tip point's Jacobian, c MuJoCo's bias forces (gravity, Coriolis) on the finger, D the
model's joint damping (α of it cancelled), and a posture spring and damper in J's null space (a
finger of more joints than the three a point force sets would otherwise drift); held joints get
the spring and damper alone.  No inertia shaping: f acts on the tip's own inertia.  The torques
go to the finger's actuators through ``HandPhysics.joint_torques_to_ctrl``.  Each episode
starts with every finger at its home point by inverse kinematics (``sim.hands.scene.reach``).

The set approach and release forces (the rig's f_appr, f_rele) become, per finger, the force
that moves its tip at ``HandControl.free_speed_m_s`` through its radial damping at its home point
(``HandRotationTask.radial_damping``): a hand's fingers differ in it (the Allegro's thumb 2-4
times the others), and the approach's delay is what sets each contact's onset.

``HandControl`` holds what a hand changes of the rig's control (period, sweep, grip bound,
damping compensation, approach and release speed); its defaults are the Allegro's, with the measurements behind them
beside each field.  ``simulate_hand_rotation`` runs ``simulate_rotation`` with them.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.settings import POSITIVE, Interval, Settings, optional
from sim.fingertip_model import APPROACH, FINGERS, RELEASE, ControlGains, FingertipTask
from sim.fingertip_rotation import Episode, simulate_rotation
from sim.hands.scene import HandScenePhysics, reach

# The null-space posture spring (N m/rad) and damper (N m s/rad): about a tenth of what the force
# laws ask of a joint, so the tip's motion is the force laws' and the rest of the finger follows.
POSTURE_STIFFNESS_NM = 0.05
POSTURE_DAMPING_NMS = 0.005
# Added to J Jᵀ (m²/rad²) for the null-space projection: a straight finger's J Jᵀ is singular.
NULL_SPACE_REGULARISER = 1e-8 * np.eye(3)


@dataclass(frozen=True)
class HandControl(Settings):
    """What a robot hand changes of the rig's control; the defaults are the Allegro's
    (research/allegro_rotation.py measures them)."""

    # The tip's inertia along J is 9–40 g (the rig's: 50 g): the rig's 10 ms hold of its PD forces
    # (kv_vertical 10 N s/m) shakes it; 5 ms does not.
    control_dt_s: float = 0.005
    # Menagerie's 0.1 N m s/rad joint damping is 6–80 N s/m at the tip (the rig's kv: 2–10), so a
    # tip lags its sweep target by (kv + damping) v / kp: at a demo subject's rhythm (0.8 s, the
    # rig's π/3 sweep) more than the sweep itself.  Cancelling all of it, through a 5 ms hold, leaves
    # the joints' velocities undamped from one step to the next (the fingers shake and drop the
    # object); half keeps them damped and halves the lag.
    damping_compensation: float = 0.5
    # Each finger's sweep per contact (rig: π/3): 0.3 rad keeps a subject's 0.56 s contact within
    # what the damped fingers track and keeps the index, middle and ring links apart (at π/3 they
    # collide, and contacts off the tip geoms are not sensed).
    finger_sweep_rad: float = 0.3
    # Eq. 5.7's grip bound (rig: 8 N): the ±0.7 N m motors over the thumb's 0.125 m lever are 5.6 N
    # at the tip (at 8 N they saturate).  2.5 N, not 4: the grip peaks while a finger that has just
    # landed pushes against one at its sweep's end, then falls to 0.3-0.8 N; at 4 N the index's touch
    # level is 2.75-2.91 N and the contact stage's two-level rule (release level + 5-15 % of the span)
    # puts its release threshold at 0.41-1.04 N, so its late, light contact reads as released
    # (subjects B, C, D: the index 0.20-0.22 of the cycle off the human pattern).  At 2.5 N its touch
    # level is 1.60-1.78 N, every contact ends at its return command, and no subject drops the object
    # (research/allegro_rotation.py).
    grip_max_n: float = 2.5
    # The speed (m/s) at which each finger's set approach and release forces (the rig's f_appr, f_rele:
    # 0.4 N for every 50 g fingertip, whose only damping is kv_back 2 N s/m) move its tip: each force
    # becomes this speed times the tip's radial damping at its home point (its joints' uncancelled
    # damping seen at the tip, plus kv_back).  None: the rig's forces.  The Allegro's radial damping
    # is 18.7 N s/m at the thumb, 4.8-7.5 at the others (+2): at 0.4 N the thumb crosses the 6 mm
    # clearance at 19 mm/s, the others at 42-59, so its contacts start 0.03-0.08 of a cycle later
    # than theirs, shifting every phase measured from its onset.  0.12 m/s: the rig's tips cross the
    # clearance in 0.05-0.063 of a 0.8 s cycle (40-50 ms), about 0.12-0.15 m/s; on the Allegro its
    # forces are thumb 2.5 N, index 1.1, middle 0.8, ring 1.1, and each finger touches 0.04-0.06 of a
    # cycle after its contact command (0.4 N: thumb 0.07-0.08, middle 0.13, ring 0.14).
    free_speed_m_s: float | None = 0.12

    CONSTRAINTS = {"control_dt_s": POSITIVE, "damping_compensation": Interval(0, 1),
                   "finger_sweep_rad": POSITIVE, "grip_max_n": POSITIVE, "free_speed_m_s": optional(POSITIVE)}

    def gains(self, gains: ControlGains) -> ControlGains:
        """The rig's ``gains`` with this hand's sweep and grip bound."""
        return dataclasses.replace(gains, finger_sweep_rad=self.finger_sweep_rad, grip_max_n=self.grip_max_n)


def simulate_hand_rotation(driver, duration_s: float, physics: HandScenePhysics, control: HandControl = HandControl(),
                           gains: ControlGains = ControlGains(), start_pose=(), **kwargs) -> Episode:
    """``simulate_rotation`` on ``physics``' hand with ``control``'s period, sweep, grip bound and damping
    compensation, the inverse kinematics to the home points starting from ``start_pose`` (``kwargs``:
    its other arguments)."""
    task = functools.partial(HandRotationTask, control=control, start_pose=start_pose)
    return simulate_rotation(driver, duration_s, gains=control.gains(gains), control_dt=control.control_dt_s,
                             physics=physics, task_type=task, **kwargs)


class HandRotationTask(FingertipTask):
    """``FingertipTask`` driving the fingers of a ``HandScenePhysics`` (roles thumb, index, middle, ring).
    ``start_pose``: (joint name in the hand's model, angle in rad) pairs set before the inverse
    kinematics; where it starts decides which of a finger's solutions it finds (none: qpos 0)."""

    def __init__(self, *args, control: HandControl = HandControl(), start_pose=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.hand_control, self.start_pose = control, tuple(start_pose)

    def initialize_episode(self, physics: HandScenePhysics):
        data = physics.data
        for name, angle in self.start_pose:
            data.qpos[physics.bind(physics.hand.root.find("joint", name)).qposadr] = angle
        for role, home in zip(FINGERS, physics.spec.home_points()):
            reach(physics, role, home)
        data.qvel[:] = 0.0
        self._physics = physics
        self._held_qpos = np.array(physics.bind(list(physics.hand.held_joints)).qposadr, dtype=int) \
            if physics.hand.held_joints else np.zeros(0, dtype=int)
        self._held_home = np.array(data.qpos[self._held_qpos])
        physics.forward()
        super().initialize_episode(physics)
        self._q_home = [np.array(data.qpos[qpos]) for qpos in self._qpos]
        self.free_forces_n = self.free_forces(physics)

    def radial_damping(self, physics: HandScenePhysics) -> np.ndarray:
        """(4,) each finger's damping (N s/m) along the horizontal radius at its current pose (the home
        point at the episode's start): its joints' damping less the compensated part, seen at the tip
        point through J (1 / (e_r J D⁻¹ Jᵀ e_r)), plus the rig's kv_back; inf for a finger with an
        undamped joint."""
        points = self.tip_points()
        damping = np.zeros(4)
        for k, (body, dofs) in enumerate(zip(self._body, self._dofs)):
            joint = (1.0 - self.hand_control.damping_compensation) * self._damping[k]
            radius = np.array([points[k][0], points[k][1], 0.0])
            radius /= np.linalg.norm(radius)
            if not np.all(joint > 0):
                damping[k] = np.inf
                continue
            mujoco.mj_jac(self._model, self._data, self._jacp, None, points[k], body)
            jacobian = self._jacp[:, dofs]
            damping[k] = 1.0 / (radius @ jacobian @ np.diag(1.0 / joint) @ jacobian.T @ radius) + self.gains.kv_back
        return damping

    def free_forces(self, physics: HandScenePhysics) -> list[float] | None:
        """Per finger the set approach and release force (N) of ``HandControl.free_speed_m_s``, or None:
        the rig's ``approach_force_n`` and ``release_force_n``."""
        speed = self.hand_control.free_speed_m_s
        if speed is None:
            return None
        return [float(speed * c) if np.isfinite(c) else float(self.gains.approach_force_n)
                for c in self.radial_damping(physics)]

    def _bind_addresses(self, physics: HandScenePhysics):
        self.spec = spec = physics.spec
        missing = [role for role in FINGERS if role not in physics.roles]
        if missing:
            raise ValueError(f"hand {physics.hand.description.name!r} has no {', '.join(missing)}: the Ch. 5 "
                             f"controller drives {', '.join(FINGERS)}")
        finger = [physics.roles.index(role) for role in FINGERS]
        model = physics.model
        self._finger = finger
        self._touch_adr = [int(physics.touch_adr[i]) for i in finger]
        self._force_adr = physics.force_adr[finger]
        self._site = physics.site_ids[finger]
        self._body = [int(physics.body_ids[i]) for i in finger]
        self._tip_offset = physics.tip_offsets[finger]
        self._weight_z = np.array([model.body_subtreemass[b] * model.opt.gravity[2] for b in self._body])
        self._qpos = [physics.qpos_adr[i] for i in finger]
        self._dofs = [physics.dof_adr[i] for i in finger]
        self._damping = [model.dof_damping[dofs] for dofs in self._dofs]
        self._actuators = [physics.actuator_ids[i] for i in finger]
        self._ctrl_of_torque = [physics.torque_to_ctrl[i] for i in finger]
        free = physics.bind(physics.mjcf_model.find("joint", "object"))
        self._object_qpos, self._object_qvel = int(free.qposadr), int(free.dofadr)
        self._object_body = int(physics.bind(physics.mjcf_model.find("body", "object")).element_id)
        self._home_xyz = spec.home_points().tolist()
        self._data, self._model = physics.data.ptr, model.ptr
        self._jacp = np.zeros((3, model.nv))
        self._jacobians = [np.zeros((3, len(dofs))) for dofs in self._dofs]

    def tip_points(self) -> np.ndarray:
        """(4, 3) the tip points (world): ``HandPhysics.tip_points`` for the Ch. 5 fingers."""
        data = self._data
        axes = data.site_xmat[self._site].reshape(-1, 3, 3)[:, :, 2]
        return data.site_xpos[self._site] + self._tip_offset[:, None] * axes

    def tip_states(self, qpos: list, qvel: list) -> list[tuple]:
        data, model, jacp = self._data, self._model, self._jacp
        points = self.tip_points()
        states = []
        for k, (body, dofs) in enumerate(zip(self._body, self._dofs)):
            mujoco.mj_jac(model, data, jacp, None, points[k], body)
            self._jacobians[k] = jacp[:, dofs]
            states.append((*points[k].tolist(), *(self._jacobians[k] @ data.qvel[dofs]).tolist()))
        return states

    def vertical_tip_forces(self) -> np.ndarray:
        """(4,) the contacts' vertical force on each tip (``HandPhysics.wrench``'s z, without its moment)."""
        data = self._data
        rows = data.site_xmat[self._site][:, 6:9]  # the rotation's z row: the world z of a site-frame vector
        return -np.einsum("ki,ki->k", rows, data.sensordata[self._force_adr]) - self._weight_z

    def sensed_contact(self, finger: int) -> tuple[np.ndarray, np.ndarray]:
        return self._physics.sensed_contact(FINGERS[finger], touch_threshold_n=0.0)

    def actuate(self, forces: list[float]) -> None:
        data, compensation = self._data, self.hand_control.damping_compensation
        if self.free_forces_n is not None:
            forces = self._free_motion_forces(forces)
        for k, (jacobian, qpos, dofs) in enumerate(zip(self._jacobians, self._qpos, self._dofs)):
            qdot = data.qvel[dofs]
            posture = POSTURE_STIFFNESS_NM * (self._q_home[k] - data.qpos[qpos]) - POSTURE_DAMPING_NMS * qdot
            # The posture torque less its part along Jᵀ: Jᵀ (J Jᵀ)⁻¹ J posture.
            null_posture = posture - jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + NULL_SPACE_REGULARISER,
                                                                  jacobian @ posture)
            torque = (jacobian.T @ np.asarray(forces[3 * k:3 * k + 3]) + data.qfrc_bias[dofs]
                      + compensation * self._damping[k] * qdot + null_posture)
            data.ctrl[self._actuators[k]] = self._ctrl_of_torque[k] @ torque
        if self._held_qpos.size:
            held = self._physics.held_dofs
            data.qfrc_applied[held] = (POSTURE_STIFFNESS_NM * (self._held_home - data.qpos[self._held_qpos])
                                       - POSTURE_DAMPING_NMS * data.qvel[held] + data.qfrc_bias[held])

    def _free_motion_forces(self, forces: list[float]) -> list[float]:
        """``forces`` with each approaching (releasing) finger's set inward (outward) force
        ``free_forces_n`` in place of the rig's ``approach_force_n`` (``release_force_n``)."""
        mode, gains, data = self.mode, self.gains, self._data
        moving = [k for k in range(4) if mode[k] in (APPROACH, RELEASE)]
        if not moving:
            return forces
        forces = list(forces)
        points = self.tip_points()
        cx, cy = data.qpos[self._object_qpos], data.qpos[self._object_qpos + 1]
        for k in moving:
            rx, ry = points[k][0] - cx, points[k][1] - cy
            rho = math.hypot(rx, ry)
            if mode[k] == APPROACH:
                extra = -(self.free_forces_n[k] - gains.approach_force_n)
            else:
                extra = self.free_forces_n[k] - gains.release_force_n
            forces[3 * k] += extra * rx / rho
            forces[3 * k + 1] += extra * ry / rho
        return forces

    def tip_touch(self) -> np.ndarray:
        return self._data.sensordata[self._touch_adr]
