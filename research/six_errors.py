"""Issue 21's six user-facing errors, put into the code one at a time: does the fast suite fail on each?

    .venv/bin/python research/six_errors.py [--tests tests/test_x.py ...] [--jobs 2]

Each error is a small source edit (file, text, replacement) applied to the working tree,
the fast suite run (``-x``: stopping at the first failure), and the file restored
(also on Ctrl-C).  Prints per error the outcome and the first failing test; exit 0
only when the suite fails on every error.  Run on a clean tree: it refuses a file
with uncommitted changes, so restoring it cannot lose work.  The whole fast suite
serially takes ~10 minutes per error on two idle cores; ``--tests`` narrows it.
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ERRORS = {
    "EMG chain ignored (always the thesis chain)": [
        ("pipeline/grasp_trials.py", "process(emg.data, emg.rate_hz, params, source=",
         "process(emg.data, emg.rate_hz, type(params)(), source=")],
    "Matsuoka inhibition matrix transposed (both kernels: they share KernelParams)": [
        ("sim/matsuoka.py", "np.ascontiguousarray(weights if weights.ndim == 3 else weights[None]))",
         "np.ascontiguousarray((weights if weights.ndim == 3 else weights[None]).swapaxes(-1, -2)))")],
    "touch/release rule holds at ten times its tolerance": [
        ("pipeline/cycles.py", "holds=bool(abs(lag) <= tolerance))", "holds=bool(abs(lag) <= 10 * tolerance))")],
    "EMG in uV converted to mV ten times too large": [
        ("pipeline/grasp_statistics.py", '"uV": 1e-3, "µV": 1e-3, "μV": 1e-3', '"uV": 1e-2, "µV": 1e-2, "μV": 1e-2')],
    "pattern_error halved": [
        ("pipeline/pattern.py", "return float(sum(np.mean(a.mask(f, resolution) != b.mask(f, resolution)) for f in fingers))",
         "return float(sum(np.mean(a.mask(f, resolution) != b.mask(f, resolution)) for f in fingers)) / 2")],
    "object tilt reported at half its angle": [
        ("sim/physics_util.py", "tilt = np.arccos(np.clip(r22, -1.0, 1.0))", "tilt = np.arccos(np.clip(r22, -1.0, 1.0)) / 2")],
}


def _run_suite(tests: list[str], jobs: int) -> tuple[int, str, str]:
    """The suite's exit status, its first failing test ("" if none) and its last line."""
    command = [sys.executable, "-m", "pytest", "-q", "-x", "-n", str(jobs), "-p", "no:cacheprovider", *tests]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", done.stdout, re.M)
    last = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr.strip()[-200:]
    return done.returncode, failed[0] if failed else "", last


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tests", nargs="*", default=[], help="test files (default: the whole fast suite)")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    files = {file for edits in ERRORS.values() for file, _, _ in edits}
    dirty = subprocess.run(["git", "status", "--porcelain", *files], cwd=ROOT, capture_output=True, text=True).stdout
    if dirty.strip():
        raise SystemExit(f"uncommitted changes in {dirty.split()}: commit them first (the script restores these files)")
    caught = 0
    for name, edits in ERRORS.items():
        originals = {file: (ROOT / file).read_text() for file, _, _ in edits}
        try:
            patched = dict(originals)
            for file, text, replacement in edits:
                if patched[file].count(text) != 1:
                    raise SystemExit(f"{name}: {text!r} is not once in {file} (the code moved: update ERRORS)")
                patched[file] = patched[file].replace(text, replacement)
            for file, source in patched.items():
                (ROOT / file).write_text(source)
            status, first, last = _run_suite(args.tests, args.jobs)
        finally:
            for file, source in originals.items():
                (ROOT / file).write_text(source)
        # pytest-xdist's -x ends the session as interrupted (exit 2) once a test has failed.
        failed = status == 1 or (status == 2 and first != "")
        caught += failed
        print(f"{'caught' if failed else 'MISSED' if status == 0 else f'exit {status}'}: {name}: {first} ({last})",
              flush=True)
    print(f"the suite fails on {caught} of {len(ERRORS)} errors")
    return 0 if caught == len(ERRORS) else 1


if __name__ == "__main__":
    sys.exit(main())
