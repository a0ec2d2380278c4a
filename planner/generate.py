"""Study-aware generation: per test problem, the most explicable plan within a sensible cost bound.

For one problem, given M_R, the current M_H (a human-model version), the study's mapping and a
trained model, `generate_problem`:

1. enumerates E(P_H) and computes the *explicable cost* as `planner.study_check` does (the
   cheapest robot plan that reads as an expected plan), and the optimal robot cost;
2. picks the cost bound: by default max(optimal, explicable cost) + `margin`, so the plan people
   expect is always inside it (a fixed "optimal + 4" misses it on 5 of the 8 delivery test
   problems and silently reports the optimal plan as best); a bound given by hand below the
   explicable cost is used but produces a warning;
3. runs reconciliation search (`planner.reconcile`), keeping every candidate it streams, so a
   cancelled or budget-cut search still has what it found;
4. scores Fast Downward's cost-optimal robot plan the same way (the paper's comparison plan);
5. picks the default plan: the most explicable one, except that within `tolerance` of the best
   score the cheaper plan wins (a cost-11 plan is not chosen over a cost-7 one for +0.005).

Everything here is pure: the caller (a job, the CLI) passes the models and the problem text.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from planner.errors import PlannerError
from planner.generation_defaults import DEFAULT_MARGIN, DEFAULT_TIME_LIMIT, DEFAULT_TOLERANCE
from planner.grounding import ground_pair
from planner.mapping import ActionMapping
from planner.pddl.model import Domain, Problem
from planner.reconcile import (
    Candidate,
    PlanScore,
    ReconcileBudget,
    SearchInput,
    expected_plans,
    reconcile,
    score_plan,
)
from planner.search import optimal_plan
from planner.study_check import explicable_cost

#: Candidates kept per problem in the result (best first); the curve keeps every solution.
DEFAULT_KEEP = 25
#: At most this many points of the score-by-solution-number curve are kept (evenly thinned).
CURVE_POINTS = 2000


@dataclass(frozen=True)
class GenerateSettings:
    """How generation searches; every field has the default a study uses unless it says otherwise."""

    margin: int = DEFAULT_MARGIN
    max_cost: int | None = None          # a bound given by hand (checked against the explicable cost)
    tolerance: float = DEFAULT_TOLERANCE
    time_limit: float | None = DEFAULT_TIME_LIMIT   # seconds of search per problem; None: no limit
    max_nodes: int | None = 1_000_000
    max_solutions: int | None = 10_000
    expected_limit: int = 1000
    keep: int = DEFAULT_KEEP
    fast_downward: bool = True           # False: the built-in A* gives the optimal plan

    def __post_init__(self) -> None:
        if self.margin < 0:
            raise PlannerError(f"margin must be non-negative, got {self.margin}")
        if not 0 <= self.tolerance < 1:
            raise PlannerError(f"tolerance must be in [0, 1), got {self.tolerance}")
        if self.max_cost is not None and self.max_cost < 0:
            raise PlannerError(f"max_cost must be non-negative, got {self.max_cost}")


@dataclass(frozen=True)
class ScoredPlan:
    """A plan with its cost, predicted score, distances and the expected plan it is closest to."""

    plan: tuple[str, ...]
    cost: int
    score: float
    action: float
    causal_link: float
    state_sequence: float
    closest_expected: tuple[str, ...]
    solution: int | None = None          # order found by the search (1-based); None: not searched

    @classmethod
    def of(cls, scored: PlanScore, expected: Sequence[Sequence[str]], solution: int | None = None) -> ScoredPlan:
        d = scored.distances
        return cls(tuple(scored.plan), scored.cost, float(scored.score), d.action, d.causal_link,
                   d.state_sequence, tuple(expected[scored.expected_index]), solution)

    def as_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["plan"] = list(self.plan)
        out["closest_expected"] = list(self.closest_expected)
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ScoredPlan:
        return cls(tuple(d["plan"]), int(d["cost"]), float(d["score"]), float(d["action"]),
                   float(d["causal_link"]), float(d["state_sequence"]), tuple(d["closest_expected"]),
                   d.get("solution"))


@dataclass(frozen=True)
class ProblemGeneration:
    """What generation found for one test problem."""

    problem: str
    status: str                          # reconcile's status, or "cancelled"
    max_cost: int
    optimal_cost: int | None
    explicable_cost: int | None
    expected_count: int
    expected_complete: bool
    candidates: tuple[ScoredPlan, ...]   # best first (score desc, cost asc, found first), at most `keep`
    solutions: int                       # candidates the search found in all
    curve: tuple[tuple[int, float, float], ...]   # (solution number, score, best so far)
    optimal: ScoredPlan | None
    optimal_source: str                  # "fast-downward" or "builtin"
    pick: ScoredPlan | None
    warnings: tuple[str, ...] = ()
    nodes: int = 0
    seconds: float = 0.0

    @property
    def pick_is_optimal(self) -> bool:
        return self.pick is not None and self.optimal is not None and self.pick.plan == self.optimal.plan

    def as_json(self) -> dict[str, Any]:
        return {
            "problem": self.problem, "status": self.status, "max_cost": self.max_cost,
            "optimal_cost": self.optimal_cost, "explicable_cost": self.explicable_cost,
            "expected_count": self.expected_count, "expected_complete": self.expected_complete,
            "candidates": [c.as_json() for c in self.candidates], "solutions": self.solutions,
            "curve": [list(p) for p in self.curve],
            "optimal": None if self.optimal is None else self.optimal.as_json(),
            "optimal_source": self.optimal_source,
            "pick": None if self.pick is None else self.pick.as_json(),
            "pick_is_optimal": self.pick_is_optimal, "warnings": list(self.warnings),
            "nodes": self.nodes, "seconds": self.seconds,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ProblemGeneration:
        opt = d.get("optimal")
        pick = d.get("pick")
        return cls(d["problem"], d["status"], int(d["max_cost"]), d.get("optimal_cost"), d.get("explicable_cost"),
                   int(d["expected_count"]), bool(d["expected_complete"]),
                   tuple(ScoredPlan.from_json(c) for c in d["candidates"]), int(d["solutions"]),
                   tuple((int(a), float(b), float(c)) for a, b, c in d["curve"]),
                   None if opt is None else ScoredPlan.from_json(opt), d.get("optimal_source", "builtin"),
                   None if pick is None else ScoredPlan.from_json(pick), tuple(d.get("warnings", ())),
                   int(d.get("nodes", 0)), float(d.get("seconds", 0.0)))


def choose(plans: Sequence[ScoredPlan], tolerance: float = DEFAULT_TOLERANCE) -> ScoredPlan | None:
    """The default pick: among plans scoring within `tolerance` of the best, the cheapest (then the
    higher score, then the one found first)."""
    if not plans:
        return None
    best = max(p.score for p in plans)
    close = [p for p in plans if p.score >= best - tolerance]
    order = {id(p): i for i, p in enumerate(plans)}
    return min(close, key=lambda p: (p.cost, -p.score, order[id(p)]))


def cost_bound(optimal: int | None, explicable: int | None, settings: GenerateSettings,
               problem: str) -> tuple[int, list[str]]:
    """The bound to search under, and warnings about a bound given by hand."""
    floor = max(c for c in (optimal, explicable, 0) if c is not None)
    warnings: list[str] = []
    if settings.max_cost is None:
        return floor + settings.margin, warnings
    if explicable is not None and settings.max_cost < explicable:
        warnings.append(f"{problem}: cost bound {settings.max_cost} is below the explicable cost {explicable}: "
                        "the plan people expect cannot be found (default bound: "
                        f"{floor + settings.margin})")
    elif optimal is not None and settings.max_cost < optimal:
        warnings.append(f"{problem}: cost bound {settings.max_cost} is below the optimal cost {optimal}: "
                        "no plan can be found")
    return settings.max_cost, warnings


def generate_problem(name: str, robot: Domain, human: Domain, mapping: ActionMapping, problem: Problem,
                     estimator: object, *, robot_text: str, problem_text: str,
                     settings: GenerateSettings = GenerateSettings(),
                     progress: Callable[[float, str], None] | None = None,
                     interruptible: Callable[[], AbstractContextManager[None]] = nullcontext,
                     ) -> ProblemGeneration:
    """Generate for one problem (see the module docstring). `interruptible()` wraps the search
    (a job's cancel interrupts it there, with `JobCancelled`, a BaseException: the candidates
    found so far are returned with status "cancelled")."""
    from planner.compiled_model import compile_model

    say = progress or (lambda _f, _t: None)
    say(0.02, "expected plans")
    robot_task, human_task = ground_pair(robot, human, problem)
    mapping = mapping.for_human(human)
    plans, complete = expected_plans(human_task, limit=settings.expected_limit, time_limit=settings.time_limit)
    search_input = SearchInput(robot_task, human_task, compile_model(estimator), plans, mapping, complete)
    say(0.08, "optimal robot plan")
    optimal_steps, optimal_cost, source = _optimal(robot_task, robot_text, problem_text, settings)
    explicable = explicable_cost(robot_task, mapping, plans)
    bound, warnings = cost_bound(optimal_cost, explicable, settings, name)
    found: list[Candidate] = []
    streamed: list[Candidate] = []

    def improved(c: Candidate) -> None:
        streamed.append(c)
        say(0.1 + 0.85 * min(1.0, c.seconds / (settings.time_limit or 60.0)),
            f"score {c.score:.3f} at cost {c.cost} ({c.nodes} nodes)")

    say(0.1, f"reconciliation search, cost <= {bound}")
    budget = ReconcileBudget(max_nodes=settings.max_nodes, time_limit=settings.time_limit,
                             max_solutions=settings.max_solutions)
    status, nodes, seconds = "complete", 0, 0.0
    try:
        with interruptible():
            result = reconcile(search_input, max_cost=bound, budget=budget, on_improvement=improved)
        found = list(result.candidates)
        status, nodes, seconds = result.status, result.nodes, result.seconds
    except Exception:
        raise
    except BaseException:  # a cancel (JobCancelled, Ctrl-C): keep the improvements streamed so far
        found = list(streamed)
        status = "cancelled"
        nodes = found[-1].nodes if found else 0
        seconds = found[-1].seconds if found else 0.0
    by_discovery = sorted(found, key=lambda c: c.nodes)
    numbered = {id(c): i for i, c in enumerate(by_discovery, start=1)}
    scored = [ScoredPlan.of(c, plans, numbered[id(c)]) for c in found]
    optimal = None
    if optimal_steps is not None:
        optimal = ScoredPlan.of(score_plan(search_input, optimal_steps), plans)
    pool = scored + ([optimal] if optimal is not None else [])
    pick = choose(pool, settings.tolerance)
    ranked = sorted(scored, key=lambda p: (-p.score, p.cost, p.solution or 0))
    say(1.0, f"picked score {pick.score:.3f} at cost {pick.cost}" if pick else "no plan found")
    return ProblemGeneration(
        problem=name, status=status, max_cost=bound, optimal_cost=optimal_cost, explicable_cost=explicable,
        expected_count=len(plans), expected_complete=complete, candidates=tuple(ranked[:settings.keep]),
        solutions=len(found), curve=curve(by_discovery), optimal=optimal, optimal_source=source, pick=pick,
        warnings=tuple(warnings), nodes=nodes, seconds=seconds)


def curve(by_discovery: Sequence[PlanScore | Candidate]) -> tuple[tuple[int, float, float], ...]:
    """The score of each solution in the order found and the best so far (the paper's Figure 5),
    thinned evenly to at most `CURVE_POINTS` points (the first and last always kept)."""
    points: list[tuple[int, float, float]] = []
    best = float("-inf")
    for i, c in enumerate(by_discovery, start=1):
        best = max(best, c.score)
        points.append((i, float(c.score), float(best)))
    if len(points) <= CURVE_POINTS:
        return tuple(points)
    step = (len(points) - 1) / (CURVE_POINTS - 1)
    return tuple(points[round(k * step)] for k in range(CURVE_POINTS))


def _optimal(robot_task: Any, robot_text: str, problem_text: str,
             settings: GenerateSettings) -> tuple[tuple[str, ...] | None, int | None, str]:
    """The cost-optimal robot plan: Fast Downward's (the paper's comparison), else the built-in A*'s."""
    if settings.fast_downward:
        from planner.fast_downward import solve

        try:
            with tempfile.TemporaryDirectory(prefix="explicable-gen-") as tmp:
                domain_path, problem_path = Path(tmp) / "domain.pddl", Path(tmp) / "problem.pddl"
                domain_path.write_text(robot_text, encoding="utf-8")
                problem_path.write_text(problem_text, encoding="utf-8")
                fd = solve(domain_path, problem_path, time_limit=settings.time_limit or 60.0, check_input=False)
            if fd.status == "solved" and fd.plan is not None:
                steps = tuple(_normal(s) for s in fd.plan)
                if all(s in robot_task.action_index for s in steps):
                    return steps, fd.cost, "fast-downward"
        except PlannerError:
            pass  # the built-in planner is as optimal; the result says which one answered
    found = optimal_plan(robot_task, time_limit=settings.time_limit)
    if found.status != "solved" or found.plan is None:
        return None, None, "builtin"
    return tuple(found.plan), found.cost, "builtin"


def _normal(step: str) -> str:
    from planner.plans import normalize_step

    return normalize_step(step)
