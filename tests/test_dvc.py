"""dvc.yaml: each stage lists exactly the code it imports, and real `dvc repro` in a temporary
copy of the repository runs everything once, nothing the second time, and after one subject's
raw file changes only the stages that depend on it."""
import ast
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from fingergait.stages import AFTER, SPLIT, STAGES, stage_module, waits_for
from pipeline.demo import write_demo_study
from pipeline.demo_rotate import write as write_rotate
from pipeline.study_section import LISTS, study_lists
from small_study import TINY_PARAMS, cut_study, demo_study, session_folder

REPO = Path(__file__).resolve().parents[1]
DVC = Path(sys.executable).with_name("dvc")


def _module_file(name: str) -> Path | None:
    """The module's file, a subpackage's ``__init__.py`` (sim.hands; the top-level packages' are
    empty), or None (not project code)."""
    path = REPO / (name.replace(".", "/") + ".py")
    package = REPO / name.replace(".", "/") / "__init__.py"
    return path if path.exists() else package if "." in name and package.exists() else None


def _imports(path: Path, package: str) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package if node.level else ""
            module = ".".join(p for p in (base, node.module or "") if p)
            if node.level or module.split(".")[0] in ("pipeline", "sim"):
                found.add(module)
                found.update(f"{module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] in ("pipeline", "sim"))
    return {m for m in found if _module_file(m)}


def code_closure(module: str) -> set[str]:
    """Every project source file ``module`` imports, directly or not (the stage's code)."""
    seen, todo = set(), [module]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(_imports(_module_file(name), name.rsplit(".", 1)[0]))
    return {_module_file(m).relative_to(REPO).as_posix() for m in seen}


def _stages() -> dict:
    return yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]


DVC_STAGES = [(name, name) for name in STAGES] + [(f"{name}-collect", name) for name in SPLIT]


@pytest.mark.parametrize("dvc_name, name", DVC_STAGES)
def test_stage_code_deps_are_exactly_what_it_imports(dvc_name, name):
    stage = _stages()[dvc_name]
    body = stage.get("do", stage)
    assert f"fingergait stage {name} " in body["cmd"]
    # A split stage: the per-subject entry writes a part, the collect the tables (same module).
    if name in SPLIT:
        assert ("--collect" in body["cmd"]) == dvc_name.endswith("-collect")
        assert ("--only" in body["cmd"]) == ("foreach" in stage)
    code = {d for d in body["deps"] if re.fullmatch(r"(pipeline|sim)/[a-z_0-9/]+\.py", d)}
    # A collect runs its own module (the figures, say), not the per-item code alone.
    module = stage_module(name).PARTS.collect_module if dvc_name.endswith("-collect") else STAGES[name]
    # Every stage also runs inside the stage framework (its context, params and fan-out).
    assert code == code_closure(module) | code_closure("pipeline.stage")
    sections = {p.split(".")[0] for p in body["params"]}
    assert name in sections


def test_run_waits_for_every_stage_whose_outputs_a_stage_reads():
    """``fingergait run --jobs N`` starts a stage once its ``AFTER`` stages are done: they must
    include every stage that writes what the stage reads under DVC (its deps on derived/), which
    must also come before it in pipeline order (the one-job run's order); every stage waits for
    validate, and the waits have no cycle."""
    # derived/sim/ holds all three stages' results; derived/cpg_fits/ is the cpg collect's.
    writers = {"sim": {"fingertip", "disturbance", "size_sweep"}, "cpg_fits": {"cpg"}}
    order = list(STAGES)
    for dvc_name, name in DVC_STAGES:
        stage = _stages()[dvc_name]
        body = stage.get("do", stage)
        read = {d.split("/")[1] for d in body["deps"] if d.startswith("derived/")}
        needed = set().union(*(writers.get(folder, {folder}) for folder in read)) - {name}
        assert needed <= set(AFTER[name]), (dvc_name, needed - set(AFTER[name]))
        assert all(order.index(b) < order.index(name) for b in needed), dvc_name

    def waits_for(name, path=()):
        assert name not in path, f"cycle: {' -> '.join(path + (name,))}"
        return set(AFTER[name]).union(*(waits_for(b, path + (name,)) for b in AFTER[name]))

    assert AFTER.keys() == STAGES.keys()
    assert all("validate" in waits_for(name) for name in STAGES if name != "validate")


