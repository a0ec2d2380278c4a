"""The PDDL reader: what it accepts (inline regression cases and every IPC file) and the exact
file:line:col of what it refuses."""

from __future__ import annotations

import pytest
from ipc_benchmarks import ipc_params
from pddl_fixtures import BLOCKS_DOMAIN as DOMAIN
from pddl_fixtures import BLOCKS_PROBLEM as PROBLEM

from planner.errors import (
    PDDLError,
    PDDLParseError,
    PDDLUnsupportedError,
    PDDLValidationError,
)
from planner.pddl import (
    FunctionTerm,
    load_domain,
    load_problem,
    parse_domain,
    parse_problem,
)


@pytest.mark.parametrize("instance", ipc_params())
def test_every_ipc_file_parses(instance) -> None:
    domain = load_domain(instance.domain)
    problem = load_problem(instance.problem, domain)
    assert domain.actions and problem.goal


def test_a_small_domain_reads_as_written() -> None:
    d = parse_domain(DOMAIN, "d.pddl")
    assert d.name == "t"
    assert d.requirements == (":strips", ":typing")
    assert d.type_parents() == {"block": ("object",)}
    (move,) = d.actions
    assert [(p.name, p.type) for p in move.parameters] == [("?x", "block"), ("?y", "block")]
    assert [str(lit) for lit in move.precondition] == ["(clear ?x)", "(clear ?y)"]
    assert [str(a) for a in move.add_effects] == ["(on ?x ?y)"]
    assert [str(a) for a in move.del_effects] == ["(clear ?y)"]
    assert move.cost is None and d.default_cost == 1
    p = parse_problem(PROBLEM, "p.pddl", d)
    assert [(o.name, o.type) for o in p.objects] == [("a", "block"), ("b", "block")]
    assert [str(a) for a in p.init] == ["(clear a)", "(clear b)"]
    assert [str(g) for g in p.goal] == ["(on a b)"]


def test_keywords_and_names_in_any_case_are_lower_cased() -> None:
    """Regression: the IPC blocks files write keywords in upper case (the `pddl` package refuses)."""
    d = parse_domain(DOMAIN.replace(":action move", ":ACTION Move").replace(":precondition", ":PRECONDITION")
                     .replace("(clear ?x)", "(CLEAR ?X)").replace("?x - block ?y", "?X - BLOCK ?y"), "d.pddl")
    assert d.actions[0].name == "move"
    assert str(d.actions[0].precondition[0]) == "(clear ?x)"


def test_costs_as_numbers_and_as_function_values() -> None:
    """Regression: function-valued costs `(increase (total-cost) (len ?a ?b))` (transport)."""
    text = """(define (domain c) (:requirements :typing :action-costs)
      (:types loc) (:predicates (at ?l - loc))
      (:functions (total-cost) - number (len ?a ?b - loc) - number)
      (:action go :parameters (?a ?b - loc) :precondition (at ?a)
        :effect (and (not (at ?a)) (at ?b) (increase (total-cost) (len ?a ?b))))
      (:action stay :parameters (?a - loc) :precondition (at ?a) :effect (and (increase (total-cost) 3)))
      (:action free :parameters (?a - loc) :precondition (at ?a) :effect (at ?a)))"""
    d = parse_domain(text, "c.pddl")
    go, stay, free = d.actions
    assert go.cost == FunctionTerm("len", ("?a", "?b"))
    assert stay.cost == 3
    assert free.cost is None and d.default_cost == 0  # IPC: no cost effect costs 0 under :action-costs
    p = parse_problem("""(define (problem q) (:domain c) (:objects x y - loc)
      (:init (at x) (= (len x y) 7) (= (total-cost) 0)) (:goal (at y)) (:metric minimize (total-cost)))""",
                      "q.pddl", d)
    assert {(f.term.name, f.term.args): f.value for f in p.numeric_init}[("len", ("x", "y"))] == 7
    assert p.metric == "minimize (total-cost)"


def test_constants_type_inheritance_equality_and_negative_preconditions() -> None:
    text = """(define (domain k) (:requirements :typing :equality :negative-preconditions)
      (:types vehicle place - object truck - vehicle) (:constants depot - place)
      (:predicates (at ?v - vehicle ?p - place) (broken ?v - vehicle))
      (:action drive :parameters (?v - vehicle ?from ?to - place)
        :precondition (and (at ?v ?from) (not (= ?from ?to)) (not (broken ?v)))
        :effect (and (at ?v ?to) (not (at ?v ?from))))
      (:action home :parameters (?t - truck) :precondition (not (at ?t depot)) :effect (at ?t depot)))"""
    d = parse_domain(text, "k.pddl")
    assert d.type_parents() == {"vehicle": ("object",), "place": ("object",), "truck": ("vehicle",)}
    assert [c.name for c in d.constants] == ["depot"]
    drive = d.actions[0]
    assert [str(lit) for lit in drive.precondition] == ["(at ?v ?from)", "(not (= ?from ?to))", "(not (broken ?v))"]
    p = parse_problem("""(define (problem q) (:domain k) (:objects t1 - truck p1 - place)
      (:init (at t1 p1)) (:goal (at t1 depot)))""", "q.pddl", d)
    assert str(p.goal[0]) == "(at t1 depot)"  # a domain constant used in a problem


