"""Simulated participants: seeded, reproducible per-action labels for pilots, tests and benchmarks.

A simulated participant holds the study's M_H and expects the distance-minimizing expected plan
of each problem (READING.md's definition, `planner.distances.best_expected`). Watching a robot
plan, it judges step k explicable (1) when

1. the step's action (in the shared vocabulary of the mapping) occurs in that expected plan, and
2. with `require_applicable` (the default), M_H could take that action in the state the robot is
   in just before step k: a person does not expect an action their model of the robot forbids
   there (e.g. squeezing into a lane before the turn light is on).

Each participant then flips each judgement with probability `noise`, independently, from one
`random.Random(seed)` consumed in a fixed order (plans by id, participants by number, steps by
index): the same arguments always give the same labels. Condition 2 makes the labels depend on
the ORDER of actions, not only on which actions occur, as the paper's LeftLightOn example needs.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

from planner.distances import LinkMode
from planner.features import LabelRow, plan_features
from planner.grounding import ground_pair
from planner.mapping import ActionMapping
from planner.task import Task

if TYPE_CHECKING:
    from planner.pddl.model import Domain
    from planner.study import Study

__all__ = ["judge_steps", "simulate_labels"]

Split = Literal["train", "test", "all"]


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
                    time_limit: float | None = None, require_applicable: bool = True) -> list[LabelRow]:
    """LABELS.csv rows of `participants` simulated participants labelling every candidate plan of
    the problems in `split` (against the M_H `human`, default the study's own)."""
    if participants < 1:
        raise ValueError(f"need at least one participant, got {participants}")
    if not 0.0 <= noise <= 1.0:
        raise ValueError(f"noise is a probability, got {noise}")
    splits = {p.name: p.split for p in study.problems}
    plans = sorted((p for p in study.plans if split == "all" or splits.get(p.problem) == split),
                   key=lambda p: p.id)
    features = plan_features(study, [p.id for p in plans], human=human, limit=limit,
                             time_limit=time_limit, links=LinkMode.NGUYEN)
    from planner.study import mapping_for

    human_domain = study.human if human is None else human
    mapping = mapping_for(study.mapping, human_domain)
    problems = {p.name: p for p in study.problems}
    tasks: dict[str, tuple[Task, Task]] = {}
    rng = random.Random(seed)
    rows: list[LabelRow] = []
    width = len(str(participants))
    for plan in plans:
        if plan.problem not in tasks:
            tasks[plan.problem] = ground_pair(study.robot, human_domain, problems[plan.problem].problem)
        robot_task, human_task = tasks[plan.problem]
        truth = judge_steps(robot_task, human_task, plan.steps, features[plan.id].expected_plan,
                            mapping, require_applicable=require_applicable)
        for who in range(1, participants + 1):
            participant = f"sim-{who:0{width}d}"
            for k, (step, label) in enumerate(zip(plan.steps, truth), start=1):
                if rng.random() < noise:
                    label = 1 - label
                rows.append(LabelRow(plan.problem, plan.id, participant, k, step, label))
    return rows
