"""The Ch. 5.3 fingertip simulator on real dm_control physics, and the stage ``fingertip``.

References: Newton (a held object's fingertip forces sum to its weight), free fall
z(t) = z0 − g t²/2, MuJoCo's own mj_contactForce against the force sensors, the CPG's
own steady pattern (sim.matsuoka.integrate_batch) against the contact stage's analysis
of the simulated log, and the thesis' qualitative result (Fig. 5.6: the object keeps
rotating about the vertical in the air).
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import yaml

from pipeline.settings import ContactParams
from pipeline.demo_rotate import PATTERNS, pattern_of
from pipeline.errors import InputError
from pipeline.pattern import pattern_error
from pipeline.rawio import read_run
from pipeline.stage import StageContext
from sim import fingertip, matsuoka
from sim.fingertip import (CpgDriver, PatternDriver, analyse_simulated_log, rotation_metrics, simulate_rotation, timing,
                           thesis_chapter5_network)
from sim.fingertip_model import FINGERS, FingertipPhysics, FingertipTask, ControlGains, ModelSpec
from sim.matsuoka import NetworkBatch, integrate_batch
from sim.physics_util import write_contact_log

CONTROL_DT = 0.005


@pytest.fixture(scope="module")
def thesis_fig52_run():
    """The thesis' Fig. 5.2 network (period ≈ 0.92 s) driving the fingertips for 12 s."""
    driver = CpgDriver(thesis_chapter5_network("5.2"), None, CONTROL_DT)
    return driver, simulate_rotation(driver, 12.0, control_dt=CONTROL_DT)


def test_static_grasp_holds_the_object_at_rest_and_carries_its_weight():
    # All four fingers hold for the whole run (settle_s = duration): a static grasp.
    driver = PatternDriver(pattern_of(PATTERNS["A"]), 0.8)
    episode = simulate_rotation(driver, 3.0, control_dt=CONTROL_DT, settle_s=3.0)
    # The CPG takes over only at the very end (settle_s = duration): look before that.
    last_second = (episode.t > 1.9) & (episode.t < 2.9)
    assert episode.displacement[last_second].max() < 1e-3
    speed = np.abs(np.diff(episode.object_position[last_second], axis=0)).max() / CONTROL_DT
    assert speed < 1e-3  # m/s: at rest
    assert abs(episode.yaw[-1]) < 1e-3
    # Newton: the fingertips' vertical sensor forces (object on fingertips) sum to −m g.
    weight = ModelSpec().object_weight_n
    assert episode.s_z[last_second].sum(axis=1).mean() == pytest.approx(-weight, rel=0.02)
    assert (episode.touch[last_second] > 0.05).all()


def test_force_sensors_agree_with_mujoco_contact_forces():
    sim = FingertipPhysics()
    task = FingertipTask(sim, ControlGains(), 1.0, np.full(4, 0.5))
    task.hold_until_s = 10.0
    task.command(0.0, np.ones(4, dtype=bool), np.zeros(4, dtype=bool))
    for k in range(400):
        sim.set_tip_forces(task.control(k * CONTROL_DT))
        sim.step(5)
    sensor, contact = sim.tip_sensor_forces(), sim.tip_contact_forces()
    assert np.abs(contact).max() > 0.1
    # The pads weigh 1 g and are at rest: the sensor reads the contact force to well under a millinewton.
    np.testing.assert_allclose(sensor, contact, atol=1e-3)


def test_released_object_falls_freely():
    spec = ModelSpec()
    sim = FingertipPhysics(spec)
    z0 = sim.object_position()[2]
    duration = 1.0
    sim.set_tip_forces(np.zeros(12))
    sim.step(int(round(duration / spec.timestep_s)))
    drop = z0 - sim.object_position()[2]
    # z(t) = z0 − g t²/2; the semi-implicit integrator is off by g·dt·t/2 = 5e-5 m here.
    assert drop == pytest.approx(spec.gravity_m_s2 * duration ** 2 / 2, abs=1e-4)
    assert (sim.touch() == 0).all()


def test_thesis_network_keeps_the_object_rotating_in_the_air(thesis_fig52_run):
    driver, episode = thesis_fig52_run
    metrics = rotation_metrics(episode)
    assert not metrics["dropped"]
    assert metrics["max_tilt_rad"] < 0.1
    assert episode.displacement.max() < 5e-3
    # Rotation about the vertical in one direction only, about a radian per cycle or more.
    assert 0.8 < abs(metrics["rotation_rad_per_cycle"]) < 2.5
    per_cycle = np.diff(episode.yaw[:: int(round(driver.period_s / CONTROL_DT))][1:])
    assert np.all(np.sign(per_cycle) == np.sign(metrics["rotation_rad"]))