def test_comments_are_ignored_and_positions_survive_them() -> None:
    text = "; a comment (with parentheses\n" + DOMAIN.replace("(:types", "(:types ; block ) (\n ") + "; end ("
    assert parse_domain(text, "d.pddl").name == "t"
    with pytest.raises(PDDLValidationError) as err:
        parse_domain(text.replace("(clear ?x) (clear ?y)", "(clear ?x) (free ?y)"), "d.pddl")
    assert (err.value.line, err.value.column) == (9, 36)  # two lines lower than without the comments


DOMAIN_FAULTS = [
    # (name, edit of DOMAIN, error class, line, column, message fragment)
    ("missing closing parenthesis", lambda t: t[:-2], PDDLParseError, 1, 1, "missing ')'"),
    ("extra closing parenthesis", lambda t: t + ")", PDDLParseError, 9, 1, "unexpected ')'"),
    ("unknown type", lambda t: t.replace("(?x - block ?y - block)\n", "(?x - blok ?y - block)\n"),
     PDDLValidationError, 6, 23, "unknown type 'blok'"),
    ("undefined predicate", lambda t: t.replace("(clear ?x) (clear ?y)", "(clear ?x) (free ?y)"),
     PDDLValidationError, 7, 36, "undefined predicate 'free'"),
    ("wrong arity", lambda t: t.replace("(and (on ?x ?y)", "(and (on ?x)"),
     PDDLValidationError, 8, 19, "predicate 'on' takes 2 argument(s), got 1"),
    ("undefined variable", lambda t: t.replace("(not (clear ?y))", "(not (clear ?z))"),
     PDDLValidationError, 8, 41, "undefined variable '?z'"),
    ("unknown requirement", lambda t: t.replace(":typing)", ":typing :fancy)"),
     PDDLValidationError, 2, 34, "unknown requirement ':fancy'"),
    ("conditional effect", lambda t: t.replace("(not (clear ?y))", "(when (clear ?x) (clear ?y))"),
     PDDLUnsupportedError, 8, 29, "a conditional effect ('when') is not supported"),
    ("undefined constant", lambda t: t.replace("(on ?x ?y)", "(on ?x table)"),
     PDDLValidationError, 8, 25, "undefined constant 'table'"),
    ("action defined twice", lambda t: t[:-2] + "\n  (:action move :parameters () :effect (and)))\n",
     PDDLValidationError, 9, 12, "action 'move' is defined twice"),
]


@pytest.mark.parametrize(("edit", "cls", "line", "column", "fragment"),
                         [pytest.param(*f[1:], id=f[0]) for f in DOMAIN_FAULTS])
def test_domain_faults_name_file_line_and_column(edit, cls, line, column, fragment) -> None:
    with pytest.raises(cls) as err:
        parse_domain(edit(DOMAIN), "d.pddl")
    e = err.value
    assert (e.file, e.line, e.column) == ("d.pddl", line, column)
    assert fragment in e.message
    text = str(e)
    assert text.startswith(f"d.pddl:{line}:{column}: ") and "\n" not in text


PROBLEM_FAULTS = [
    ("wrong domain name", lambda t: t.replace("(:domain t)", "(:domain u)"), PDDLValidationError, 1, 30,
     "problem is for domain 'u'"),
    ("undefined object", lambda t: t.replace("(clear b))", "(clear c))"), PDDLValidationError, 3, 27,
     "undefined object 'c'"),
    ("unknown object type", lambda t: t.replace("a b - block", "a b - blok"), PDDLValidationError, 2, 19,
     "unknown type 'blok'"),
    ("wrong arity in goal", lambda t: t.replace("(on a b)", "(on a)"), PDDLValidationError, 4, 16,
     "takes 2 argument(s), got 1"),
    ("undefined predicate in init", lambda t: t.replace("(clear a)", "(free a)"), PDDLValidationError, 3, 11,
     "undefined predicate 'free'"),
    ("missing closing parenthesis", lambda t: t[:-2], PDDLParseError, 1, 1, "missing ')'"),
    ("no goal", lambda t: t.replace("\n  (:goal (and (on a b))))", ")"), PDDLValidationError, 1, 1,
     "no '(:goal ...)'"),
]


