"""A `fingergait run` killed with SIGKILL at random moments leaves only complete files, and the
next run completes with the same bytes as a clean run (issue 9: atomic outputs)."""
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.rawio import read_run
from small_study import tiny_run


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    """The shared tiny study, its settings and a clean run of it (small_study.tiny_run)."""
    return tiny_run(tmp_path_factory)


def _command(raw, params, out):
    return [sys.executable, "-m", "fingergait.cli", "run", str(raw), "--out", str(out), "--params", str(params)]


def _check_complete(out: Path) -> None:
    """Every output file that is not a temporary parses as what its name says."""
    for path in sorted(p for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")):
        data = path.read_bytes()
        if path.suffix == ".json":
            json.loads(data)
        elif path.suffix == ".csv":
            pd.read_csv(path)
        elif path.suffix == ".png":
            assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82"), path
        elif path.suffix == ".html":
            assert data.rstrip().endswith(b"</html>"), path
        elif path.suffix == ".mcap":
            assert not read_run(path).errors, path


def _tables(out: Path) -> dict[str, object]:
    tables = {}
    for path in sorted((out / "derived").rglob("*")):
        if path.is_file():
            tables[path.relative_to(out).as_posix()] = path.read_bytes()
    return tables


def _kill_and_resume(small, tmp_path, kills: int, seed: int):
    raw, params, clean = small / "raw", small / "tiny.yaml", small / "out"
    full_s = float((small / "seconds.txt").read_text())
    out = tmp_path / "killed"
    # Moments spread over a whole run, so kills land in every stage.  The clean run had one job and
    # the killed ones the default two, which finish in about three quarters of its time: a moment
    # past that finds the run complete (with seed 0 none is: the latest is at 0.64 of it).
    killed = 0
    for delay in np.random.default_rng(seed).uniform(0.3, full_s, kills):
        process = subprocess.Popen(_command(raw, params, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   start_new_session=True)
        try:
            process.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)  # the run and its worker processes, mid-write
            process.wait()
            killed += 1
        _check_complete(out)
    assert killed >= max(1, kills // 2), f"only {killed} of {kills} runs were still running when killed"
    subprocess.run(_command(raw, params, out), check=True, capture_output=True)
    assert not [p for p in out.rglob(".*tmp")], "temporary files left after a completed run"
    assert _tables(out) == _tables(clean)


def test_killed_runs_leave_complete_files_and_resume_identically(small, tmp_path):
    _kill_and_resume(small, tmp_path, kills=3, seed=0)


@pytest.mark.slow
def test_twenty_random_kills(small, tmp_path):
    _kill_and_resume(small, tmp_path, kills=20, seed=1)


def _workers_of(out: Path) -> list[str]:
    """Processes still running with ``out`` on their command line (forked workers keep the parent's)."""
    found = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
    return [pid for pid in found if int(pid) != os.getpid()]


# With more than one job the stages' threads share stderr, and one's message can run into
# another's line (print writes the text and its newline apart): look for the messages, not lines.
def _stage_seconds(stderr: str) -> dict[str, float]:
    """Each stage's wall time, from a run's 'fingergait: stage NAME done in X s' messages."""
    return {name: float(seconds) for name, seconds in
            re.findall(r"fingergait: stage ([a-z_]+) done in ([0-9]+\.[0-9]) s", stderr)}


def _signal_inside(process: subprocess.Popen, stage: str, delay_s: float, target: str, signum) -> str:
    """Send ``signum`` ``delay_s`` after the run has said that ``stage`` starts; the run's whole stderr."""
    lines, started = [], threading.Event()

    def read():  # the whole stderr, in a thread, so the run never blocks on a full pipe
        for line in process.stderr:
            lines.append(line)
            if re.search(rf"fingergait: stage \d+/\d+ {stage} \.\.\.", line):
                started.set()
        started.set()  # stderr closed: the run is over

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    started.wait(timeout=600)
    time.sleep(delay_s)
    assert process.poll() is None, f"the run ended before the signal: {''.join(lines)[-2000:]}"
    (os.killpg if target == "group" else os.kill)(process.pid, signum)
    try:
        process.wait(timeout=120)
    except subprocess.TimeoutExpired:  # workers left holding stderr: end them, then fail
        os.killpg(process.pid, signal.SIGKILL)
        raise
    reader.join(timeout=30)
    return "".join(lines)


# (stage, fraction of its time, signalled: the process group or the run alone, signal, --jobs): each
# signal and target with one job (the stages and the numba-compiled CPG kernel in the run's own
# process) and with two (the signal meets busy and idle workers).
SIGNAL_CASES = [("grasp", 0.3, "group", signal.SIGINT, 1), ("cpg", 0.5, "run", signal.SIGTERM, 1),
                ("disturbance", 0.3, "group", signal.SIGINT, 2), ("size_sweep", 0.25, "run", signal.SIGTERM, 2)]


@pytest.mark.parametrize("stage, fraction, target, signum, jobs", SIGNAL_CASES,
                         ids=[case[0] for case in SIGNAL_CASES])
def test_ctrl_c_or_sigterm_stops_a_run_with_one_line_and_no_traceback(small, tmp_path, stage, fraction, target,
                                                                    signum, jobs):
    """SIGINT to the run's process group (Ctrl-C in a terminal) and SIGTERM to the run alone (what
    `timeout` or a CI runner sends) inside four stages: status 130 or 143 and one line, never a
    traceback, also when the signal lands in the numba-compiled CPG kernel or in an idle worker; no
    worker left running and no temporary file left behind."""
    raw, params = small / "raw", small / "tiny.yaml"
    # The clean run filled numba's and matplotlib's caches, as every interrupted run finds them, and
    # gives each stage's duration.  The signal goes once the run has said the stage starts, that
    # fraction of the stage's time later: inside the stage whatever the load on the machine (a
    # loaded run only takes longer), or, in a run more than 1/fraction times faster than the
    # measured one, a later stage.  The last one signalled, size_sweep, still has the report after it.
    seconds = _stage_seconds((small / "stderr.txt").read_text())
    out = tmp_path / "out"
    process = subprocess.Popen(_command(raw, params, out) + ["--jobs", str(jobs)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    stderr = _signal_inside(process, stage, fraction * seconds[stage], target, signum)
    word, status = ("interrupted", 130) if signum == signal.SIGINT else ("terminated", 143)
    assert process.returncode == status, stderr[-2000:]
    assert "Traceback" not in stderr and "Error" not in stderr, stderr[-2000:]
    assert stderr.splitlines()[-1] == f"fingergait: {word}", stderr[-2000:]
    assert _workers_of(out) == []
    assert not [p for p in out.rglob(".*tmp")]
    _check_complete(out)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in (b"Z", b"X")


def test_the_stop_handler_ends_a_child_multiprocessing_does_not_list():
    """A signal that lands while the pool forks runs the handler before multiprocessing lists the new
    worker (seen twice in CI-like runs: the run stopped, its unlisted worker held stderr forever).
    The handler ends every child process it finds: here one forked outside multiprocessing that
    ignores SIGTERM."""
    script = (
        "import os, signal, time\n"
        "from fingergait import cli\n"
        "cli._stop_at_once()\n"
        "pid = os.fork()\n"
        "if pid == 0:\n"
        "    signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "    time.sleep(60)\n"
        "    os._exit(0)\n"
        "print(pid, flush=True)\n"
        "time.sleep(60)\n")
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    child = int(process.stdout.readline())
    assert _alive(child)
    process.send_signal(signal.SIGTERM)
    try:
        _, stderr = process.communicate(timeout=20)  # the child holds stderr too, until it is gone
    except subprocess.TimeoutExpired:
        os.kill(child, signal.SIGKILL)
        process.kill()
        raise
    assert process.returncode == 143
    assert stderr.strip().splitlines()[-1] == "fingergait: terminated"
    deadline = time.monotonic() + 5
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child)
