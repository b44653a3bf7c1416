"""Stage size_sweep: the Ch. 6 object-size experiment on real dm_control runs."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import InputError
from pipeline.stage import StageContext
from sim import size_sweep, size_sweep_analysis
from sim.hand_model import HandRun

CONTRACT_COLUMNS = ["motion", "diameter_mm", "cycle_period_s", "contact_period_s", "noncontact_period_s",
                    "rotation_rad_per_cycle", "lift_m_per_cycle", "n_cycles", "dropped"]


def synthetic_run(onsets, offsets, dt=0.01, end=30.0):
    """A HandRun with a square-wave y1 and the object turning at 0.1 rad/s, rising 1 mm/s."""
    t = np.arange(0, end, dt)
    y1 = np.zeros_like(t)
    for on, off in zip(onsets, offsets):
        y1[(t >= on) & (t < off)] = 1.0
    n = t.size
    position = np.zeros((n, 3))
    position[:, 2] = 0.25 + 0.001 * t
    return HandRun(t=t, y=np.stack([y1, 1 - y1], axis=1), feedback=np.zeros((n, 2)), angular_velocity_cmd=np.zeros(n),
                   velocity_cmd=np.zeros((n, 3)), joint_angles=np.zeros((n, 4, 3)), joint_targets=np.zeros((n, 4, 3)),
                   object_yaw=0.1 * t, object_position=position, object_tilt=np.zeros(n), touch=np.zeros((n, 4)),
                   phase=np.zeros((n, 4), dtype=int), grasp_height_m=0.25, realtime_factor=1.0)


def test_lift_is_measured_against_gravity():
    # With the hand facing up (lifting) the world's up is −z: a run sinking along z rises.
    run = synthetic_run([1, 8, 15], [5, 12, 19])
    flipped = HandRun(**{**run.__dict__, "object_position": run.object_position * [1, 1, -1], "up": -1.0})
    assert size_sweep_analysis.cycle_stats(flipped, 0).lift_m_per_cycle == pytest.approx(0.007, abs=1e-5)
    assert not size_sweep_analysis.dropped(flipped, 0.03, 0.5)


def test_cycle_stats_on_a_known_square_wave():
    # Onsets every 7 s, on for 4 s: cycle 7, contact 4, non-contact 3, 0.7 rad and 7 mm per cycle.
    run = synthetic_run([1, 8, 15, 22], [5, 12, 19, 26])
    stats = size_sweep_analysis.cycle_stats(run, settle_cycles=0)
    assert stats.n_cycles == 3
    assert stats.cycle_period_s == pytest.approx(7.0, abs=0.011)
    assert stats.contact_period_s == pytest.approx(4.0, abs=0.011)
    assert stats.noncontact_period_s == pytest.approx(3.0, abs=0.011)
    assert stats.rotation_rad_per_cycle == pytest.approx(0.7, abs=1e-3)
    assert stats.lift_m_per_cycle == pytest.approx(0.007, abs=1e-5)
    assert size_sweep_analysis.cycle_stats(run, settle_cycles=1).n_cycles == 2
    assert size_sweep_analysis.cycle_stats(run, settle_cycles=5).n_cycles == 0


def test_drop_detection_uses_the_fall_from_the_highest_point():
    run = synthetic_run([1], [5])
    assert not size_sweep_analysis.dropped(run, 0.03, 0.5)  # rising steadily
    z = run.object_position[:, 2].copy()
    z[-100:] -= 0.05
    fallen = HandRun(**{**run.__dict__, "object_position": np.column_stack([np.zeros((z.size, 2)), z])})
    assert size_sweep_analysis.dropped(fallen, 0.03, 0.5)


def test_params_are_validated_with_the_file_and_key_named():
    context = StageContext(params={"size_sweep": {"duration_s": -1.0}}, params_source="params.yaml")
    with pytest.raises(InputError, match="duration_s"):
        context.stage_params("size_sweep", size_sweep.Params)
    context = StageContext(params={"size_sweep": {"rotate_diameters_mm": [50, 500]}})
    with pytest.raises(InputError, match="500"):
        context.stage_params("size_sweep", size_sweep.Params)


def test_unknown_only_label_is_an_input_error(tmp_path):
    context = StageContext(out=tmp_path)
    with pytest.raises(InputError, match="rotate_55"):
        size_sweep.run(context, only=["rotate_55"])
    assert not (tmp_path / "derived").exists()


# A coarse sweep in the default run: the smallest and largest sizes of each motion, 36 s each
# (rotation: four N1 cycles, the first dropped; lifting at 80 mm: two steady cycles), and a slide.
SHORT = {"rotate_diameters_mm": [50.0, 75.0], "lift_diameters_mm": [50.0, 80.0], "slide_diameters_mm": [60.0],
         "duration_s": 36.0, "settle_cycles": 1}


@pytest.fixture(scope="module")
def short_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("size_sweep")
    context = StageContext(out=out, params={"size_sweep": SHORT}, jobs=2)
    size_sweep.run(context)
    return out


def test_short_sweep_writes_the_contract(short_sweep):
    table = pd.read_csv(short_sweep / "derived" / "sim" / "size_sweep.csv")
    assert list(table.columns) == CONTRACT_COLUMNS
    # results.md's motions only: the slide goes to the JSON and the figures.
    assert list(zip(table["motion"], table["diameter_mm"])) == [("rotate", 50.0), ("rotate", 75.0), ("lift", 50.0),
                                                                ("lift", 80.0)]
    assert table["rotation_rad_per_cycle"].notna().tolist() == [True, True, False, False]
    assert table["lift_m_per_cycle"].notna().tolist() == [False, False, True, True]
    assert not table["dropped"].any()
    assert (table["n_cycles"] >= 1).all()
    np.testing.assert_allclose(table["cycle_period_s"], table["contact_period_s"] + table["noncontact_period_s"],
                               atol=1e-9)
    summary = json.loads((short_sweep / "derived" / "sim" / "size_sweep.json").read_text())
    assert summary["thesis_fig_6_13"]["rotation_rad_per_cycle"]["60"] == pytest.approx(11 * np.pi / 36)
    assert summary["ratios_to_smallest"]["cycle_period_s"]["75/50"]["thesis"] == pytest.approx(6.3 / 6.8)
    figures = sorted(p.name for p in (short_sweep / "derived" / "size_sweep" / "figures").iterdir())
    assert figures == ["lift_50mm.png", "lift_80mm.png", "rotate_50mm.png", "rotate_75mm.png",
                       "size_rotation_period.png", "slide_60mm.png"]
    # Lifting raises the object (Eq. 6.10 with v_oz = k_v y_g > 0).
    assert (table.loc[table["motion"] == "lift", "lift_m_per_cycle"] > 0).all()
    slide = summary["slide"]["60"]
    assert slide["slide_m"] > 0.02 and slide["max_drift_y_m"] < 0.005 and not slide["dropped"]


# Thesis Fig. 6.13 and its text, 75 mm against 50 mm.
FIG_6_13_RATIO_75_50 = {"cycle_period_s": 6.3 / 6.8, "contact_period_s": 3.4 / 4.0, "noncontact_period_s": 2.9 / 2.8,
                        "rotation_rad_per_cycle": (np.pi / 4) / (np.pi / 3)}


def test_short_sweep_shows_the_size_trend(short_sweep):
    # Fig. 6.13: the larger object has the shorter cycle and contact period and turns less per cycle.
    table = pd.read_csv(short_sweep / "derived" / "sim" / "size_sweep.csv")
    rotate = table[table["motion"] == "rotate"].set_index("diameter_mm")
    ratio = {key: rotate.loc[75.0, key] / rotate.loc[50.0, key] for key in FIG_6_13_RATIO_75_50}
    assert ratio["cycle_period_s"] < 1 and ratio["contact_period_s"] < 1 and ratio["rotation_rad_per_cycle"] < 1
    assert ratio["contact_period_s"] == pytest.approx(FIG_6_13_RATIO_75_50["contact_period_s"], abs=0.05)
    assert ratio["rotation_rad_per_cycle"] == pytest.approx(FIG_6_13_RATIO_75_50["rotation_rad_per_cycle"], abs=0.05)
    assert ratio["cycle_period_s"] == pytest.approx(FIG_6_13_RATIO_75_50["cycle_period_s"], abs=0.08)
    # The cycle shortens mainly through the contact period (thesis: all of it, the non-contact period
    # 2.8 → 2.9 s).  Ours still falls with size (the other neuron's feedback, see sim/size_sweep.py),
    # but by a smaller fraction than the contact period, and the contact carries most of the change.
    assert ratio["noncontact_period_s"] > ratio["contact_period_s"] + 0.02
    contact_change = rotate.loc[50.0, "contact_period_s"] - rotate.loc[75.0, "contact_period_s"]
    cycle_change = rotate.loc[50.0, "cycle_period_s"] - rotate.loc[75.0, "cycle_period_s"]
    assert contact_change > 0.55 * cycle_change


def test_short_sweep_lift_switches_sooner_on_the_smaller_object(short_sweep):
    # Sec. 6.3.3 (Figs. 6.15, 6.16): joint 3 reaches its limit 0 sooner on the smaller object, so the
    # 50 mm lift's cycle is shorter than the 80 mm one's ("obviously different").
    table = pd.read_csv(short_sweep / "derived" / "sim" / "size_sweep.csv")
    lift = table[table["motion"] == "lift"].set_index("diameter_mm")
    assert not lift["dropped"].any()
    assert lift.loc[50.0, "cycle_period_s"] < 0.8 * lift.loc[80.0, "cycle_period_s"]


@pytest.mark.slow
def test_full_sweep_reproduces_fig_6_13_trend_and_ratios(tmp_path):
    context = StageContext(out=tmp_path, jobs=2)
    size_sweep.run(context)
    table = pd.read_csv(tmp_path / "derived" / "sim" / "size_sweep.csv")
    assert not table["dropped"].any()
    assert table.loc[table["motion"] == "lift", "diameter_mm"].tolist() == [50.0, 60.0, 75.0, 80.0]
    assert (table.loc[table["motion"] == "lift", "lift_m_per_cycle"] > 0).all()
    assert summary_trend(tmp_path)["lift_cycle_grows_with_size"]
    # Every lift size switches later than the next smaller one (Sec. 6.3.3's joint-3 limit).
    assert np.all(np.diff(table.loc[table["motion"] == "lift", "cycle_period_s"]) > 0)
    rotate = table[table["motion"] == "rotate"].sort_values("diameter_mm")
    assert rotate["diameter_mm"].tolist() == [50.0, 60.0, 75.0]
    for key in ("cycle_period_s", "contact_period_s", "rotation_rad_per_cycle"):
        assert np.all(np.diff(rotate[key]) < 0), key
    summary = json.loads((tmp_path / "derived" / "sim" / "size_sweep.json").read_text())
    for key in ("cycle_period_s", "contact_period_s", "rotation_rad_per_cycle"):
        for pair, values in summary["ratios_to_smallest"][key].items():
            # The size ratios come within 15 % of the thesis' (Fig. 6.13).
            assert values["ours"] == pytest.approx(values["thesis"], rel=0.15), (key, pair)
    # The thesis' non-contact period is about constant (2.8–2.9 s).  Ours falls with size too
    # (the other neuron's feedback, see sim/size_sweep.py), but the contact carries most of the change.
    trend = summary["trend"]
    assert trend["noncontact_spread_s"] < 0.5 * trend["cycle_spread_s"]
    assert trend["contact_share_of_cycle_change"] > 0.55
    # 50 mm is the calibration point: within 10 % of the thesis' absolute values (the non-contact
    # period, not calibrated, within 15 %).
    for key, thesis in summary["thesis_fig_6_13"].items():
        tolerance = 0.15 if key == "noncontact_period_s" else 0.10
        assert summary["ours_rotate"][key]["50"] == pytest.approx(thesis["50"], rel=tolerance), key


def summary_trend(out):
    return json.loads((out / "derived" / "sim" / "size_sweep.json").read_text())["trend"]
