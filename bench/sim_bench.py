"""Cost of the fingertip simulation against raw MuJoCo physics on the same model.

    .venv/bin/python bench/sim_bench.py [--seconds 60] [--repeats 3]

Measured in one run, on one core:
- raw: ``mujoco.mj_step`` on the fingertip model replaying the motor forces
  the closed loop computed, from the same initial state — the same trajectory,
  contacts and all, without sensors, CPG or controller (and, for reference,
  from a four-finger grasp with the controls held);
- ours: ``simulate_rotation`` — sensors, Eq. 5.4 feedback, CPG (RK4, ``NetworkStepper``), motion
  triggers, force laws, recording — over ``--seconds`` simulated at 1 ms physics;
- overhead ratio (ours − raw) / raw per physics step (goal ≤ 0.5) and the wall
  time of 60 s simulated (goal ≤ 5 s), for each control step tried.
Times are CPU times of this process (time.process_time), the best of
``--repeats``: the machine may be shared, and wall time would then measure the
other processes too.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.demo_rotate import PATTERNS, pattern_of  # noqa: E402
from sim.fingertip_rotation import CpgDriver, PatternDriver, simulate_rotation, thesis_chapter5_network  # noqa: E402
from sim.fingertip_model import ControlGains, FeedbackLaw, FingertipPhysics, FingertipTask  # noqa: E402
from sim.matsuoka import NetworkStepper, rk4_step  # noqa: E402


def grasping_state(seconds: float = 2.0):
    """A FingertipPhysics holding the object with all four fingers, its task and its state vector."""
    sim = FingertipPhysics.of()
    task = FingertipTask(PatternDriver(pattern_of(PATTERNS["A"]), 0.8), ControlGains(), 0.005, settle_s=1e9)
    task.initialize_episode(sim)
    for _ in range(int(seconds / 0.005)):
        task.control_step()
        mujoco.mj_step(sim.model.ptr, sim.data.ptr, 5)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(sim.model.ptr, spec))
    mujoco.mj_getState(sim.model.ptr, sim.data.ptr, state, spec)
    return sim, task, state, spec


def best(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.process_time()
        function()
        times.append(time.process_time() - start)
    return min(times)


def closed_loop_cost(seconds: float, repeats: int, control_dt: float) -> dict:
    """CPU time of ``simulate_rotation`` and of raw ``mj_step`` replaying its motor forces."""
    network, law = thesis_chapter5_network("5.2"), FeedbackLaw()
    replay_sim = FingertipPhysics.of()
    steps = int(round(seconds / replay_sim.spec.timestep_s))
    substeps = int(round(control_dt / replay_sim.spec.timestep_s))
    cpu_times, commands = [], []
    original = FingertipTask.control
    for repeat in range(repeats + 1):
        log = []
        if repeat == 0:
            FingertipTask.control = lambda self, t: log.append(original(self, t)) or log[-1]
        try:
            episode = simulate_rotation(CpgDriver(network, law, control_dt), seconds, control_dt=control_dt)
        finally:
            FingertipTask.control = original
        if repeat == 0:
            commands = log  # the first run carried the logging hook: not timed
        else:
            cpu_times.append(episode.cpu_s)
    model, data = replay_sim.model.ptr, replay_sim.data.ptr
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    replay_state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, replay_state, spec)

    def replay():
        mujoco.mj_setState(model, data, replay_state, spec)
        for forces in commands:
            data.ctrl[:12] = forces
            mujoco.mj_step(model, data, substeps)

    replay_s = best(replay, repeats)
    # The replay is the closed loop's trajectory: the object ends where it ended there.
    mismatch = float(np.abs(replay_sim.object_position() - episode.object_position[-1]).max())
    return {"ours_s": min(cpu_times), "raw_s": replay_s, "steps": steps, "substeps": substeps, "mismatch_m": mismatch}


def measure(quick: bool = False) -> list[dict]:
    """bench/run.py's entries, at the fingertip stage's default control step (10 ms)."""
    seconds = 20.0 if quick else 60.0
    cost = closed_loop_cost(seconds, 2 if quick else 3, 0.01)
    overhead = (cost["ours_s"] - cost["raw_s"]) / cost["raw_s"]
    return [
        {"name": "sim_overhead_vs_mj_step", "value": overhead, "unit": "(ours - raw) / raw per physics step",
         "baseline": "raw mujoco.mj_step replaying the closed loop's motor forces",
         "baseline_value": cost["raw_s"] / cost["steps"], "ratio": cost["ours_s"] / cost["raw_s"]},
        {"name": "sim_60s_at_1ms_wall_s", "value": cost["ours_s"] * 60.0 / seconds, "unit": "s (CPU)",
         "baseline": "goal 5 s on one core", "baseline_value": 5.0, "ratio": cost["ours_s"] * 60.0 / seconds / 5.0},
    ]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)

    sim, task, state, spec = grasping_state()
    steps = int(round(args.seconds / sim.spec.timestep_s))
    print(f"model: {sim.model.ptr.nbody} bodies, {sim.model.ptr.nv} dofs; contacts in the grasping state: {sim.data.ptr.ncon}")

    def held():
        mujoco.mj_setState(sim.model.ptr, sim.data.ptr, state, spec)
        mujoco.mj_step(sim.model.ptr, sim.data.ptr, steps)

    held_s = best(held, args.repeats)
    print(f"raw mujoco.mj_step, four-finger grasp, controls held: {held_s / steps * 1e6:.1f} us/step")

    # Component costs, per control step.
    network = thesis_chapter5_network("5.2")
    u, v = np.full(4, 1.0), np.zeros(4)
    law = FeedbackLaw()
    calls = 20000
    rk4_s = best(lambda: [rk4_step(network, u, v, 0.005, law(np.zeros(4))) for _ in range(calls)], 1) / calls
    stepper = NetworkStepper(network, u, v)
    stepper.step(0.005)  # load the compiled kernel (numba's disk cache) before timing
    cpg_s = best(lambda: [stepper.step(0.005, law(np.zeros(4))) for _ in range(calls)], 1) / calls
    mujoco.mj_setState(sim.model.ptr, sim.data.ptr, state, spec)
    mujoco.mj_forward(sim.model.ptr, sim.data.ptr)
    control_s = best(lambda: [task.control(1.0) for _ in range(calls)], 1) / calls
    print(f"per control step: CPG NetworkStepper.step + feedback {cpg_s * 1e6:.1f} us (rk4_step: "
          f"{rk4_s * 1e6:.1f} us), force laws {control_s * 1e6:.1f} us")

    for control_dt in (0.005, 0.01):
        cost = closed_loop_cost(args.seconds, args.repeats, control_dt)
        ours, replay_s = cost["ours_s"], cost["raw_s"]
        ratio = (ours - replay_s) / replay_s
        print(f"raw replay of the same trajectory at {control_dt * 1e3:g} ms: {replay_s / steps * 1e6:.1f} us/step "
              f"(final object position within {cost['mismatch_m']:.1e} m of the closed loop's)")
        print(f"control every {control_dt * 1e3:g} ms ({cost['substeps']} physics steps): {ours / steps * 1e6:.1f} "
              f"us/step, overhead (ours - raw)/raw = {ratio:.2f} (goal <= 0.5), 60 s simulated in "
              f"{ours * 60.0 / args.seconds:.2f} s (goal <= 5 s), realtime factor {args.seconds / ours:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
