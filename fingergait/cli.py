"""The ``fingergait`` command: a thin layer over the library API.

Every failure the user can fix is an ``InputError``: printed one line per
defect on stderr, exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import multiprocessing
import os
import signal
import sys
import threading
from pathlib import Path

from pipeline import output_lock
from pipeline.allocator import keep_freed_memory
from pipeline.errors import Defect, InputError, count_severities, printable
from pipeline.stage import DEMO_RAW, StageContext

from .stages import STAGES

# Commands owned by their modules: each exposes add_arguments(parser) and command(args) -> int.
MODULE_COMMANDS = {
    "import": ("pipeline.importers", "convert lab exports (CSV/TSV, PhysioNet WFDB, gaitpdb) into the raw data contract"),
    "stats": ("pipeline.stats", "one-way ANOVA and pooled-MSe Bonferroni pairwise t tests on any per-trial table"),
    "study": ("pipeline.study_section", "write params.yaml's study section (the items DVC fans out over) from a study folder"),
}


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: the repository root)")
    parser.add_argument("--params", type=Path, default=None, help="params YAML file (default: built-in defaults)")
    parser.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)),
                        help="parallel worker processes (default: the usable cores, %(default)s here; 1: one at a time)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the per-run and per-subject work on a Dask distributed scheduler (tcp://host:port)")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; a module-owned command's options are added only when it is the one
    asked for, so every other command starts without importing that module."""
    parser = argparse.ArgumentParser(prog="fingergait", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="every stage end to end")
    run.add_argument("raw", nargs="?", type=Path, default=None, help="study folder (default: the embedded demo study)")
    _common(run)

    validate = sub.add_parser("validate", help="check a study against the raw data contract", description=(
        "Print every finding, one line each, marked error (breaks the contract), warning (data quality the "
        "pipeline handles: a gap, non-finite samples) or note (an unknown topic). Exit 0 unless there is an "
        "error, or a warning with --strict (or strict: true in the params file's validate section)."))
    validate.add_argument("raw", type=Path)
    validate.add_argument("--params", type=Path, default=None)
    validate.add_argument("--strict", action="store_true", help="warnings are fatal too (exit 1), as strict: true does for run")

    demo = sub.add_parser("demo-data", help="write the synthetic demo study with its ground truth")
    demo.add_argument("dir", type=Path)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--encoding", choices=("json", "protobuf"), default="json",
                      help="sample block encoding of the run files (raw data contract)")
    demo.add_argument("--if-missing", action="store_true",
                      help="do nothing when DIR already holds a study (its dataset_description.json)")

    stage = sub.add_parser("stage", help="run one stage, as dvc.yaml calls it")
    stage.add_argument("name", choices=list(STAGES))
    stage.add_argument("--raw", type=Path, default=None)
    stage.add_argument("--only", action="append", default=None, metavar="ITEM",
                       help="only this subject's part (validate, grasp: SUBJECT) or fit/simulation "
                            "(contact, cpg, fingertip: SUBJECT_CONDITION; robot_hand: HAND/SUBJECT_CONDITION); "
                            "repeatable")
    stage.add_argument("--collect", action="store_true",
                       help="validate, grasp, contact, cpg: only the tables, summaries and figures, from the "
                            "parts written with --only")
    _common(stage)

    hand = sub.add_parser("check-hand", help="check a hand description file against its MJCF", description=(
        "Read a hand description (YAML: name, mjcf, and per finger role its tip_body, joints and actuators; "
        "README: Bring your own hand), compile its MJCF and find every named part. Prints one line per "
        "finger and exits 0, or prints each problem on its own line and exits 2."))
    hand.add_argument("file", type=Path, help="the hand description file (YAML)")

    for name, (module, help_text) in MODULE_COMMANDS.items():
        module_parser = sub.add_parser(name, help=help_text)
        if name == command:
            importlib.import_module(module).add_arguments(module_parser)
    return parser


