"""The paper's test-phase comparison: explicable against optimal plans, from test-phase labels.

Per test problem (Figures 6 to 9 of the paper): the mean explicability score participants gave
the explicable plan and the optimal plan, each with a 95% confidence interval (Student's t on
the per-participant plan scores, cut to the scores' range [0, 1]: with two or three labels a plan
the t interval reaches far outside it, and the mean cannot lie there) and the number of
participants, and each plan's cost. Where the
explicable plan is the optimal plan it was shown once and both rows carry the same scores.

Across problems: a paired Wilcoxon signed-rank test (scipy, two-sided) on the per-problem mean
scores; problems whose two plans score the same (identical plans) carry no sign and are left out
by its "wilcox" zero method, as the test prescribes. The effect size is the matched-pairs
rank-biserial correlation r = (R+ - R-) / (R+ + R-) (1: every problem favours the explicable
plan). The cost paid for explicability is the explicable plans' extra cost over the optimal ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from planner.errors import PlannerError

#: A plan's explicability score is the share of its actions labelled explicable.
SCORE_RANGE = (0.0, 1.0)


@dataclass(frozen=True)
class PlanOutcome:
    """One plan of one problem: its cost and the scores participants gave it."""

    plan_id: str
    cost: int
    scores: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.scores)

    @property
    def mean(self) -> float | None:
        return sum(self.scores) / len(self.scores) if self.scores else None

    @property
    def ci95(self) -> tuple[float, float] | None:
        """Student's t interval of the mean within [0, 1]; None below two scores (no spread to estimate)."""
        return mean_ci(self.scores, bounds=SCORE_RANGE)

    def as_json(self) -> dict[str, Any]:
        ci = self.ci95
        return {"plan_id": self.plan_id, "cost": self.cost, "score": self.mean, "n": self.n,
                "ci95": None if ci is None else [ci[0], ci[1]]}


@dataclass(frozen=True)
class ProblemOutcome:
    problem: str
    explicable: PlanOutcome
    optimal: PlanOutcome

    @property
    def same_plan(self) -> bool:
        return self.explicable.plan_id == self.optimal.plan_id

    @property
    def difference(self) -> float | None:
        a, b = self.explicable.mean, self.optimal.mean
        return None if a is None or b is None else a - b

    def as_json(self) -> dict[str, Any]:
        return {"problem": self.problem, "same_plan": self.same_plan, "explicable": self.explicable.as_json(),
                "optimal": self.optimal.as_json(), "difference": self.difference,
                "cost_paid": self.explicable.cost - self.optimal.cost}


@dataclass(frozen=True)
class Comparison:
    """The across-problem test."""

    pairs: int                       # problems with both means
    nonzero: int                     # of them, with a non-zero difference (what the test ranks)
    statistic: float | None          # scipy's W (the smaller signed-rank sum, two-sided)
    p_value: float | None
    rank_biserial: float | None
    mean_difference: float | None
    favour_explicable: int
    cost_paid_total: int
    cost_paid_mean: float | None
    cost_paid_relative: float | None  # extra cost over the optimal plans' total cost
    note: str = ""

    def as_json(self) -> dict[str, Any]:
        return {"pairs": self.pairs, "nonzero": self.nonzero, "statistic": self.statistic,
                "p_value": self.p_value, "effect_size": self.rank_biserial,
                "effect_size_measure": "matched-pairs rank-biserial correlation",
                "mean_difference": self.mean_difference, "favour_explicable": self.favour_explicable,
                "cost_paid": {"total": self.cost_paid_total, "mean": self.cost_paid_mean,
                              "relative": self.cost_paid_relative}, "note": self.note}


@dataclass(frozen=True)
class Results:
    problems: tuple[ProblemOutcome, ...]
    comparison: Comparison

    def as_json(self) -> dict[str, Any]:
        return {"problems": [p.as_json() for p in self.problems], "wilcoxon": {
            "statistic": self.comparison.statistic, "p_value": self.comparison.p_value},
            "comparison": self.comparison.as_json()}


def mean_ci(scores: Sequence[float], level: float = 0.95,
            bounds: tuple[float, float] | None = None) -> tuple[float, float] | None:
    """The t-interval of the mean of `scores` at `level`; None for fewer than two values.

    With `bounds`, the interval is intersected with the range the mean can take: the mean of
    scores in [0, 1] lies in [0, 1], so the cut interval covers it exactly as often as the
    uncut one does, and it no longer shows values no plan can score."""
    from scipy import stats

    n = len(scores)
    if n < 2:
        return None
    mean = sum(scores) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in scores) / (n - 1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    if bounds is None:
        return (mean - half, mean + half)
    return (max(bounds[0], mean - half), min(bounds[1], mean + half))


def rank_biserial(differences: Sequence[float]) -> float | None:
    """(R+ - R-) / (R+ + R-) over the non-zero differences, ranks of |d| with ties averaged."""
    from scipy.stats import rankdata

    nonzero = [d for d in differences if d != 0]
    if not nonzero:
        return None
    ranks = rankdata([abs(d) for d in nonzero])
    plus = sum(r for r, d in zip(ranks, nonzero) if d > 0)
    minus = sum(r for r, d in zip(ranks, nonzero) if d < 0)
    return float((plus - minus) / (plus + minus))


def compare(problems: Sequence[ProblemOutcome]) -> Results:
    """Per-problem outcomes and the across-problem comparison (see the module docstring)."""
    from scipy.stats import wilcoxon

    names = [p.problem for p in problems]
    if len(set(names)) != len(names):
        raise PlannerError("each test problem may appear once in a comparison")
    paired = [p for p in problems if p.difference is not None]
    diffs = [p.difference for p in paired if p.difference is not None]
    nonzero = [d for d in diffs if d != 0]
    statistic = p_value = None
    note = ""
    if nonzero:
        test = wilcoxon([p.explicable.mean for p in paired], [p.optimal.mean for p in paired],
                        zero_method="wilcox", alternative="two-sided")
        statistic, p_value = float(test.statistic), float(test.pvalue)
        if len(nonzero) < 6:
            note = (f"only {len(nonzero)} problem(s) with differing scores: the test cannot reach p < 0.05 "
                    "with fewer than 6")
    else:
        note = "no problem with differing scores: nothing to test"
    extra = [p.explicable.cost - p.optimal.cost for p in problems]
    optimal_total = sum(p.optimal.cost for p in problems)
    comparison = Comparison(
        pairs=len(paired), nonzero=len(nonzero), statistic=statistic, p_value=p_value,
        rank_biserial=rank_biserial(diffs), mean_difference=sum(diffs) / len(diffs) if diffs else None,
        favour_explicable=sum(1 for d in diffs if d > 0), cost_paid_total=sum(extra),
        cost_paid_mean=sum(extra) / len(extra) if extra else None,
        cost_paid_relative=sum(extra) / optimal_total if optimal_total else None, note=note)
    return Results(tuple(problems), comparison)
