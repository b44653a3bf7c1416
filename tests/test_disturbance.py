"""The thesis' Ch. 5 disturbance test (Figs. 5.8, 5.9) on real dm_control physics, and the stage.

References: Eq. 5.4 evaluated by hand; the same closed loop without feedback (the
feedback must be silent, so both runs coincide, until something pushes the
object; at the stage's sweep_fraction 0.25 a few touch impacts already reach it, see
sim/disturbance.py); the same window one CPG period earlier (the undisturbed rotation rate);
the thesis' Sec. 5.2.3 (the feedback adds grasping fingers while the object is
pushed), line 882 (the contact fingers keep their contact command) and Fig. 5.8
(rotation halts during the push and resumes after it).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from pipeline.stage import StageContext
from sim import disturbance, disturbance_analysis
from sim.fingertip import Params as FingertipParams
from sim.fingertip_rotation import CpgDriver, Disturbance, simulate_rotation, thesis_chapter5_network
from sim.fingertip_model import FeedbackLaw

# The thesis' test (Table 5.1 network, period 4.0 s; 3 N for 1.5 s) moved four cycles
# earlier so the run is short: 9.02 s is, like 25.0 s, about 0.5 s after the thumb's
# contact command (the driver's cycles start at the 0.5 s hand-over), where thumb, index
# and middle hold the object.  What follows the push depends on the grasp it meets (see
# test_a_push_on_a_two_finger_grasp_silences_both_and_the_object_is_lost), even within a
# few control steps: the halt ratio (during / the same window a cycle before, "halted" below
# 0.2) falls from 0.31 at 8.95 s through 0.19 at 9.0 s to 0.02 at 9.1 s, and a push at
# 9.15 s drops the object (research/disturbance_halt_margin.py).  9.02 s (0.15) is where
# every Fig. 5.8 criterion holds for onsets 9.00–9.12 s and for 2.8 and 3.2 N as well.
SHORT = {"network": "thesis_table5.1", "start_s": 9.02, "end_s": 10.52, "duration_s": 24.0,
         "before_window_s": 5.0, "figure_window_s": [5.0, 20.0], "phase_map_onsets": 1}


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
    network = thesis_chapter5_network("5.1")
    episodes = disturbance.simulate_pair(network, params, fingertip, context.map)
    calm = disturbance.undisturbed_push(params)
    undisturbed = disturbance._simulate((network, params.feedback(), calm, calm.fingertip_for_disturbance(fingertip)))
    result = disturbance.write_outputs(episodes, params, fingertip, root / "derived", undisturbed=undisturbed)
    return root, {**episodes, "undisturbed": undisturbed}, result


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
                 "disturbance_neural_without_feedback.png", "undisturbed_rotation_fig_5_6.png",
                 "undisturbed_neural_fig_5_7.png"):
        assert (figures / name).read_bytes()[:4] == b"\x89PNG"


def test_the_undisturbed_run_is_the_pushed_run_without_its_push(pair):
    # Figs. 5.6/5.7: the Table 5.1 network with the feedback on and no push.  Until the push starts it
    # is the with-feedback run step for step; it keeps the object and turns it on through the window.
    root, episodes, result = pair
    calm, pushed = episodes["undisturbed"], episodes["with_feedback"]
    before = calm.t < SHORT["start_s"]
    np.testing.assert_array_equal(calm.yaw[before], pushed.yaw[before])
    assert not result["undisturbed"]["dropped"] and result["undisturbed"]["force_feedback"] is True
    assert abs(result["undisturbed"]["rotation_rad_per_cycle"]) > 0.8
    assert np.abs(calm.feedback).max() < np.abs(pushed.feedback).max()


def test_without_feedback_the_grasp_holds_and_rotation_goes_on_through_the_push(pair):
    _, episodes, result = pair
    run = result["without_feedback"]
    assert not run["dropped"]
    assert run["max_displacement_m"] < 0.01
    # The rhythm goes on: the push window turns as the same window a cycle before (at this
    # phase about 0.4 of the mean rate: fingers stand at their targets).
    assert run["rotation_rate_during_rad_s"] == pytest.approx(run["rotation_rate_same_window_a_cycle_before_rad_s"],
                                                             rel=0.15)
    assert run["rotation_rate_same_window_a_cycle_before_rad_s"] < 0.6 * run["rotation_rate_before_rad_s"]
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
    np.testing.assert_array_equal(with_fb.yaw[:onset], without.yaw[:onset])  # identical until the push
    holding = [k for k, f in enumerate(with_fb.neuron_fingers) if with_fb.touch[onset, k] > 0.1]
    assert holding
    for k in holding:
        assert with_fb.feedback[first, k].min() < 0  # S_i < 0: the sensor has seen the push
        # Within 0.1 s each loaded finger's output falls below the unpushed run's (by 0.06–0.25 here).
        # (Touch impacts had already nudged the states apart by < 0.01, never moving a trigger.)
        gap_at_onset = with_fb.y[onset, k] - without.y[onset, k]
        assert with_fb.y[onset + 10, k] - without.y[onset + 10, k] < gap_at_onset - 0.05
    assert with_fb.y[onset:onset + 50][:, holding].min() > 0  # inhibited, but still active


def test_with_feedback_a_three_finger_grasp_keeps_its_contacts_and_fingers_are_added(pair):
    _, _, result = pair
    run = result["with_feedback"]
    assert not run["dropped"]
    assert run["max_displacement_m"] < 0.01
    # Thesis line 882: the contact fingers' neurons stay positive through the push ...
    assert set(run["contact_fingers_at_onset"]) == {"thumb", "index", "middle"}
    assert set(run["contact_fingers_at_onset"]) <= set(run["contact_command_kept_through_push"])
    # ... and Sec. 5.2.3: fingers are added while the object is pushed (2.4 before, 3.0 during).
    assert run["fingers_in_contact_during"] > run["fingers_in_contact_before"] + 0.5
    assert run["rotation_rate_after_rad_s"] == pytest.approx(run["rotation_rate_before_rad_s"], rel=0.15)


def test_a_push_on_a_two_finger_grasp_silences_both_and_the_object_is_lost():
    """Eq. 5.4 as printed inhibits the loaded fingers' neurons; on a thumb–ring grasp (7.0 s, 2.5 s after
    the thumb's contact command) both fall silent, both fingers let go and nothing holds the pushed
    object (without the feedback it stays held)."""
    fingertip = disturbance.Params().fingertip_for_disturbance(FingertipParams())
    push = Disturbance((0.0, 0.0, 3.0), 7.0, 8.5)
    runs = {}
    for name, law in (("with", FeedbackLaw()), ("without", None)):
        driver = CpgDriver(thesis_chapter5_network("5.1"), law, fingertip.control_dt_s)
        runs[name] = simulate_rotation(driver, 11.0, fingertip.model_spec(), fingertip.gains(), fingertip.control_dt_s,
                                       fingertip.settle_s, push)
    t = runs["with"].t
    onset, during = int(np.searchsorted(t, push.start_s)), (t >= push.start_s) & (t < push.end_s)
    held = runs["with"].touch[onset] > 0.01
    assert [f for f, h in zip(runs["with"].neuron_fingers, held) if h] == ["thumb", "ring"]
    assert (runs["with"].touch[during] > 0.01).sum(axis=1).mean() < 1.0  # measured 0.27 fingers
    assert runs["with"].displacement.max() > fingertip.drop_distance_m
    assert runs["without"].displacement.max() < 0.015


def test_thesis_fig_5_8_contact_commands_kept_rotation_halts_during_the_push_and_resumes_after(pair):
    """Thesis line 882: with the feedback the contact fingers keep issuing the contact command, the
    rotation halts during the push (here: below HALT_FRACTION, 0.2, of the same window a cycle
    before; measured 0.15, between 0.19 and 0.09 for pushes 0.02 s earlier or 0.03 s later, see
    SHORT) and resumes after it (within 30 % of the rate before), and the object is not dropped."""
    _, _, result = pair
    run = result["with_feedback"]
    halt = abs(run["rotation_rate_during_rad_s"]) / run["rotation_rate_same_window_a_cycle_before_rad_s"]
    assert halt < disturbance_analysis.HALT_FRACTION
    assert result["thesis_fig_5_8"] == {"object_held": True, "contact_commands_kept": True,
                                        "rotation_halted_during_push": True, "rotation_resumed_after_push": True,
                                        "reproduced": True}


def test_the_verdict_on_fig_5_8_follows_its_criteria():
    """disturbance.json's thesis_fig_5_8 on hand-made runs: each criterion alone turns it off."""
    halted = {"dropped": False, "contact_fingers_at_onset": ["index", "ring"],
              "contact_command_kept_through_push": ["index", "ring", "thumb"], "rotation_rate_before_rad_s": 0.5,
              "rotation_rate_same_window_a_cycle_before_rad_s": 0.4,
              "rotation_rate_during_rad_s": 0.07, "rotation_rate_after_rad_s": -0.6}
    assert disturbance_analysis.thesis_fig_5_8(halted)["reproduced"]  # the direction of turning does not matter, only the rate
    for change in ({"dropped": True}, {"contact_command_kept_through_push": ["index"]},
                   {"rotation_rate_during_rad_s": 0.09},  # halted means below 0.2 of the same window's 0.4
                   {"rotation_rate_after_rad_s": 0.3},
                   # without a cycle before the push, the rate before (0.5) is the reference
                   {"rotation_rate_same_window_a_cycle_before_rad_s": None, "rotation_rate_during_rad_s": 0.11}):
        verdict = disturbance_analysis.thesis_fig_5_8({**halted, **change})
        assert not verdict["reproduced"] and sum(not v for v in verdict.values()) == 2, change
    fallback = {**halted, "rotation_rate_same_window_a_cycle_before_rad_s": None, "rotation_rate_during_rad_s": 0.09}
    assert disturbance_analysis.thesis_fig_5_8(fallback)["reproduced"]


