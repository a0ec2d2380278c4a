"""The built-in optimal search on tiny tasks: statuses, budgets, determinism, the successor
generator, and the admissibility of its heuristics against exact costs-to-go."""

from __future__ import annotations

import random

import pytest
from ipc_benchmarks import REPO, ipc_instance
from search_tasks import TINY, exact_cost_to_go, reachable_states, tiny_task

from planner.errors import PlannerError
from planner.grounding import ground
from planner.pddl import load_domain, load_problem, parse_domain, parse_problem
from planner.search import HEURISTICS, optimal_plan
from planner.search.heuristics import blind, hmax, lmcut
from planner.search.successors import SuccessorGenerator
from planner.validate import validate


def ipc_task(instance_id: str):
    inst = ipc_instance(instance_id)
    d = load_domain(inst.domain)
    return ground(d, load_problem(inst.problem, d))


@pytest.mark.parametrize("heuristic", sorted(HEURISTICS))
@pytest.mark.parametrize(("name", "cost"), [("switches", 3), ("corridor", 2), ("ring", 1)])
def test_every_heuristic_finds_a_valid_optimal_plan(name: str, cost: int, heuristic: str) -> None:
    task = tiny_task(name)
    r = optimal_plan(task, heuristic=heuristic)
    assert r.status == "solved" and r.cost == cost
    assert r.plan is not None
    v = validate(task, r.plan)
    assert v.valid and v.cost == cost
    assert r.expanded >= 1 and r.seconds >= 0


def test_the_optimum_is_the_exact_cost_to_go_of_the_initial_state() -> None:
    for name in ("switches", "corridor", "ring"):
        task = tiny_task(name)
        assert optimal_plan(task).cost == exact_cost_to_go(task, reachable_states(task))[task.init]


def test_an_unsolvable_task_is_proven_so() -> None:
    r = optimal_plan(tiny_task("locked"))
    assert (r.status, r.plan, r.cost) == ("unsolvable", None, None)
    r = optimal_plan(tiny_task("locked"), heuristic="blind")
    assert r.status == "unsolvable" and r.expanded == 1  # only the initial state: nothing applies


def test_a_goal_that_holds_initially_gives_the_empty_plan() -> None:
    d = parse_domain(TINY["switches"][0], "s.pddl")
    task = ground(d, parse_problem("(define (problem z) (:domain switches) (:objects s1 - switch) "
                                   "(:init (on s1)) (:goal (on s1)))", "z.pddl", d))
    r = optimal_plan(task)
    assert (r.status, r.plan, r.cost, r.expanded) == ("solved", (), 0, 0)


def test_an_unreachable_goal_atom_is_a_dead_end_at_once() -> None:
    d = parse_domain(TINY["locked"][0], "l.pddl")
    task = ground(d, parse_problem("(define (problem z) (:domain locked) (:init) (:goal (has-key)))",
                                   "z.pddl", d))
    assert lmcut(task)(task.init) is None and hmax(task)(task.init) is None
    assert optimal_plan(task).status == "unsolvable"


def test_budgets_stop_the_search_with_their_status() -> None:
    task = ipc_task("gripper/prob03")
    r = optimal_plan(task, time_limit=0.0)
    assert (r.status, r.plan, r.cost) == ("timeout", None, None)
    r = optimal_plan(task, max_expansions=10, heuristic="blind")
    assert (r.status, r.plan, r.expanded) == ("limit", None, 10)
    with pytest.raises(PlannerError, match="unknown heuristic"):
        optimal_plan(task, heuristic="ff")
    with pytest.raises(PlannerError, match="non-negative"):
        optimal_plan(task, time_limit=-1)


def test_the_search_is_deterministic() -> None:
    task = ipc_task("gripper/prob01")
    first = optimal_plan(task)
    again = optimal_plan(ipc_task("gripper/prob01"))
    assert (first.plan, first.cost, first.expanded) == (again.plan, again.cost, again.expanded)


@pytest.mark.parametrize("source", ["switches", "corridor", "ring", "gripper/prob01", "blocks/probBLOCKS-4-0",
                                    "transport-opt08-strips/p01", "parcprinter-opt11-strips/p01"])