def test_the_push_waits_for_the_cpg_stage_only_when_a_fitted_network_drives_it(tmp_path):
    # disturbance reads derived/cpg/<network>.json only for a fitted network (sim/disturbance.py: _network).
    from pipeline.stage import StageContext

    thesis = StageContext.create(tmp_path / "raw", tmp_path / "out", None, jobs=2)
    assert waits_for("disturbance", thesis) == ("validate",)
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"disturbance": {"network": "A_d65"}}))
    fitted = StageContext.create(tmp_path / "raw", tmp_path / "out", params, jobs=2)
    assert waits_for("disturbance", fitted) == ("validate", "cpg")
    assert waits_for("fingertip", fitted) == AFTER["fingertip"]


def test_foreach_items_are_the_demo_study(tmp_path):
    """params.yaml's study lists (DVC needs them static) are the subjects and items of the demo
    study that `dvc repro` writes."""
    study = yaml.safe_load((REPO / "params.yaml").read_text())["study"]
    write_demo_study(tmp_path, seed=study["demo_seed"])
    assert {key: study[key] for key in LISTS} == study_lists(tmp_path)


def test_raw_stage_code_deps():
    body = _stages()["raw"]
    code = {d for d in body["deps"] if d.endswith(".py")}
    assert code == code_closure("pipeline.demo")


# ----------------------------------------------------------------------------- real dvc repro

GIT = ["git", "-c", "user.name=t", "-c", "user.email=t@t"]


def _ran(output: str) -> set[str]:
    return set(re.findall(r"Running stage '([^']+)'", output))


def _dvc(cwd: Path, *args: str) -> str:
    env = {**os.environ, "PATH": f"{DVC.parent}{os.pathsep}{os.environ['PATH']}"}
    result = subprocess.run([str(DVC), *args], cwd=cwd, capture_output=True, text=True, env=env)
    assert result.returncode == 0, (" ".join(args) + "\n" + result.stdout + result.stderr)[-4000:]
    return result.stdout + result.stderr


def _repro(copy: Path) -> str:
    return _dvc(copy, "repro")


def _git(cwd: Path, *args: str) -> str:
    return subprocess.run(GIT + list(args), cwd=cwd, check=True, capture_output=True, text=True).stdout


