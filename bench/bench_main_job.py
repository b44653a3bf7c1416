"""Benchmark: the Quick start's main job, ``fingergait run`` on the demo study (issue 28).

One run with the default settings and the default ``--jobs`` in a fresh process, on a fresh copy
of the demo (``fingergait demo-data``), ``--quick`` or not (the goal is about what users run):
- ``main_job_wall_s``: its wall time (goal <= 60 s on 2 cores), with the load average before and
  after, its CPU time (every process of the run) and the idle fraction of the usable cores,
  1 - CPU / (wall x cores);
- ``main_job_cpu_vs_physics``: that CPU time over the bare ``mujoco.mj_step`` CPU time of every
  physics step the run simulated, counted in the same run by ``sim.physics_clock`` (goal <= 2.0).

    .venv/bin/python bench/bench_main_job.py
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main_job(folder: Path) -> dict:
    """Wall, CPU and physics CPU seconds of one ``fingergait run`` of the demo in ``folder``."""
    fingergait = [sys.executable, "-m", "fingergait.cli"]
    subprocess.run(fingergait + ["demo-data", str(folder / "raw")], check=True, capture_output=True, cwd=REPO)
    clock = folder / "physics_clock"
    clock.mkdir()
    env = {**os.environ, "FINGERGAIT_PHYSICS_CLOCK": str(clock)}
    load_before = os.getloadavg()[0]
    cpu, wall = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(fingergait + ["run", str(folder / "raw"), "--out", str(folder / "out")],
                          capture_output=True, text=True, cwd=REPO, env=env)
    wall, cpu = time.perf_counter() - wall, _children_cpu_s() - cpu
    if done.returncode:
        raise RuntimeError(f"fingergait run exited {done.returncode}: {done.stderr[-800:]}")
    physics = sum(float(path.read_text()) for path in clock.glob("*.txt"))
    return {"wall_s": wall, "cpu_s": cpu, "physics_cpu_s": physics, "cores": len(os.sched_getaffinity(0)),
            "load_before": load_before, "load_after": os.getloadavg()[0]}


def entries(run: dict) -> list[dict]:
    idle = 1.0 - run["cpu_s"] / (run["wall_s"] * run["cores"])
    return [
        {"name": "main_job_wall_s", "value": run["wall_s"], "unit": f"s wall (default --jobs, {run['cores']} cores)",
         "baseline": "goal 60 s", "baseline_value": 60.0, "ratio": run["wall_s"] / 60.0,
         "note": f"CPU {run['cpu_s']:.1f} s, idle fraction {idle:.2f}; load average {run['load_before']:.1f} before, "
                 f"{run['load_after']:.1f} after"},
        {"name": "main_job_cpu_vs_physics", "value": run["cpu_s"] / run["physics_cpu_s"],
         "unit": "run CPU / bare mj_step CPU", "baseline": "bare mj_step CPU of the run's physics steps (s)",
         "baseline_value": run["physics_cpu_s"], "ratio": run["cpu_s"] / run["physics_cpu_s"]},
    ]


def measure(quick: bool = False) -> list[dict]:
    """The two entries; ``quick`` changes nothing (the goal is about the run users make)."""
    with tempfile.TemporaryDirectory(prefix="fingergait-main-job-") as folder:
        return entries(main_job(Path(folder)))


def main() -> int:
    for entry in measure():
        print(f"{entry['name']}: {entry['value']:.2f} {entry['unit']}; {entry.get('note', '')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
