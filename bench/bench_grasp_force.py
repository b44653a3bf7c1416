"""Benchmark: the Eqs. 6.5–6.7 force distribution (sim.grasp_force) against its scipy linprog version.

Run: ``nice -n 5 .venv/bin/python bench/bench_grasp_force.py``.  The baseline is sim/grasp_force.py as
it was at ``LINPROG_COMMIT`` (matrices built in Python loops, solved by ``scipy.optimize.linprog``),
read from git history and measured in the same run as the current one: one disturbance-stage run
(Table 5.1 network, feedback on, a 3 N push; ``SECONDS`` simulated) with each, and with the Eq. 5.7
grip that needs no LP (what the stage cost before the LP), alternating, best CPU time of
``REPEATS``; then the calls that run made, one by one.  It also checks that both versions give the
same episode bit for bit.
"""
from __future__ import annotations

import subprocess
import sys
import time
import types
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sim import disturbance, fingertip_model, grasp_force  # noqa: E402
from sim.fingertip import Params as FingertipParams  # noqa: E402
from sim.fingertip_rotation import CpgDriver, Disturbance, simulate_rotation, thesis_chapter5_network  # noqa: E402

LINPROG_COMMIT = "2290ed7"  # main before the highspy route (issue 18b)
SECONDS, REPEATS = 12.0, 2


def linprog_version() -> types.ModuleType:
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{LINPROG_COMMIT}:sim/grasp_force.py"],
                            capture_output=True, text=True, check=True).stdout
    module = types.ModuleType("grasp_force_linprog")
    exec(compile(source, f"{LINPROG_COMMIT}:sim/grasp_force.py", "exec"), module.__dict__)
    return module


def episode(distribute, grip_law: str = "eqs_6_5_to_6_7", calls: list | None = None):
    """One push run with ``distribute`` in the controller; (CPU seconds, episode)."""
    def recorded(*args, **kwargs):
        calls.append((args, kwargs))
        return distribute(*args, **kwargs)

    fingertip = disturbance.Params().fingertip_for_disturbance(FingertipParams())
    gains = replace(fingertip.gains(), grip_law=grip_law)
    driver = CpgDriver(thesis_chapter5_network("5.1"), fingertip_model.FeedbackLaw(), fingertip.control_dt_s)
    fingertip_model.distribute = distribute if calls is None else recorded
    try:
        start = time.process_time()
        run = simulate_rotation(driver, SECONDS, fingertip.model_spec(), gains, fingertip.control_dt_s,
                                fingertip.settle_s, Disturbance((0.0, 0.0, 3.0), 7.0, 8.5))
        return time.process_time() - start, run
    finally:
        fingertip_model.distribute = grasp_force.distribute


def per_call_s(distribute, calls) -> float:
    start = time.process_time()
    for args, kwargs in calls:
        try:
            distribute(*args, **kwargs)
        except ValueError:
            pass
    return (time.process_time() - start) / len(calls)


def main() -> None:
    old = linprog_version()
    calls: list = []
    episode(grasp_force.distribute, calls=calls)  # warm-up, and the calls of one run
    best = {"highspy": np.inf, "linprog": np.inf, "eq_5_7": np.inf}
    runs = {}
    for _ in range(REPEATS):
        for name, distribute, law in (("highspy", grasp_force.distribute, "eqs_6_5_to_6_7"),
                                      ("linprog", old.distribute, "eqs_6_5_to_6_7"),
                                      ("eq_5_7", grasp_force.distribute, "eq_5_7")):
            cpu_s, runs[name] = episode(distribute, law)
            best[name] = min(best[name], cpu_s)
    same = all(np.array_equal(getattr(runs["highspy"], field), getattr(runs["linprog"], field))
               for field in ("object_position", "object_quaternion", "touch", "s_z", "y"))
    new_call, old_call = per_call_s(grasp_force.distribute, calls), per_call_s(old.distribute, calls)
    contacts = np.bincount([len(args[0]) for args, _ in calls])
    print(f"{SECONDS:.0f} s simulated, best CPU of {REPEATS}: highspy {best['highspy']:.2f} s, "
          f"linprog {best['linprog']:.2f} s, Eq. 5.7 grip (no LP) {best['eq_5_7']:.2f} s")
    print(f"ratio highspy / linprog {best['highspy'] / best['linprog']:.3f}; "
          f"highspy / no LP {best['highspy'] / best['eq_5_7']:.2f}; linprog / no LP {best['linprog'] / best['eq_5_7']:.2f}")
    print(f"one call ({len(calls)} calls, contacts: {dict(enumerate(contacts.tolist()))}): "
          f"highspy {new_call * 1e3:.3f} ms, linprog {old_call * 1e3:.3f} ms, ratio {new_call / old_call:.3f}")
    print(f"the two episodes are the same bit for bit: {same}")


if __name__ == "__main__":
    main()
