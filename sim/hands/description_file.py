"""A hand description file: a YAML file naming an MJCF hand's parts, read into a ``HandDescription``.

    name: allegro_right                 # the hand's name
    mjcf: right_hand.xml                # the MJCF file, relative to this file (or absolute)
    fingers:                            # role -> finger, in the order the readers use
      thumb:                            # a role: thumb, index, middle, ring or little
        tip_body: th_tip                # the body holding the tip geom
        joints: [thj0, thj1, thj2, thj3]    # the finger's joints, base to tip
        actuators: [tha0, tha1, tha2, tha3] # the actuators that drive them
        tip_geom: th_tip_capsule        # optional: default the tip body's only colliding geom
        held_joints: []                 # optional: other joints a controller holds still
        couplings: []                   # optional: [follower, leader, ratio], follower = ratio x leader
    palm_up_euler: [0, 0, 3.14159]      # optional: xyz Euler angles (rad) turning the MJCF palm up,
                                        # thumb towards +x (HandDescription.palm_up_euler; default 0 0 0)
    notes:                              # optional: what differs from the MJCF's source
      - torque motors in place of position servos

Every name is a string (quote a name YAML would read as a number).  ``read_hand_description``
checks the file itself: YAML that does not parse or repeats a key, a key unknown, missing or of
the wrong type, an unknown role, an empty or repeated list, and the MJCF file missing.  It
raises ``HandError`` with the description file as the source, one line per problem naming the
key ("fingers.thumb.joints: ...").  Whether the MJCF compiles and holds each named part is
``sim.hands.load_hand``'s check, whose problems name the MJCF file.
"""
from __future__ import annotations

import difflib
from pathlib import Path

from sim.hands import ROLES, FingerDescription, HandDescription, HandError

TOP_KEYS = {"name": True, "mjcf": True, "fingers": True, "palm_up_euler": False, "notes": False}  # key: required
FINGER_KEYS = {"tip_body": True, "joints": True, "actuators": True, "tip_geom": False, "held_joints": False,
               "couplings": False}
NEEDS = ("a hand description is a YAML file with name, mjcf (the MJCF file, relative to it) and "
         "fingers: a mapping of role (thumb, index, middle, ring, little) to tip_body, joints and actuators")


def read_hand_description(path: str | Path) -> HandDescription:
    """The description in the YAML file at ``path``; ``HandError`` (source ``path``) lists every problem."""
    path = Path(path)
    if path.suffix.lower() in (".xml", ".mjcf"):
        raise HandError(path, [f"an MJCF file, not a hand description: {NEEDS} (README: Bring your own hand)"])
    document = _load(path)
    problems: list[str] = []
    if not isinstance(document, dict):
        raise HandError(path, [f"expected a mapping: {NEEDS}"])
    _keys(document, TOP_KEYS, "", problems)
    name = _name(document, "name", "name", problems)
    mjcf = _name(document, "mjcf", "mjcf", problems, what="a file path")
    if mjcf is not None:
        mjcf = path.parent / mjcf
        if not mjcf.is_file():
            problems.append(f"mjcf: {'not a file' if mjcf.exists() else 'no such file'}: {mjcf}")
    notes = document.get("notes", [])
    if isinstance(notes, str):
        notes = (notes,)
    elif not (isinstance(notes, list) and all(isinstance(n, str) for n in notes)):
        problems.append(f"notes: expected a list of strings, got {_kind(notes)}")
        notes = ()
    euler = document.get("palm_up_euler", [0.0, 0.0, 0.0])
    if not (isinstance(euler, list) and len(euler) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in euler)):
        problems.append(f"palm_up_euler: expected three angles in radians ([x, y, z]), got {_kind(euler)}")
        euler = [0.0, 0.0, 0.0]
    fingers = []
    roles = document.get("fingers")
    if "fingers" in document and not (isinstance(roles, dict) and roles):
        problems.append(f"fingers: expected a mapping of role ({', '.join(ROLES)}) to a finger, got {_kind(roles)}")
    for role, finger in (roles.items() if isinstance(roles, dict) else ()):
        where = f"fingers.{role}"
        if role not in ROLES:
            problems.append(f"{where}: unknown finger role ({_suggest(role, ROLES)}roles: {', '.join(ROLES)})")
            continue
        if not isinstance(finger, dict):
            problems.append(f"{where}: expected a mapping with tip_body, joints and actuators, got {_kind(finger)}")
            continue
        _keys(finger, FINGER_KEYS, where + ".", problems)
        fingers.append(FingerDescription(
            role=role, tip_body=_name(finger, "tip_body", f"{where}.tip_body", problems),
            joints=_names(finger, "joints", f"{where}.joints", problems),
            actuators=_names(finger, "actuators", f"{where}.actuators", problems),
            tip_geom=_name(finger, "tip_geom", f"{where}.tip_geom", problems),
            held_joints=_names(finger, "held_joints", f"{where}.held_joints", problems, empty=True),
            couplings=_couplings(finger, f"{where}.couplings", problems)))
    if problems:
        raise HandError(path, problems)
    description = HandDescription(name=name, mjcf=mjcf, fingers=tuple(fingers), notes=tuple(notes),
                                  palm_up_euler=tuple(float(v) for v in euler))
    if description.problems():  # anything HandDescription checks that the file's own checks did not
        raise HandError(path, description.problems())
    return description


