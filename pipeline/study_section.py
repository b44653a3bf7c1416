"""``fingergait study``: params.yaml's ``study`` section written from what the study folder holds.

DVC's ``foreach`` stages fan out over lists that must be written in params.yaml (``subjects``,
``grasp_subjects``, ``items``); this command writes them from the study's run files, so a new
subject's recordings dropped into ``raw/`` need no hand edit.  The file is edited in place with a
round-trip YAML parser: every comment, key order and the other sections stay as they were.
``--check`` changes nothing and exits 1 naming each list that is missing or stale.
"""
from __future__ import annotations

import io
import os
import sys
from pathlib import Path

from .atomic import write_text
from .errors import Defect, InputError
from .layout import scan_study

SECTION = "study"
LISTS = ("subjects", "grasp_subjects", "items")


def study_lists(raw: Path) -> dict:
    """The section's lists for the study at ``raw``: every subject with a run, those with grasp runs,
    and ``SUBJECT_CONDITION: SUBJECT`` of every rotate recording, in study order."""
    if not Path(raw).is_dir():
        raise InputError(Defect(str(raw), "", "not a folder: expected a study folder in the raw data contract"))
    study = scan_study(raw)
    return {"subjects": sorted({r.subject for r in study.runs}),
            "grasp_subjects": sorted({r.subject for r in study.runs_of("grasp")}),
            "items": {f"{r.subject}_{r.condition}": r.subject for r in study.runs_of("rotate")}}


def _yaml():
    from ruamel.yaml import YAML

    yaml = YAML()  # round trip: comments, key order and flow style survive
    yaml.preserve_quotes = True
    yaml.width = 4096  # never re-wrap a line the file's author wrote on one
    yaml.representer.add_representer(type(None), lambda r, _: r.represent_scalar("tag:yaml.org,2002:null", "null"))
    return yaml


def _load(params_file: Path):
    from ruamel.yaml import YAMLError

    try:
        document = _yaml().load(params_file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(Defect(str(params_file), "", "params file not found")) from None
    except (YAMLError, UnicodeDecodeError) as exc:
        raise InputError(Defect(str(params_file), "", f"not valid YAML ({str(exc).splitlines()[0]})")) from None
    if not isinstance(document, dict) or not isinstance(document.get(SECTION), dict):
        raise InputError(Defect(str(params_file), SECTION, "expected a study section (a mapping with raw and the lists)"))
    return document


def _raw_entry(params_file: Path, raw: Path | None, section) -> tuple[str, Path]:
    """(``study.raw`` as it should read, the folder it names): RAW relative to the params file's
    folder (DVC runs there), or the section's own ``raw`` when RAW is not given."""
    base = params_file.parent
    if raw is None:
        entry = str(section.get("raw", "raw"))
        return entry, base / entry
    relative = os.path.relpath(Path(raw).resolve(), base.resolve())
    entry = Path(raw).resolve().as_posix() if relative.startswith("..") else Path(relative).as_posix()
    return entry, Path(raw)


def stale(params_file: Path, raw: Path | None = None) -> list[Defect]:
    """One defect per entry of the study section that differs from what the study holds."""
    section = _load(params_file)[SECTION]
    entry, folder = _raw_entry(params_file, raw, section)
    wanted = {"raw": entry, **study_lists(folder)}
    defects = []
    for key, value in wanted.items():
        have = section.get(key)
        have = dict(have) if isinstance(have, dict) else list(have) if isinstance(have, list) else have
        if key not in section:
            defects.append(Defect(str(params_file), f"{SECTION}.{key}", f"missing: {folder} needs {value}"))
        elif have != value:
            defects.append(Defect(str(params_file), f"{SECTION}.{key}", f"stale: {have} but {folder} holds {value}"))
    return defects


def update(params_file: Path, raw: Path | None = None) -> bool:
    """Write the study section from the study; True if the file changed."""
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    document = _load(params_file)
    section = document[SECTION]
    entry, folder = _raw_entry(params_file, raw, section)
    lists = study_lists(folder)
    if raw is not None:
        section["raw"] = entry
    for key in LISTS:
        value = CommentedSeq(lists[key]) if isinstance(lists[key], list) else CommentedMap(lists[key])
        value.fa.set_flow_style()  # one line each, as the file writes them
        section[key] = value
    buffer = io.StringIO()
    _yaml().dump(document, buffer)
    if buffer.getvalue() == params_file.read_text(encoding="utf-8"):
        return False
    write_text(params_file, buffer.getvalue())
    return True


def add_arguments(parser) -> None:
    parser.add_argument("raw", nargs="?", type=Path, default=None,
                        help="study folder (default: the params file's study.raw, relative to that file)")
    parser.add_argument("--params", type=Path, default=Path("params.yaml"), help="params file to update (default: params.yaml)")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 naming each study entry that is missing or stale")


def command(args) -> int:
    if args.check:
        defects = stale(args.params, args.raw)
        for defect in defects:
            print(f"fingergait: {defect}: run `fingergait study`", file=sys.stderr)
        return 1 if defects else 0
    changed = update(args.params, args.raw)
    print(f"{args.params}: study section {'updated' if changed else 'already up to date'}")
    return 0
