"""Property tests on random small STRIPS tasks (zero-cost actions, negative preconditions and
dead ends included): the built-in searches against exhaustive oracles from search_tasks."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from search_tasks import exact_cost_to_go, loopless_plans, reachable_states

from planner.pddl.model import Domain, Problem
from planner.search import all_optimal_plans, optimal_plan
from planner.search.heuristics import hmax, lmcut
from planner.task import GroundAction, Task

N_ATOMS = 4  # 16 states: the exhaustive oracles stay fast even with many zero-cost actions


def _atoms(draw: st.DrawFn, low: int, high: int) -> int:
    """A sparse random set of atoms as a bitset (sparse sets make solvable, plan-rich tasks)."""
    chosen = draw(st.lists(st.integers(0, N_ATOMS - 1), min_size=low, max_size=high))
    return sum(1 << i for i in set(chosen))


@st.composite
def tasks(draw: st.DrawFn) -> Task:
    actions = []
    for i in range(draw(st.integers(1, 8))):
        pre_pos = _atoms(draw, 0, 2)
        pre_neg = _atoms(draw, 0, 1) & ~pre_pos
        add = _atoms(draw, 1, 2)
        delete = _atoms(draw, 0, 2) & ~add
        actions.append(GroundAction(f"a{i}", f"a{i}", (), pre_pos, pre_neg, add, delete, draw(st.integers(0, 2))))
    goal_pos = _atoms(draw, 1, 2)
    goal_neg = _atoms(draw, 0, 1) & ~goal_pos
    fluents = 0
    for a in actions:
        fluents |= a.add | a.delete
    return Task(tuple(f"(p{i})" for i in range(N_ATOMS)), _atoms(draw, 0, 3), goal_pos, goal_neg,
                tuple(actions), fluents, Domain("random"), Problem("random", "random"))


LIMIT = 2000
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(tasks())
def test_optimal_cost_is_the_exact_cost_to_go(task: Task) -> None:
    exact = exact_cost_to_go(task, reachable_states(task)).get(task.init)
    for heuristic in ("lmcut", "hmax", "blind"):
        r = optimal_plan(task, heuristic=heuristic)
        if exact is None:
            assert r.status == "unsolvable"
        else:
            assert r.status == "solved" and r.cost == exact


@SETTINGS
@given(tasks())
def test_lmcut_is_admissible_and_dominates_hmax(task: Task) -> None:
    graph = reachable_states(task)
    exact = exact_cost_to_go(task, graph)
    hl, hm = lmcut(task), hmax(task)
    for state in graph:
        lm, m = hl(state), hm(state)
        if lm is None:
            assert state not in exact
            continue
        assert m is not None and m <= lm
        if state in exact:
            assert lm <= exact[state]


@SETTINGS
@given(tasks(), st.integers(0, 5))
def test_all_optimal_plans_are_exactly_the_cheapest_loopless_plans(task: Task, limit: int) -> None:
    found = all_optimal_plans(task, limit=LIMIT)
    exact = exact_cost_to_go(task, reachable_states(task)).get(task.init)
    if exact is None:
        assert (found.cost, found.plans, found.complete) == (None, (), True)
        return
    expected = sorted(set(loopless_plans(task, exact)))
    assert found.cost == exact
    # Zero-cost actions can make thousands of optimal loopless plans even on 16 states.
    assert list(found.plans) == expected[:LIMIT] and found.complete == (len(expected) <= LIMIT)
    cut = all_optimal_plans(task, limit=limit)
    assert cut.plans == tuple(expected[:limit]) and cut.complete == (len(expected) <= limit)