@pytest.mark.parametrize(("edit", "cls", "line", "column", "fragment"),
                         [pytest.param(*f[1:], id=f[0]) for f in PROBLEM_FAULTS])
def test_problem_faults_name_file_line_and_column(edit, cls, line, column, fragment) -> None:
    domain = parse_domain(DOMAIN, "d.pddl")
    with pytest.raises(cls) as err:
        parse_problem(edit(PROBLEM), "p.pddl", domain)
    e = err.value
    assert (e.file, e.line, e.column) == ("p.pddl", line, column)
    assert fragment in e.message


def test_a_missing_file_is_a_pddl_error_naming_it(tmp_path) -> None:
    with pytest.raises(PDDLError, match="no such file") as err:
        load_domain(tmp_path / "absent.pddl")
    assert err.value.file.endswith("absent.pddl")


def test_a_missing_parenthesis_is_reported_where_the_next_section_opens_inside_the_unclosed_one() -> None:
    """Regression: a ')' missing in the middle of a file was reported at 1:1 (the 'define')."""
    text = DOMAIN.replace("(clear ?x - block))", "(clear ?x - block)", 1)
    with pytest.raises(PDDLParseError) as info:
        parse_domain(text, "d.pddl")
    err = info.value
    assert (err.line, err.column) == (5, 3)
    assert "section ':action' starts inside the list opened at line 4, column 3" in str(err)


def test_a_problem_missing_a_parenthesis_in_init_points_at_the_goal() -> None:
    text = PROBLEM.replace("(clear b))", "(clear b)", 1)
    with pytest.raises(PDDLParseError) as info:
        parse_problem(text, "p.pddl", parse_domain(DOMAIN, "d.pddl"))
    assert (info.value.line, info.value.column) == (4, 3)
    assert str(info.value).startswith("p.pddl:4:3: missing ')'")


# Where PDDL leaves room the reader decides as Fast Downward does (see planner/pddl/parser.py);
# each case below is an IPC domain Fast Downward accepts that this reader once refused.

def test_a_repeated_variable_in_a_predicate_declaration_is_harmless_as_in_logistics00() -> None:
    d = parse_domain("""(define (domain l) (:predicates (in ?obj ?obj) (at ?x ?y))
      (:action load :parameters (?o ?t) :precondition (at ?o ?t) :effect (in ?o ?t)))""", "l.pddl")
    assert [p.name for p in d.predicate("in").parameters] == ["?obj", "?obj"]
    with pytest.raises(PDDLValidationError, match="parameter '\\?o' appears twice in action 'load'") as err:
        parse_domain("""(define (domain l) (:predicates (in ?a ?b))
          (:action load :parameters (?o ?o) :effect (in ?o ?o)))""", "l.pddl")
    assert (err.value.line, err.value.column) == (2, 41)  # an action's parameters still bind, so not there


def test_a_name_ends_at_a_question_mark_as_in_zenotravel() -> None:
    d = parse_domain("""(define (domain z) (:predicates (aircraft ?a) (flown ?a))
      (:action fly :parameters (?a) :precondition (and (aircraft?a)) :effect (flown ?a)))""", "z.pddl")
    assert str(d.actions[0].precondition[0]) == "(aircraft ?a)"
    with pytest.raises(PDDLValidationError, match="undefined variable '\\?b'") as err:
        parse_domain("""(define (domain z) (:predicates (aircraft ?a))
          (:action fly :parameters (?a) :precondition (aircraft?b) :effect (aircraft ?a)))""", "z.pddl")
    assert (err.value.line, err.value.column) == (2, 64)  # the column of '?b', inside the word


STORAGE = """(define (domain s) (:requirements :typing)
  (:types hoist surface place area - object
          storearea transitarea - area
          area crate - surface)
  (:predicates (on ?c - crate ?s - surface) (clear ?s - storearea) (in ?x - (either storearea crate) ?p - place)
               (seen ?a - area))
  (:action look :parameters (?s - surface ?a - area) :precondition (on ?s ?a) :effect (seen ?a)))"""


def test_a_type_under_two_parents_is_a_subtype_of_both_as_in_storage() -> None:
    d = parse_domain(STORAGE, "s.pddl")
    assert d.type_parents()["area"] == ("object", "surface")
    p = parse_problem("""(define (problem q) (:domain s) (:objects a1 - storearea c1 - crate)
      (:init (on c1 a1)) (:goal (seen a1)))""", "q.pddl", d)
    assert str(p.init[0]) == "(on c1 a1)"  # a storearea is an area, hence a surface
    from planner.grounding import ground
    from planner.pddl import parse_domain as reparse
    from planner.pddl.printer import print_domain

    assert [a.name for a in ground(d, p).actions] == ["look c1 a1"]
    assert reparse(print_domain(d), "printed.pddl") == d  # both parents survive the round trip


