"""Benchmark ``disturbance_stage_cpu_s`` (issue 28 item 1): the disturbance stage's runs share their start.

    .venv/bin/python bench/bench_disturbance.py [--quick] [--repeats N] [--keep FOLDER]

``fingergait stage disturbance --jobs 1`` in a fresh process (CPU time of the process and any
children, the imports excluded), at the defaults (17 runs of 40–43.5 s) or with ``--quick`` at
``QUICK_PARAMS`` (the pipeline bench's small settings).  Baseline: the same stage with
sim/fingertip_rotation.py and sim/disturbance.py as they were at ``BASELINE_COMMIT`` (every run
simulated from its start), read from git history into the process in place of today's, the rest
of the tree today's; the two alternate, best of ``--repeats``.  Both write their outputs, and
their files under derived/ must be the same bytes (the note says so; a difference is an error);
``--keep`` leaves the output folders there (``baseline0``, ``ours0``, ...) for tests/compare_outputs.py.
Goal: ratio (ours / baseline) at most 0.4.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
BASELINE_COMMIT = "42b12e3"  # main before the shared start (each run simulated from t = 0)
BASELINE_FILES = ("sim/fingertip_rotation.py", "sim/disturbance.py")  # in import order
QUICK_PARAMS = {"duration_s": 8.0, "start_s": 4.0, "end_s": 5.0, "before_window_s": 2.0, "figure_window_s": [1.0, 8.0]}

_STAGE = r"""
import json, resource, subprocess, sys, time, types
repo, out, params, commit, files = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
import sim
for path in files:  # the baseline: these modules as they were at the commit
    name = path[:-3].replace("/", ".")
    source = subprocess.run(["git", "-C", repo, "show", f"{commit}:{path}"], capture_output=True, text=True,
                            check=True).stdout
    module = types.ModuleType(name)
    module.__package__, module.__file__ = "sim", f"{commit}:{path}"
    sys.modules[name] = module
    exec(compile(source, module.__file__, "exec"), module.__dict__)
    setattr(sim, name.split(".")[-1], module)
from fingergait.cli import main
import matplotlib.pyplot, sim.disturbance, sim.fingertip_figures  # imports are not the stage's cost
def cpu_s():
    usage = map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return sum(u.ru_utime + u.ru_stime for u in usage)
wall, cpu = time.perf_counter(), cpu_s()
code = main(["stage", "disturbance", "--out", out, "--jobs", "1"] + (["--params", params] if params else []))
print(json.dumps({"code": code, "wall_s": time.perf_counter() - wall, "cpu_s": cpu_s() - cpu,
                  "stage": sim.disturbance.__file__}))
"""


def stage_in_fresh_process(out: Path, params: Path | None, baseline: bool) -> dict:
    """One ``fingergait stage disturbance --jobs 1``: {"cpu_s", "wall_s"}; ``baseline``: with the
    ``BASELINE_FILES`` of ``BASELINE_COMMIT``."""
    files = list(BASELINE_FILES) if baseline else []
    done = subprocess.run([sys.executable, "-c", _STAGE, str(REPO), str(out), str(params or ""), BASELINE_COMMIT,
                           *files], cwd=REPO, capture_output=True, text=True)
    if done.returncode or not done.stdout.strip():
        raise RuntimeError(f"disturbance stage ({'baseline' if baseline else 'ours'}) failed: {done.stderr[-800:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if result["code"]:
        raise RuntimeError(f"disturbance stage exited {result['code']}: {done.stderr[-800:]}")
    expected = f"{BASELINE_COMMIT}:sim/disturbance.py" if baseline else str(REPO / "sim" / "disturbance.py")
    if result["stage"] != expected:
        raise RuntimeError(f"the stage ran from {result['stage']}, not {expected}")
    return result


def outputs(out: Path) -> dict[str, bytes]:
    from pipeline.contract import Files

    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(Files.of(out).root.rglob("*")) if p.is_file()}


def measure(quick: bool, repeats: int | None = None, keep: Path | None = None) -> list[dict]:
    repeats = repeats or 2
    with tempfile.TemporaryDirectory(prefix="bench_disturbance_") as folder:
        folder = Path(keep or folder)
        folder.mkdir(parents=True, exist_ok=True)
        params = None
        if quick:
            params = folder / "params.yaml"
            params.write_text(yaml.safe_dump({"disturbance": QUICK_PARAMS}))
        best = {"ours": None, "baseline": None}
        written = {}
        for repeat in range(repeats):
            for side in ("baseline", "ours"):
                out = folder / f"{side}{repeat}"
                result = stage_in_fresh_process(out, params, side == "baseline")
                if best[side] is None or result["cpu_s"] < best[side]["cpu_s"]:
                    best[side] = result
                written.setdefault(side, outputs(out))
        ours, theirs = written["ours"], written["baseline"]
        differ = sorted(path for path in set(ours) | set(theirs) if ours.get(path) != theirs.get(path))
        if differ:
            raise RuntimeError(f"the outputs differ from the baseline's: {', '.join(differ)}")
    value, baseline_value = best["ours"]["cpu_s"], best["baseline"]["cpu_s"]
    settings = "QUICK_PARAMS (8 s runs, push at 4 s)" if quick else "the defaults (17 runs of 40-43.5 s)"
    note = (f"{settings}, --jobs 1, best of {repeats}; wall {best['ours']['wall_s']:.1f} s against "
            f"{best['baseline']['wall_s']:.1f} s; all {len(ours)} files under derived/ the same bytes")
    print(f"  disturbance stage: {value:.1f} s CPU branching, {baseline_value:.1f} s from the start "
          f"(ratio {value / baseline_value:.3f}); {note}")
    return [{"name": "disturbance_stage_cpu_s", "value": value, "unit": "s (CPU)",
             "baseline": f"the stage at {BASELINE_COMMIT} (each run from t = 0), same run",
             "baseline_value": baseline_value, "ratio": value / baseline_value, "note": note}]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="QUICK_PARAMS instead of the defaults")
    parser.add_argument("--repeats", type=int, default=None, help="alternating repeats (default 2)")
    parser.add_argument("--keep", type=Path, default=None, help="write the outputs here and keep them")
    args = parser.parse_args()
    print(json.dumps(measure(args.quick, args.repeats, args.keep), indent=1))


if __name__ == "__main__":
    main()
