"""The Wonik Allegro Hand V3, right hand, from MuJoCo Menagerie (``right_hand.xml``: its kinematics
and collision geoms, no meshes, torque motors; SOURCE.md lists every change; BSD-2-Clause, LICENSE).

The palm's frame has the fingers along +x and the palm's normal along +z (Menagerie's palm body
turns the finger chains so).  Four fingers of four hinge joints, each driven by a torque motor:

* index (ff), middle (mf), ring (rf): j0 abduction (±0.47 rad), then j1, j2, j3 flexion
  (−0.196…1.61, −0.174…1.709, −0.227…1.618 rad);
* thumb (th): j0 rotation towards the palm (0.263…1.396 rad), j1 about the thumb's axis
  (−0.105…1.163), j2, j3 flexion (−0.189…1.644, −0.162…1.719).

Each fingertip is a body of its own (``*_tip``) below the distal link, holding one capsule of
radius 12 mm: contacts are sensed on it, and its far end cap's centre is the tip point.

``hand.yaml`` names these parts (the README's example of a hand description file,
``sim.hands.description_file``); ``ALLEGRO_RIGHT`` is read from it.
"""
from __future__ import annotations

from pathlib import Path

from sim.hands.description_file import read_hand_description

DESCRIPTION_FILE = Path(__file__).with_name("hand.yaml")
ALLEGRO_RIGHT = read_hand_description(DESCRIPTION_FILE)
MJCF = ALLEGRO_RIGHT.mjcf
