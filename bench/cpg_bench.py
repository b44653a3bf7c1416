"""Batch Matsuoka integrator vs a per-candidate scipy solve_ivp loop, and the demo fits' wall times.

    .venv/bin/python bench/cpg_bench.py [--quick]

Measured side by side in one run:
- candidates: networks from the fit's own search box (4 neurons, τ = 1, random weights,
  τ′/τ and β) that oscillate steadily: with ``--quick`` as many as one CMA-ES generation
  integrates at once (population × fit_starts = 64 with the stage's defaults), else 256;
- reference periods: DOP853 at rtol 1e-11 with event location (not timed);
- ours: ``integrate_batch`` over all candidates at once, RK4 at the fit's step (τ/10) and
  horizon, periods from Hermite-located crossings;
- baseline: ``solve_ivp`` (RK45, event location) one candidate at a time, over the same
  horizon, at the loosest rtol whose period error is no larger than ours (equal accuracy:
  compared on the 90th percentile of the relative period error over the candidates);
- ``cpg_batch_vs_solve_ivp`` = baseline CPU time per candidate / ours per candidate (CPU
  time: the machine may be shared; both run on one core);
- ``cpg_fit_wall_s``: one fit of demo subject A's pattern with the stage's default Params
  (CPU time and load average printed beside it: the 2 cores are shared);
- ``cpg_fits_wall_s``: the cpg stage's fits of the five demo subjects (demo study → contact
  stage → ``sim.cpg`` parts, params.yaml, the CLI's default jobs), wall; printed beside it: CPU,
  jobs 1 (not with --quick), and the integrator's cost of one call for five populations vs
  five calls (the premise of issue 28's cross-subject batch: it is linear in the batch).
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from pipeline.demo_rotate import PATTERNS, pattern_of  # noqa: E402
from sim import cpg, cpg_fit  # noqa: E402
from sim.matsuoka import NetworkBatch, derivatives, integrate_batch  # noqa: E402

FINGERS = ("thumb", "index", "middle", "ring")


def candidates(count: int, seed: int = 0) -> NetworkBatch:
    """Steadily oscillating candidates drawn from the fit's search box."""
    settings = cpg.Params()
    rng = np.random.default_rng(seed)
    points = rng.uniform(0.0, 1.0, (count * 4, 2 + 16))
    batch = cpg_fit._decode(points, FINGERS, settings)
    run = integrate_batch(batch, settings.horizon_tau, 1.0 / settings.steps_per_tau, record_s=settings.record_tau)
    keep = np.flatnonzero(run.steady & np.isfinite(run.period_s))[:count]
    return NetworkBatch(batch.tau[keep], batch.tau_prime[keep], batch.beta[keep], batch.u0[keep],
                        batch.weights[keep], FINGERS)


def ivp_period(network, horizon: float, record: float, start, method: str, rtol: float) -> float:
    """Period as the batch integrator defines it: mean of the last 4 reference-neuron cycles."""
    n = network.n_neurons

    def rhs(t, state):
        du, dv = derivatives(network, state[:n], state[n:])
        return np.concatenate([du, dv])

    def onset(t, state):
        return state[0]
    onset.direction = 1.0
    solution = solve_ivp(rhs, (0.0, horizon), np.concatenate([start, np.zeros(n)]), method=method,
                         rtol=rtol, atol=rtol * 1e-2, events=onset)
    times = solution.t_events[0]
    times = times[times >= horizon - record]
    return float((times[-1] - times[-5]) / 4) if times.size >= 5 else float("nan")


def p90_error(periods, reference) -> float:
    return float(np.nanpercentile(np.abs(np.asarray(periods) / reference - 1), 90))


