"""Run benchmark trials, in parallel processes, saving each result as it arrives."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from typing import Any

from tqdm import tqdm

from cell.bench.store import ResultStore

TrialFn = Callable[[dict[str, Any]], dict[str, Any]]


TRIAL_WAIT_S = 900.0
"""Hang guard: the longest the run waits for the next trial of its pool (a trial takes seconds)."""


class TrialError(RuntimeError):
    """A trial raised in a worker: the text names the trial's spec and the error (type and message)."""


def run_trials(specs: Sequence[dict[str, Any]], trial: TrialFn, store: ResultStore, jobs: int = 1,
               desc: str = "trials", progress: bool = True, wait_s: float = TRIAL_WAIT_S) -> int:
    """Run every spec not yet in ``store``; returns how many ran now.

    ``trial`` must be a module-level function (it is pickled into worker processes when jobs > 1).
    Workers are spawned, not forked, so no zenoh session or torch thread pool is shared by accident.
    A trial that raises ends the run with TrialError (the results so far are kept: a rerun resumes);
    no trial arriving within ``wait_s`` ends it with TimeoutError. Either way the pool is terminated.
    """
    todo = [s for s in specs if not store.done(s)]
    if not todo:
        return 0
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc=desc, disable=not progress,
               unit="trial", dynamic_ncols=True)
    call = _Call(trial)
    try:
        if jobs <= 1:
            for spec in todo:
                store.add(*_checked(call(spec)))
                bar.update()
        else:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(processes=jobs) as pool:  # leaving the block terminates the workers
                arrivals = pool.imap_unordered(call, todo)
                for _ in todo:
                    try:
                        outcome = arrivals.next(timeout=wait_s)
                    except multiprocessing.TimeoutError:
                        raise TimeoutError(f"no trial of {desc} ended within {wait_s} s: a worker hangs") from None
                    store.add(*_checked(outcome))
                    bar.update()
    finally:
        bar.close()
    return len(todo)


_Outcome = tuple[dict[str, Any], dict[str, Any] | None, str | None]


def _checked(outcome: _Outcome) -> tuple[dict[str, Any], dict[str, Any]]:
    spec, result, error = outcome
    if error is not None or result is None:
        raise TrialError(f"trial {spec} failed: {error}")
    return spec, result


class _Call:
    """Picklable wrapper: (spec, result, None), or (spec, None, the error as text) when the trial raised.

    The error goes back as text because an exception that does not survive pickling would leave the
    pool waiting for a result that never comes.
    """

    def __init__(self, trial: TrialFn) -> None:
        self.trial = trial

    def __call__(self, spec: dict[str, Any]) -> _Outcome:
        try:
            return spec, self.trial(spec), None
        except Exception as exc:
            return spec, None, f"{type(exc).__name__}: {exc}"
