"""Benchmark: the Ch. 5 controller on the Allegro hand (sim/hands/rotation.py) against raw ``mj_step``.

Measured in one run, on one core, on the same model (the robot_hand stage's scene: the Allegro
under the 65 mm cylinder, the thesis' Table 5.1 network with the Eq. 5.4 feedback):
- ours: the closed loop (``sim.fingertip_rotation.ClosedLoop`` with ``HandRotationTask``, as
  the stage runs it: sensors, CPG, force laws, Jᵀf, recording) over ``seconds`` simulated;
- raw: bare ``mujoco.mj_step`` replaying the motor controls the closed loop set each control
  period, from the same initial state (the same trajectory, contacts and all);
- ``robot_hand_overhead_vs_mj_step`` = (ours − raw) / raw (issue 27's goal ≤ 1.0), and the CPU
  time of a 60 s run (goal ≤ 10 s).  CPU times of this process, best of ``repeats`` in turn.

    .venv/bin/python bench/bench_robot_hand.py [--seconds 20] [--repeats 3]
"""
from __future__ import annotations

import argparse
import functools
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bench.timing import best_of  # noqa: E402
from sim.fingertip_model import ControlGains, FeedbackLaw  # noqa: E402
from sim.fingertip_rotation import ClosedLoop, CpgDriver, thesis_chapter5_network  # noqa: E402
from sim.hands.rotation import HandControl, HandRotationTask  # noqa: E402
from sim.hands.scene import HandScenePhysics  # noqa: E402
from sim.robot_hand import hand_setup, model_spec  # noqa: E402
from sim.fingertip import Params as FingertipParams  # noqa: E402


def closed_loop_cost(seconds: float, repeats: int) -> dict:
    spec = model_spec("allegro_right", FingertipParams())
    setup, mount = hand_setup("allegro_right", spec)
    control: HandControl = setup.control
    steps = int(round(seconds / control.control_dt_s))

    def loop() -> ClosedLoop:
        driver = CpgDriver(thesis_chapter5_network(), FeedbackLaw(), control.control_dt_s)
        return ClosedLoop(driver, spec, control.gains(ControlGains()), control.control_dt_s,
                          physics=HandScenePhysics.of(setup.factory, spec, mount),
                          task_type=functools.partial(HandRotationTask, control=control))

    recorded = loop()
    model, data = recorded.physics.model.ptr, recorded.physics.data.ptr
    state = mujoco.mjtState.mjSTATE_INTEGRATION
    start = np.empty(mujoco.mj_stateSize(model, state))
    mujoco.mj_getState(model, data, start, state)
    substeps = int(round(control.control_dt_s / model.opt.timestep))
    controls = np.empty((steps, model.nu))
    for k in range(steps):
        recorded.advance(k + 1)
        controls[k] = data.ctrl
    end = data.qpos.copy()

    def ours():
        loop().advance(steps)

    def replay():
        mujoco.mj_setState(model, data, start, state)
        for row in controls:
            data.ctrl[:] = row
            mujoco.mj_step(model, data, substeps)

    raw, closed = best_of([replay, ours], repeats)
    replay()
    return {"ours_s": closed.cpu_s, "raw_s": raw.cpu_s, "steps": steps * substeps,
            "mismatch": float(np.abs(data.qpos - end).max())}


def measure(quick: bool = False) -> list[dict]:
    seconds = 10.0 if quick else 20.0
    cost = closed_loop_cost(seconds, 3)
    raw = cost["raw_s"]
    baseline = "raw mujoco.mj_step replaying the closed loop's motor controls"
    return [
        {"name": "robot_hand_overhead_vs_mj_step", "value": (cost["ours_s"] - raw) / raw,
         "unit": "(closed loop - raw) / raw per physics step", "baseline": baseline,
         "baseline_value": raw / cost["steps"], "ratio": cost["ours_s"] / raw},
        {"name": "robot_hand_60s_cpu_s", "value": cost["ours_s"] * 60.0 / seconds, "unit": "s (CPU)",
         "baseline": "goal 10 s on one core", "baseline_value": 10.0, "ratio": cost["ours_s"] * 6.0 / seconds},
    ]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    cost = closed_loop_cost(args.seconds, args.repeats)
    steps, ours, raw = cost["steps"], cost["ours_s"], cost["raw_s"]
    print(f"Allegro, {args.seconds:g} s simulated (replay ends within {cost['mismatch']:.1e} of the loop):\n"
          f"  raw mj_step replay {raw / steps * 1e6:.1f} us/step; closed loop {ours / steps * 1e6:.1f} us/step, "
          f"overhead (ours - raw)/raw = {(ours - raw) / raw:.2f} (goal <= 1.0); 60 s in {ours * 60 / args.seconds:.2f} s "
          "CPU (goal <= 10)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
