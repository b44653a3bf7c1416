"""Scale-out: the same stage on one process, on local worker processes and on a local Dask
cluster writes the same bytes (issue 7; StageContext.map is the one fan-out)."""
import pytest

from pipeline import contact, grasp
from pipeline.stage import StageContext
from sim import cpg
from small_study import cut_study, demo_study

TINY_CPG = {"population": 8, "generations": 3, "initial_samples": 32, "check_starts": 2, "figures": False}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return cut_study(tmp_path_factory.mktemp("cut") / "raw", demo_study(tmp_path_factory, 1), grasp_subjects=("A", "B"))


def _outputs(raw, out, **kwargs) -> dict[str, bytes]:
    params = {"grasp": {"figure_muscle": "AbPB"}, "contact": {"figures": False}, "cpg": TINY_CPG}
    context = StageContext(raw=raw, out=out, params=params, **kwargs)
    grasp.run(context)
    contact.run(context)
    cpg.run(context)
    files = [p for p in sorted((out / "derived").rglob("*")) if p.is_file() and p.suffix in (".csv", ".json")]
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in files}


def test_one_process_local_workers_and_a_dask_cluster_agree(study, tmp_path):
    distributed = pytest.importorskip("distributed")
    serial = _outputs(study, tmp_path / "serial", jobs=1)
    local = _outputs(study, tmp_path / "local", jobs=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = _outputs(study, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert "derived/grasp/precontact.csv" in serial and "derived/cpg/A_d65.json" in serial
    assert local == serial
    assert dask == serial
