"""planner/edits.py: every edit op, and the errors that keep a questionnaire answer meaningful."""

from __future__ import annotations

import pytest

from planner.edits import Edit, apply_edit, apply_edits
from planner.errors import StudyError
from planner.pddl import parse_domain
from planner.pddl.model import Atom, Literal

DOMAIN = parse_domain("""
(define (domain lane)
  (:requirements :strips :typing :negative-preconditions :action-costs)
  (:types car cell)
  (:predicates (at ?x - car ?c - cell) (next ?a ?b - cell) (light ?x - car) (drifting ?x - car))
  (:functions (total-cost))
  (:action move
    :parameters (?x - car ?a ?b - cell)
    :precondition (and (at ?x ?a) (next ?a ?b))
    :effect (and (at ?x ?b) (not (at ?x ?a)) (increase (total-cost) 1)))
  (:action signal
    :parameters (?x - car)
    :precondition (and (not (light ?x)))
    :effect (and (light ?x) (increase (total-cost) 1))))
""", "lane.pddl")

WAIT = """(:action wait
  :parameters (?x - car ?c - cell)
  :precondition (and (at ?x ?c))
  :effect (and (increase (total-cost) 2)))"""


def test_add_and_remove_precondition() -> None:
    edited = apply_edit(DOMAIN, Edit("add_precondition", "move", "(not (drifting ?x))"))
    move = edited.action("move")
    assert move is not None
    assert move.precondition[-1] == Literal(Atom("drifting", ("?x",)), positive=False)
    back = apply_edit(edited, Edit("remove_precondition", "move", "(not  (drifting ?x))"))
    assert back == DOMAIN


def test_add_and_remove_effects_of_both_signs() -> None:
    edited = apply_edits(DOMAIN, [Edit("add_effect", "move", "(drifting ?x)"),
                                  Edit("add_effect", "signal", "(not (drifting ?x))"),
                                  Edit("remove_effect", "move", "(not (at ?x ?a))")])
    move, signal = edited.action("move"), edited.action("signal")
    assert move is not None and signal is not None
    assert Atom("drifting", ("?x",)) in move.add_effects
    assert move.del_effects == ()
    assert signal.del_effects == (Atom("drifting", ("?x",)),)


def test_set_cost_add_action_remove_action() -> None:
    edited = apply_edits(DOMAIN, [Edit("set_cost", "signal", cost=5), Edit("add_action", "wait", pddl=WAIT),
                                  Edit("remove_action", "move")])
    assert [a.name for a in edited.actions] == ["signal", "wait"]
    signal, wait = edited.action("signal"), edited.action("wait")
    assert signal is not None and signal.cost == 5
    assert wait is not None and wait.cost == 2 and [p.name for p in wait.parameters] == ["?x", "?c"]


def test_input_domain_is_not_changed() -> None:
    before = DOMAIN
    apply_edits(DOMAIN, [Edit("remove_action", "move"), Edit("set_cost", "signal", cost=9)])
    assert DOMAIN == before and DOMAIN.action("move") is not None


@pytest.mark.parametrize(("edit", "message"), [
    (Edit("add_precondition", "fly", "(light ?x)"), "has no action 'fly'"),
    (Edit("add_precondition", "move", "(glowing ?x)"), "undefined predicate 'glowing' in action 'move'"),
    (Edit("add_precondition", "move", "(light ?x ?a)"), "takes 1 argument(s), got 2"),
    (Edit("add_precondition", "move", "(light ?y)"), "undefined variable '?y'"),
    (Edit("add_precondition", "move", "(next ?a ?b)"), "already a precondition"),
    (Edit("remove_precondition", "move", "(light ?x)"), "is not a precondition"),
    (Edit("add_effect", "move", "(at ?x ?b)"), "already an effect"),
    (Edit("remove_effect", "signal", "(not (light ?x))"), "is not an effect"),
    (Edit("add_precondition", "move", "(and (light ?x) (drifting ?x))"), "expected one literal"),
    (Edit("add_precondition", "move", "light ?x"), "expected one literal"),
    (Edit("add_effect", "move", "(= ?a ?b)"), "'=' cannot be an effect"),
    (Edit("remove_action", "fly"), "has no action 'fly'"),
    (Edit("add_action", "signal", pddl=WAIT.replace("wait", "signal")), "already has an action 'signal'"),
    (Edit("add_action", "pause", pddl=WAIT), "defines 'wait', not 'pause'"),
    (Edit("add_action", "wait", pddl="(wait)"), "one '(:action NAME ...)' block"),
    (Edit("add_action", "wait", pddl=WAIT.replace("(at ?x ?c)", "(parked ?x)")),
     "undefined predicate 'parked' in action 'wait' (line 3"),
])
def test_faulty_edits_are_errors(edit: Edit, message: str) -> None:
    with pytest.raises(StudyError) as info:
        apply_edit(DOMAIN, edit)
    assert message in str(info.value)
    assert edit.action in str(info.value)


def test_set_cost_needs_total_cost() -> None:
    plain = parse_domain("(define (domain d) (:requirements :strips) (:predicates (p)) "
                         "(:action a :parameters () :effect (p)))", "d")
    with pytest.raises(StudyError, match="declares no \\(total-cost\\)"):
        apply_edit(plain, Edit("set_cost", "a", cost=3))


@pytest.mark.parametrize("kwargs", [
    {"op": "rename", "action": "move"},
    {"op": "add_precondition", "action": "move"},
    {"op": "add_precondition", "action": "Move", "literal": "(light ?x)"},
    {"op": "set_cost", "action": "move", "cost": -1},
    {"op": "set_cost", "action": "move", "cost": True},
    {"op": "add_action", "action": "wait"},
])
def test_malformed_edit_values_are_refused(kwargs: dict[str, object]) -> None:
    with pytest.raises(StudyError):
        Edit(**kwargs)  # type: ignore[arg-type]


def test_describe_reads_as_a_change() -> None:
    assert Edit("add_precondition", "move", "(not   (drifting ?x))").describe() == \
        "move: add precondition (not (drifting ?x))"
    assert Edit("set_cost", "move", cost=4).describe() == "move: set cost to 4"
    assert Edit("remove_action", "move").describe() == "remove action move"