def test_demo_subject_pattern_replayed_by_rule_rotates_at_the_human_rhythm():
    driver = PatternDriver(pattern_of(PATTERNS["B"]), 0.8)
    episode = simulate_rotation(driver, 6.0, control_dt=CONTROL_DT)
    metrics = rotation_metrics(episode)
    assert not metrics["dropped"]
    assert abs(metrics["rotation_rad_per_cycle"]) > 0.8
    assert metrics["max_tilt_rad"] < 0.1


def test_fingers_reaching_their_targets_early_still_rotate_the_demo_pattern():
    # sweep_fraction 0.5: each target sweeps in half the planned contact time and then holds.
    gains = dataclasses.replace(ControlGains(), sweep_fraction=0.5)
    episode = simulate_rotation(PatternDriver(pattern_of(PATTERNS["B"]), 0.8), 6.0, gains=gains, control_dt=CONTROL_DT)
    metrics = rotation_metrics(episode)
    assert not metrics["dropped"]
    assert abs(metrics["rotation_rad_per_cycle"]) > 0.8
    assert metrics["max_tilt_rad"] < 0.1


def test_stages_use_the_one_reconstruction_of_the_thesis_fig_5_1_network():
    # sim.matsuoka's wiring (tests/test_matsuoka.py: which Ch. 4 rules it keeps) with the constants
    # of Fig. 5.2 and Table 5.1 (τ, τ′, u0, β, w).
    for table, constants in (("5.2", (0.3, 1.5, 7.0, 3.0, 2.2)), ("5.1", (0.9, 12.0, 7.0, 3.0, 2.3))):
        assert thesis_chapter5_network(table) == matsuoka.thesis_chapter5_network(*constants)
    with pytest.raises(ValueError, match="table"):
        thesis_chapter5_network("5.3")


def test_contact_log_analysed_by_the_contact_stage_gives_back_the_cpg_pattern(thesis_fig52_run, tmp_path):
    driver, episode = thesis_fig52_run
    run_file = write_contact_log(tmp_path / "fsr.mcap", "S1", "sim", episode.touch, 1 / CONTROL_DT,
                                 fsr_threshold_n=fingertip.Params().fsr_threshold_n)
    recording = read_run(run_file.path, run_file)
    assert not recording.defects
    np.testing.assert_allclose(recording.signals["/fsr"].data, episode.touch, rtol=1e-12)
    simulated, reason = analyse_simulated_log(run_file, driver.period_s, ContactParams(), 0.15)
    assert simulated is not None, reason
    own = integrate_batch(NetworkBatch.of([driver.network]), 45.0, 0.005).patterns[0]
    # Edge by edge against the CPG's own pattern (the network integrated alone, an independent
    # run of the same equations).  Measured at 10 ms control steps: every touch onset within
    # 0.004 of the cycle of its contact command, every release 0.038 +- 0.001 of the cycle
    # (45 ms) before its return command, on all four fingers alike (the fingertip's normal force
    # falls under the FSR threshold while the finger lifts off at the end of its sweep).  The
    # bounds leave 0.006 of the cycle (7 ms, under one control step) around what is measured:
    # one edge moved by a control step, or one finger's lead unlike the others', fails.
    assert simulated.fingers == own.fingers
    leads = []
    for finger in own.fingers:
        ours, theirs = simulated.intervals[finger], own.intervals[finger]
        assert len(ours) == len(theirs), finger
        for (on, off), (cpg_on, cpg_off) in zip(ours, theirs):
            if cpg_on > 0:  # an interval starting at phase 0 continues one that ends at 1
                assert on == pytest.approx(cpg_on, abs=0.01), (finger, on, cpg_on)
            if cpg_off < 1:
                leads.append(cpg_off - off)
    assert len(leads) == 4 and 0.03 < min(leads) and max(leads) < 0.046, leads
    assert max(leads) - min(leads) < 0.006, leads
    assert pattern_error(simulated, own) == pytest.approx(0.161, abs=0.01)
    # ... and much closer to its own CPG's pattern than to another subject's.
    assert pattern_error(simulated, own) < 0.5 * pattern_error(simulated, pattern_of(PATTERNS["A"]))