def _study(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fingergait.cli", "study", *args], cwd=cwd, capture_output=True, text=True)


def _outputs(repo: Path) -> dict[str, bytes]:
    """Every file under the study, derived/ and reports/ (what DVC tracks), by path."""
    return {p.relative_to(repo).as_posix(): p.read_bytes() for folder in ("raw", "derived", "reports")
            for p in sorted((repo / folder).rglob("*")) if p.is_file()}


# Files no stage declares, so DVC neither caches nor restores them (see README, DVC).
UNDECLARED = re.compile(r"derived/(sim/[^/]+|robot_hand/[^/]+/[^/]+)/fsr\.mcap")


def _declared(files: dict[str, bytes]) -> dict[str, bytes]:
    return {name: data for name, data in files.items() if not UNDECLARED.fullmatch(name)}


def _clone(source: Path, dest: Path) -> Path:
    """A git clone of ``source`` sharing its DVC cache, its outputs checked out (nothing run); the
    tests clone a private copy of the session's repository, whose cache they then write."""
    subprocess.run(["git", "clone", "-q", str(source), str(dest)], check=True)
    _dvc(dest, "cache", "dir", "--local", str(source / ".dvc" / "cache"))
    _dvc(dest, "checkout")
    return dest


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """The tracked files in a fresh git repository with a two-subject study (A: rotate and grasp,
    B: rotate) and tiny settings; ``dvc repro`` run once and its dvc.lock committed.  Built once per
    test session (the tests work on clones of it).  Returns the repository and the stages that first
    repro ran."""
    def build(copy: Path) -> None:
        tracked = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
        for name in tracked:
            if (REPO / name).is_file():
                (copy / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(REPO / name, copy / name)
        cut_study(copy / "raw", demo_study(tmp_path_factory, 3), grasp_runs="*run-01")
        params = yaml.safe_load((copy / "params.yaml").read_text())
        for section, values in TINY_PARAMS.items():
            params[section].update(values)
        (copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
        assert _study(copy).returncode == 0  # the lists: A and B
        subprocess.run(["git", "init", "-q"], cwd=copy, check=True)
        _git(copy, "add", "-A")
        _git(copy, "commit", "-qm", "copy")
        (copy.parent / f"{copy.name}.first-repro").write_text("\n".join(sorted(_ran(_repro(copy)))))
        _git(copy, "add", "-A")
        _git(copy, "commit", "-qm", "first results")

    copy = session_folder(tmp_path_factory, "dvc-repo", build)
    return copy, set((copy.parent / f"{copy.name}.first-repro").read_text().split())


def _copy(reproduced, dest: Path) -> Path:
    """A copy of the reproduced repository with every file (a clone lacks the undeclared fsr.mcap
    files, whose absence alone reruns the report)."""
    return Path(shutil.copytree(reproduced[0], dest, symlinks=True))


def test_repro_runs_all_then_nothing(reproduced, tmp_path):
    repo_copy, first = _copy(reproduced, tmp_path / "work"), reproduced[1]
    assert {"raw", "validate@A", "validate@B", "validate-collect", "grasp@A", "grasp-collect", "contact@A_d65",
            "contact@B_d65", "contact-collect", "cpg@A_d65", "cpg@B_d65", "cpg-collect", "fingertip@A_d65", "fingertip@B_d65",
            "disturbance", "size_sweep", "robot_hand@allegro_right-A_d65", "robot_hand@allegro_right-B_d65",
            "report"} <= first
    assert (repo_copy / "reports" / "index.html").is_file()
    # The per-subject parts and their collect give the bytes of the whole stage in one process.
    whole = tmp_path / "whole"
    for stage in ("validate", "grasp", "contact"):
        subprocess.run([sys.executable, "-m", "fingergait.cli", "stage", stage, "--raw", "raw", "--out", str(whole),
                        "--params", "params.yaml"], cwd=repo_copy, check=True, capture_output=True)
    for path in sorted(p for p in (whole / "derived").rglob("*") if p.is_file()):
        assert path.read_bytes() == (repo_copy / path.relative_to(whole)).read_bytes(), path
    assert _ran(_repro(repo_copy)) == set()


def test_repro_after_a_changed_recording_runs_only_that_subjects_stages(reproduced, tmp_path):
    repo_copy = _copy(reproduced, tmp_path / "work")
    # A new recording of subject B's rotation (another seed of the demo generator).
    other = tmp_path / "other"
    write_rotate(other, seed=11)
    target = next((repo_copy / "raw" / "sub-B").glob("*_task-rotate_*.mcap"))
    shutil.copy(next((other / "sub-B").glob("*_task-rotate_*.mcap")), target)
    # raw: DVC records the study's new state (its command leaves an existing study alone).
    assert _ran(_repro(repo_copy)) == {"raw", "validate@B", "validate-collect", "contact@B_d65", "contact-collect",
                                       "cpg@B_d65", "cpg-collect", "fingertip@B_d65", "robot_hand@allegro_right-B_d65",
                                       "report"}


def test_repro_after_a_new_subject_runs_its_items_and_the_collects(reproduced, tmp_path):
    repo_copy = _copy(reproduced, tmp_path / "work")
    # A new subject C (rotate runs only) dropped into raw/: --check fails until `fingergait study`.
    other = tmp_path / "other"
    write_rotate(other, seed=11)
    shutil.copytree(other / "sub-C", repo_copy / "raw" / "sub-C")
    with (repo_copy / "raw" / "participants.tsv").open("a") as participants:
        participants.write("sub-C\n")
    check = _study(repo_copy, "--check")
    assert check.returncode == 1 and "study.subjects" in check.stderr and "study.items" in check.stderr
    assert _study(repo_copy).returncode == 0
    assert _study(repo_copy, "--check").returncode == 0
    # C's items, then the collects (grasp-collect too: it reads participants.tsv, which lists C now).
    assert _ran(_repro(repo_copy)) == {"raw", "validate@C", "validate-collect", "contact@C_d65", "contact-collect",
                                       "cpg@C_d65", "cpg-collect", "fingertip@C_d65", "robot_hand@allegro_right-C_d65",
                                       "grasp-collect", "report"}
    assert (repo_copy / "derived" / "sim" / "C_d65" / "metrics.json").is_file()


def test_checkout_push_pull_and_an_experiment(reproduced, tmp_path):
    """An experiment on one parameter reruns only what reads it and is compared by dvc exp show,
    dvc metrics diff and dvc plots; git checkout of the earlier commit + dvc checkout restores its
    files byte for byte; dvc push then dvc pull gives a second clone the same files, running nothing."""
    work = _clone(_copy(reproduced, tmp_path / "source"), tmp_path / "work")
    v1 = _outputs(work)
    ran = _ran(_dvc(work, "exp", "run", "-S", "grasp.thesis_lowpass_hz=20"))
    assert ran == {"grasp@A", "grasp-collect", "report"}
    shown = json.loads(_dvc(work, "exp", "show", "--json"))
    workspace = shown[0]
    assert workspace["rev"] == "workspace"
    experiments = [e for branch in shown[1:] for e in branch.get("experiments") or []]
    params = experiments[0]["revs"][0]["data"]["params"]["params.yaml"]["data"]
    assert params["grasp"]["thesis_lowpass_hz"] == 20
    diff = json.loads(_dvc(work, "metrics", "diff", "--json"))
    # The median pre-contact EMG moves with the low-pass; nothing of contact, cpg or the simulations.
    assert set(diff) == {"derived/grasp/summary.json"}
    changed = diff["derived/grasp/summary.json"]
    assert any(key.startswith("precontact_median.") for key in changed), changed
    plots = tmp_path / "plots"
    _dvc(work, "plots", "diff", "HEAD", "-o", str(plots))
    html = (plots / "index.html").read_text()
    assert "precontact_rhythm.png" in html and "cycle_durations.png" in html and "Fig. 6.13" in html
    assert len(list((plots / "static").glob("*.png"))) >= 2 * 5  # every key figure, of both revisions

    _git(work, "add", "-A")
    _git(work, "commit", "-qm", "low-pass 20 Hz")
    v2 = _outputs(work)
    assert v2["derived/grasp/summary.json"] != v1["derived/grasp/summary.json"]
    _git(work, "checkout", "-q", "HEAD~1")
    _dvc(work, "checkout")
    assert _declared(_outputs(work)) == _declared(v1)
    _git(work, "checkout", "-q", "-")
    _dvc(work, "checkout")
    assert _outputs(work) == v2

    remote = tmp_path / "remote"
    _dvc(work, "remote", "add", "-d", "lab", str(remote))
    _git(work, "commit", "-qam", "a remote")
    _dvc(work, "push")
    colleague = tmp_path / "colleague"
    subprocess.run(["git", "clone", "-q", str(work), str(colleague)], check=True)
    pulled = _dvc(colleague, "pull")
    assert _ran(pulled) == set()
    assert _outputs(colleague) == _declared(v2)


def test_touching_a_figure_module_reruns_only_the_stage_that_draws_it(reproduced, tmp_path):
    """Only the contact collect draws the contact figures: no per-subject entry, no simulation reruns."""
    work = _clone(_copy(reproduced, tmp_path / "source"), tmp_path / "work")
    with (work / "pipeline" / "contact_figures.py").open("a") as module:
        module.write("\n# touched\n")
    assert _ran(_repro(work)) == {"contact-collect", "report"}


def test_the_study_stages_are_peers():
    """validate, grasp and contact share settings (pipeline.settings), never each other's code, so a
    change to one reruns none of the others; their collects alone draw the figures."""
    stages = ("validate", "grasp", "contact")
    for name in stages:
        code = code_closure(STAGES[name])
        assert not {f"pipeline/{other}.py" for other in stages if other != name} & code, name
        assert not {d for d in code if "figures" in d}, name
    assert not {d for d in code_closure("pipeline.grasp") | code_closure("pipeline.validate") if "contact" in d}
