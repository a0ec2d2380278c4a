"""Grounding: reachability pruning, costs, types, constants, static and equality pruning, and the
shared atom numbering of `ground_pair`."""

from __future__ import annotations

import pytest
from ipc_benchmarks import ipc_params

from planner.errors import PDDLValidationError
from planner.grounding import ground, ground_pair
from planner.pddl import load_domain, load_problem, parse_domain, parse_problem

ROADS = """(define (domain roads) (:requirements :typing :action-costs :negative-preconditions :equality)
  (:types place vehicle - object truck - vehicle)
  (:constants depot - place)
  (:predicates (at ?v - vehicle ?p - place) (road ?a ?b - place) (closed ?p - place) (visited ?p - place))
  (:functions (total-cost) - number (length ?a ?b - place) - number)
  (:action drive :parameters (?v - truck ?a ?b - place)
    :precondition (and (at ?v ?a) (road ?a ?b) (not (closed ?b)) (not (= ?a ?b)))
    :effect (and (not (at ?v ?a)) (at ?v ?b) (visited ?b) (increase (total-cost) (length ?a ?b))))
  (:action honk :parameters (?v - vehicle ?p - place) :precondition (at ?v ?p) :effect (visited ?p)))
"""
ROADS_PROBLEM = """(define (problem r1) (:domain roads)
  (:objects t - truck x y z w - place)
  (:init (at t x) (road x y) (road y x) (road y z) (road x x) (road z w) (closed w)
         (= (length x y) 4) (= (length y x) 4) (= (length y z) 2) (= (length x x) 1) (= (length z w) 9))
  (:goal (visited z)))
"""


def roads_task(problem: str = ROADS_PROBLEM):
    d = parse_domain(ROADS, "roads.pddl")
    return ground(d, parse_problem(problem, "r1.pddl", d))


def test_only_reachable_actions_are_grounded_in_name_order() -> None:
    task = roads_task()
    # drive t z w is pruned by the static (closed w); drive t x x by the equality; nothing reaches w.
    assert [a.name for a in task.actions] == [
        "drive t x y", "drive t y x", "drive t y z",
        "honk t x", "honk t y", "honk t z",
    ]
    assert "(at t w)" not in task.atoms


def test_costs_come_from_the_function_values_of_the_problem() -> None:
    task = roads_task()
    assert {a.name: a.cost for a in task.actions} == {
        "drive t x y": 4, "drive t y x": 4, "drive t y z": 2, "honk t x": 0, "honk t y": 0, "honk t z": 0}


def test_a_cost_function_missing_from_init_is_an_error_naming_the_action() -> None:
    with pytest.raises(PDDLValidationError, match=r"the cost of 'drive t y z' is \(length y z\)"):
        roads_task(ROADS_PROBLEM.replace("(= (length y z) 2)", ""))


def test_actions_without_cost_cost_one_without_action_costs() -> None:
    d = parse_domain("""(define (domain u) (:predicates (p) (q))
      (:action a :parameters () :precondition (p) :effect (q)))""", "u.pddl")
    task = ground(d, parse_problem("(define (problem v) (:domain u) (:init (p)) (:goal (q)))", "v.pddl", d))
    assert [(a.name, a.cost) for a in task.actions] == [("a", 1)]


def test_bitsets_encode_preconditions_effects_init_and_goal() -> None:
    task = roads_task()
    idx = task.atom_index
    drive = task.action("drive t x y")
    assert drive is not None
    assert drive.pre_pos == (1 << idx["(at t x)"]) | (1 << idx["(road x y)"])
    assert drive.add == (1 << idx["(at t y)"]) | (1 << idx["(visited y)"])
    assert drive.delete == 1 << idx["(at t x)"]
    assert task.goal_pos == 1 << idx["(visited z)"]
    assert task.atom_names(task.init) == sorted(
        ["(at t x)", "(closed w)", "(road x x)", "(road x y)", "(road y x)", "(road y z)", "(road z w)"])
    # Static atoms (roads, closures) are not fluents; positions and visits are.
    assert set(task.atom_names(task.fluent_mask)) == {
        "(at t x)", "(at t y)", "(at t z)", "(visited x)", "(visited y)", "(visited z)"}
    s = drive.apply(task.init)
    assert "(at t y)" in task.atom_names(s) and "(at t x)" not in task.atom_names(s)
    assert [a.name for a in task.applicable(s)] == ["drive t y x", "drive t y z", "honk t y"]


