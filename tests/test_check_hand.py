"""``fingergait check-hand`` and the hand description file: the Allegro's file checks ok (and is
what the README shows), and each broken description gives exactly one line naming the file and
the element, exit status 2, no traceback."""
from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import pytest
from conftest import run_cli

from sim.hands import HandError
from sim.hands.allegro import ALLEGRO_RIGHT, DESCRIPTION_FILE
from sim.hands.description_file import read_hand_description

REPO = Path(__file__).resolve().parents[1]
ALLEGRO = REPO / "sim" / "hands" / "allegro"
YAML_TEXT = (ALLEGRO / "hand.yaml").read_text()
XML_TEXT = (ALLEGRO / "right_hand.xml").read_text()


def _hand(tmp_path: Path, yaml_text: str = YAML_TEXT, xml_text: str = XML_TEXT) -> tuple[Path, Path]:
    """A copy of the Allegro's description and MJCF in ``tmp_path``: (description, MJCF)."""
    (tmp_path / "right_hand.xml").write_text(xml_text)
    (tmp_path / "hand.yaml").write_text(yaml_text)
    return tmp_path / "hand.yaml", tmp_path / "right_hand.xml"


def _edit(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def _refused(*args) -> list[str]:
    result = run_cli("check-hand", *args)
    assert result.returncode == 2, result
    assert "Traceback" not in result.stdout + result.stderr
    assert result.stdout == ""
    return result.stderr.splitlines()


def test_the_allegro_file_is_the_description_and_checks_ok(tmp_path):
    assert DESCRIPTION_FILE == ALLEGRO / "hand.yaml"
    assert ALLEGRO_RIGHT.mjcf == ALLEGRO / "right_hand.xml"
    assert ALLEGRO_RIGHT.roles == ("thumb", "index", "middle", "ring")
    for role, prefix in zip(ALLEGRO_RIGHT.roles, ("th", "ff", "mf", "rf")):
        finger = ALLEGRO_RIGHT.finger(role)
        assert (finger.tip_body, finger.tip_geom, finger.held_joints) == (f"{prefix}_tip", None, ())
        assert finger.joints == tuple(f"{prefix}j{i}" for i in range(4))
        assert finger.actuators == tuple(f"{prefix}a{i}" for i in range(4))
    assert len(ALLEGRO_RIGHT.notes) == 2 and ALLEGRO_RIGHT.palm_up_euler == (0.0, 0.0, math.pi)
    result = run_cli("check-hand", DESCRIPTION_FILE)
    assert result.returncode == 0 and result.stderr == "", result
    lines = result.stdout.splitlines()
    assert lines[0] == (f"{DESCRIPTION_FILE}: hand allegro_right, MJCF {ALLEGRO / 'right_hand.xml'}: 4 fingers, "
                        "every named part found")
    assert lines[1:] == [
        "  thumb: tip body th_tip, 4 joints, 4 actuators, tip geom: capsule, radius 12 mm, half-length 8 mm",
        "  index: tip body ff_tip, 4 joints, 4 actuators, tip geom: capsule, radius 12 mm, half-length 10 mm",
        "  middle: tip body mf_tip, 4 joints, 4 actuators, tip geom: capsule, radius 12 mm, half-length 10 mm",
        "  ring: tip body rf_tip, 4 joints, 4 actuators, tip geom: capsule, radius 12 mm, half-length 10 mm"]


def test_the_readme_shows_the_allegro_file_and_what_check_hand_prints(monkeypatch):
    section = (REPO / "README.md").read_text().split("## Bring your own hand\n", 1)[1].split("\n## ", 1)[0]
    assert f"```yaml\n{YAML_TEXT}```" in section
    shown = re.search(r"```\n\$ fingergait check-hand sim/hands/allegro/hand.yaml\n(.*?)```", section, re.S)
    monkeypatch.chdir(REPO)  # the README runs it from the repository root
    result = run_cli("check-hand", "sim/hands/allegro/hand.yaml")
    assert shown is not None and shown.group(1) == result.stdout


@pytest.mark.parametrize("old, new, where, line", [
    ("tip_body: th_tip", "tip_body: th_tipp", "xml", "thumb: no body named 'th_tipp' in the MJCF"),
    ("[ffj0, ffj1, ffj2, ffj3]", "[ffj0, ffj1, ffj2, ffj4]", "xml", "index: no joint named 'ffj4' in the MJCF"),
    ("[mfa0, mfa1, mfa2, mfa3]", "[mfa0, mfa1, mfa2, rfa3]", "xml",
     "middle: actuator 'rfa3' moves none of the finger's joints"),
    ("    tip_body: rf_tip", "    tip_bdy: rf_tip", "yaml", "fingers.ring.tip_bdy: unknown key (did you mean "
     "tip_body? known keys: tip_body, joints, actuators, tip_geom, held_joints, "
     "couplings)"),
    ("name: allegro_right", "name: allegro_right\ncolour: white", "yaml",
     "colour: unknown key (known keys: name, mjcf, fingers, palm_up_euler, notes)"),
    ("mjcf: right_hand.xml", "mjcf: left_hand.xml", "yaml", "mjcf: no such file: {dir}/left_hand.xml"),
    ("joints: [thj0, thj1, thj2, thj3]", "joints: thj0", "yaml",
     "fingers.thumb.joints: expected a list of names, got the string 'thj0'"),
    ("  ring:", "  pinky:", "yaml", "fingers.pinky: unknown finger role (roles: thumb, index, middle, ring, little)"),
    ("name: allegro_right", "name: allegro_right\nname: again", "yaml",
     'not valid YAML (line 4: found duplicate key "name" with value "again" (original value: "allegro_right"))'),
])
def test_a_broken_description_is_one_line_naming_the_file_and_the_element(tmp_path, old, new, where, line):
    description, mjcf = _hand(tmp_path, _edit(YAML_TEXT, old, new))
    named = mjcf if where == "xml" else description
    assert _refused(description) == [f"fingergait: {named}: {line.format(dir=tmp_path)}"]


def test_a_tip_geom_that_is_a_box_is_refused(tmp_path):
    box = '<geom name="th_tip_box" type="box" size="0.01 0.01 0.01" pos="0 0 0.035"/>'
    description, mjcf = _hand(tmp_path, xml_text=_edit(XML_TEXT, '<geom class="thumbtip_collision"/>', box))
    assert _refused(description) == [f"fingergait: {mjcf}: thumb: tip geom 'th_tip_box' is a box: "
                                     "Appendix B's contact sensing needs a sphere or a capsule"]


def test_an_mjcf_that_does_not_parse_is_one_line(tmp_path):
    description, mjcf = _hand(tmp_path, xml_text=XML_TEXT[:3000])  # cut inside an element
    (line,) = _refused(description)
    assert re.fullmatch(rf"fingergait: {re.escape(str(mjcf))}: not a readable MJCF file \(XMLSyntaxError: .*\)", line)


def test_an_mjcf_given_as_the_file_says_what_a_description_needs(tmp_path):
    _, mjcf = _hand(tmp_path)
    (line,) = _refused(mjcf)
    assert line.startswith(f"fingergait: {mjcf}: an MJCF file, not a hand description: a hand description is a "
                           "YAML file with name, mjcf")
    assert line.endswith("(README: Bring your own hand)")


def test_a_missing_description_file(tmp_path):
    assert _refused(tmp_path / "nope.yaml") == [f"fingergait: {tmp_path / 'nope.yaml'}: no such file"]


def test_every_problem_of_the_file_is_a_line_naming_its_key(tmp_path):
    text = ("name: 7\nmjcf: right_hand.xml\npalm_up_euler: [0, 1]\nnotes: 3\nfingers:\n"
            "  Index: {tip_body: ff_tip}\n"
            "  ring: {tip_body: rf_tip, joints: [rfj0, rfj0], actuators: [], tip_geom: 5, held_joints: [1]}\n"
            "  thumb: {joints: [thj0], actuators: [tha0]}\n")
    description, _ = _hand(tmp_path, text)
    with pytest.raises(HandError) as raised:
        read_hand_description(description)
    assert raised.value.source == str(description)
    assert raised.value.problems == [
        "name: expected a name (a string), got int 7: quote it",
        "notes: expected a list of strings, got int 3",
        "palm_up_euler: expected three angles in radians ([x, y, z]), got a list",
        "fingers.Index: unknown finger role (did you mean index? roles: thumb, index, middle, ring, little)",
        "fingers.ring.joints: rfj0 named twice",
        "fingers.ring.actuators: empty: a finger needs at least one",
        "fingers.ring.tip_geom: expected a name (a string), got int 5: quote it",
        "fingers.ring.held_joints: expected names (strings), got int 1: quote them",
        "fingers.thumb.tip_body: missing"]
    assert str(raised.value).splitlines()[0] == f"{description}: name: expected a name (a string), got int 7: quote it"


def test_the_description_reads_optional_keys_and_the_mjcf_relative_to_it(tmp_path):
    shutil.copy(ALLEGRO / "right_hand.xml", tmp_path / "right_hand.xml")
    (tmp_path / "hands").mkdir()
    (tmp_path / "hands" / "index.yaml").write_text(
        "name: one\nmjcf: ../right_hand.xml\npalm_up_euler: [0, 0, 3.5]\nnotes: one finger\nfingers:\n"
        "  index: {tip_body: ff_tip, joints: [ffj0, ffj1], actuators: [ffa0, ffa1], held_joints: [mfj0]}\n")
    hand = read_hand_description(tmp_path / "hands" / "index.yaml")
    assert hand.mjcf == tmp_path / "hands" / ".." / "right_hand.xml"
    assert (hand.palm_up_euler, hand.notes, hand.finger("index").held_joints) == ((0.0, 0.0, 3.5), ("one finger",),
                                                                                  ("mfj0",))
    result = run_cli("check-hand", tmp_path / "hands" / "index.yaml")
    assert result.returncode == 0, result
    assert result.stdout.splitlines()[1] == ("  index: tip body ff_tip, 2 joints, 2 actuators, 1 held joint, "
                                             "tip geom: capsule, radius 12 mm, half-length 10 mm")


def test_an_actuator_that_is_not_a_motor_is_noted(tmp_path):
    servo = '<position name="tha0" joint="thj0" kp="1" ctrlrange="0.3 1.3"/>'
    description, _ = _hand(tmp_path, xml_text=_edit(XML_TEXT, '<motor name="tha0" joint="thj0" ctrlrange="-0.7 0.7"/>',
                                                    servo))
    result = run_cli("check-hand", description)
    assert result.returncode == 0, result
    assert result.stdout.splitlines()[2].startswith("  note: thumb: actuator 'tha0' is not a motor (force = ctrl")
