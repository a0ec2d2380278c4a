"""The delete relaxation LM-cut and h^max work on: one relaxed action per distinct (preconditions,
new effects), at the cheapest cost, and none that only re-adds what it requires. Hiking's
ground actions are mostly such copies (a car driven to where it stands; driver and passenger
swapped), and every LM-cut evaluation walks all relaxed actions: without the merge one cost
0.82 ms there instead of 0.33 ms, and bench/planner.py --corpus put Fast Downward 3.6x faster
on it instead of 1.0x."""

from __future__ import annotations

from search_tasks import reachable_states

from planner.grounding import ground
from planner.pddl import parse_domain, parse_problem
from planner.search.heuristics import lmcut, lmcut_reference
from planner.search.relaxed import RelaxedTask
from planner.task import Task

# `drive` to the place the car is at changes nothing; `carpool` with the two persons swapped has
# the same preconditions and effects; `taxi` does what `drive` does, dearer.
DOMAIN = """(define (domain cars) (:requirements :strips :typing :action-costs)
  (:types person place car)
  (:predicates (at ?p - person ?l - place) (car-at ?c - car ?l - place))
  (:functions (total-cost) - number)
  (:action drive :parameters (?p - person ?a ?b - place ?c - car)
    :precondition (and (at ?p ?a) (car-at ?c ?a))
    :effect (and (not (at ?p ?a)) (not (car-at ?c ?a)) (at ?p ?b) (car-at ?c ?b) (increase (total-cost) 2)))
  (:action taxi :parameters (?p - person ?a ?b - place ?c - car)
    :precondition (and (at ?p ?a) (car-at ?c ?a))
    :effect (and (not (at ?p ?a)) (not (car-at ?c ?a)) (at ?p ?b) (car-at ?c ?b) (increase (total-cost) 5)))
  (:action carpool :parameters (?p ?q - person ?a ?b - place ?c - car)
    :precondition (and (at ?p ?a) (at ?q ?a) (car-at ?c ?a))
    :effect (and (not (at ?p ?a)) (not (at ?q ?a)) (not (car-at ?c ?a)) (at ?p ?b) (at ?q ?b) (car-at ?c ?b)
                 (increase (total-cost) 3))))
"""
PROBLEM = """(define (problem two) (:domain cars) (:objects ann bob - person home work - place c - car)
  (:init (at ann home) (at bob home) (car-at c home))
  (:goal (and (at ann work) (at bob work))) (:metric minimize (total-cost)))
"""


def _task() -> Task:
    d = parse_domain(DOMAIN, "cars-domain.pddl")
    return ground(d, parse_problem(PROBLEM, "cars.pddl", d))


def _relaxed_actions(rt: RelaxedTask) -> list[tuple[frozenset[int], frozenset[int], int]]:
    return [(frozenset(rt.pre[k]), frozenset(rt.add[k]), rt.cost[k]) for k in range(len(rt.cost))
            if k != rt.goal_action]


def test_one_relaxed_action_per_distinct_preconditions_and_new_effects_at_the_cheapest_cost() -> None:
    task = _task()
    rt = RelaxedTask(task)
    expected: dict[tuple[frozenset[int], frozenset[int]], int] = {}
    for a in task.actions:
        pre = frozenset(i for i in range(len(task.atoms)) if a.pre_pos >> i & 1)
        new = frozenset(i for i in range(len(task.atoms)) if a.add >> i & 1) - pre
        if new:
            expected[pre, new] = min(a.cost, expected.get((pre, new), a.cost))
    got = _relaxed_actions(rt)
    assert len(got) == len(expected) < len(task.actions)
    assert {(pre, add): cost for pre, add, cost in got} == expected
    # Driving ann and bob to work costs 3 together; no relaxed action costs the taxi's 5.
    assert 5 not in {cost for _, _, cost in got}


def test_lmcut_of_the_merged_relaxation_is_the_optimal_relaxed_cost_here() -> None:
    task = _task()
    fast, reference = lmcut(task), lmcut_reference(task)
    values = {s: fast(s) for s in reachable_states(task)}
    assert values == {s: reference(s) for s in values}
    assert values[task.init] == 3  # carpool both to work