def test_ground_pair_numbers_atoms_once_for_both_models() -> None:
    human = ROADS.replace("(visited ?b) ", "")  # the human thinks driving does not mark a visit
    robot_d = parse_domain(ROADS, "r.pddl")
    human_d = parse_domain(human, "h.pddl")
    problem = parse_problem(ROADS_PROBLEM, "r1.pddl", robot_d)
    robot, hum = ground_pair(robot_d, human_d, problem)
    assert robot.atoms == hum.atoms
    assert robot.init == hum.init
    assert robot.action("drive t x y").add != hum.action("drive t x y").add


@pytest.mark.parametrize("instance", ipc_params())
def test_ipc_groundings_are_consistent(instance) -> None:
    d = load_domain(instance.domain)
    task = ground(d, load_problem(instance.problem, d))
    assert len(set(task.atoms)) == len(task.atoms)
    assert [a.name for a in task.actions] == sorted(a.name for a in task.actions)
    everything = (1 << len(task.atoms)) - 1
    for a in task.actions:
        assert not (a.pre_pos | a.pre_neg | a.add | a.delete) & ~everything
        assert a.cost >= 0


def test_a_parameter_whose_type_has_no_objects_gives_no_actions_not_a_traceback() -> None:
    """organic-synthesis-split: schemas take parameters of element types (magnesium, ...) that no
    positive precondition binds and that a problem may have no objects of; grounding once died
    with a KeyError there. Such a schema has no instantiation; the others are unaffected."""
    d = parse_domain("""(define (domain chem) (:requirements :typing)
      (:types atom - object carbon magnesium - atom)
      (:predicates (free ?a - atom) (used ?a - atom))
      (:action grignard :parameters (?c - carbon ?mg - magnesium) :precondition (free ?c) :effect (used ?c))
      (:action burn :parameters (?c - carbon ?x - atom) :precondition (free ?c) :effect (used ?x)))""", "c.pddl")
    p = parse_problem("""(define (problem c1) (:domain chem) (:objects c - carbon)
      (:init (free c)) (:goal (used c)))""", "c1.pddl", d)
    assert [a.name for a in ground(d, p).actions] == ["burn c c"]


def test_equalities_and_static_negations_prune_inside_the_join() -> None:
    """The join applies (not (= ...)) and negative static preconditions as soon as their variables
    are bound; the result is the same set of actions as pruning at the end."""
    d = parse_domain("""(define (domain tri) (:requirements :typing :equality :negative-preconditions)
      (:types h n)
      (:predicates (bond ?h - h ?n - n) (broken ?h - h) (done ?n - n))
      (:action three :parameters (?n - n ?a ?b ?c - h)
        :precondition (and (bond ?a ?n) (bond ?b ?n) (bond ?c ?n) (not (= ?a ?b)) (not (= ?b ?c))
                           (not (= ?a ?c)) (not (broken ?b)))
        :effect (done ?n)))""", "tri.pddl")
    p = parse_problem("""(define (problem t1) (:domain tri) (:objects h1 h2 h3 h4 - h n1 - n)
      (:init (bond h1 n1) (bond h2 n1) (bond h3 n1) (broken h3)) (:goal (done n1)))""", "t1.pddl", d)
    assert [a.name for a in ground(d, p).actions] == [
        "three n1 h1 h2 h3", "three n1 h2 h1 h3", "three n1 h3 h1 h2", "three n1 h3 h2 h1"]
