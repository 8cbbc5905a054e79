"""Wilson intervals against published values (Newcombe 1998, Table I; Agresti & Coull 1998)."""

import math

import pytest

from cell.bench.stats import goal_verdict, percentile, wilson_interval


@pytest.mark.parametrize(("successes", "trials", "low", "high"), [
    (81, 263, 0.2553, 0.3662),  # Newcombe 1998, example (a)
    (15, 148, 0.0624, 0.1605),  # example (b)
    (0, 20, 0.0, 0.1611),       # example (c)
    (1, 29, 0.0061, 0.1718),    # example (d)
])
def test_wilson_matches_published_intervals(successes: int, trials: int, low: float, high: float) -> None:
    lo, hi = wilson_interval(successes, trials)
    assert lo == pytest.approx(low, abs=5e-4)
    assert hi == pytest.approx(high, abs=5e-4)


def test_wilson_all_successes_stays_below_one_but_near() -> None:
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0
    assert lo == pytest.approx(0.8389, abs=5e-4)


def test_wilson_rejects_impossible_counts() -> None:
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match="trials"):
        wilson_interval(0, 0)


def test_percentile_interpolates() -> None:
    assert percentile([1.0, 2.0, 3.0, 4.0], 50) == 2.5
    assert percentile([5.0], 95) == 5.0
    assert math.isnan(percentile([], 50))


@pytest.mark.parametrize(("successes", "trials", "verdict"), [
    (2, 2, "not shown at n = 2"),  # 34-100 %: two packed pairs say little about a 99 % goal
    (380, 380, "not shown at n = 380"),  # lower bound 98.999 %
    (381, 381, "met"),  # the first all-success count whose lower bound reaches 99 %
    (90, 100, "not met"),  # upper bound 94.5 %
])
def test_a_goal_is_claimed_only_where_the_wilson_bound_shows_it(successes: int, trials: int, verdict: str) -> None:
    assert goal_verdict(successes, trials, 0.99) == verdict


def test_the_packing_report_says_not_shown_for_few_trials() -> None:
    from cell.commands.bench import _packing_goal

    def row(k: int, n: int) -> dict[str, object]:
        return {"mode": "closed_loop", "paper": 0.9, "combo": "top+side", "shoe": "sports", "trials": n,
                "success": k / n, "wilson95": wilson_interval(k, n)}

    assert "**not shown at n = 2**" in _packing_goal([row(2, 2)])
    assert "**not met in 1 of 2 cells**" in _packing_goal([row(2, 2), row(50, 100)])
    assert "**met**" in _packing_goal([row(400, 400)])
