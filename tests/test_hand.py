"""The Ch. 6 hand: kinematics, the thesis' control laws, and short real dm_control runs."""
from __future__ import annotations

import numpy as np
import pytest

from sim import hand_model as hm
from sim.hands import HandPhysics, check_lines
from sim.matsuoka import NetworkStepper, output, thesis_chapter6_network

GEOMETRY = hm.HandGeometry()
Z = hm.GRASP_HEIGHT_M


def _rotation(axis, angle):
    """Rodrigues' formula: an independent way to compose the finger chain."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def chain_fingertip(finger, q):
    """Fingertip centre by composing frames: base yaw, joint 1 about −z, joints 2, 3 about −y, links along −z."""
    g = GEOMETRY
    a = finger * np.pi / 2
    base = np.array([g.base_radius_m * np.cos(a), g.base_radius_m * np.sin(a), Z + g.finger_depth_m])
    frame = _rotation((0, 0, 1), a + np.pi) @ _rotation((0, 0, -1), q[0]) @ _rotation((0, -1, 0), q[1])
    knee = base + frame @ np.array([0, 0, -g.proximal_m])
    frame = frame @ _rotation((0, -1, 0), q[2])
    return knee + frame @ np.array([0, 0, -g.distal_m])


def random_joint_angles(rng, n, margin=0.05):
    lo, hi = GEOMETRY.limits[:, 0] + margin, GEOMETRY.limits[:, 1] - margin
    return rng.uniform(lo, hi, size=(n, 3))


@pytest.fixture(scope="module")
def hand():
    model = hm.build_hand(hm.ObjectSpec(diameter_mm=60.0))
    return model, hm.physics_for(model)


def test_the_hand_is_a_hand_description_that_load_hand_accepts():
    # KURITA_HAND names hand_mjcf's parts as sim.hands describes a robot hand: fingers 1-4 in role
    # order, 10 mm sphere tips, and the position servos noted as not motors (force = ctrl).
    lines = check_lines(hm.KURITA_HAND, hm.hand_mjcf())
    assert lines[0] == f"hand kurita_hand, MJCF {hm.KURITA_HAND.mjcf}: 4 fingers, every named part found"
    assert [line for line in lines[1:] if not line.startswith("note: ")] == [
        f"{role}: tip body f{f + 1}_tip, 3 joints, 3 actuators, tip geom f{f + 1}_tip: sphere, radius 10 mm"
        for f, role in enumerate(hm.FINGER_ROLES)]
    assert sum(line.startswith("note: ") and "is not a motor" in line for line in lines) == 12


def test_hand_physics_reads_each_finger_by_its_names(hand):
    _, physics = hand
    assert isinstance(physics, HandPhysics) and physics.roles == hm.FINGER_ROLES
    hm.set_joint_angles(physics, random_joint_angles(np.random.default_rng(5), 4))
    named = physics.named.data
    for finger, role in enumerate(physics.roles):
        joints = [f"f{finger + 1}_j{j}" for j in (1, 2, 3)]
        np.testing.assert_array_equal(physics.joint_angles(role), named.qpos[joints])
        np.testing.assert_array_equal(physics.data.ctrl[physics.actuator_ids[finger]],
                                      named.ctrl[[f"f{finger + 1}_servo{j}" for j in (1, 2, 3)]])
        assert physics.touch_adr[finger] == physics.model.sensor_adr[physics.model.name2id(f"{role}_touch", "sensor")]
    np.testing.assert_array_equal(physics.tip_points(), named.xpos[[f"f{f + 1}_tip" for f in range(4)]])


def test_joint_ranges_are_table_6_2(hand):
    model, physics = hand
    expected = [(-np.pi / 9, np.pi / 9), (-np.pi / 2, 4 * np.pi / 9), (0.0, np.pi / 2)]
    for finger in range(4):
        ranges = physics.bind(model.hand.joints[finger]).range
        np.testing.assert_allclose(ranges, expected, atol=1e-12)
        assert np.all(physics.bind(model.hand.joints[finger]).limited)


def test_forward_kinematics_matches_mujoco_and_an_independent_chain(hand):
    _, physics = hand
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = random_joint_angles(rng, 4, margin=0.0)
        hm.set_joint_angles(physics, q)
        tips = physics.tip_points()
        for finger in range(4):
            independent = chain_fingertip(finger, q[finger])
            np.testing.assert_allclose(tips[finger], independent, atol=1e-9)
            np.testing.assert_allclose(hm.forward_kinematics(GEOMETRY, finger, q[finger], Z), independent, atol=1e-12)


def test_zero_pose_hangs_straight_down_below_the_base():
    # Analytic: at q = 0 both links hang vertically, so the tip is (l1 + l2) below the base.
    for finger in range(4):
        tip = hm.forward_kinematics(GEOMETRY, finger, (0, 0, 0), Z)
        base = GEOMETRY.base_position(finger, Z)
        np.testing.assert_allclose(tip, base - [0, 0, GEOMETRY.proximal_m + GEOMETRY.distal_m], atol=1e-12)


def test_inverse_kinematics_round_trip_and_in_physics(hand):
    _, physics = hand
    rng = np.random.default_rng(7)
    q = random_joint_angles(rng, 40)
    for k, angles in enumerate(q):
        finger = k % 4
        target = chain_fingertip(finger, angles)
        solved = hm.inverse_kinematics(GEOMETRY, finger, target, Z)
        np.testing.assert_allclose(solved, angles, atol=1e-9)
    # The solved angles put MuJoCo's fingertip sites on the targets.
    targets = [hm.forward_kinematics(GEOMETRY, f, q[f], Z) for f in range(4)]
    hm.set_joint_angles(physics, [hm.inverse_kinematics(GEOMETRY, f, targets[f], Z) for f in range(4)])
    np.testing.assert_allclose(physics.tip_points(), targets, atol=1e-9)


def test_joint_margins_eqs_6_1_to_6_4():
    limits = GEOMETRY.limits
    q = np.array([[0.0, 0.0, 0.5], [0.3, 1.0, 1.5], [-0.1, -1.4, 0.2], [0.2, 0.0, 0.05]])
    # Hand-computed Eq. 6.1 for finger 1: |±π/9 − 0| = π/9; |−π/2|, |4π/9| → 4π/9; 0.5 → 0.5.
    np.testing.assert_allclose(hm.joint_margins(q[0], limits), [np.pi / 9, 4 * np.pi / 9, 0.5])
    margins = hm.finger_margins(q, limits)  # Eq. 6.2
    np.testing.assert_allclose(margins, [np.pi / 9 - 0.0, np.pi / 9 - 0.3, np.pi / 2 - 1.4, 0.05])
    np.testing.assert_array_equal(hm.neuron_selection(hm.FACING_PAIRS), [[1, 0, 1, 0], [0, 1, 0, 1]])  # A_ki
    s = hm.margin_feedback(margins, hm.neuron_selection(hm.FACING_PAIRS), gain=10.0)  # Eqs. 6.3–6.4
    np.testing.assert_allclose(s, [10 * min(margins[0], margins[2]), 10 * min(margins[1], margins[3])])
    s = hm.margin_feedback(margins, hm.neuron_selection(hm.ADJACENT_PAIRS), gain=2.0)
    np.testing.assert_allclose(s, [2 * min(margins[0], margins[1]), 2 * min(margins[2], margins[3])])


def test_finger_velocities_eq_6_8_is_rigid_body_motion():
    # Reference: the finite-difference velocity of points carried by a rigid motion.
    rng = np.random.default_rng(1)
    r = rng.normal(size=(4, 3)) * 0.03
    v_o, w_o = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.2
    dt = 1e-6
    moved = (_rotation(w_o, np.linalg.norm(w_o) * dt) @ r.T).T + v_o * dt
    np.testing.assert_allclose(hm.finger_velocities(v_o, w_o, r), (moved - r) / dt, rtol=1e-4, atol=1e-9)


def test_bad_geometry_and_controller_values_are_refused():
    with pytest.raises(ValueError, match="proximal_m"):
        hm.HandGeometry(proximal_m=0.0)
    with pytest.raises(ValueError, match="motion"):
        hm.ControllerParams(motion="spin")
    with pytest.raises(ValueError, match="diameter_mm"):
        hm.ObjectSpec(diameter_mm=1.0)


@pytest.fixture(scope="module")
def rotation_run():
    return hm.simulate_hand(hm.ObjectSpec(diameter_mm=60.0), hm.ControllerParams(), 12.0)


def test_object_stays_grasped_and_rotates(rotation_run):
    run = rotation_run
    z = run.object_position[:, 2]
    assert z.min() > z[0] - 0.01, "the object slid more than 10 mm down the fingers"
    assert run.object_tilt.max() < 0.1
    assert np.all(np.linalg.norm(run.object_position[:, :2], axis=1) < 0.01)
    # At least one facing pair touches at every sample after the first grip builds up.
    touching = run.touch > 0.05
    pairs = np.stack([touching[:, 0] & touching[:, 2], touching[:, 1] & touching[:, 3]], axis=1)
    assert pairs[run.t > 0.1].any(axis=1).mean() > 0.98
    # Counter-clockwise rotation, as commanded by ω_oz = k_w y_g > 0 (Eq. 6.9).
    assert run.object_yaw[-1] > 1.0
    assert np.all(run.angular_velocity_cmd >= 0)


def test_servo_targets_and_joints_respect_table_6_2(rotation_run):
    run = rotation_run
    lo, hi = GEOMETRY.limits[:, 0], GEOMETRY.limits[:, 1]
    assert np.all(run.joint_targets >= lo - 1e-12) and np.all(run.joint_targets <= hi + 1e-12)
    # Soft joint limits let the angle overshoot a little under load, never far.
    assert np.all(run.joint_angles >= lo - 0.03) and np.all(run.joint_angles <= hi + 0.03)
    # Joint 1 of finger 1 rises during rotation and is driven to (near) its limit π/9 (Fig. 6.10(b)).
    assert run.joint_angles[:, 0, 0].max() > np.pi / 9 - 0.05


def test_feedback_follows_the_margins_during_the_run(rotation_run):
    run = rotation_run
    margins = hm.finger_margins(run.joint_angles, GEOMETRY.limits)
    selection = hm.neuron_selection(hm.FACING_PAIRS)
    expected = np.stack([hm.margin_feedback(m, selection, hm.ControllerParams.feedback_gain) for m in margins])
    # S is computed once per control period from the angles read then: compare to the next sample.
    np.testing.assert_allclose(run.feedback[1:], expected[:-1], atol=0.05 * hm.ControllerParams.feedback_gain)


def test_cpg_without_feedback_has_the_field_notes_period_and_duty():
    # Field notes: the Ch. 6 network without feedback has a period ≈ 9.8 s and y > 0 for ≈ 61 %.
    # The CPG starts once the first grasp is sensed (the first onset, ≈ 0.4 s); the first cycle
    # after it is a transient (9.7 s): measure the second.
    run = hm.simulate_hand(hm.ObjectSpec(diameter_mm=60.0), hm.ControllerParams(feedback=False), 29.6)
    assert np.all(run.feedback == 0)
    active = run.y[:, 0] > 0
    onsets = run.t[1:][active[1:] & ~active[:-1]]
    offsets = run.t[1:][~active[1:] & active[:-1]]
    assert onsets.size == 4 and onsets[0] < 0.6
    period = onsets[3] - onsets[2]
    assert period == pytest.approx(9.8, abs=0.05)
    on_time = offsets[(offsets > onsets[2]) & (offsets < onsets[3])][0] - onsets[2]
    assert on_time / period == pytest.approx(0.61, abs=0.01)


def test_sliding_eq_6_11_shifts_the_object_along_x_and_keeps_it_grasped():
    # Adjacent pairs (1, 2) and (3, 4) slide the cylinder along a table with v_ox = k_v y_g (Eq. 6.11).
    # Reference: the shift the controller commanded, ∫ v_ox dt; the fixed hand's reach ends it after
    # ≈ 15 s, so 12 s are checked.
    params = hm.ControllerParams(motion="slide")
    run = hm.simulate_hand(hm.ObjectSpec(diameter_mm=60.0), params, 12.0)
    assert run.phase.shape[1] == 4 and hm.ControllerParams(motion="slide").assignment == hm.ADJACENT_PAIRS
    commanded = np.sum(run.velocity_cmd[:, 0]) * params.control_period_s
    shift = run.object_position[-1] - run.object_position[0]
    assert commanded > 0.02
    assert shift[0] == pytest.approx(commanded, rel=0.25)
    assert np.abs(run.object_position[:, 1] - run.object_position[0, 1]).max() < 0.005  # no drift across x
    assert np.abs(run.object_position[:, 2] - run.object_position[0, 2]).max() < 0.005  # on the table
    assert run.object_tilt.max() < 0.2
    # Grasped throughout: at least two fingertips on the object at (almost) every sample.
    touching = (run.touch > 0.05).sum(axis=1)
    assert np.mean(touching[run.t > 1.0] >= 2) > 0.95


def test_two_adjacent_fingers_alone_cannot_hold_the_cylinder_in_the_air():
    # Why sliding runs on a table (hand_model.SUPPORTED): without it the adjacent pairs drop the object.
    run = hm.simulate_hand(hm.ObjectSpec(diameter_mm=60.0), hm.ControllerParams(motion="slide"), 3.0, table=False)
    assert run.object_position[-1, 2] < run.object_position[0, 2] - 0.05


def test_lifting_hand_faces_up_and_lifts_against_gravity():
    # Eq. 6.10 moves the object away from the palm; with the hand facing up that is upwards.
    obj = hm.ObjectSpec(diameter_mm=50.0, length_m=0.36, grasp_offset_m=0.12)
    model = hm.build_hand(obj, facing="up")
    physics = hm.physics_for(model)
    assert model.up == -1.0 and physics.model.opt.gravity[2] == pytest.approx(9.81)
    run = hm.simulate_hand(obj, hm.ControllerParams(motion="lift"), 8.0, geometry=hm.HandGeometry(finger_depth_m=0.10))
    assert run.up == -1.0
    assert np.all(run.up * run.velocity_cmd[:, 2] >= 0)
    assert run.object_height[-1] - run.object_height[0] > 0.005
    # Lifting extends joint 3 (towards its limit 0, Sec. 6.3.3) during N1's first stroke, from the
    # CPG's start at the first sensed grasp.
    start = np.argmax(run.y[:, 0] > 0)
    stroke = np.arange(start, start + np.argmax(run.y[start:, 0] <= 0))
    q3 = run.joint_angles[stroke, 0, 2]
    assert q3[-1] < q3[0] - 0.3


def _n1_contact_and_noncontact(drop_1, drop_2, s_start=7.0, s_home=5.4, duration_s=90.0, dt=0.02):
    """N1's mean contact (y1 > 0) and non-contact periods of the Ch. 6 network (Table 6.2) when neuron
    k's feedback S_k starts at s_start with its contact and falls by drop_k per second of it (its
    fingers nearing their limit), and is s_home while its fingers are away."""
    stepper = NetworkStepper(thesis_chapter6_network(), np.array([5.0, 0.0]), np.zeros(2))
    active_s, y = np.zeros(2), output(stepper.u)
    rises, falls = [], []
    for i in range(int(duration_s / dt)):
        s = np.where(y > 0, np.maximum(s_start - np.array([drop_1, drop_2]) * active_s, 0.0), s_home)
        y_next = stepper.step(dt, s)
        active_s = np.where(y_next > 0, active_s + dt, 0.0)
        if y_next[0] > 0 >= y[0]:
            rises.append(i * dt)
        if y[0] > 0 >= y_next[0]:
            falls.append(i * dt)
        y = y_next
    rises = [r for r in rises if r > 30.0]  # past the start's transient
    contact = [min(f for f in falls if f > r) - r for r in rises[:-1]]
    cycle = np.diff(rises)
    return float(np.mean(contact)), float(np.mean(cycle) - np.mean(contact))


def test_which_neurons_feedback_shortens_which_phase():
    # Eqs. 5.1, 6.3–6.4 in the two-neuron network, with S unchanged while a neuron's fingers are away
    # (the thesis' premise for its constant non-contact period).  A steeper fall of S_1 (N1's fingers
    # on a larger object) shortens N1's contact more than its non-contact period; a steeper fall of
    # S_2 (N2's fingers turning the object meanwhile) shortens N1's non-contact period by as much as
    # its contact.  With both (the larger object) the non-contact period falls too.
    base = _n1_contact_and_noncontact(0.5, 0.5)
    own = _n1_contact_and_noncontact(1.0, 0.5)
    other = _n1_contact_and_noncontact(0.5, 1.0)
    both = _n1_contact_and_noncontact(1.0, 1.0)
    assert base[0] - own[0] > 1.5 * (base[1] - own[1]) > 0
    assert base[1] - other[1] > 0.2
    assert base[1] - both[1] > 0.4 and base[0] - both[0] > base[1] - both[1]


def test_the_slow_return_keeps_the_noncontact_period_from_falling_as_much():
    # The back motion's margin recovery: a finger released nearer its joint limit (75 mm) holds its
    # neuron's S low for longer when it returns slowly, which lengthens that neuron's non-contact period.
    def noncontact_ratio(back_duration_s):
        periods = []
        for diameter in (50.0, 75.0):
            run = hm.simulate_hand(hm.ObjectSpec(diameter_mm=diameter),
                                   hm.ControllerParams(back_duration_s=back_duration_s), 36.0)
            active = run.y[:, 0] > 0
            rises = run.t[1:][active[1:] & ~active[:-1]]
            falls = run.t[1:][~active[1:] & active[:-1]]
            periods.append(np.mean([r - falls[falls < r].max() for r in rises[1:]]))
        return periods[1] / periods[0]

    quick, slow = noncontact_ratio(0.8), noncontact_ratio(hm.ControllerParams.back_duration_s)
    assert quick < 1 and slow < 1
    assert slow > quick + 0.03


@pytest.mark.slow
@pytest.mark.parametrize("settings", [
    {},  # the defaults
    {"feedback_gain": 8.66, "velocity_gain": 0.0102, "back_duration_s": 3.89, "release_clearance_m": 0.0053,
     "release_speed_m_s": 0.0395, "home_radius_m": 0.0594, "approach_speed_m_s": 0.0617},
    {"feedback_gain": 31.9, "velocity_gain": 0.0325, "back_duration_s": 1.17, "release_clearance_m": 0.0077,
     "release_speed_m_s": 0.0301, "home_radius_m": 0.0556, "approach_speed_m_s": 0.0775},
], ids=["defaults", "weak_feedback_slow_return", "strong_feedback_quick_return"])
def test_the_noncontact_period_falls_with_size_as_the_contact_period_does(settings):
    """Thesis Fig. 6.13: from 50 to 75 mm the contact period falls to 0.85 of its length and the non-contact
    period stays (1.04), a gap of 0.19.  In this two-neuron half-centre N1's non-contact period is N2's
    contact less the overlap, and it follows the contact period whatever the controller's own knobs: over
    16 random settings of k_s, k_w, the back duration, release clearance and speed, home radius, approach
    speed, normal-force margin and friction_safety (10 holding the object at every size), the 75/50 ratios
    correlated 0.87 and the non-contact ratio exceeded the contact ratio by −0.02 to +0.05, never above 0.94
    (research/noncontact_search.py, seed 2).  The defaults (contact 0.83, non-contact 0.88) and two settings
    of the earlier fixed-grip search (seed 1)."""
    ratios = {"contact": [], "noncontact": []}
    for diameter in (50.0, 75.0):
        run = hm.simulate_hand(hm.ObjectSpec(diameter_mm=diameter, length_m=0.08), hm.ControllerParams(**settings), 48.0)
        active = run.y[:, 0] > 0
        rises = run.t[1:][active[1:] & ~active[:-1]][1:]
        falls = run.t[1:][~active[1:] & active[:-1]]
        ratios["contact"].append(np.mean([falls[falls > r].min() - r for r in rises[:-1]]))
        ratios["noncontact"].append(np.mean([r - falls[falls < r].max() for r in rises]))
    contact = ratios["contact"][1] / ratios["contact"][0]
    noncontact = ratios["noncontact"][1] / ratios["noncontact"][0]
    assert contact < 0.95 and noncontact < 0.97
    assert -0.05 < noncontact - contact < 0.1  # the thesis: 0.19


def test_a_released_set_keeps_its_grip_until_the_other_set_holds():
    # The hand-over (Sec. 6.3.3: "temporarily grasped using four fingers").  Lifting 60 mm, N2's
    # fingers reach joint 3's limit, S_2 falls to 0 and N2 issues its return command at ≈ 13.1 s
    # while N1's fingers are still approaching; opening then let the object fall 7 cm.
    obj = hm.ObjectSpec(diameter_mm=60.0, length_m=0.36, grasp_offset_m=0.12)
    params = hm.ControllerParams(motion="lift", feedback_gain=20.0, back_duration_s=0.8)
    run = hm.simulate_hand(obj, params, 16.0, geometry=hm.HandGeometry(finger_depth_m=0.10))
    touching = run.touch > params.touch_threshold_n
    assert np.all(touching[run.t > 0.5].any(axis=1))
    height = run.object_height
    assert (np.maximum.accumulate(height) - height).max() < 0.01


def test_the_fast_loop_equals_a_dm_control_environment():
    # simulate_hand steps MuJoCo a whole control period per call; dm_control's Environment steps the
    # same task one physics step at a time through before_step (its split mj_step2/mj_step1).  The
    # fast loop's touch, force/torque and fingertip readings are one physics step (1 ms) older, which
    # can move a contact detection by a control period and shifts the sensed contacts the grasp
    # forces are solved at: the runs agree within that (object position within 0.05 mm).
    from dm_control.rl import control

    obj = hm.ObjectSpec(diameter_mm=60.0)
    model = hm.build_hand(obj)
    physics = hm.physics_for(model)
    task = hm.HandTask(model, hm.ControllerParams())
    env = control.Environment(physics, task, time_limit=9.6)  # 400 control periods, past one cycle
    step = env.reset()
    while not step.last():
        step = env.step(np.zeros(0))
    run = hm.simulate_hand(obj, hm.ControllerParams(), 9.6)
    assert run.t[-1] == pytest.approx(physics.data.time, abs=1e-9)
    np.testing.assert_allclose(step.observation["y"], run.y[-1], atol=0.25)  # of ≈ 7
    pose = np.array(physics.bind(model.object_joint).qpos)
    np.testing.assert_allclose(pose[:3], run.object_position[-1], atol=5e-5)
    w, x, y, z = pose[3:]
    assert np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(
        np.angle(np.exp(1j * run.object_yaw[-1])), abs=1e-3)
    np.testing.assert_allclose(step.observation["joint_angles"], run.joint_angles[-1], atol=5e-3)


def _held_grasp(diameter_mm=60.0, control_periods=30):
    """The first grasp, made by closing until contact is sensed, 0.3 s after the object is let go
    (all four fingertips still on it: set 2's return comes later)."""
    import mujoco

    model = hm.build_hand(hm.ObjectSpec(diameter_mm=diameter_mm))
    physics = hm.physics_for(model)
    task = hm.HandTask(model, hm.ControllerParams())
    task.initialize_episode(physics)
    raw, data = physics.model.ptr, physics.data.ptr
    for _ in range(control_periods):
        task.control_step()
        mujoco.mj_step(raw, data, task.substeps(raw.opt.timestep))
    tips = [mujoco.mj_name2id(raw, mujoco.mjtObj.mjOBJ_GEOM, f"f{f + 1}_tip") for f in range(hm.N_FINGERS)]
    contacts = []
    for geom in tips:
        ids = [i for i in range(data.ncon) if geom in (data.contact[i].geom1, data.contact[i].geom2)]
        assert len(ids) == 1
        contact, wrench = data.contact[ids[0]], np.zeros(6)
        mujoco.mj_contactForce(raw, data, ids[0], wrench)
        on_object = contact.frame.reshape(3, 3).T @ wrench[:3] * (1 if contact.geom1 == geom else -1)
        contacts.append((contact.pos.copy(), on_object))
    return task, physics, contacts


def test_the_first_grasp_is_found_by_sensing_and_the_sensed_contacts_match_mujoco():
    # Appendix B against MuJoCo's own contact points: within 1 mm on a held grasp.  The object starts
    # on the hand's axis held by a weld; no finger is placed at its radius.
    task, physics, contacts = _held_grasp()
    assert not physics.data.eq_active[task._hold]  # let go: the fingertips hold it
    assert all(f.phase == "manipulate" for f in task.fingers)
    task.contacts = task.sensed_contacts()
    for role, (point, normal) in zip(physics.roles, task.contacts):  # the generic layer's reading agrees
        generic_point, generic_normal = physics.sensed_contact(role, task.params.touch_threshold_n)
        np.testing.assert_allclose(generic_point, point, atol=1e-9)
        np.testing.assert_allclose(generic_normal, normal, atol=1e-6)
    for (point, normal), (mujoco_point, _) in zip(task.contacts, contacts):
        assert np.linalg.norm(point - mujoco_point) < 1e-3
        centre = physics.named.data.xpos["object"]
        radial = (centre - mujoco_point)[:2] / np.linalg.norm((centre - mujoco_point)[:2])
        assert normal[:2] @ radial > 0.99  # the sensed normal points into the object
    # The object state from the sensed contacts: its centre within 1 mm.
    np.testing.assert_allclose(task.center[:2], physics.named.data.xpos["object"][:2], atol=1e-3)


def test_the_grasp_forces_balance_the_weight_and_mujoco_carries_them():
    # Eqs. 6.5–6.7 in the held grasp: the solved forces cancel the weight exactly, and MuJoCo's contact
    # forces on the object (what the servos actually press with) come close to the solved normal forces
    # and carry the weight (the object hangs still).
    task, physics, contacts = _held_grasp()
    weight = task.model.object.mass_kg * np.array(physics.model.opt.gravity)
    np.testing.assert_allclose(task.grasp_forces.sum(axis=0), -weight, atol=1e-6)
    normals = np.array([c[1] for c in task.contacts])
    solved = (task.grasp_forces * normals).sum(axis=1)
    # (solved at normals up to GRASP_RESOLVE_RAD from the ones sensed now)
    assert np.all(solved >= hm.ControllerParams.min_normal_force_n * (1 - hm.GRASP_RESOLVE_RAD))
    simulated = np.array([(force * n).sum() for (_, force), n in zip(contacts, normals)])
    np.testing.assert_allclose(simulated, solved, rtol=0.3)
    net = np.sum([force for _, force in contacts], axis=0)
    np.testing.assert_allclose(net, -weight, atol=0.05 * np.abs(weight).max() + 0.02)
