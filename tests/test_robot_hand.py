"""Stage robot_hand (sim/robot_hand.py): its items, a subject without a network, and what a run
writes (tests/test_run.py runs it in the whole pipeline, tests/test_hand_rotation.py the physics)."""
from __future__ import annotations

import json

import pytest

from pipeline.contract import Files, write_no_network
from pipeline.errors import InputError
from pipeline.stage import StageContext
from sim import robot_hand


def test_an_unknown_item_is_one_line_naming_what_there_is(tmp_path):
    files = Files.of(tmp_path)
    (files.root / "cpg").mkdir(parents=True)
    write_no_network(files.root / "cpg" / "A_d65.json", "A_d65", "no kept cycle")
    with pytest.raises(InputError) as refused:
        robot_hand.run(StageContext(out=tmp_path), only=["allegro_right/Z_d65"])
    assert str(refused.value) == ("robot_hand: allegro_right/Z_d65: expected HAND/SUBJECT_CONDITION of a cpg network "
                                  "(have: allegro_right/A_d65)")


def test_a_subject_without_a_network_gets_the_cpg_placeholder_and_an_empty_figures_folder(tmp_path):
    files = Files.of(tmp_path)
    (files.root / "cpg").mkdir(parents=True)
    write_no_network(files.root / "cpg" / "A_d65.json", "A_d65", "no kept cycle")
    robot_hand.run(StageContext(out=tmp_path), only=["allegro_right/A_d65"])
    for path in (files.robot_hand_metrics("allegro_right", "A_d65"), files.robot_hand_details("allegro_right", "A_d65")):
        assert json.loads(path.read_text()) == {"no_network": "no kept cycle", "subject": "A", "condition": "d65"}
    assert list(files.robot_hand_figures("allegro_right", "A_d65").iterdir()) == []
    assert not files.robot_hand_contact_log("allegro_right", "A_d65").exists()


def test_an_unknown_hand_in_the_params_is_refused():
    from pipeline.settings import check

    with pytest.raises(ValueError, match="hands"):
        check(robot_hand.Params(hands=("allegro_right", "robonaut")))


def test_a_run_no_longer_than_the_first_grasp_is_refused(tmp_path):
    files = Files.of(tmp_path)
    (files.root / "cpg").mkdir(parents=True)
    write_no_network(files.root / "cpg" / "A_d65.json", "A_d65", "no kept cycle")
    context = StageContext(out=tmp_path, params={"robot_hand": {"duration_s": 0.5}})
    with pytest.raises(InputError) as refused:
        robot_hand.run(context)
    assert str(refused.value) == ("params.yaml: robot_hand.duration_s: 0.5 s: expected more than fingertip.settle_s "
                                  "(0.5 s), the first grasp")
