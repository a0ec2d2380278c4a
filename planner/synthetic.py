"""Simulated participants: seeded, reproducible per-action labels for pilots, tests and benchmarks.

A simulated participant holds an M_H and judges each step k of a robot plan, in the state s the
robot is in just before it, by one of two criteria:

- `"expected"` (default): the step's action (in the shared vocabulary of the mapping) occurs in
  the distance-minimizing expected plan of the problem (READING.md's definition,
  `planner.distances.best_expected`), and, with `require_applicable` (default), M_H could take
  that action in s: a person does not expect an action their model forbids there (e.g. squeezing
  into a lane before the turn light is on). This makes labels depend on the ORDER of actions, not
  only on which occur, as the paper's LeftLightOn example needs.
- `"optimal"`: a rational observer. The action is explicable iff M_H can take it in s and it
  starts a cost-optimal M_H continuation to the goal: h*(s) = c_H(a) + h*(a_H(s)), h* the optimal
  M_H cost-to-go (A*, cached per state; a state from which M_H cannot reach the goal makes every
  action inexplicable). This also catches actions M_H allows but finds wasteful (carrying a cup
  with a device when M_H makes that dearer), which the first criterion cannot see when the
  expected plan uses the same ground actions elsewhere.

Each participant then flips each judgement with probability `noise`, independently, from one
`random.Random(seed)` consumed in a fixed order (plans by id, participants by number, steps by
index): the same arguments always give the same labels.

M_H's ground actions are those grounding kept (relaxed-reachable from the initial state in M_H);
an M_H action outside that set counts as not applicable.
"""

from __future__ import annotations

import dataclasses
import random
from collections.abc import Sequence
from typing import Literal

from planner.distances import LinkMode
from planner.features import LabelRow, plan_features
from planner.grounding import ground_pair
from planner.mapping import ActionMapping
from planner.pddl.model import Domain
from planner.study import Study
from planner.task import Task

__all__ = ["CostToGo", "judge_optimal", "judge_steps", "simulate_labels"]

Split = Literal["train", "test", "all"]
Criterion = Literal["expected", "optimal"]


class CostToGo:
    """h*(s) of a task: the optimal cost from state s to the goal, None when there is no plan.

    One A* per distinct state, cached; `time_limit` (seconds) bounds each A* and a timeout raises
    `FeaturesTimeout` rather than guessing.
    """

    def __init__(self, task: Task, time_limit: float | None = None) -> None:
        self.task = task
        self.time_limit = time_limit
        self._cache: dict[int, int | None] = {}

    def __call__(self, state: int) -> int | None:
        if state in self._cache:
            return self._cache[state]
        from planner.features import FeaturesTimeout
        from planner.search import optimal_plan

        result = optimal_plan(dataclasses.replace(self.task, init=state), time_limit=self.time_limit)
        if result.status == "solved":
            value: int | None = result.cost
        elif result.status == "unsolvable":
            value = None
        else:
            raise FeaturesTimeout(f"out of time computing the M_H cost-to-go of a state of "
                                  f"'{self.task.problem.name}'")
        self._cache[state] = value
        return value


def judge_optimal(robot_task: Task, human_task: Task, steps: Sequence[str], mapping: ActionMapping,
                  cost_to_go: CostToGo | None = None) -> list[int]:
    """The noise-free judgement of each step by the `"optimal"` criterion (module docstring)."""
    h = cost_to_go if cost_to_go is not None else CostToGo(human_task)
    state = robot_task.init
    out = []
    for step in steps:
        action = robot_task.action(step)
        if action is None or not action.applicable(state):
            raise ValueError(f"'{step}' is not executable in the robot model here")
        human_action = human_task.action(mapping.canonical_robot(step))
        ok = False
        if human_action is not None and human_action.applicable(state):
            here, there = h(state), h(human_action.apply(state))
            ok = here is not None and there is not None and here == human_action.cost + there
        out.append(int(ok))
        state = action.apply(state)
    return out


def judge_steps(robot_task: Task, human_task: Task, steps: Sequence[str], expected_plan: Sequence[str],
                mapping: ActionMapping, *, require_applicable: bool = True) -> list[int]:
    """The noise-free judgement of each step of a robot plan (1 explicable, 0 not); see the module
    docstring. `robot_task` and `human_task` must share one atom numbering (`ground_pair`)."""
    expected = {mapping.canonical_human(s) for s in expected_plan}
    state = robot_task.init
    out = []
    for step in steps:
        action = robot_task.action(step)
        if action is None or not action.applicable(state):
            raise ValueError(f"'{step}' is not executable in the robot model here")
        name = mapping.canonical_robot(step)
        ok = name in expected
        if ok and require_applicable:
            human_action = human_task.action(name)
            ok = human_action is not None and human_action.applicable(state)
        out.append(int(ok))
        state = action.apply(state)
    return out


def simulate_labels(study: Study, *, participants: int = 4, seed: int = 0, noise: float = 0.1,
                    split: Split = "train", human: Domain | None = None, limit: int = 1000,
                    time_limit: float | None = None, require_applicable: bool = True,
                    criterion: Criterion = "expected") -> list[LabelRow]:
    """LABELS.csv rows of `participants` simulated participants labelling every candidate plan of
    the problems in `split` (against the M_H `human`, default the study's own), judging by
    `criterion` (module docstring)."""
    if criterion not in ("expected", "optimal"):
        raise ValueError(f"criterion is 'expected' or 'optimal', got {criterion!r}")
    if participants < 1:
        raise ValueError(f"need at least one participant, got {participants}")
    if not 0.0 <= noise <= 1.0:
        raise ValueError(f"noise is a probability, got {noise}")
    splits = {p.name: p.split for p in study.problems}
    plans = sorted((p for p in study.plans if split == "all" or splits.get(p.problem) == split),
                   key=lambda p: p.id)
    features = (plan_features(study, [p.id for p in plans], human=human, limit=limit,
                              time_limit=time_limit, links=LinkMode.NGUYEN)
                if criterion == "expected" else {})
    costs: dict[str, CostToGo] = {}

    human_domain = study.human if human is None else human
    mapping = study.mapping.for_human(human_domain)
    problems = {p.name: p for p in study.problems}
    tasks: dict[str, tuple[Task, Task]] = {}
    rng = random.Random(seed)
    rows: list[LabelRow] = []
    width = len(str(participants))
    for plan in plans:
        if plan.problem not in tasks:
            tasks[plan.problem] = ground_pair(study.robot, human_domain, problems[plan.problem].problem)
        robot_task, human_task = tasks[plan.problem]
        if criterion == "expected":
            truth = judge_steps(robot_task, human_task, plan.steps, features[plan.id].expected_plan,
                                mapping, require_applicable=require_applicable)
        else:
            h = costs.setdefault(plan.problem, CostToGo(human_task, time_limit))
            truth = judge_optimal(robot_task, human_task, plan.steps, mapping, h)
        for who in range(1, participants + 1):
            participant = f"sim-{who:0{width}d}"
            for k, (step, label) in enumerate(zip(plan.steps, truth), start=1):
                if rng.random() < noise:
                    label = 1 - label
                rows.append(LabelRow(plan.problem, plan.id, participant, k, step, label))
    return rows
