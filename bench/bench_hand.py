"""Benchmark: the Ch. 6 hand's controller + CPG overhead against raw ``mujoco.mj_step``.

Measured in one run, on one core, on the same model (the 60 mm rotation of the size sweep):
- ours: ``simulate_hand`` as the size_sweep stage runs it — every control period the
  joint-margin feedback (Eqs. 6.1–6.4), the CPG step, motion triggers, Eq. 6.8 and the
  inverse kinematics (``HandTask.control_step``), then ``mujoco.mj_step(..., nstep)`` over
  the period, and the recording;
- raw: bare ``mujoco.mj_step`` replaying the servo targets the closed loop computed, from the
  same initial state — the same trajectory, contacts and all, without controller or CPG;
- overhead (ours − raw) / raw per physics step (issue 6's goal ≤ 0.5) and the CPU time of
  60 s simulated at 1 ms (goal ≤ 5 s).
Times are CPU times of this process (time.process_time), the best of ``repeats`` taken in
turn (bench/timing.py): the machine is shared.

    .venv/bin/python bench/bench_hand.py [--seconds 20] [--repeats 3]

``measure(quick)`` returns the same numbers as bench/run.py entries.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bench.timing import best_of  # noqa: E402
from sim import hand_model as hm  # noqa: E402

OBJECT = hm.ObjectSpec(diameter_mm=60.0)


def closed_loop_cost(seconds: float, repeats: int, params: hm.ControllerParams = hm.ControllerParams()) -> dict:
    """CPU seconds of ``simulate_hand`` and of raw ``mj_step`` replaying its servo targets."""
    model = hm.build_hand(OBJECT)
    physics = hm.physics_for(model)
    task = hm.HandTask(model, params)
    task.initialize_episode(physics)
    raw_model, data = physics.model.ptr, physics.data.ptr
    substeps = task.substeps(raw_model.opt.timestep)
    periods = int(round(seconds / (substeps * raw_model.opt.timestep)))
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    start = np.empty(mujoco.mj_stateSize(raw_model, spec))
    mujoco.mj_getState(raw_model, data, start, spec)
    # The closed loop once, recording the servo targets it sets every control period.
    controls = np.empty((periods, raw_model.nu))
    for i in range(periods):
        if i:
            task.control_step()
        controls[i] = data.ctrl
        mujoco.mj_step(raw_model, data, substeps)
    closed_loop_end = data.qpos.copy()

    def replay():
        mujoco.mj_setState(raw_model, data, start, spec)
        for row in controls:
            data.ctrl[:] = row
            mujoco.mj_step(raw_model, data, substeps)

    def ours():
        hm.simulate_hand(OBJECT, params, seconds)

    raw_time, ours_time = best_of([replay, ours], repeats)
    # The replay is the closed loop's trajectory: the state ends where it ended there.
    mismatch = float(np.abs(data.qpos - closed_loop_end).max())
    return {"ours_s": ours_time.cpu_s, "raw_s": raw_time.cpu_s, "steps": periods * substeps, "substeps": substeps,
            "mismatch": mismatch}


def measure(quick: bool = False) -> list[dict]:
    """bench/run.py's entries for the hand (size_sweep's default control period)."""
    seconds = 20.0 if quick else 60.0
    cost = closed_loop_cost(seconds, 2 if quick else 3)
    overhead = (cost["ours_s"] - cost["raw_s"]) / cost["raw_s"]
    return [
        {"name": "hand_sim_overhead_vs_mj_step", "value": overhead, "unit": "(ours - raw) / raw per physics step",
         "baseline": "raw mujoco.mj_step replaying the closed loop's servo targets",
         "baseline_value": cost["raw_s"] / cost["steps"], "ratio": cost["ours_s"] / cost["raw_s"]},
        {"name": "hand_sim_60s_at_1ms_cpu_s", "value": cost["ours_s"] * 60.0 / seconds, "unit": "s (CPU)",
         "baseline": "goal 5 s on one core", "baseline_value": 5.0, "ratio": cost["ours_s"] * 60.0 / seconds / 5.0},
    ]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    for period in sorted({hm.ControllerParams.control_period_s, 0.012}):
        cost = closed_loop_cost(args.seconds, args.repeats, hm.ControllerParams(control_period_s=period))
        steps, ours, raw = cost["steps"], cost["ours_s"], cost["raw_s"]
        print(f"control every {period * 1e3:g} ms ({cost['substeps']} physics steps), {args.seconds:g} s simulated: "
              f"raw mj_step replay {raw / steps * 1e6:.1f} us/step (state within {cost['mismatch']:.1e} of the "
              f"closed loop's), simulate_hand {ours / steps * 1e6:.1f} us/step; overhead (ours - raw)/raw = "
              f"{(ours - raw) / raw:.2f} (goal <= 0.5); 60 s at 1 ms in {ours * 60 / args.seconds:.2f} s CPU "
              f"(goal <= 5), realtime factor {args.seconds / ours:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
