"""The thesis' Ch. 5 disturbance test (Figs. 5.8, 5.9) on real dm_control physics, and the stage.

References: Eq. 5.4 evaluated by hand; the same closed loop without feedback (the
feedback must be silent, so both runs coincide, until something pushes the
object); the thesis' Sec. 5.2.3 (the feedback adds grasping fingers while the object
is pushed) and Fig. 5.8 (rotation is held back during the push and resumes after it).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from pipeline.stage import StageContext
from sim import disturbance
from sim.fingertip import CpgDriver, Disturbance, Params as FingertipParams, simulate_rotation, thesis_chapter5_network
from sim.fingertip_model import FeedbackLaw

# The thesis' test (Table 5.1 network, period 3.07 s; 3 N for 1.5 s) moved earlier so the
# run is short; what follows the push depends on the phase of the cycle it meets (see
# test_outcome_depends_on_the_phase_the_push_meets), and 8.0 s is a phase the grasp survives.
SHORT = {"network": "thesis_table5.1", "start_s": 8.0, "end_s": 9.5, "duration_s": 30.0,
         "before_window_s": 5.0, "figure_window_s": [5.0, 25.0]}


def test_feedback_law_is_eq_5_4():
    law = FeedbackLaw(gain=2.0, s_min_n=-0.3)
    s_z = np.array([-0.05, 0.0, 0.3, 0.5, 1.3])
    # S = −k_s max(0, s_z + s_min): silent up to 0.3 N of upward force, then linear.
    np.testing.assert_allclose(law(s_z), [0.0, 0.0, 0.0, -0.4, -2.0], atol=1e-12)
    with pytest.raises(ValueError):
        FeedbackLaw(gain=-1.0)
    with pytest.raises(ValueError):
        FeedbackLaw(s_min_n=0.2)


def test_feedback_is_silent_while_nothing_pushes_the_object():
    network = thesis_chapter5_network("5.2")
    runs = [simulate_rotation(CpgDriver(network, law), 5.0) for law in (FeedbackLaw(), None)]
    assert np.abs(runs[0].feedback).max() == 0.0
    np.testing.assert_array_equal(runs[0].yaw, runs[1].yaw)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """Both runs of the short test, and the stage's outputs written from them."""
    root = tmp_path_factory.mktemp("disturbance")
    params_file = root / "params.yaml"
    params_file.write_text(yaml.safe_dump({"disturbance": SHORT}))
    context = StageContext.create(root / "raw", root, params_file, jobs=2)
    params = context.stage_params("disturbance", disturbance.Params)
    fingertip = context.stage_params("fingertip", FingertipParams)
    episodes = disturbance.simulate_pair(thesis_chapter5_network("5.1"), params, fingertip, context.map)
    result = disturbance.write_outputs(episodes, params, fingertip, root / "derived")
    return root, episodes, result


def test_stage_writes_the_contract_keys_and_figures(pair):
    root, _, result = pair
    on_disk = json.loads((root / "derived" / "sim" / "disturbance.json").read_text())
    assert on_disk == json.loads(json.dumps(result))
    for run in ("with_feedback", "without_feedback"):
        assert {"dropped", "rotation_rate_before_rad_s", "rotation_rate_during_rad_s", "rotation_rate_after_rad_s",
                "max_displacement_m"} <= set(on_disk[run])
    assert on_disk["settings"]["force_n"] == 3.0
    figures = root / "derived" / "disturbance" / "figures"
    for name in ("disturbance_rotation.png", "disturbance_neural_with_feedback.png",
                 "disturbance_neural_without_feedback.png"):
        assert (figures / name).read_bytes()[:4] == b"\x89PNG"


def test_without_feedback_the_grasp_holds_and_rotation_goes_on_through_the_push(pair):
    _, episodes, result = pair
    run = result["without_feedback"]
    assert not run["dropped"]
    assert run["max_displacement_m"] < 0.01
    assert run["rotation_rate_during_rad_s"] == pytest.approx(run["rotation_rate_before_rad_s"], rel=0.15)
    assert run["rotation_rate_after_rad_s"] == pytest.approx(run["rotation_rate_before_rad_s"], rel=0.15)
    assert run["rotation_resumed_s_after_push"] == 0.0
    # The push reaches the fingertip sensors: the holding fingers are pressed upward (Fig. 5.9).
    t, episode = episodes["without_feedback"].t, episodes["without_feedback"]
    during = (t >= SHORT["start_s"]) & (t < SHORT["end_s"])
    assert episode.s_z[during].sum(axis=1).mean() == pytest.approx(3.0 - 0.1, rel=0.2)


