"""planner.results: per-problem means with t intervals, the paired Wilcoxon test, the
rank-biserial effect size and the cost paid, checked against direct computations."""

from __future__ import annotations

import math

import pytest
from scipy import stats

from planner.results import PlanOutcome, ProblemOutcome, compare, mean_ci, rank_biserial


def test_mean_ci_is_the_student_t_interval() -> None:
    scores = [0.5, 0.75, 1.0, 0.25]
    lo, hi = mean_ci(scores)  # type: ignore[misc]
    expected = stats.t.interval(0.95, 3, loc=0.625, scale=stats.sem(scores))
    assert (lo, hi) == pytest.approx(expected)
    assert mean_ci([0.5]) is None


def test_a_plans_interval_stays_within_the_scores_range() -> None:
    """Two or three labels a plan give t intervals far outside [0, 1] (0.286 [-1.529, 2.101] was
    shown on the results page); a plan's interval is cut to [0, 1] and keeps its inner ends."""
    wide = PlanOutcome("p", cost=3, scores=(0.0, 0.571))
    assert mean_ci(wide.scores)[0] < 0 < 1 < mean_ci(wide.scores)[1]  # type: ignore[index]
    assert wide.ci95 == (0.0, 1.0)
    high = PlanOutcome("q", cost=3, scores=(0.9, 1.0, 1.0))
    t_lo, t_hi = mean_ci(high.scores)  # type: ignore[misc]
    assert t_hi > 1 and high.ci95 == (pytest.approx(t_lo), 1.0)
    narrow = PlanOutcome("r", cost=3, scores=(0.5, 0.6, 0.55, 0.5))
    assert narrow.ci95 == pytest.approx(mean_ci(narrow.scores))
    assert wide.as_json()["ci95"] == [0.0, 1.0]


def test_rank_biserial_is_one_when_every_difference_favours_the_first() -> None:
    assert rank_biserial([0.1, 0.2, 0.0]) == 1.0
    assert rank_biserial([0.1, -0.2]) == pytest.approx((1 - 2) / 3)
    assert rank_biserial([0.0]) is None


def test_compare_pairs_problem_means_and_leaves_identical_plans_out_of_the_test() -> None:
    problems = []
    for i in range(7):
        explicable = PlanOutcome(f"p{i}.x", 9 + i % 2, (0.8 + i / 100, 0.9, 1.0))
        optimal = PlanOutcome(f"p{i}.o", 7, (0.3, 0.4 + i / 50, 0.5))
        problems.append(ProblemOutcome(f"p{i}", explicable, optimal))
    same = PlanOutcome("q.both", 6, (0.7, 0.8))
    problems.append(ProblemOutcome("q", same, same))
    results = compare(problems)
    c = results.comparison
    x = [p.explicable.mean for p in problems]
    y = [p.optimal.mean for p in problems]
    direct = stats.wilcoxon(x, y, zero_method="wilcox")
    assert (c.statistic, c.p_value) == (pytest.approx(direct.statistic), pytest.approx(direct.pvalue))
    assert c.pairs == 8 and c.nonzero == 7 and c.favour_explicable == 7 and c.rank_biserial == 1.0
    assert c.cost_paid_total == sum(2 + i % 2 for i in range(7)) and c.cost_paid_relative == pytest.approx(
        c.cost_paid_total / (7 * 7 + 6))
    row = results.as_json()["problems"][-1]
    assert row["same_plan"] is True and row["difference"] == 0 and row["cost_paid"] == 0
    assert math.isclose(results.as_json()["problems"][0]["explicable"]["score"], 0.9)


def test_no_differing_problem_gives_no_test_and_says_why() -> None:
    same = PlanOutcome("q.both", 6, (0.7, 0.8))
    c = compare([ProblemOutcome("q", same, same)]).comparison
    assert c.statistic is None and c.p_value is None and "nothing to test" in c.note
