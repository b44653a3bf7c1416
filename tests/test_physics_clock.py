"""sim.physics_clock: the bare physics CPU a run's processes spend in mj_step, for the main job's
benchmark (bench/bench_main_job.py)."""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# A 2 s fingertip rotation in the parent, then 1 s of the same in a forked multiprocessing worker
# (as the stages' workers are); each prints its own process CPU time.
SCRIPT = """
import multiprocessing, os, time
from sim.fingertip_rotation import CpgDriver, ClosedLoop, thesis_chapter5_network
from sim.fingertip_model import ControlGains, FeedbackLaw, ModelSpec

def simulate(seconds):
    loop = ClosedLoop(CpgDriver(thesis_chapter5_network(), FeedbackLaw(), 0.01), ModelSpec(), ControlGains(), 0.01)
    loop.advance(int(seconds / 0.01))

def child():
    simulate(1.0)
    print('child', os.getpid(), time.process_time(), flush=True)

simulate(2.0)
worker = multiprocessing.get_context('fork').Process(target=child)
worker.start()
worker.join()
print('parent', os.getpid(), time.process_time(), flush=True)
"""


def test_each_process_writes_its_own_mj_step_cpu_below_its_cpu(tmp_path):
    env = {**os.environ, "FINGERGAIT_PHYSICS_CLOCK": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    printed = {role: (pid, float(seconds)) for role, pid, seconds in (line.split() for line in done.stdout.splitlines())}
    counted = {path.stem.split("-")[0]: float(path.read_text()) for path in tmp_path.glob("*.txt")}
    assert sorted(counted) == sorted(pid for pid, _ in printed.values())
    for pid, cpu in printed.values():
        assert 0 < counted[pid] < cpu, (pid, counted[pid], cpu)
    # The child counts its own 1 s from zero: with the parent's 2 s as well it would count more than the parent.
    assert counted[printed["child"][0]] < counted[printed["parent"][0]]

def test_without_the_variable_step_is_mj_step():
    done = subprocess.run([sys.executable, "-c", "import mujoco; from sim import physics_clock; "
                           "print(physics_clock.step is mujoco.mj_step)"], cwd=REPO, capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "FINGERGAIT_PHYSICS_CLOCK"})
    assert done.stdout.split() == ["True"], done.stderr[-2000:]
