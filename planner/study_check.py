"""Check that a study shows something: per problem, how the robot's optimal plan compares with the
plans the human expects.

For every problem: the optimal M_R cost and plan, the optimal M_H cost and the expected plans
E(P_H) (every cost-optimal loopless M_H plan, up to a cap), whether the robot's optimal plan, in
the mapping's shared vocabulary, is one of them, and the *explicable cost*: the cheapest M_R plan
that reads as an expected plan. An explicable cost above the robot's optimal cost is the price
the robot pays to be understood; equal costs mean only the planner's tie-breaking decides whether
an optimal planner behaves explicably. A study in which the optimal plan is always expected shows
nothing, which is what `explicable study check` is for.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from planner.grounding import ground_pair
from planner.mapping import ActionMapping
from planner.pddl.model import Domain
from planner.search import all_optimal_plans, optimal_plan
from planner.study import Study, StudyProblem
from planner.task import GroundAction, Task

DEFAULT_PLAN_LIMIT = 1000


@dataclass(frozen=True)
class ProblemCheck:
    """One row of `explicable study check`. Costs are None when the search did not finish or the
    problem is unsolvable (`status` says which); `optimal_is_expected` is None when a capped E(P_H)
    leaves the answer open."""

    problem: str
    split: str
    status: str                          # "solved", "unsolvable" (in either model), "timeout"
    robot_cost: int | None
    human_cost: int | None
    expected_plans: int
    expected_complete: bool
    optimal_is_expected: bool | None
    explicable_cost: int | None          # cheapest M_R plan whose mapped steps are an expected plan
    plans_checked: int                   # shipped candidate plans of this problem (all validated)
    robot_plan: tuple[str, ...]
    seconds: float

    def as_json(self) -> dict[str, object]:
        return {
            "problem": self.problem, "split": self.split, "robot_cost": self.robot_cost,
            "human_cost": self.human_cost, "expected_plans": self.expected_plans,
            "optimal_is_expected": self.optimal_is_expected, "plans_checked": self.plans_checked,
            "expected_complete": self.expected_complete, "explicable_cost": self.explicable_cost,
            "status": self.status, "robot_plan": list(self.robot_plan),
        }


def check_study(study: Study, human: Domain, *, plan_limit: int = DEFAULT_PLAN_LIMIT,
                time_limit: float | None = 60.0) -> list[ProblemCheck]:
    """Check every problem of `study` against `human` (a version of its M_H), in study order."""
    mapping = study.mapping.for_human(human)
    return [check_problem(study, p, human, mapping, plan_limit=plan_limit, time_limit=time_limit)
            for p in study.problems]


def check_problem(study: Study, problem: StudyProblem, human: Domain, mapping: ActionMapping, *,
                  plan_limit: int = DEFAULT_PLAN_LIMIT, time_limit: float | None = 60.0) -> ProblemCheck:
    """One row; `time_limit` bounds each of the two searches."""
    started = time.perf_counter()
    robot_task, human_task = ground_pair(study.robot, human, problem.problem)
    robot = optimal_plan(robot_task, time_limit=time_limit)
    expected = all_optimal_plans(human_task, limit=plan_limit, time_limit=time_limit)
    plans_checked = len(study.plans_for(problem.name))
    if robot.status != "solved" or expected.cost is None:
        status = "timeout" if "timeout" in (robot.status, expected.status) else "unsolvable"
        return ProblemCheck(problem.name, problem.split, status, robot.cost, expected.cost,
                            len(expected.plans), expected.complete, None, None, plans_checked,
                            tuple(robot.plan or ()), time.perf_counter() - started)
    assert robot.plan is not None
    plan_set = set(expected.plans)
    mapped = tuple(mapping.canonical_robot(s) for s in robot.plan)
    is_expected: bool | None = mapped in plan_set
    if not is_expected and not expected.complete:
        is_expected = None
    explicable = explicable_cost(robot_task, mapping, expected.plans)
    return ProblemCheck(problem.name, problem.split, expected.status if expected.status == "timeout" else "solved",
                        robot.cost, expected.cost, len(expected.plans), expected.complete, is_expected,
                        explicable, plans_checked, tuple(robot.plan), time.perf_counter() - started)


def explicable_cost(robot_task: Task, mapping: ActionMapping,
                    expected_plans: Sequence[Sequence[str]]) -> int | None:
    """The least M_R cost of a robot plan whose steps, mapped, are one of `expected_plans`.

    Each expected step may stand for several robot actions (many-to-one mapping, or the robot's
    two definitions of one crossing); a depth-first search over those choices, pruned by the best
    cost found so far, finds the cheapest valid one. None: no expected plan is executable by the
    robot (its model forbids what people expect).
    """
    by_name: dict[str, list[GroundAction]] = {}
    for action in robot_task.actions:
        by_name.setdefault(mapping.canonical_robot(action.name), []).append(action)
    best: int | None = None

    def cheapest(steps: Sequence[str], i: int, state: int, cost: int) -> None:
        nonlocal best
        if best is not None and cost >= best:
            return
        if i == len(steps):
            if robot_task.is_goal(state):
                best = cost
            return
        for action in by_name.get(steps[i], ()):
            if action.applicable(state):
                cheapest(steps, i + 1, action.apply(state), cost + action.cost)

    for plan in expected_plans:
        cheapest(plan, 0, robot_task.init, 0)
    return best


@dataclass(frozen=True)
class StrandingAnswer:
    """An answer whose edits alone leave a problem without any plan in the base M_H: people who
    answer so expect nothing there, so the problem's labels cannot be measured against them
    (retraining leaves such problems out, generation cannot score plans for them)."""

    question: str
    option: str
    problem: str

    def as_json(self) -> dict[str, str]:
        return {"question": self.question, "option": self.option, "problem": self.problem}


def stranding_answers(study: Study, *, time_limit: float = 5.0) -> list[StrandingAnswer]:
    """Every (answer, problem) where the answer's edits, applied alone to the base M_H, make the
    problem provably unsolvable (A* with h^max; a search that runs out of time proves nothing and
    is not reported)."""
    from planner.edits import apply_edits

    found = []
    for question in study.questionnaire:
        for option in question.options:
            if not option.edits:
                continue
            human = apply_edits(study.human, option.edits)
            for problem in study.problems:
                _, human_task = ground_pair(study.robot, human, problem.problem)
                if optimal_plan(human_task, time_limit=time_limit, heuristic="hmax").status == "unsolvable":
                    found.append(StrandingAnswer(question.id, option.value, problem.name))
    return found