def _validate(args) -> int:
    from pipeline.params import from_mapping, read_params_file
    from pipeline.settings import ContactParams, ValidateParams
    from pipeline.validate import validate_study

    sections = read_params_file(args.params)
    params = from_mapping(ValidateParams, sections.get("validate"), str(args.params), "validate")  # a misspelt or old key is refused
    # The one reference-channel knob is the contact stage's (it cuts the cycles at that channel).
    contact = from_mapping(ContactParams, sections.get("contact"), str(args.params), "contact")
    study, defects, index = validate_study(args.raw, contact.reference_channel)
    for defect in defects:
        print(f"{defect.severity}: {defect}", file=sys.stderr)
    counts = count_severities(defects)
    print(f"{study.root}: {len(index)} runs, " + ", ".join(f"{n} {level}s" for level, n in counts.items()))
    strict = args.strict or params.strict
    return 1 if any(d.refuses(strict) for d in defects) else 0


def _demo(args) -> int:
    from pipeline.demo import write_demo_study

    if args.if_missing and (args.dir / "dataset_description.json").exists():
        print(f"{args.dir}: a study is already there; left as it is")
        return 0
    write_demo_study(args.dir, seed=args.seed, encoding=args.encoding)
    print(args.dir)
    return 0


def _check_hand(args) -> int:
    from sim.hands import HandError, check_lines
    from sim.hands.description_file import read_hand_description

    try:
        lines = check_lines(read_hand_description(args.file))
    except HandError as exc:
        raise InputError([Defect(exc.source, "", problem) for problem in exc.problems]) from None
    # Names come from the file: escaped as a defect's are, so a hostile one cannot break the line.
    print(printable(f"{args.file}: {lines[0]}", 2000))
    for line in lines[1:]:
        print(printable(f"  {line}", 2000))
    return 0


def _context(args) -> StageContext:
    """The stage context of a run or stage command; a misspelt params section is refused."""
    if args.jobs < 1:
        raise InputError(Defect("command line", "--jobs", f"{args.jobs}: expected a whole number of at least 1"))
    if args.raw is not None and not args.raw.is_dir():
        # A stage over a missing study would write empty tables as if the study had no runs.
        raise InputError(Defect(str(args.raw), "", "not a folder: expected a study folder in the raw data contract"))
    context = StageContext.create(args.raw, args.out, args.params, args.jobs, args.scheduler)
    known = set(STAGES) | {"study"}
    unknown = sorted(set(context.params) - known)
    if unknown:
        raise InputError([Defect(str(args.params), section, f"unknown section (known: {', '.join(sorted(known))})")
                          for section in unknown])
    return context


def _resolve_all(context: StageContext) -> StageContext:
    """Validate every stage's section up front (a bad value is refused before any stage runs)
    and keep the result for the report's provenance."""
    from .stages import resolved_params

    context.resolved_params = resolved_params(context)
    return context


def _stage(args) -> int:
    from .stages import SPLIT, stage_module

    context = _context(args)
    module = stage_module(args.name)
    if args.collect:
        if args.only:
            raise InputError(Defect("command line", "--collect", "reads every part: it does not take --only"))
        if getattr(getattr(module, "PARTS", None), "collect_module", None) is None:
            raise InputError(Defect("command line", "--collect", f"stage {args.name} has no parts to collect "
                                                                  f"(split stages: {', '.join(SPLIT)})"))
    if args.name == "report":
        _resolve_all(context)
    with output_lock.hold(context.out):
        try:
            module.PARTS.collect(context) if args.collect else module.run(context, only=args.only)
        except BaseException:
            context.close(wait=False)  # failed or interrupted: the queued items are dropped
            raise
        context.close()
    return 0


