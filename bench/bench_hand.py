"""Benchmark: the Ch. 6 hand's controller + CPG overhead against raw ``mujoco.mj_step``.

The closed loop is run by hand here so both costs come from the same run on the
same model in the same grasp (contact count dominates the physics' cost): every
step times ``HandTask.before_step`` (the CPG, Eq. 6.8 and inverse kinematics,
every control period) and the bare ``mujoco.mj_step`` that follows it.  A second
pass times ``simulate_hand`` as the stage runs it (with dm_control's
``physics.step`` and the logging).  Prints µs per step, the overhead ratio and the
realtime factor (issue 6's targets: overhead ≤ 0.5× the physics; 60 s at 1 ms in
≤ 5 s on one core).

    .venv/bin/python bench/bench_hand.py [simulated seconds, default 20]
"""
from __future__ import annotations

import sys
import time

import mujoco

from sim import hand_model as hm


def main(duration_s: float = 20.0) -> None:
    obj = hm.ObjectSpec(diameter_mm=60.0)
    params = hm.ControllerParams()
    steps = int(round(duration_s / 0.001))
    model = hm.build_hand(obj)
    physics = hm.physics_for(model)
    task = hm.HandTask(model, params)
    task.initialize_episode(physics)
    raw_model, raw_data = physics.model.ptr, physics.data.ptr
    controller_s = physics_s = 0.0
    clock = time.process_time  # CPU time: the machine may be shared
    for _ in range(steps):
        a = clock()
        task.before_step(None, physics)
        b = clock()
        mujoco.mj_step(raw_model, raw_data)
        physics_s += clock() - b
        controller_s += b - a

    start = time.process_time()
    hm.simulate_hand(obj, params, duration_s)
    stage_s = time.process_time() - start

    us = 1e6 / steps
    print(f"simulated {duration_s:g} s at 1 ms ({steps} steps), control every {params.control_period_s * 1e3:g} ms")
    print(f"raw mj_step in the closed loop: {physics_s * us:.1f} us/step")
    print(f"controller + CPG (before_step): {controller_s * us:.1f} us/step "
          f"= {controller_s / physics_s:.2f} x the physics (target <= 0.5)")
    print(f"simulate_hand as the stage runs it: {stage_s * us:.1f} us/step, realtime factor "
          f"{duration_s / stage_s:.1f}; 60 s at 1 ms in {stage_s * 60 / duration_s:.1f} s CPU (target <= 5)")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0)
