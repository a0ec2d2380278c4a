"""Plan validation: the first failing step and atom, the goal, the cost, and agreement with two
independent validators (VAL and unified-planning) on valid and deliberately broken plans."""

from __future__ import annotations

import functools

import pytest
from ipc_benchmarks import IpcInstance, ipc_params
from planning_oracles import up_validate, val_validate

from planner.fast_downward import solve
from planner.grounding import ground
from planner.pddl import load_domain, load_problem, parse_domain, parse_problem
from planner.validate import validate

DOMAIN = """(define (domain door) (:requirements :strips :negative-preconditions :action-costs)
  (:predicates (in-a) (in-b) (open) (locked) (has-key))
  (:functions (total-cost) - number)
  (:action take-key :parameters () :precondition (and (in-a) (not (has-key))) :effect (has-key))
  (:action unlock :parameters () :precondition (and (has-key) (locked))
     :effect (and (not (locked)) (increase (total-cost) 2)))
  (:action open-door :parameters () :precondition (and (not (locked)) (not (open)))
     :effect (and (open) (increase (total-cost) 1)))
  (:action go :parameters () :precondition (and (in-a) (open))
     :effect (and (in-b) (not (in-a)) (increase (total-cost) 5))))
"""
PROBLEM = "(define (problem p) (:domain door) (:init (in-a) (locked)) (:goal (in-b)))"


@pytest.fixture(scope="module")
def door():
    d = parse_domain(DOMAIN, "door.pddl")
    return ground(d, parse_problem(PROBLEM, "p.pddl", d))


def test_a_valid_plan_reports_its_cost_and_states(door) -> None:
    v = validate(door, ["take-key", "unlock", "open-door", "go"])
    assert v.valid and v.goal_reached and v.cost == 8
    assert v.failed_step is None and v.unsatisfied_goals == ()
    assert len(v.states) == 5 and v.states[0] == door.init
    assert door.atom_names(v.states[-1]) == ["(has-key)", "(in-b)", "(open)"]
    assert v.message == "Plan valid: 4 step(s), cost 8"


def test_the_first_failing_step_and_its_atom_are_reported(door) -> None:
    v = validate(door, ["take-key", "open-door", "go"])
    assert not v.valid
    assert v.failed_step == 2 and v.failed_atoms == ("(not (locked))",)
    assert v.cost == 0 and len(v.states) == 2
    assert "step 2 (open-door)" in v.message and "(not (locked))" in v.message
    v = validate(door, ["unlock"])
    assert v.failed_step == 1 and v.failed_atoms == ("(has-key)",)


def test_a_plan_that_runs_but_misses_the_goal(door) -> None:
    v = validate(door, ["take-key", "unlock"])
    assert not v.valid and not v.goal_reached and v.failed_step is None
    assert v.unsatisfied_goals == ("(in-b)",) and v.cost == 2
    assert v.message == "goal not reached: (in-b)"


def test_an_unknown_action_is_a_failing_step_not_a_crash(door) -> None:
    v = validate(door, ["take-key", "fly"])
    assert not v.valid and v.failed_step == 2 and v.unknown_action == "unknown action 'fly'"
    v = validate(door, ["take-key", "go now"])
    assert v.failed_step == 2 and "takes 0 argument(s), got 1" in (v.unknown_action or "")


def test_the_empty_plan_is_valid_exactly_when_the_initial_state_is_a_goal(door) -> None:
    assert not validate(door, []).valid
    d = parse_domain(DOMAIN, "door.pddl")
    task = ground(d, parse_problem(PROBLEM.replace("(:goal (in-b))", "(:goal (locked))"), "p.pddl", d))
    v = validate(task, [])
    assert v.valid and v.cost == 0


@functools.cache
def _reference(instance: IpcInstance) -> tuple[str, ...]:
    result = solve(instance.domain, instance.problem, time_limit=60)
    assert result.plan is not None
    return result.plan


def _broken(plan: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    return {
        "truncated": plan[:-1],
        "first step dropped": plan[1:],
        "first two swapped": (plan[1], plan[0], *plan[2:]),
        "first step repeated": (plan[0], *plan),
        "reversed": plan[::-1],
        "last step doubled": (*plan, plan[-1]),
    }


@pytest.mark.parametrize("instance", ipc_params())
def test_validity_and_cost_agree_with_val_and_unified_planning(instance) -> None:
    d = load_domain(instance.domain)
    task = ground(d, load_problem(instance.problem, d))
    plan = _reference(instance)
    ours = validate(task, plan)
    assert ours.valid and ours.cost == instance.cost
    val = val_validate(instance.domain, instance.problem, plan)
    assert val.valid, val.output
    assert val.value == ours.cost
    assert up_validate(instance.domain, instance.problem, plan).valid
    invalid_seen = 0
    for name, steps in _broken(plan).items():
        mine = validate(task, steps).valid
        theirs = val_validate(instance.domain, instance.problem, steps)
        assert mine == theirs.valid, f"{name}: ours {mine}, VAL {theirs.valid}\n{theirs.output}"
        up = up_validate(instance.domain, instance.problem, steps)
        assert mine == up.valid, f"{name}: ours {mine}, unified-planning {up.valid} ({up.reason})"
        invalid_seen += not mine
    assert invalid_seen >= 3  # the mutations really do break plans
