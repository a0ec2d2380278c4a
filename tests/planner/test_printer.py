"""planner/pddl/printer.py: parse -> print -> parse gives an equal model, for every real file."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.pddl import parse_domain, parse_problem
from planner.pddl.model import Action, Atom, Domain, Literal, Parameter, TypeDef
from planner.pddl.parser import load_domain, load_problem
from planner.pddl.printer import print_action, print_domain, print_problem

REPO = Path(__file__).resolve().parents[2]
IPC = (REPO / ".." / "shared" / "ipc").resolve()
STUDIES = REPO / "studies"


def _ipc_pairs() -> list[object]:
    pairs = []
    for folder in sorted(p for p in IPC.iterdir() if p.is_dir()) if IPC.is_dir() else []:
        for problem in sorted(folder.glob("*.pddl")):
            if "domain" in problem.name:
                continue
            own = folder / problem.name.replace(".pddl", "-domain.pddl")
            domain = own if own.exists() else folder / "domain.pddl"
            pairs.append(pytest.param(domain, problem, id=f"{folder.name}/{problem.stem}"))
    return pairs or [pytest.param(None, None, id="no-ipc", marks=pytest.mark.skip(reason=f"no {IPC}"))]


def _study_pairs() -> list[object]:
    pairs = []
    for study in sorted(p for p in STUDIES.iterdir() if p.is_dir()):
        for model in ("robot.pddl", "human.pddl"):
            for problem in sorted((study / "problems").glob("*/*.pddl")):
                pairs.append(pytest.param(study / model, problem,
                                          id=f"{study.name}/{model[:-5]}/{problem.parent.name}/{problem.stem}"))
    return pairs


def _round_trip(domain_path: Path, problem_path: Path) -> None:
    domain = load_domain(domain_path)
    problem = load_problem(problem_path, domain)
    domain_text = print_domain(domain)
    again = parse_domain(domain_text, "printed-domain")
    assert again == domain
    assert print_domain(again) == domain_text  # printing is a fixpoint
    problem_text = print_problem(problem)
    assert parse_problem(problem_text, "printed-problem", again) == problem
    assert print_problem(parse_problem(problem_text, "p", again)) == problem_text


@pytest.mark.parametrize(("domain_path", "problem_path"), _ipc_pairs())
def test_round_trip_ipc(domain_path: Path, problem_path: Path) -> None:
    _round_trip(domain_path, problem_path)


@pytest.mark.parametrize(("domain_path", "problem_path"), _study_pairs())
def test_round_trip_studies(domain_path: Path, problem_path: Path) -> None:
    _round_trip(domain_path, problem_path)


def test_untyped_names_before_typed_ones_keep_their_type() -> None:
    """Regression: `a b - t` gives a and b type t, so an object-typed group that is followed by a
    typed group must print `- object` explicitly."""
    domain = Domain("d", (":typing",), (TypeDef("loose"), TypeDef("t")),
                    (Parameter("k1"), Parameter("k2", "t")), ())
    text = print_domain(domain)
    assert "k1 - object k2 - t" in text
    assert parse_domain(text, "x") == domain


def test_action_without_precondition_or_effects_round_trips() -> None:
    text = """(define (domain d) (:requirements :strips) (:predicates (p))
      (:action noop :parameters ())
      (:action set :parameters () :precondition (and) :effect (p)))"""
    domain = parse_domain(text, "d")
    printed = print_domain(domain)
    assert parse_domain(printed, "again") == domain
    assert "(:action noop" in printed


def test_costs_equality_constants_and_negative_goals_round_trip() -> None:
    domain_text = """(define (domain roads)
      (:requirements :strips :typing :negative-preconditions :equality :action-costs)
      (:types place)
      (:constants depot - place)
      (:predicates (at ?p - place) (road ?a ?b - place) (visited ?p - place))
      (:functions (total-cost) (len ?a ?b - place))
      (:action drive :parameters (?a ?b - place)
        :precondition (and (at ?a) (road ?a ?b) (not (= ?a ?b)) (not (visited ?b)))
        :effect (and (at ?b) (visited ?b) (not (at ?a)) (increase (total-cost) (len ?a ?b))))
      (:action home :parameters (?a - place)
        :precondition (and (at ?a) (road ?a depot))
        :effect (and (at depot) (not (at ?a)) (increase (total-cost) 7))))"""
    domain = parse_domain(domain_text, "roads")
    problem = parse_problem("""(define (problem r1) (:domain roads) (:objects a b - place)
      (:init (at a) (road a b) (road b depot) (= (len a b) 3) (= (total-cost) 0))
      (:goal (and (at depot) (not (visited a))))
      (:metric minimize (total-cost)))""", "r1", domain)
    printed = print_domain(domain)
    assert "(increase (total-cost) (len ?a ?b))" in printed
    assert "(not (= ?a ?b))" in printed
    again = parse_domain(printed, "again")
    assert again == domain
    printed_problem = print_problem(problem)
    assert "(not (visited a))" in printed_problem and "(= (len a b) 3)" in printed_problem
    assert parse_problem(printed_problem, "again", again) == problem


def test_print_action_is_parseable_on_its_own() -> None:
    action = Action("go", (Parameter("?x", "t"),), (Literal(Atom("p", ("?x",)), False),),
                    (Atom("p", ("?x",)),), (), 2)
    text = print_action(action)
    domain = parse_domain(f"(define (domain d) (:requirements :typing :negative-preconditions :action-costs)"
                          f" (:types t) (:predicates (p ?x - t)) (:functions (total-cost)) {text})", "d")
    assert domain.actions == (action,)
