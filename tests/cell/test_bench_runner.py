"""The benchmark runner resumes: a rerun after an interruption runs only what is missing."""

from pathlib import Path
from typing import Any

import pytest

from cell.bench.runner import TrialError, run_trials
from cell.bench.store import ResultStore

pytestmark = pytest.mark.slow

CALLS: list[int] = []


def square(spec: dict[str, Any]) -> dict[str, Any]:
    CALLS.append(spec["n"])
    if spec["n"] == 3 and spec.get("explode"):
        raise KeyboardInterrupt
    return {"value": spec["n"] ** 2}


def test_interrupted_run_resumes_where_it_stopped(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    specs = [{"n": n, "explode": True} for n in range(6)]
    CALLS.clear()
    with pytest.raises(KeyboardInterrupt):
        run_trials(specs, square, ResultStore(path), progress=False)
    assert CALLS == [0, 1, 2, 3]
    with path.open("a") as f:
        f.write('{"key": "torn')  # a line cut by kill -9

    store = ResultStore(path)
    assert len(store.records()) == 3
    CALLS.clear()
    fixed = [dict(s, explode=False) if s["n"] == 3 else s for s in specs]
    ran = run_trials(fixed, square, store, progress=False)
    assert ran == 3
    assert sorted(CALLS) == [3, 4, 5]
    assert sorted(r["result"]["value"] for r in ResultStore(path).records()) == [0, 1, 4, 9, 16, 25]


def test_parallel_jobs_match_serial(tmp_path: Path) -> None:
    specs = [{"n": n} for n in range(5)]
    store = ResultStore(tmp_path / "r.jsonl")
    assert run_trials(specs, square, store, jobs=2, progress=False) == 5
    assert {r["spec"]["n"]: r["result"]["value"] for r in store.records()} == {n: n * n for n in range(5)}


class _Unpicklable(Exception):
    """An error a worker cannot send back as it is (two required arguments, as CatalogueError had)."""

    def __init__(self, file: str, problem: str) -> None:
        super().__init__(f"{file}: {problem}")


def clog(spec: dict[str, Any]) -> dict[str, Any]:
    if spec["n"] == 2:
        raise _Unpicklable("shoes/clog.yaml", "no such shoe file")
    return {"value": spec["n"]}


def stall(spec: dict[str, Any]) -> dict[str, Any]:
    import time

    time.sleep(30.0 if spec["n"] == 1 else 0.0)
    return {"value": spec["n"]}


@pytest.mark.parametrize("jobs", [1, 2])
def test_an_error_in_a_trial_ends_the_run_naming_the_trial_and_the_error(tmp_path: Path, jobs: int) -> None:
    store = ResultStore(tmp_path / "r.jsonl")
    with pytest.raises(TrialError, match=r"trial \{'n': 2\} failed: _Unpicklable: shoes/clog.yaml: no such shoe file"):
        run_trials([{"n": n} for n in range(4)], clog, store, jobs=jobs, progress=False)
    assert {r["spec"]["n"] for r in store.records()} <= {0, 1, 3}  # what ended before is kept for a rerun


def test_a_worker_that_hangs_ends_the_run_after_the_wait(tmp_path: Path) -> None:
    with pytest.raises(TimeoutError, match=r"no trial of trials ended within 2\.0 s"):
        run_trials([{"n": n} for n in range(3)], stall, ResultStore(tmp_path / "r.jsonl"), jobs=2, progress=False,
                   wait_s=2.0)


def test_the_catalogue_and_tree_errors_survive_pickling() -> None:
    import pickle

    from domain.catalogue.loader import CatalogueError
    from skills.results import SkillPlanningError, SkillStatus
    from trees.loader import TreeFileError

    for error in (CatalogueError("shoes/clog.yaml", "(file)", "no such shoe file"),
                  SkillPlanningError(SkillStatus.PLANNING_FAILURE, "no motion"), TreeFileError([])):
        again = pickle.loads(pickle.dumps(error))
        assert type(again) is type(error) and str(again) == str(error)