def _load(path: Path):
    from ruamel.yaml import YAML, YAMLError

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise HandError(path, ["no such file"]) from None
    except IsADirectoryError:
        raise HandError(path, ["a folder, not a hand description file"]) from None
    except UnicodeDecodeError:
        raise HandError(path, ["not a text file (UTF-8): expected a YAML hand description"]) from None
    if text.lstrip().startswith("<"):
        raise HandError(path, [f"looks like XML, not a hand description: {NEEDS} (README: Bring your own hand)"])
    try:
        return YAML(typ="safe").load(text)  # YAML 1.2, and a repeated key is an error
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or (str(exc).splitlines() or [""])[0]
        raise HandError(path, [f"not valid YAML ({line}{problem})"]) from None


def _keys(mapping: dict, known: dict, prefix: str, problems: list) -> None:
    """Unknown keys and missing required ones; a misspelt key is one line, not also its key missing."""
    missing = [key for key, required in known.items() if required and key not in mapping]
    for key in mapping:
        if key not in known:
            close = difflib.get_close_matches(str(key), list(known), n=1)
            if close and close[0] in missing:
                missing.remove(close[0])
            hint = f"did you mean {close[0]}? " if close else ""
            problems.append(f"{prefix}{key}: unknown key ({hint}known keys: {', '.join(known)})")
    problems.extend(f"{prefix}{key}: missing" for key in missing)


def _name(mapping: dict, key: str, where: str, problems: list, what: str = "a name") -> str | None:
    if key not in mapping:
        return None  # reported by _keys if required
    value = mapping[key]
    if isinstance(value, str) and value:
        return value
    problems.append(f"{where}: expected {what} (a string), got {_kind(value)}"
                    + (": quote it" if isinstance(value, (int, float, bool)) else ""))
    return None


def _names(mapping: dict, key: str, where: str, problems: list, empty: bool = False) -> tuple[str, ...]:
    if key not in mapping:
        return ()  # reported by _keys if required
    value = mapping[key]
    if not isinstance(value, list):
        problems.append(f"{where}: expected a list of names, got {_kind(value)}")
        return ()
    bad = [item for item in value if not (isinstance(item, str) and item)]
    if bad:
        problems.append(f"{where}: expected names (strings), got {', '.join(_kind(b) for b in bad)}"
                        + (": quote them" if any(isinstance(b, (int, float, bool)) for b in bad) else ""))
    elif not value and not empty:
        problems.append(f"{where}: empty: a finger needs at least one")
    elif len(set(value)) != len(value):
        problems.append(f"{where}: {', '.join(sorted({v for v in value if value.count(v) > 1}))} named twice")
    return tuple(value)


def _couplings(mapping: dict, where: str, problems: list) -> tuple[tuple[str, str, float], ...]:
    """``couplings: [[follower, leader, ratio], ...]``."""
    value = mapping.get("couplings", [])
    good = isinstance(value, list) and all(
        isinstance(c, list) and len(c) == 3 and all(isinstance(n, str) and n for n in c[:2])
        and isinstance(c[2], (int, float)) and not isinstance(c[2], bool) for c in value)
    if not good:
        problems.append(f"{where}: expected a list of [follower joint, leader joint, ratio], got {_kind(value)}")
        return ()
    return tuple((c[0], c[1], float(c[2])) for c in value)


def _kind(value) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, (dict, list)):
        return ("a" if value else "an empty") + (" mapping" if isinstance(value, dict) else " list")
    return f"{type(value).__name__} {value!r}" if not isinstance(value, str) else f"the string {value!r}"


def _suggest(word, choices) -> str:
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1)
    return f"did you mean {close[0]}? " if close else ""
