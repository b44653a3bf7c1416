"""Benchmark: the Ch. 6 hand's controller + CPG overhead against raw ``mujoco.mj_step``.

Measured in one run, on one core, on the same model (the 60 mm rotation of the size sweep):
- controller: the closed loop alone — every control period the joint-margin feedback
  (Eqs. 6.1–6.4), the CPG step, motion triggers, Eq. 6.8 and the inverse kinematics
  (``HandTask.control_step``), then ``mujoco.mj_step(..., nstep)`` over the period;
- ours: ``simulate_hand`` as the size_sweep stage runs it — the same loop plus building the
  model and recording every control period;
- raw: bare ``mujoco.mj_step`` replaying the servo targets the closed loop computed, from the
  same initial state — the same trajectory, contacts and all, without controller or CPG;
- overheads (controller − raw) / raw — issue 6's "controller + CPG overhead", goal ≤ 0.5 —
  and (ours − raw) / raw, and the CPU time of 60 s simulated at 1 ms (goal ≤ 5 s).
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

    def closed_loop():
        mujoco.mj_setState(raw_model, data, start, spec)
        task.initialize_episode(physics)
        mujoco.mj_step(raw_model, data, substeps)
        for _ in range(periods - 1):
            task.control_step()
            mujoco.mj_step(raw_model, data, substeps)

    def replay():
        mujoco.mj_setState(raw_model, data, start, spec)
        for row in controls:
            data.ctrl[:] = row
            mujoco.mj_step(raw_model, data, substeps)

    def ours():
        hm.simulate_hand(OBJECT, params, seconds)

    raw_time, controller_time, ours_time = best_of([replay, closed_loop, ours], repeats)
    # The closed loop, rerun from its start, ends where it ended the first time.
    repeatable = float(np.abs(data.qpos - closed_loop_end).max())
    replay()
    # The replay is the closed loop's trajectory: the state ends where it ended there.
    mismatch = float(np.abs(data.qpos - closed_loop_end).max())
    return {"ours_s": ours_time.cpu_s, "controller_s": controller_time.cpu_s, "raw_s": raw_time.cpu_s,
            "steps": periods * substeps, "substeps": substeps, "mismatch": max(mismatch, repeatable)}


def measure(quick: bool = False) -> list[dict]:
    """bench/run.py's entries for the hand (size_sweep's default control period)."""
    # Three alternating repeats also with --quick: with two, one busy moment on the shared cores
    # once read 0.67 for what reads 0.34-0.40 in runs around it.
    seconds = 20.0 if quick else 60.0
    cost = closed_loop_cost(seconds, 3)
    raw, baseline = cost["raw_s"], "raw mujoco.mj_step replaying the closed loop's servo targets"
    return [
        {"name": "hand_controller_overhead_vs_mj_step", "value": (cost["controller_s"] - raw) / raw,
         "unit": "(controller loop - raw) / raw per physics step", "baseline": baseline,
         "baseline_value": raw / cost["steps"], "ratio": cost["controller_s"] / raw},
        {"name": "hand_sim_overhead_vs_mj_step", "value": (cost["ours_s"] - raw) / raw,
         "unit": "(simulate_hand - raw) / raw per physics step", "baseline": baseline,
         "baseline_value": raw / cost["steps"], "ratio": cost["ours_s"] / raw},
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
        steps, ours, controller, raw = cost["steps"], cost["ours_s"], cost["controller_s"], cost["raw_s"]
        print(f"control every {period * 1e3:g} ms ({cost['substeps']} physics steps), {args.seconds:g} s simulated "
              f"(final states within {cost['mismatch']:.1e}):\n"
              f"  raw mj_step replay {raw / steps * 1e6:.1f} us/step; controller loop {controller / steps * 1e6:.1f} "
              f"us/step, overhead (controller - raw)/raw = {(controller - raw) / raw:.2f} (goal <= 0.5)\n"
              f"  simulate_hand {ours / steps * 1e6:.1f} us/step, overhead (ours - raw)/raw = {(ours - raw) / raw:.2f}; "
              f"60 s at 1 ms in {ours * 60 / args.seconds:.2f} s CPU (goal <= 5), realtime factor "
              f"{args.seconds / ours:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