def measure(quick: bool = False) -> list[dict]:
    settings = cpg.Params()
    horizon, record, dt = settings.horizon_tau, settings.record_tau, 1.0 / settings.steps_per_tau
    batch = candidates(settings.population * settings.fit_starts if quick else 256)
    n = batch.size
    start = np.linspace(0.5, 0.0, 4, endpoint=False)
    networks = [batch.network(i) for i in range(n)]
    # Accuracy is compared on the candidates the baseline is timed on (all of them, or 32 with
    # --quick, where the reference integrations would cost more than the rest of the entry).
    # The DOP853 references cost about 1 s each (a Python right-hand side at rtol 1e-11): --quick times 16.
    timed = networks if not quick else networks[:16]
    reference = np.array([ivp_period(net, horizon, record, start, "DOP853", 1e-11) for net in timed])

    # Best of three (it takes a fraction of a second): the first call also loads the compiled
    # kernel from numba's disk cache, or compiles it where there is none yet.
    ours_s = float("inf")
    for _ in range(3):
        began = time.process_time()
        ours = integrate_batch(batch, horizon, dt, record_s=record, initial_u=start).period_s
        ours_s = min(ours_s, time.process_time() - began)
    our_error = p90_error(ours[:len(timed)], reference)

    # The loosest RK45 tolerance at least as accurate as ours, chosen on a subset, timed on all.
    subset = networks[:16]
    chosen = None
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        began = time.process_time()
        trial = [ivp_period(net, horizon, record, start, "RK45", rtol) for net in subset]
        trial_s = time.process_time() - began
        chosen = rtol
        if p90_error(trial, reference[:16]) <= our_error:
            break
    if len(timed) == len(subset):  # --quick: the search's last trial already is the timed loop
        baseline, baseline_s = trial, trial_s
    else:
        began = time.process_time()
        baseline = [ivp_period(net, horizon, record, start, "RK45", chosen) for net in timed]
        baseline_s = time.process_time() - began
    baseline_error = p90_error(baseline, reference)
    ratio = (baseline_s / len(timed)) / (ours_s / n)
    print(f"candidates {n}: batch RK4 dt=τ/{settings.steps_per_tau} {ours_s:.2f} s "
          f"(p90 period error {our_error:.1e}); solve_ivp RK45 rtol={chosen:g} loop over {len(timed)}: "
          f"{baseline_s:.2f} s (p90 error {baseline_error:.1e}); per-candidate speed ratio {ratio:.0f}x")

    human = pattern_of(PATTERNS["A"])
    load = os.getloadavg()[0]
    wall, cpu = time.perf_counter(), time.process_time()
    fit = cpg_fit.fit_network(human, 0.8, FINGERS, settings)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    print(f"demo fit (subject A): wall {wall:.1f} s, CPU {cpu:.1f} s, pattern_error {fit.pattern_error:.3f}, "
          f"{fit.generations} generations, {fit.evaluations} evaluations; load average before {load:.1f} on "
          f"{os.cpu_count()} cores")
    return [
        {"name": "cpg_batch_vs_solve_ivp", "value": ours_s / n, "unit": "s per candidate",
         "baseline": f"scipy solve_ivp RK45 rtol={chosen:g} per candidate", "baseline_value": baseline_s / len(timed),
         "ratio": ratio},
        {"name": "cpg_fit_wall_s", "value": wall, "unit": "s", "baseline": "goal 60 s on 2 cores",
         "baseline_value": 60.0, "ratio": wall / 60.0},
    ]


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def demo_fits(out: Path, raw: Path, jobs: int) -> dict:
    """The cpg stage's parts (the fits, the JSON files) of every demo item, timed: wall, and CPU
    of this process plus its workers (reaped at ``close``)."""
    from pipeline.stage import StageContext

    context = StageContext.create(raw=raw, out=out, params_file=REPO / "params.yaml", jobs=jobs)
    items = list(cpg.PARTS.items(context))
    load = os.getloadavg()[0]
    wall, cpu, children = time.perf_counter(), time.process_time(), _children_cpu_s()
    try:
        cpg.PARTS.run(context, only=items)
    finally:
        context.close()
    return {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu + _children_cpu_s() - children,
            "items": len(items), "load": load}


def one_call_vs_five(population: int = 64, subjects: int = 5) -> tuple[float, float]:
    """CPU s of ``integrate_batch`` over five generations' candidates in one call, and in five."""
    settings = cpg.Params()
    batch = candidates(population * subjects, seed=1)
    assert batch.size == population * subjects, batch.size
    dt, horizon, record = 1.0 / settings.steps_per_tau, settings.horizon_tau, settings.record_tau
    parts = [NetworkBatch(*(a[k * population:(k + 1) * population] for a in
                            (batch.tau, batch.tau_prime, batch.beta, batch.u0, batch.weights)), FINGERS)
             for k in range(subjects)]
    one = five = float("inf")
    for _ in range(3):
        began = time.process_time()
        integrate_batch(batch, horizon, dt, record_s=record)
        one = min(one, time.process_time() - began)
        began = time.process_time()
        for part in parts:
            integrate_batch(part, horizon, dt, record_s=record)
        five = min(five, time.process_time() - began)
    return one, five


def measure_fits(quick: bool = False) -> dict:
    """``cpg_fits_wall_s``: the five demo subjects' fits as the demo run does them."""
    from pipeline import contact
    from pipeline.demo import write_demo_study
    from pipeline.stage import StageContext

    jobs = len(os.sched_getaffinity(0))  # the CLI's default
    folder = Path(tempfile.mkdtemp(prefix="cpg_fits_bench_"))
    try:
        raw, out = folder / "raw", folder / "out"
        write_demo_study(raw, seed=0)
        setup = StageContext.create(raw=raw, out=out, params_file=REPO / "params.yaml", jobs=jobs)
        try:
            contact.run(setup)
        finally:
            setup.close()
        runs = {jobs: demo_fits(out, raw, jobs)}
        if not quick and jobs != 1:
            runs[1] = demo_fits(out, raw, 1)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    one, five = one_call_vs_five()
    for count, run in runs.items():
        print(f"cpg stage, {run['items']} demo fits, jobs {count}: wall {run['wall_s']:.1f} s, "
              f"CPU {run['cpu_s']:.1f} s (load average before {run['load']:.1f} on {os.cpu_count()} cores)")
    print(f"integrate_batch, five populations of 64 (fit horizon): one call {one:.3f} s CPU, five calls {five:.3f} s")
    wall = runs[jobs]["wall_s"]
    return {"name": "cpg_fits_wall_s", "value": wall, "unit": "s",
            "baseline": f"goal 20 s for the {runs[jobs]['items']} demo subjects' fits (jobs {jobs})",
            "baseline_value": 20.0, "ratio": wall / 20.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    for entry in [*measure(args.quick), measure_fits(args.quick)]:
        print(entry)


if __name__ == "__main__":
    main()