def test_either_types_are_read_in_predicate_declarations_only_as_in_storage() -> None:
    d = parse_domain(STORAGE, "s.pddl")
    problem = """(define (problem q) (:domain s) (:objects a1 - storearea c1 - crate h - hoist d - place)
      (:init (in {x} d)) (:goal (seen a1)))"""
    assert str(parse_problem(problem.format(x="c1"), "q.pddl", d).init[0]) == "(in c1 d)"
    assert str(parse_problem(problem.format(x="a1"), "q.pddl", d).init[0]) == "(in a1 d)"
    with pytest.raises(PDDLValidationError, match="object 'h' of type 'hoist' cannot be argument \\?x of 'in'"):
        parse_problem(problem.format(x="h"), "q.pddl", d)
    with pytest.raises(PDDLUnsupportedError, match="an 'either' type is not supported in the parameters of "
                                                   "action 'look'; only predicate declarations") as err:
        parse_domain(STORAGE.replace("(?s - surface ?a", "(?s - (either crate area) ?a"), "s.pddl")
    assert (err.value.line, err.value.column) == (7, 35)


UNSUPPORTED = [
    # (feature, edit of DOMAIN, line, column, the sentence's start)
    ("forall", lambda t: t.replace("(clear ?x) (clear ?y)", "(clear ?x) (forall (?z) (clear ?z))"), 7, 35,
     "universal quantification ('forall') is not supported (precondition of action 'move')"),
    ("exists", lambda t: t.replace("(clear ?x) (clear ?y)", "(clear ?x) (exists (?z) (clear ?z))"), 7, 35,
     "existential quantification ('exists') is not supported (precondition of action 'move')"),
    ("negated exists", lambda t: t.replace("(clear ?x) (clear ?y)", "(clear ?x) (not (exists (?z) (clear ?z)))"),
     7, 40, "existential quantification ('exists') is not supported (precondition of action 'move')"),
    ("or", lambda t: t.replace("(clear ?x) (clear ?y)", "(or (clear ?x) (clear ?y))"), 7, 24,
     "disjunction ('or') is not supported (precondition of action 'move')"),
    ("imply", lambda t: t.replace("(clear ?x) (clear ?y)", "(imply (clear ?x) (clear ?y))"), 7, 24,
     "implication ('imply') is not supported (precondition of action 'move')"),
    ("negated and", lambda t: t.replace("(clear ?x) (clear ?y)", "(not (and (clear ?x) (clear ?y)))"), 7, 29,
     "a negated formula ('not' around 'and') is not supported (precondition of action 'move')"),
    ("when", lambda t: t.replace("(not (clear ?y))", "(when (clear ?x) (clear ?y))"), 8, 29,
     "a conditional effect ('when') is not supported (effect of action 'move')"),
    ("derived", lambda t: t[:-2] + "\n  (:derived (clear ?x) (on ?x ?x)))\n", 9, 3,
     "a derived predicate (':derived') is not supported"),
    ("numeric condition", lambda t: t.replace("(clear ?x) (clear ?y)", "(clear ?x) (>= (fuel) 1)"), 7, 35,
     "a numeric condition ('>=') is not supported (precondition of action 'move')"),
    ("numeric fluent", lambda t: t.replace("(not (clear ?y))", "(increase (fuel) 1)")
     .replace("(:predicates", "(:functions (total-cost) (fuel)) (:predicates"), 8, 39,
     "a numeric fluent ('fuel') is not supported in action 'move'"),
    ("numeric effect", lambda t: t.replace("(not (clear ?y))", "(decrease (fuel) 1)"), 8, 29,
     "a numeric effect ('decrease') is not supported in action 'move'"),
]


@pytest.mark.parametrize(("edit", "line", "column", "sentence"),
                         [pytest.param(*f[1:], id=f[0]) for f in UNSUPPORTED])
def test_an_unsupported_feature_is_named_at_its_position_in_a_sentence_that_agrees(edit, line, column,
                                                                                     sentence) -> None:
    with pytest.raises(PDDLUnsupportedError) as err:
        parse_domain(edit(DOMAIN), "d.pddl")
    e = err.value
    assert (e.line, e.column) == (line, column), e.message
    assert e.message.startswith(sentence), e.message
    assert " are not supported" not in e.message  # every feature is named in the singular


def test_an_unsupported_goal_formula_is_named_at_its_position() -> None:
    domain = parse_domain(DOMAIN, "d.pddl")
    with pytest.raises(PDDLUnsupportedError, match=r"universal quantification \('forall'\) is not supported "
                                                   r"in the goal") as err:
        parse_problem(PROBLEM.replace("(on a b)", "(forall (?x - block) (clear ?x))"), "p.pddl", domain)
    assert (err.value.line, err.value.column) == (4, 15)