class HeldThroughPush:
    """A CpgDriver whose outputs are held at their values of the push onset until the push ends (its
    network paused meanwhile): every contact command kept and no finger switching — what the thesis
    says the feedback does (line 882)."""

    def __init__(self, driver: CpgDriver, push: Disturbance, first_step_s: float):
        # The loop first steps the driver in the control step that ends at settle_s.
        self.driver, self.push, self.t, self.held = driver, push, first_step_s, None
        for name in ("neuron_fingers", "finger_of_neuron", "period_s", "contact_durations_s", "onset_phases", "s",
                     "cycle_start_finger"):
            setattr(self, name, getattr(driver, name))

    @property
    def output(self):
        return self.driver.output

    def step(self, dt, s_z):
        now, self.t = self.t, self.t + dt
        if self.push.start_s <= now < self.push.end_s:
            if self.held is None:
                self.held = self.driver.step(dt, s_z)
            return self.held.copy()
        return self.driver.step(dt, s_z)


@pytest.mark.parametrize("sweep_fraction, during_over_before", [(1.0, (0.4, 1.2)), (0.4, (-0.1, 0.15))])
def test_held_contacts_halt_the_rotation_only_if_the_fingers_reach_their_targets_early(sweep_fraction,
                                                                                      during_over_before):
    """The controller's half of the thesis' halt: "the fingers motions are stopped at the desired position".

    Every contact held through the push (thumb and ring at 7.0 s).  With the default sweep
    (target moving over the whole planned contact, 2.6 s, longer than the 1.5 s push) the
    object keeps turning (measured 0.54 of its rate before); with sweep_fraction 0.4 the
    targets are reached within 1.05 s of the touch and the object stands still (0.028).
    After the push the rhythm and the rate return.
    """
    import dataclasses

    from sim.fingertip_model import RELEASE
    from sim.physics_util import mean_rate

    push = Disturbance((0.0, 0.0, 3.0), 7.0, 8.5)
    fingertip = dataclasses.replace(FingertipParams(), sweep_fraction=sweep_fraction)
    driver = HeldThroughPush(CpgDriver(thesis_chapter5_network("5.1"), None, fingertip.control_dt_s), push,
                             fingertip.settle_s - fingertip.control_dt_s)
    episode = simulate_rotation(driver, 16.0, fingertip.model_spec(), fingertip.gains(), fingertip.control_dt_s,
                                fingertip.settle_s, push)
    t, yaw = episode.t, episode.yaw
    during = (t >= push.start_s) & (t < push.end_s)
    before = mean_rate(t, yaw, push.start_s - 5.0, push.start_s)
    assert episode.displacement.max() < 0.01
    assert not (episode.mode[during] == RELEASE).any()  # every contact kept
    low, high = during_over_before
    assert low < mean_rate(t, yaw, push.start_s, push.end_s) / before < high
    assert mean_rate(t, yaw, push.end_s + 1.0, 16.0) == pytest.approx(before, rel=0.1)


