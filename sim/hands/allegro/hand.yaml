# The Wonik Allegro Hand V3, right hand (sim/hands/allegro/__init__.py describes it; SOURCE.md
# lists every change from MuJoCo Menagerie's file).  Each tip body holds one capsule, the tip geom.
name: allegro_right
mjcf: right_hand.xml
# Menagerie's palm faces +z with the fingers along +x: half a turn about z puts the thumb on +x.
palm_up_euler: [0, 0, 3.141592653589793]
fingers:
  thumb:
    tip_body: th_tip
    joints: [thj0, thj1, thj2, thj3]
    actuators: [tha0, tha1, tha2, tha3]
  index:
    tip_body: ff_tip
    joints: [ffj0, ffj1, ffj2, ffj3]
    actuators: [ffa0, ffa1, ffa2, ffa3]
  middle:
    tip_body: mf_tip
    joints: [mfj0, mfj1, mfj2, mfj3]
    actuators: [mfa0, mfa1, mfa2, mfa3]
  ring:
    tip_body: rf_tip
    joints: [rfj0, rfj1, rfj2, rfj3]
    actuators: [rfa0, rfa1, rfa2, rfa3]
notes:
  - "Menagerie's meshes dropped: masses and inertias from the collision geoms at its density 800"
  - torque motors (±0.7 N m) in place of Menagerie's position servos