def test_controller_scales_with_the_rhythm():
    # The same network slowed down three times: the object turns the same angle per cycle.
    fast = thesis_chapter5_network("5.2")
    slow = fast.time_scaled(3.0)
    rotations = []
    for network, duration in ((fast, 6.0), (slow, 18.0)):
        episode = simulate_rotation(CpgDriver(network, None, 0.01), duration, control_dt=0.01)
        metrics = rotation_metrics(episode)
        assert not metrics["dropped"]
        rotations.append(metrics["rotation_rad_per_cycle"])
    assert rotations[1] == pytest.approx(rotations[0], rel=0.15)


def test_a_runs_cycles_start_at_the_first_fingers_contact_command(thesis_fig52_run):
    # Ch. 4 cuts cycles at the thumb's touch onset: the driver waits just past the thumb's contact
    # command until the hand-over (settle_s 0.5 s), and the command recurs once a period after.
    driver, episode = thesis_fig52_run
    assert driver.cycle_start_finger == episode.cycle_start_finger == "thumb"
    starts = episode.cycle_starts_s
    assert starts[0] == pytest.approx(0.5 - 2 * CONTROL_DT)
    assert len(starts) == 1 + int((episode.duration_s - starts[0]) / driver.period_s)
    np.testing.assert_allclose(np.diff(starts), driver.period_s, atol=2 * CONTROL_DT)
    # Without a thumb neuron the first finger with one (in FINGERS order) starts the cycles.
    two = matsuoka.thesis_chapter6_network()
    two = type(two)(two.tau, two.tau_prime, two.beta, two.u0, two.weights, ("ring", "index"))
    no_thumb = CpgDriver(two, None, 0.01)
    assert no_thumb.cycle_start_finger == "index"
    assert 0 < no_thumb.output[1] < 0.1  # just switched on (its steady peak is about 3.1)


def test_network_with_unknown_fingers_is_refused():
    network = thesis_chapter5_network("5.2")
    bad = type(network)(network.tau, network.tau_prime, network.beta, network.u0, network.weights,
                        ("thumb", "index", "middle", "pinky"))
    with pytest.raises(ValueError, match="neuron_fingers"):
        CpgDriver(bad)


# ----------------------------------------------------------------------------- the stage


def _study(tmp_path, subjects=("B",)):
    """derived/cpg/<s>_d65.json and contact/patterns/<s>_d65.csv as the cpg and contact stages write them."""
    derived = tmp_path / "derived"
    network = thesis_chapter5_network("5.2")
    (derived / "cpg").mkdir(parents=True)
    import pandas as pd

    (derived / "contact" / "patterns").mkdir(parents=True)
    for subject in subjects:
        human = pattern_of(PATTERNS[subject])
        (derived / "cpg" / f"{subject}_d65.json").write_text(json.dumps(
            {**network.to_json(), "period_s": 0.92, "pattern": {}, "pattern_error": 0.0}))
        pd.DataFrame(human.rows(subject=subject, condition="d65")).to_csv(
            derived / "contact" / "patterns" / f"{subject}_d65.csv", index=False)
    (derived / "cpg" / "summary.json").write_text("{}")
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"fingertip": {"duration_s": 8.0, "control_dt_s": 0.01, "filmstrip_frames": 3,
                                                    "figure_window_s": [2.0, 8.0]}}))
    return StageContext.create(tmp_path / "raw", tmp_path, params)