def test_the_push_is_applied_for_its_window_only():
    # An object held still (static grasp) rises while pushed and returns after.
    network = thesis_chapter5_network("5.2")
    episode = simulate_rotation(CpgDriver(network), 4.0, settle_s=4.0, disturbance=Disturbance((0, 0, 3.0), 1.5, 2.5))
    z = episode.object_position[:, 2] - episode.desired_center[2]
    t = episode.t
    assert z[(t > 2.0) & (t < 2.5)].mean() > z[(t > 1.0) & (t < 1.5)].mean() + 1e-3
    assert abs(z[(t > 3.5) & (t < 3.9)].mean() - z[(t > 1.0) & (t < 1.5)].mean()) < 1e-3


def test_a_fitted_network_that_does_not_oscillate_is_a_one_line_error(tmp_path, capsys):
    """`fingergait stage disturbance` with disturbance.network naming a network that settles (no
    inhibition: every neuron at rest): one line naming the setting, no traceback, no output."""
    from fingergait.cli import main

    network = thesis_chapter5_network("5.1")
    still = type(network)(network.tau, network.tau_prime, network.beta, network.u0, 0 * network.weights,
                          network.neuron_fingers)
    (tmp_path / "derived" / "cpg").mkdir(parents=True)
    (tmp_path / "derived" / "cpg" / "X_d65.json").write_text(json.dumps(still.to_json()))
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"disturbance": {"network": "X_d65"}}))
    assert main(["stage", "disturbance", "--out", str(tmp_path), "--params", str(params)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"fingergait: {params}: disturbance.network: X_d65: ") and "oscillate" in err[-1]
    assert "Traceback" not in "\n".join(err)
    assert not (tmp_path / "derived" / "sim" / "disturbance.json").exists()


def test_params_are_validated():
    with pytest.raises(ValueError, match="start_s"):
        disturbance.Params(start_s=30.0, end_s=26.0)
    with pytest.raises(ValueError, match="s_min"):
        disturbance.Params(s_min_n=0.5)


@pytest.mark.slow
def test_thesis_setting_end_to_end(tmp_path):
    # The defaults are the thesis' experiment: Table 5.1 network, 3.0 N from 25.0 s to 26.5 s.
    disturbance.run(StageContext.create(tmp_path / "raw", tmp_path, None, jobs=2))
    result = json.loads((tmp_path / "derived" / "sim" / "disturbance.json").read_text())
    assert result["settings"]["network"] == "thesis_table5.1"
    without, with_fb = result["without_feedback"], result["with_feedback"]
    assert not without["dropped"]
    assert without["rotation_rate_after_rad_s"] == pytest.approx(without["rotation_rate_before_rad_s"], rel=0.1)
    assert result["settings"]["sweep_fraction"] == 0.25
    # The grasp forces of Eqs. 6.5–6.7 at contacts sensed by Appendix B, by default.
    assert result["settings"]["grip_law"] == "eqs_6_5_to_6_7"
    # At 25.0 s (0.5 s after the thumb's contact command) the push meets a thumb–index–middle grasp.
    assert with_fb["contact_fingers_at_onset"] == ["thumb", "index", "middle"]
    assert result["thesis_fig_5_8"]["reproduced"]
    # The phase map: the same push at 8 onsets over one cycle.  Without the feedback the object
    # is never lost and the push leaves the rotation as it was; the printed Eq. 5.4 silences the
    # loaded neurons of some grasps, which lose it (measured: 4 of 8, three of them two-finger grasps,
    # the fourth thumb–index–middle 1.0 s into the cycle), and the halt holds near the thesis' onset
    # only (measured: 1 of 8, the onset 25.0 s itself).
    phase_map = result["phase_map"]
    rows = phase_map["rows"]
    assert phase_map["onsets"] == len(rows) == 8
    assert rows[0]["start_s"] == 25.0 and rows[0]["reproduced"]
    assert phase_map["dropped_without_feedback"] == 0
    assert all(0.8 < r["without_feedback_rate_during_over_undisturbed"] < 1.25 for r in rows)
    assert phase_map["dropped_with_feedback"] == 4
    assert sum(len(r["contact_fingers_at_onset"].split()) <= 2 for r in rows if r["with_feedback_dropped"]) == 3
    assert phase_map["reproduced"] == 1
    assert rows[0]["after_cycle_start_s"] == pytest.approx(0.53, abs=0.02)  # the cycle start measured in the run
    assert (tmp_path / "derived" / "disturbance" / "figures" / "disturbance_phase_map.png").read_bytes()[:4] == b"\x89PNG"


def test_the_phase_map_moves_the_push_over_one_cycle_and_measures_each_onset_from_its_cycle_start():
    params = disturbance.Params(phase_map_onsets=4)
    pushes = disturbance.phase_map_pushes(params, 4.0)
    assert pushes[0] == params  # the first onset is the set push itself
    assert [p.start_s for p in pushes] == [25.0, 26.0, 27.0, 28.0]
    assert all(p.end_s - p.start_s == 1.5 and p.duration_s - p.end_s == 13.5 for p in pushes)  # as long after it

    def run(during, same_window, dropped=False):
        return {"dropped": dropped, "contact_fingers_at_onset": ["thumb", "index"],
                "contact_command_kept_through_push": ["thumb", "index"], "rotation_rate_before_rad_s": 0.5,
                "rotation_rate_same_window_a_cycle_before_rad_s": same_window, "rotation_rate_during_rad_s": during,
                "rotation_rate_after_rad_s": 0.5}

    starts = np.array([0.48, 4.48, 8.48, 24.48, 28.48])
    row = disturbance_analysis.phase_map_row({"with_feedback": run(0.02, 0.4), "without_feedback": run(0.4, 0.4)},
                                    pushes[0], starts)
    assert row["after_cycle_start_s"] == pytest.approx(0.52)
    assert row["with_feedback_rate_during_over_undisturbed"] == pytest.approx(0.05)
    assert row["without_feedback_rate_during_over_undisturbed"] == pytest.approx(1.0)
    assert row["reproduced"] and row["undisturbed_reference"] == "same_window_a_cycle_before"
    assert row["contact_fingers_at_onset"] == "thumb index"
    # A push just after a cycle start reads as early in that cycle (not as the end of the one before).
    late = disturbance_analysis.phase_map_row({"with_feedback": run(0.3, None), "without_feedback": run(0.3, None)},
                                     disturbance.Params(start_s=28.5, end_s=30.0, duration_s=43.5), starts)
    assert late["after_cycle_start_s"] == pytest.approx(0.02)
    # Without the window a cycle before, the rate before (0.5) is the reference, and the row says so.
    assert late["with_feedback_rate_during_over_undisturbed"] == pytest.approx(0.6)
    assert late["undisturbed_reference"] == "rate_before"
    # No cycle start before the push (a driver without one): no phase.
    assert disturbance_analysis.phase_map_row({"with_feedback": run(0.3, 0.4), "without_feedback": run(0.3, 0.4)},
                                     pushes[0], np.empty(0))["after_cycle_start_s"] is None


def test_the_phase_map_figure_draws_the_rows():
    from sim.fingertip_figures import phase_map_figure

    rows = [{"after_cycle_start_s": 0.5, "with_feedback_dropped": False, "with_feedback_rate_during_over_undisturbed": 0.1,
             "reproduced": True, "without_feedback_dropped": False, "without_feedback_rate_during_over_undisturbed": 1.0},
            {"after_cycle_start_s": 2.5, "with_feedback_dropped": True, "with_feedback_rate_during_over_undisturbed": 12.0,
             "reproduced": False, "without_feedback_dropped": False, "without_feedback_rate_during_over_undisturbed": None},
            {"after_cycle_start_s": None, "with_feedback_dropped": False, "with_feedback_rate_during_over_undisturbed": 1.0,
             "reproduced": False, "without_feedback_dropped": False, "without_feedback_rate_during_over_undisturbed": 1.0}]
    png = phase_map_figure(rows, 4.0, "thumb", "test")
    assert png[:4] == b"\x89PNG" and len(png) > 10_000
