"""The disturbance stage's shared start (issue 28): a run copied where its push starts and run on from
there is, number for number, the run simulated from the start.

References: ``simulate_rotation`` from the start, one fresh driver per run (what the stage did
before it branched), compared by the bytes of every recorded array; and the stage's outputs, written
once by branching and once with every run from the start, compared file by file.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from pipeline.stage import StageContext
from sim import disturbance
from sim.fingertip import Params as FingertipParams
from sim.fingertip_model import FeedbackLaw
from sim.fingertip_rotation import (ClosedLoop, CpgDriver, Disturbance, Episode, simulate_branches, simulate_rotation,
                                    thesis_chapter5_network)

TIMING_FIELDS = ("wall_s", "cpu_s")  # measurements of the machine, not results
# A short stage: the default push moved to 4 s and shortened to 1 s, three onsets over the 4.0 s
# cycle (4, 5.33, 6.67 s: the last two between control steps), figures on.
SHORT = {"network": "thesis_table5.1", "start_s": 4.0, "end_s": 5.0, "duration_s": 8.0,
         "before_window_s": 2.0, "figure_window_s": [1.0, 8.0], "phase_map_onsets": 3}


def same_bits(a: Episode, b: Episode) -> list[str]:
    """The fields of two episodes that differ in any bit (arrays: dtype, shape and bytes)."""
    differ = []
    for field in dataclasses.fields(Episode):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name in TIMING_FIELDS:
            continue
        if isinstance(x, np.ndarray):
            same = x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        else:
            same = x == y
        if not same:
            differ.append(field.name)
    return differ


def from_start(network, law, runs, fingertip):
    return [simulate_rotation(CpgDriver(network, law, fingertip.control_dt_s), duration, fingertip.model_spec(),
                              fingertip.gains(), fingertip.control_dt_s, fingertip.settle_s, push)
            for duration, push in runs]


@pytest.mark.parametrize("law", [FeedbackLaw(), None], ids=["with_feedback", "without_feedback"])
def test_branched_runs_are_the_runs_from_the_start_to_the_bit(law):
    fingertip = disturbance.Params().fingertip_for_disturbance(FingertipParams())
    network = thesis_chapter5_network("5.1")
    push = Disturbance((0.0, 0.0, 3.0), 3.0, 4.0)
    runs = [(6.0, push), (5.0, None),
            (6.5, dataclasses.replace(push, start_s=3.333, end_s=4.333)),  # between two control steps
            (3.0, dataclasses.replace(push, start_s=3.0)),  # ends where its push would start
            (2.0, dataclasses.replace(push, start_s=3.5)),  # ends before it
            (6.0, None), (4.0, dataclasses.replace(push, start_s=0.2, end_s=0.6))]  # pushed in the initial grasp
    driver = CpgDriver(network, law, fingertip.control_dt_s)
    branched = simulate_branches(driver, runs, fingertip.model_spec(), fingertip.gains(), fingertip.control_dt_s,
                                 fingertip.settle_s)
    for (duration, push), ours, reference in zip(runs, branched, from_start(network, law, runs, fingertip)):
        assert same_bits(ours, reference) == [], (duration, push)
        assert ours.duration_s == pytest.approx(duration) and ours.disturbance == push
    # The push mattered (the runs are not all one run): the pushed one leaves the unpushed one.
    assert not np.array_equal(branched[0].object_position, branched[5].object_position)
    # A branch's times count the stretch it shares.
    assert branched[0].cpu_s >= branched[3].cpu_s > 0


def test_a_run_advanced_in_pieces_and_read_on_the_way_is_the_run_in_one_go():
    network = thesis_chapter5_network("5.2")
    loop = ClosedLoop(CpgDriver(network, FeedbackLaw()))
    read = {}
    for steps in (0, 7, 7, 150, 230):
        loop.advance(steps)
        read[steps] = loop.episode()  # reading the run does not change it
    early = read[150]
    assert same_bits(loop.episode(), simulate_rotation(CpgDriver(network, FeedbackLaw()), 2.3)) == []
    assert same_bits(early, simulate_rotation(CpgDriver(network, FeedbackLaw()), 1.5)) == []
    with pytest.raises(ValueError, match="past"):
        loop.advance(100)


def test_a_copy_goes_on_on_its_own_and_a_push_that_has_acted_is_not_replaced():
    network = thesis_chapter5_network("5.2")
    loop = ClosedLoop(CpgDriver(network), disturbance=Disturbance((0.0, 0.0, 3.0), 1.0, 1.5))
    loop.advance(100)  # the control step at 1.0 s is next: the push has not acted yet
    assert loop.steps_before(1.0) == 100 and loop.steps_before(0.995) == 100 and loop.steps_before(1.0001) == 101
    calm = loop.copy(None)
    assert calm.task._data is calm.physics.data.ptr and calm.physics.data.ptr is not loop.physics.data.ptr
    assert calm.physics.model.ptr is loop.physics.model.ptr and calm.physics.spec is loop.physics.spec
    assert calm.driver is calm.task.driver and calm.driver is not loop.driver
    calm.advance(200)
    assert loop.steps == 100 and loop.episode().duration_s == pytest.approx(1.0)  # the original stood still
    loop.advance(101)
    with pytest.raises(ValueError, match="past the push"):
        loop.copy(None)
    with pytest.raises(ValueError, match="past the push"):
        calm.copy(Disturbance((0.0, 0.0, 3.0), 1.5, 2.0))
    kept = loop.copy()  # the same push, going on: allowed
    kept.advance(200)
    pushed = simulate_rotation(CpgDriver(network), 2.0, disturbance=Disturbance((0.0, 0.0, 3.0), 1.0, 1.5))
    assert same_bits(kept.episode(), pushed) == []
    assert same_bits(calm.episode(), simulate_rotation(CpgDriver(network), 2.0)) == []


def test_a_run_that_draws_frames_is_not_copied():
    loop = ClosedLoop(CpgDriver(thesis_chapter5_network("5.2")), renderer=lambda physics: np.zeros((2, 2, 3)),
                      frame_times_s=(0.05,))
    loop.advance(10)
    assert [t for t, _ in loop.episode().frames] == [0.05]
    with pytest.raises(ValueError, match="frames"):
        loop.copy()


def _stage_outputs(root, params: dict, branching: bool, jobs: int, monkeypatch) -> dict:
    """Every file the disturbance stage writes under root/derived: {relative path: bytes}."""
    params_file = root / "params.yaml"
    params_file.write_text(yaml.safe_dump({"disturbance": params}))
    with monkeypatch.context() as patch:
        if not branching:  # every run simulated from its start, one after the other
            patch.setattr(disturbance, "simulate_runs", lambda network, runs, fingertip, map_runs=map: [
                disturbance._simulate((network, feedback, push, push.fingertip_for_disturbance(fingertip)))
                for feedback, push in runs])
        context = StageContext.create(root / "raw", root, params_file, jobs=jobs)
        try:
            disturbance.run(context)
        finally:
            context.close()
    files = sorted(p for p in (root / "derived").rglob("*") if p.is_file())
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in files}


def _assert_same_outputs(branched: dict, reference: dict) -> None:
    assert sorted(branched) == sorted(reference)
    assert "derived/sim/disturbance.json" in reference and len(reference) > 5  # the JSON and the figures
    assert [path for path in reference if branched[path] != reference[path]] == []


def test_the_stage_writes_the_same_bytes_branching_as_from_the_start(tmp_path, monkeypatch):
    """disturbance.json (every number it writes) and each figure, the runs branched (two chains side by
    side on two workers) and each run simulated from the start."""
    (tmp_path / "branched").mkdir()
    (tmp_path / "from_start").mkdir()
    branched = _stage_outputs(tmp_path / "branched", SHORT, True, 2, monkeypatch)
    reference = _stage_outputs(tmp_path / "from_start", SHORT, False, 1, monkeypatch)
    _assert_same_outputs(branched, reference)
    assert b'"phase_map"' in branched["derived/sim/disturbance.json"]


@pytest.mark.slow
def test_the_thesis_setting_writes_the_same_bytes_branching_as_from_the_start(tmp_path, monkeypatch):
    """The defaults (17 runs of 40–43.5 s): about 1.5 CPU minutes from the start."""
    defaults = dataclasses.asdict(disturbance.Params())
    defaults["figure_window_s"] = list(defaults["figure_window_s"])
    (tmp_path / "branched").mkdir()
    (tmp_path / "from_start").mkdir()
    branched = _stage_outputs(tmp_path / "branched", defaults, True, 2, monkeypatch)
    reference = _stage_outputs(tmp_path / "from_start", defaults, False, 2, monkeypatch)
    _assert_same_outputs(branched, reference)
