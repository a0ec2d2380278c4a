"""Budgets that hold: a time limit stops the search inside one expensive heuristic evaluation, and
the node and memory budgets of `all_optimal_plans` stop dead branches on zero-cost cycles, each
reported by name. No timing thresholds: the tests assert which budget stopped the search and
that it did stop where nothing else would have."""

from __future__ import annotations

import time

import pytest
from search_tasks import chains, clique, toggles

from planner.errors import PlannerError
from planner.search import all_optimal_plans, optimal_plan
from planner.search import relaxed
from planner.search.budget import OutOfTime, SearchBudget, resident_mb
from planner.search.heuristics import hmax, lmcut
from planner.search.packed import packed_task
from planner.search.successors import SuccessorGenerator
from planner.validate import validate


def test_the_chain_task_is_what_it_claims() -> None:
    task = chains(3, 4)
    assert lmcut(task)(task.init) == 12 and hmax(task)(task.init) == 4
    r = optimal_plan(task)
    assert r.status == "solved" and r.cost == 12


def test_one_lmcut_evaluation_stops_at_the_deadline(monkeypatch: pytest.MonkeyPatch) -> None:
    """The kernel reads the clock inside its cut loop: with a passed deadline the evaluation of a
    state whose LM-cut needs 10,000 cuts raises instead of finishing. (The set-up's own clock
    reading is switched off here: the next test holds it to the deadline.)"""
    monkeypatch.setattr(relaxed, "check_deadline", lambda deadline: None)
    task, small = chains(100, 100), chains(3, 4)
    h = lmcut(task, deadline=time.perf_counter())
    with pytest.raises(OutOfTime):
        h(task.init)
    assert lmcut(small, deadline=time.perf_counter())(small.init) == 12  # too little work to look at the clock


def test_the_heuristic_and_successor_set_ups_stop_at_the_deadline() -> None:
    """On tasks with tens of thousands of actions the relaxed task, the successor buckets and the
    blind search's packed arrays take about a second to build (openstacks-sat14 in the corpus
    test): each reads the clock."""
    task = chains(100, 100)
    with pytest.raises(OutOfTime):
        lmcut(task, deadline=time.perf_counter())
    with pytest.raises(OutOfTime):
        SuccessorGenerator(task, time.perf_counter())
    with pytest.raises(OutOfTime):  # the compiled blind search's arrays
        packed_task(task, SuccessorGenerator(task), time.perf_counter())


def test_a_time_limit_holds_inside_an_expensive_first_evaluation() -> None:
    task = chains(100, 100)
    r = optimal_plan(task, time_limit=0.05)
    assert (r.status, r.stopped_by, r.plan, r.expanded) == ("timeout", "time_limit", None, 0)
    found = all_optimal_plans(task, time_limit=0.05)
    assert (found.status, found.stopped_by, found.cost, found.plans, found.complete) == (
        "timeout", "time_limit", None, (), False)


def test_the_expansion_budget_is_reported_by_name() -> None:
    r = optimal_plan(chains(3, 4), max_expansions=2, heuristic="blind")
    assert (r.status, r.stopped_by, r.expanded) == ("limit", "max_expansions", 2)


def test_a_node_budget_stops_dead_branches_on_zero_cost_cycles() -> None:
    task = clique(9)
    full = all_optimal_plans(clique(5), limit=100_000)
    assert full.complete and full.status == "solved" and full.stopped_by is None and full.cost == 1
    cut = all_optimal_plans(task, limit=100_000, max_nodes=2000)
    assert (cut.status, cut.stopped_by, cut.complete, cut.cost) == ("limit", "max_nodes", False, 1)
    assert cut.nodes == 2001  # the node that would have exceeded the budget is counted, not searched
    assert cut.plans and list(cut.plans) == sorted(cut.plans)
    for plan in cut.plans:
        v = validate(task, plan)
        assert v.valid and v.cost == 1
    more = all_optimal_plans(task, limit=100_000, max_nodes=8000)
    assert more.plans[:len(cut.plans)] == cut.plans and len(more.plans) > len(cut.plans)


@pytest.mark.skipif(resident_mb() is None, reason="resident memory is read from /proc/self/statm")
def test_a_memory_budget_stops_a_region_that_outgrows_it() -> None:
    """Resident memory is what is measured, and memory freed by earlier tests in this process is
    reused before it grows: the budget is small against what the task needs (A* and the region
    store 2^16 states each, the region's edges 16 per state: tens of MiB)."""
    found = all_optimal_plans(toggles(16), max_memory_mb=1, heuristic="blind")
    assert (found.status, found.stopped_by, found.complete) == ("limit", "max_memory_mb", False)
    assert found.nodes < 2 * 2 ** 16  # stopped before the region had stored every state


def test_budgets_are_keyword_only_and_checked() -> None:
    with pytest.raises(TypeError):
        SearchBudget(1.0, 10)  # type: ignore[misc]
    for bad in ({"time_limit": -1}, {"max_nodes": -1}, {"max_memory_mb": -0.5}, {"max_expansions": -2}):
        with pytest.raises(PlannerError, match="must be non-negative"):
            SearchBudget(**bad)
    with pytest.raises(PlannerError, match="max_nodes must be non-negative"):
        all_optimal_plans(clique(4), max_nodes=-1)


def test_the_kernels_clock_is_perf_counter() -> None:
    """Deadlines are `time.perf_counter()` readings and the kernels compare their own clock with them."""
    from planner.search.kernels import _now

    _now()
    for _ in range(100):
        before = time.perf_counter()
        now = _now()
        assert before <= now <= time.perf_counter()