def test_the_successor_generator_lists_exactly_the_applicable_actions(source: str) -> None:
    task = tiny_task(source) if source in TINY else ipc_task(source)
    gen = SuccessorGenerator(task)
    graph = reachable_states(task)
    for state, out in graph.items():
        assert gen.applicable(state) == [i for i, _, _ in out]
        assert gen.successors(state) == out


@pytest.mark.parametrize("pair", [("childsnack-sat14-strips/domain.pddl", "childsnack-sat14-strips/child-snack_pfile05.pddl"),
                                  ("hiking-agl14-strips/domain.pddl", "hiking-agl14-strips/testing-3-4-3.pddl")],
                         ids=["childsnack-sat14", "hiking-agl14"])
def test_the_successor_tree_lists_exactly_the_applicable_actions_on_large_corpus_tasks(pair) -> None:
    """Thousands of actions filed three and four levels deep (`SPLIT`, `MAX_DEPTH`): on the
    states of random walks, the tree's answer is the one of testing every action."""
    corpus = REPO.parent / "shared" / "ipc-corpus"
    if not (corpus / pair[0]).is_file():
        pytest.skip(f"corpus pair not found under {corpus}")
    domain = load_domain(corpus / pair[0])
    task = ground(domain, load_problem(corpus / pair[1], domain))
    gen = SuccessorGenerator(task)
    rng = random.Random(0)
    for _ in range(4):
        state = task.init
        for _ in range(15):
            out = [(i, a.apply(state), a.cost) for i, a in enumerate(task.actions) if a.applicable(state)]
            assert gen.successors(state) == out
            assert gen.applicable(state) == [i for i, _, _ in out]
            if not out:
                break
            state = rng.choice(out)[1]


@pytest.mark.parametrize("source", ["switches", "corridor", "ring", "locked", "gripper/prob01",
                                    "blocks/probBLOCKS-4-0", "transport-opt08-strips/p01",
                                    "parcprinter-opt11-strips/p01"])
def test_heuristics_are_admissible_and_ordered_on_every_reachable_state(source: str) -> None:
    """blind <= h^max <= LM-cut <= h*, and a dead end is only reported where h* is infinite."""
    task = tiny_task(source) if source in TINY else ipc_task(source)
    graph = reachable_states(task)
    exact = exact_cost_to_go(task, graph)
    hb, hm, hl = blind(task), hmax(task), lmcut(task)
    strictly_better = 0
    for state in graph:
        star = exact.get(state)
        m, lm = hm(state), hl(state)
        if lm is None or m is None:
            assert star is None, f"a dead end reported on a state with h* = {star}"
            assert lm is None  # LM-cut dominates h^max, dead ends included
            continue
        assert hb(state) == 0 <= m <= lm
        if star is not None:
            assert lm <= star
        strictly_better += lm > m
    if source in ("gripper/prob01", "transport-opt08-strips/p01"):
        assert strictly_better  # LM-cut is really more informed than h^max here


@pytest.mark.parametrize("source", ["switches", "corridor", "ring", "locked", "gripper/prob01", "blocks/probBLOCKS-4-0",
                                    "transport-opt08-strips/p01", "parcprinter-opt11-strips/p01"])
def test_blind_search_by_buckets_is_exactly_a_star_with_h_zero(source: str) -> None:
    """The bucket queue used for blind search expands the same states in the same order as the
    general A* does with a zero heuristic it does not recognise."""
    from planner.search.astar import astar
    from planner.search.budget import SearchBudget

    task = tiny_task(source) if source in TINY else ipc_task(source)
    fast = optimal_plan(task, heuristic="blind")
    general = astar(task, lambda state: 0, SearchBudget())
    assert (fast.status, fast.plan, fast.cost, fast.expanded) == (
        general.status, general.plan, general.cost, general.expanded)
    for k in (0, 1, 7):
        cut = optimal_plan(task, heuristic="blind", max_expansions=k)
        assert cut.expanded == astar(task, lambda state: 0, SearchBudget(max_expansions=k)).expanded
