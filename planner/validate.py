"""Simulate a plan from the initial state and say exactly where and why it fails."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planner.grounding import instantiate
from planner.plans import normalize_step
from planner.task import Task, iter_bits


@dataclass(frozen=True, slots=True)
class Validation:
    """The outcome of running a plan. `states[k]` is the state after step k (`states[0]` = init);
    on failure the states stop at the last state reached."""

    valid: bool
    steps: tuple[str, ...]
    states: tuple[int, ...]
    cost: int
    failed_step: int | None = None
    failed_atoms: tuple[str, ...] = ()
    unknown_action: str | None = None
    goal_reached: bool = False
    unsatisfied_goals: tuple[str, ...] = ()

    @property
    def message(self) -> str:
        if self.valid:
            return f"Plan valid: {len(self.steps)} step(s), cost {self.cost}"
        if self.failed_step is not None:
            step = self.steps[self.failed_step - 1]
            if self.unknown_action:
                return f"step {self.failed_step} ({step}): {self.unknown_action}"
            return (f"step {self.failed_step} ({step}): precondition not satisfied: "
                    + ", ".join(self.failed_atoms))
        return "goal not reached: " + ", ".join(self.unsatisfied_goals)


def validate(task: Task, steps: Sequence[str]) -> Validation:
    """Run `steps` (ground actions as "name arg ...") in `task`; see `Validation`."""
    names = tuple(normalize_step(s) for s in steps)
    state = task.init
    states = [state]
    cost = 0
    for k, name in enumerate(names, start=1):
        action = task.action(name)
        if action is None:
            schema, *args = name.split()
            pos, neg, fault = instantiate(task.domain, task.problem, schema, tuple(args))
            if fault is not None:
                return Validation(False, names, tuple(states), cost, k, (), fault)
            failed = [a for a in pos if not _holds(task, state, a)]
            failed += [f"(not {a})" for a in neg if _holds(task, state, a)]
            # A well-typed action outside the reachable set cannot have all its preconditions true.
            return Validation(False, names, tuple(states), cost, k, tuple(failed) or ("(unreachable)",))
        if not action.applicable(state):
            missing = action.pre_pos & ~state
            present = action.pre_neg & state
            failed = [task.atoms[i] for i in iter_bits(missing)]
            failed += [f"(not {task.atoms[i]})" for i in iter_bits(present)]
            return Validation(False, names, tuple(states), cost, k, tuple(failed))
        state = action.apply(state)
        cost += action.cost
        states.append(state)
    unsatisfied = [task.atoms[i] for i in iter_bits(task.goal_pos & ~state)]
    unsatisfied += [f"(not {task.atoms[i]})" for i in iter_bits(task.goal_neg & state)]
    goal = not unsatisfied
    return Validation(goal, names, tuple(states), cost, None, (), None, goal, tuple(unsatisfied))


def _holds(task: Task, state: int, atom: str) -> bool:
    i = task.atom_index.get(atom)
    return i is not None and bool(state >> i & 1)