def test_with_feedback_the_contact_fingers_neurons_are_inhibited_by_the_push(pair):
    _, episodes, _ = pair
    with_fb, without = episodes["with_feedback"], episodes["without_feedback"]
    t = with_fb.t
    onset = int(np.searchsorted(t, SHORT["start_s"]))
    first = (t >= SHORT["start_s"] + 0.02) & (t < SHORT["start_s"] + 0.2)
    # The first 50 ms, before the inhibited fingers have let go and the runs diverge.
    early = slice(onset + 1, onset + 6)
    np.testing.assert_array_equal(with_fb.yaw[:onset], without.yaw[:onset])  # identical until the push
    holding = [k for k, f in enumerate(with_fb.neuron_fingers) if with_fb.touch[onset, k] > 0.1]
    assert holding
    for k in holding:
        assert with_fb.feedback[first, k].min() < 0  # S_i < 0: the sensor has seen the push
        assert np.all(with_fb.y[early, k] <= without.y[early, k] + 1e-12)
    assert any(with_fb.y[early, k].sum() < without.y[early, k].sum() for k in holding)


def test_with_feedback_rotation_is_held_back_after_the_push_then_resumes(pair):
    _, episodes, result = pair
    run = result["with_feedback"]
    assert not run["dropped"]
    # Sec. 5.2.3: more fingers grasp while the object is pushed than before it.
    assert run["fingers_in_contact_during"] > run["fingers_in_contact_before"] + 0.3
    # The rotation is held back after the push (the CPG oscillates low and positive, so no
    # finger lets go) and resumes within the run.
    episode = episodes["with_feedback"]
    from sim.physics_util import mean_rate

    before = run["rotation_rate_before_rad_s"]
    held = mean_rate(episode.t, episode.yaw, SHORT["end_s"], SHORT["end_s"] + 5.0)
    assert abs(held) < 0.6 * abs(before)
    assert run["rotation_resumed_s_after_push"] is not None
    assert run["rotation_resumed_s_after_push"] > 0.0  # it did fall below half the rate before
    late = mean_rate(episode.t, episode.yaw, SHORT["duration_s"] - 5.0, SHORT["duration_s"])
    assert late == pytest.approx(before, rel=0.15)


@pytest.mark.xfail(strict=True, reason="not reproduced: Eq. 5.4 inhibits the loaded fingers' neurons, which then "
                                       "let go; the fingers it adds keep turning the object until the push ends. "
                                       "No reading of Eq. 5.4 can halt it with this controller: see "
                                       "test_holding_every_contact_through_the_push_does_not_halt_the_rotation")
def test_thesis_claim_contact_fingers_keep_contact_and_rotation_halts_during_the_push(pair):
    _, _, result = pair
    run = result["with_feedback"]
    assert set(run["contact_fingers_at_onset"]) <= set(run["contact_command_kept_through_push"])
    assert abs(run["rotation_rate_during_rad_s"]) < 0.25 * abs(run["rotation_rate_before_rad_s"])


class HeldThroughPush:
    """A CpgDriver whose outputs are held at their values of the push onset until the push ends (its
    network paused meanwhile): every contact command kept and no finger switching — the best any
    feedback S_i could do for the thesis' claim."""

    def __init__(self, driver: CpgDriver, push: Disturbance):
        self.driver, self.push, self.t, self.held = driver, push, 0.0, None
        for name in ("neuron_fingers", "finger_of_neuron", "period_s", "contact_durations_s", "onset_phases", "s"):
            setattr(self, name, getattr(driver, name))

    def step(self, dt, s_z):
        now, self.t = self.t, self.t + dt
        if self.push.start_s <= now < self.push.end_s:
            if self.held is None:
                self.held = self.driver.step(dt, s_z)
            return self.held.copy()
        return self.driver.step(dt, s_z)


