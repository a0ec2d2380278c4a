"""The compiled search's state side (planner/compiled_states.py: M_R's successors, M_H's lazy
Dijkstra and its path summaries, the state table) against the Python loop's readable one
(`SuccessorGenerator`, `HumanPaths`), on IPC tasks, and the time limit inside M_H's Dijkstra."""

from __future__ import annotations

import re
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from ipc_benchmarks import ipc_instance

from planner.compiled_model import compile_model
from planner.grounding import ground_pair
from planner.pddl import parse_domain, parse_problem
from planner.reconcile import ReconcileBudget, SearchInput, expected_plans, reconcile
from planner.search import optimal_plan

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_reconcile import _forest, _outcome, _tree  # noqa: E402


def _with_beacon(domain_text: str) -> str:
    """The domain plus a `light` action that makes `(beacon)` true: M_H (the domain without it)
    reaches no state where the beacon is on, so the search meets states M_H cannot reach and
    M_H's Dijkstra has to settle every state it can reach to find that out."""
    text = re.sub(r"\(:predicates", "(:predicates (beacon)", domain_text, count=1)
    return re.sub(r"\(:action", "(:action light :parameters () :precondition (and) :effect (beacon))\n(:action",
                  text, count=1)


@pytest.mark.slow
@pytest.mark.parametrize("instance_id, beacon, models", [
    ("gripper/prob01", True, (_forest, _tree)),
    ("blocks/probBLOCKS-4-0", False, (_forest, _tree)),
    ("blocks/probBLOCKS-4-0", True, (_forest, _tree)),
    ("transport-opt08-strips/p01", False, (_forest, _tree)),
    # the forest only: the time goes to settling M_H's states (the Python loop's Dijkstra, about
    # 5 s a search), the same for either model, and the tree is covered by the tasks above
    ("elevators-opt08-strips/p01", True, (_forest,)),
])
def test_the_compiled_loop_equals_the_python_loop_on_ipc_tasks(instance_id: str, beacon: bool,
                                                               models: tuple[Callable[[], object], ...]) -> None:
    """Same candidates, scores, features, expected plans, node counts and budget cuts, bit for
    bit, on tasks with more atoms than one 64-bit word, hundreds of actions, action costs, and
    (with the beacon) states M_H cannot reach; the node budget cuts the larger ones partway."""
    inst = ipc_instance(instance_id)
    text = inst.domain.read_text()
    human = parse_domain(text, "human.pddl")
    robot = parse_domain(_with_beacon(text), "robot.pddl") if beacon else human
    robot_task, human_task = ground_pair(robot, human, parse_problem(inst.problem.read_text(), "p.pddl", robot))
    plans, complete = expected_plans(human_task, limit=20, time_limit=30.0)
    bound = (optimal_plan(robot_task).cost or 0) + 1
    for model in (compile_model(make()) for make in models):
        inp = SearchInput(robot_task, human_task, model, plans, expected_complete=complete)
        budget = ReconcileBudget(max_nodes=3000, time_limit=None, max_solutions=None)
        compiled = reconcile(inp, max_cost=bound, budget=budget)
        python = reconcile(inp, max_cost=bound, budget=budget, engine="python")
        assert compiled.nodes > 0
        assert _outcome(compiled) == _outcome(python), instance_id


def _visit_all(width: int, height: int) -> str:
    places = [f"p{x}-{y}" for x in range(width) for y in range(height)]
    links = [f"(connected p{x}-{y} p{x + dx}-{y + dy})" for x in range(width) for y in range(height)
             for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)) if 0 <= x + dx < width and 0 <= y + dy < height]
    return (f"(define (problem visit) (:domain grid-visit-all) (:objects {' '.join(places)} - place)"
            f" (:init (at-robot p0-0) (visited p0-0) {' '.join(links)})"
            f" (:goal (and {' '.join(f'(visited {p})' for p in places)})))")


_VISIT_ALL_DOMAIN = """
(define (domain grid-visit-all)
  (:requirements :typing)
  (:types place - object)
  (:predicates (connected ?x ?y - place) (at-robot ?x - place) (visited ?x - place))
  (:action move
    :parameters (?curpos ?nextpos - place)
    :precondition (and (at-robot ?curpos) (connected ?curpos ?nextpos))
    :effect (and (at-robot ?nextpos) (not (at-robot ?curpos)) (visited ?nextpos))))
"""


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_a_time_limit_stops_m_h_dijkstra_that_would_run_for_seconds(engine: str) -> None:
    """Visit-all on a 5x4 grid has 10^7 M_H states; the first state the search meets with the
    beacon on makes M_H's Dijkstra settle all of them (about 3 s and 1 GB compiled) before it
    can say "unreachable". The time limit holds there too, with the status saying so (the
    kernel reads the clock inside that Dijkstra, and Python between kernel calls, which the
    Dijkstra's growing arrays also make)."""
    human = parse_domain(_VISIT_ALL_DOMAIN, "human.pddl")
    robot = parse_domain(_with_beacon(_VISIT_ALL_DOMAIN), "robot.pddl")
    model = compile_model(_forest())

    def search_input(width: int, height: int) -> SearchInput:
        robot_task, human_task = ground_pair(robot, human, parse_problem(_visit_all(width, height), "p.pddl", robot))
        return SearchInput(robot_task, human_task, model, [("move p0-0 p1-0",)], expected_complete=False)

    reconcile(search_input(2, 1), max_cost=3, budget=ReconcileBudget.unlimited(), engine=engine)  # loaded
    inp = search_input(5, 4)
    start = time.perf_counter()
    result = reconcile(inp, max_cost=3, budget=ReconcileBudget(max_nodes=None, time_limit=0.1, max_solutions=None),
                       engine=engine)  # type: ignore[arg-type]
    elapsed = time.perf_counter() - start
    assert result.status == "time_limit"
    assert elapsed < 0.6