def test_stage_writes_metrics_log_figures_and_filmstrip(tmp_path, capsys):
    context = _study(tmp_path)
    fingertip.run(context, only=["B_d65"])
    out = tmp_path / "derived" / "sim" / "B_d65"
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"sim_duration_s", "rotation_rad", "rotation_rad_per_cycle", "dropped", "max_tilt_rad",
                            "pattern_error_vs_human", "force_feedback"}
    assert metrics["force_feedback"] is True  # Eq. 5.4 on, as the thesis' Ch. 5 runs
    # How fast it ran is a measurement, kept out of derived/ (results are the same bytes every run).
    timing = json.loads((tmp_path / "timings" / "fingertip" / "B_d65.json").read_text())
    assert timing["realtime_factor"] == pytest.approx(timing["sim_duration_s"] / timing["wall_s"], rel=0.01)
    assert metrics["sim_duration_s"] == pytest.approx(8.0)
    assert metrics["dropped"] is False
    assert abs(metrics["rotation_rad"]) > 3.0
    # The fitted network here is the thesis' own, not B's: its error against B's pattern is
    # what pattern_error says of the simulated pattern and B's, recomputed from details.json.
    details = json.loads((out / "details.json").read_text())
    from pipeline.pattern import ContactPattern

    simulated = ContactPattern({f: tuple(map(tuple, s)) for f, s in details["simulated_pattern"].items()})
    assert metrics["pattern_error_vs_human"] == pytest.approx(pattern_error(simulated, pattern_of(PATTERNS["B"])))
    from pipeline.layout import RunFile

    recording = read_run(out / "fsr.mcap", RunFile(out / "fsr.mcap", "B", "rotate", "d65", 1))
    assert not recording.defects
    assert recording.signals["/fsr"].channels == FINGERS
    assert recording.metadata["fsr_threshold"] == "0.1"
    for name in ("rotation.png", "neural_sensor.png"):
        assert (out / "figures" / name).read_bytes()[:4] == b"\x89PNG"
    # A filmstrip always: MuJoCo's render with OpenGL, else the top view (tests/test_no_gl.py forces that).
    assert details["filmstrip"] == "figures/filmstrip.png"
    assert (out / "figures" / "filmstrip.png").read_bytes()[:4] == b"\x89PNG"
    assert details["filmstrip_renderer"].startswith(("MuJoCo offscreen render", "matplotlib top view"))
    assert "B_d65" in capsys.readouterr().out


def test_reruns_agree_in_every_metric_and_the_timing_is_kept_apart():
    """Determinism (results.md: byte-identical reruns); the wall-clock realtime factor is in ``timing``."""
    episodes = [simulate_rotation(CpgDriver(thesis_chapter5_network("5.2"), None, 0.01), 3.0) for _ in range(2)]
    runs = [rotation_metrics(episode) for episode in episodes]
    assert runs[0] == runs[1]
    assert "realtime_factor" not in runs[0]
    assert all(timing(e)["realtime_factor"] > 1.0 for e in episodes)  # faster than real time on any machine here


def test_stage_refuses_unknown_subject_and_broken_network(tmp_path):
    context = _study(tmp_path)
    with pytest.raises(InputError, match="no fitted network X_d65"):
        fingertip.run(context, only=["X_d65"])
    (tmp_path / "derived" / "cpg" / "B_d65.json").write_text('{"tau": 1}')
    with pytest.raises(InputError) as caught:
        fingertip.run(context, only=["B_d65"])
    assert "B_d65.json" in caught.value.defects[0].file
    assert not (tmp_path / "derived" / "sim" / "B_d65" / "metrics.json").exists()


def test_params_are_validated():
    with pytest.raises(ValueError, match="cycle_tolerance"):
        fingertip.Params(cycle_tolerance=1.5)
    with pytest.raises(ValueError, match="settle_s"):
        fingertip.Params(duration_s=1.0, settle_s=2.0)
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="sweep_fraction"):
            fingertip.Params(sweep_fraction=bad)
    assert math.isclose(fingertip.Params().model_spec().object_radius, 0.0325)


def test_stage_without_fitted_networks_is_a_note_not_a_failure(tmp_path, capsys):
    """A grasp-only study (or one whose every subject the cpg stage skipped) still runs end to end."""
    (tmp_path / "derived" / "cpg").mkdir(parents=True)
    fingertip.run(StageContext.create(tmp_path / "raw", tmp_path, None))
    assert "no fitted networks" in capsys.readouterr().err
    assert not (tmp_path / "derived" / "sim").exists()


@pytest.mark.parametrize("table, ring_lag", [("5.2", -0.104), ("5.1", -0.113)])
def test_the_reconstructed_network_breaks_the_ring_index_rule(table, ring_lag):
    # What sim.fingertip.thesis_chapter5_network's docstring claims, by the contact stage's own
    # check_rules at params.yaml's tolerance (0.05 of the cycle): two rules kept, ring>index broken.
    from pipeline.cycles import check_rules
    from sim.matsuoka import NetworkBatch, integrate_batch

    network = thesis_chapter5_network(table)
    pattern = integrate_batch(NetworkBatch.of([network]), 250 * network.tau, network.tau / 10).patterns[0]
    rows = {r["rule"]: r for r in check_rules(pattern, ["thumb>ring", "ring>index", "index>thumb"], 0.05)}
    assert rows["thumb>ring"]["holds"] and rows["index>thumb"]["holds"]
    assert not rows["ring>index"]["holds"]
    assert rows["ring>index"]["release_lag_phase"] == pytest.approx(ring_lag, abs=0.002)