def test_holding_every_contact_through_the_push_does_not_halt_the_rotation():
    """Why the thesis' halt (Fig. 5.8) is out of reach of Eq. 5.4 here, whatever its sign or gains.

    The thesis: the held contact fingers stop "at the desired position", so the rotation halts.
    Here each touching finger's target moves on until its planned sweep ends (contacts of the
    Table 5.1 network last 2.2 s, the push 1.5 s), so even with the CPG held still the object
    keeps turning — at 0.82 of its rate before at this phase (0.63–0.85 over five phases of
    the cycle) — and no finger lets go; after the push the rhythm and the rate return.
    """
    from sim.fingertip_model import RELEASE
    from sim.physics_util import mean_rate

    push = Disturbance((0.0, 0.0, 3.0), SHORT["start_s"], SHORT["end_s"])
    fingertip = FingertipParams()
    driver = HeldThroughPush(CpgDriver(thesis_chapter5_network("5.1"), None, fingertip.control_dt_s), push)
    episode = simulate_rotation(driver, 16.0, fingertip.model_spec(), fingertip.gains(), fingertip.control_dt_s,
                                fingertip.settle_s, push)
    t, yaw = episode.t, episode.yaw
    during = (t >= push.start_s) & (t < push.end_s)
    before = mean_rate(t, yaw, push.start_s - 5.0, push.start_s)
    assert episode.displacement.max() < 0.01
    assert not (episode.mode[during] == RELEASE).any()  # every contact kept
    assert mean_rate(t, yaw, push.start_s, push.end_s) / before > 0.5  # measured 0.82: not halted
    assert mean_rate(t, yaw, push.end_s + 1.0, 16.0) == pytest.approx(before, rel=0.1)


def test_the_push_is_applied_for_its_window_only():
    # An object held still (static grasp) rises while pushed and returns after.
    network = thesis_chapter5_network("5.2")
    episode = simulate_rotation(CpgDriver(network), 4.0, settle_s=4.0, disturbance=Disturbance((0, 0, 3.0), 1.5, 2.5))
    z = episode.object_position[:, 2] - episode.desired_center[2]
    t = episode.t
    assert z[(t > 2.0) & (t < 2.5)].mean() > z[(t > 1.0) & (t < 1.5)].mean() + 1e-3
    assert abs(z[(t > 3.5) & (t < 3.9)].mean() - z[(t > 1.0) & (t < 1.5)].mean()) < 1e-3


def test_params_are_validated():
    with pytest.raises(ValueError, match="start_s"):
        disturbance.Params(start_s=30.0, end_s=26.0)
    with pytest.raises(ValueError, match="s_min"):
        disturbance.Params(s_min_n=0.5)


@pytest.mark.slow
def test_without_feedback_the_grasp_survives_the_push_at_every_phase_of_the_cycle():
    network = thesis_chapter5_network("5.1")  # period 3.07 s: five onsets spread over one cycle
    fingertip = FingertipParams()
    for start in (8.0, 8.6, 9.2, 9.8, 10.4):
        push = Disturbance((0.0, 0.0, 3.0), start, start + 1.5)
        episode = simulate_rotation(CpgDriver(network, None), 20.0, fingertip.model_spec(), fingertip.gains(),
                                    disturbance=push)
        assert episode.displacement.max() < 0.01, start
        assert episode.tilt.max() < 0.1, start


@pytest.mark.slow
def test_thesis_setting_end_to_end(tmp_path):
    # The defaults are the thesis' experiment: Table 5.1 network, 3.0 N from 25.0 s to 26.5 s.
    disturbance.run(StageContext.create(tmp_path / "raw", tmp_path, None, jobs=2))
    result = json.loads((tmp_path / "derived" / "sim" / "disturbance.json").read_text())
    assert result["settings"]["network"] == "thesis_table5.1"
    without, with_fb = result["without_feedback"], result["with_feedback"]
    assert not without["dropped"] and not with_fb["dropped"]
    assert without["rotation_rate_after_rad_s"] == pytest.approx(without["rotation_rate_before_rad_s"], rel=0.1)
    assert abs(with_fb["rotation_rate_after_rad_s"]) < 0.5 * abs(with_fb["rotation_rate_before_rad_s"])