def _run(args) -> int:
    from .run import run_all

    context = _resolve_all(_context(args))
    if args.raw is None and not (DEMO_RAW / "dataset_description.json").exists():
        from pipeline.demo import write_demo_study

        write_demo_study(DEMO_RAW, seed=0)
    report = run_all(context)
    print(report)
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line (``argv`` None: ``sys.argv``, and ``run`` and ``stage`` stop at once on
    Ctrl-C, see ``_stop_at_once``); with ``argv``, a call from Python that leaves signals alone."""
    from_shell = argv is None
    argv = sys.argv[1:] if argv is None else argv
    asked = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(asked).parse_args(argv)
    keep_freed_memory()  # every command reads and frees run-sized arrays: reuse them (pipeline.allocator)
    handlers = {"run": _run, "validate": _validate, "demo-data": _demo, "stage": _stage, "check-hand": _check_hand}
    replaced = {}
    if from_shell and args.command in ("run", "stage") and threading.current_thread() is threading.main_thread():
        replaced = _stop_at_once()
    try:
        if args.command in handlers:
            return handlers[args.command](args)
        return importlib.import_module(MODULE_COMMANDS[args.command][0]).command(args)
    except InputError as exc:
        for defect in exc.defects:
            print(f"fingergait: {defect}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fingergait: interrupted", file=sys.stderr)
        return 130
    finally:
        for number, handler in replaced.items():
            signal.signal(number, handler)


def _stop_at_once() -> dict:
    """Ctrl-C (SIGINT) or SIGTERM ends ``run`` and ``stage`` at once: one line, exit status 130
    (143), the worker processes killed and this process's temporaries removed; returns the
    handlers it replaced.

    Python's own KeyboardInterrupt is not enough there: raised inside the numba-compiled CPG
    kernel it comes out as a SystemError traceback, raised inside a weakref callback it is
    printed and ignored (the run goes on), and idle workers print their own tracebacks; on
    SIGTERM the workers were left running.  Stopping at once loses nothing: every output is
    written atomically (tests/test_kill.py).
    """
    from pipeline.atomic import remove_own_temporaries

    command = os.getpid()
    words = {signal.SIGINT: (b"interrupted", 130), signal.SIGTERM: (b"terminated", 143)}

    def stop(signum, frame):
        word, status = words[signum]
        if os.getpid() == command:  # forked workers inherit the handler: they only clean up and leave
            workers = multiprocessing.active_children()
            for worker in workers:
                worker.terminate()  # this handler, in the worker: its temporaries go too
            for worker in workers:
                worker.join(timeout=2.0)  # a worker inside a compiled kernel runs it to its end first
                if worker.is_alive():
                    worker.kill()
            # A signal that lands while the pool forks runs this handler right after the fork,
            # before multiprocessing lists the new worker; unlisted, it would wait forever on
            # its task queue (holding the terminal's stderr).  Every child process goes.
            for child in _child_processes(command):
                with contextlib.suppress(OSError):
                    os.kill(child, signal.SIGKILL)
            with contextlib.suppress(Exception):  # stdout may be mid-write in this very thread
                sys.stdout.flush()
            os.write(2, b"fingergait: " + word + b"\n")
        remove_own_temporaries()
        os._exit(status)

    return {number: signal.signal(number, stop) for number in words}


def _child_processes(parent: int) -> list[int]:
    """The live child processes of ``parent``, read from /proc (none where there is no /proc)."""
    children = []
    with contextlib.suppress(OSError):
        for entry in os.scandir("/proc"):
            if not entry.name.isdigit():
                continue
            with contextlib.suppress(OSError, ValueError, IndexError):
                with open(f"/proc/{entry.name}/stat", "rb") as stat:
                    # pid (comm) state ppid …: comm may hold spaces and parentheses, so split after the last ")".
                    fields = stat.read().rsplit(b")", 1)[1].split()
                if int(fields[1]) == parent and fields[0] != b"Z":
                    children.append(int(entry.name))
    return children


if __name__ == "__main__":
    sys.exit(main())
