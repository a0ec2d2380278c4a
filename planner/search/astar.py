"""A* with an admissible heuristic: the built-in cost-optimal planner.

Choices, each for a reason:
- States are the task's int bitsets; `g`, parents and heuristic values live in dicts keyed by them.
- Ties on f are broken by lower h, then first-in-first-out, as Fast Downward's `astar` does, so
  the plan found is deterministic.
- Heuristic values are computed lazily, when a state is first popped rather than generated: a
  child is queued with the bound `h(parent) - cost(action)`, which is admissible because h is
  admissible, and re-queued with its real value if that is larger. A* never pops most of the
  states of its last f-layer, so this saves most LM-cut calls, the dominant cost.
- LM-cut is admissible but not consistent, so a state reached again more cheaply is re-opened;
  the goal test happens when a state is popped, which keeps the first plan optimal.
- Zero-cost actions are fine: they can only re-open states, never loop (g must strictly drop).
- The budget is checked on every pop, evaluations included, and the compiled heuristics check
  the deadline inside one evaluation too, so a time limit holds whatever one evaluation costs.
"""

from __future__ import annotations

import time
from heapq import heappop, heappush

from planner.errors import PlannerError
from planner.search.budget import OutOfTime, SearchBudget, StoppedBy
from planner.search.heuristics import HEURISTICS, Heuristic
from planner.search.results import SearchResult
from planner.search.successors import SuccessorGenerator
from planner.task import Task

_UNKNOWN = -1


def astar(task: Task, heuristic: Heuristic, budget: SearchBudget,
          successors: SuccessorGenerator | None = None) -> SearchResult:
    """Run A*; see the module docstring. `budget` bounds time, expansions, nodes and memory."""
    return _astar(task, heuristic, budget, successors or SuccessorGenerator(task))


def _stopped(by: StoppedBy, budget: SearchBudget, expanded: int) -> SearchResult:
    status = "timeout" if by == "time_limit" else "limit"
    return SearchResult(status, None, None, expanded, budget.elapsed(), stopped_by=by)


def _astar(task: Task, heuristic: Heuristic, budget: SearchBudget, gen: SuccessorGenerator) -> SearchResult:
    goal_pos, goal_neg = task.goal_pos, task.goal_neg
    init = task.init
    successors = gen.successors
    g: dict[int, int] = {init: 0}
    parent: dict[int, tuple[int, int]] = {}
    hval: dict[int, int | None] = {}
    heap: list[tuple[int, int, int, int, int]] = [(0, 0, 0, init, 0)]  # (f, h, order, state, g)
    order = 0
    expanded = 0
    timed = budget.time_limit is not None
    deadline = budget.deadline or 0.0
    clock = time.perf_counter
    max_expansions = budget.max_expansions
    count_node = budget.count_node
    while heap:
        f, _h, _, state, gs = heappop(heap)
        if gs != g[state]:
            continue  # a cheaper path to this state was queued since
        if timed and clock() >= deadline:
            return _stopped("time_limit", budget, expanded)
        known = hval.get(state, _UNKNOWN)
        if known == _UNKNOWN:
            try:
                known = heuristic(state)
            except OutOfTime:
                return _stopped("time_limit", budget, expanded)
            hval[state] = known
        if known is None:
            continue  # dead end
        if gs + known > f:
            order += 1
            heappush(heap, (gs + known, known, order, state, gs))
            continue
        if state & goal_pos == goal_pos and not state & goal_neg:
            return SearchResult("solved", _plan(task, parent, state), gs, expanded, budget.elapsed())
        if max_expansions is not None and expanded >= max_expansions:
            return _stopped("max_expansions", budget, expanded)
        by = count_node()
        if by is not None:
            return _stopped(by, budget, expanded)
        expanded += 1
        for i, child, cost in successors(state):
            gc = gs + cost
            old = g.get(child)
            if old is not None and old <= gc:
                continue
            g[child] = gc
            parent[child] = (state, i)
            hc = hval.get(child, _UNKNOWN)
            if hc is None:
                continue
            if hc == _UNKNOWN:
                hc = known - cost if known > cost else 0
            order += 1
            heappush(heap, (gc + hc, hc, order, child, gc))
    return SearchResult("unsolvable", None, None, expanded, budget.elapsed())


def _plan(task: Task, parent: dict[int, tuple[int, int]], state: int) -> tuple[str, ...]:
    steps: list[str] = []
    while state in parent:
        state, i = parent[state]
        steps.append(task.actions[i].name)
    steps.reverse()
    return tuple(steps)


def optimal_plan(task: Task, *, time_limit: float | None = None, max_expansions: int | None = None,
                 max_memory_mb: float | None = None, heuristic: str = "lmcut") -> SearchResult:
    """A cost-optimal plan of `task` by A* with `heuristic` ("lmcut", "hmax" or "blind").

    `time_limit` (seconds, heuristic evaluations included) ends the search with status
    "timeout"; `max_expansions` and `max_memory_mb` (growth of resident memory) with status
    "limit". `stopped_by` names the budget that ended it.
    """
    budget = SearchBudget(time_limit=time_limit, max_expansions=max_expansions, max_memory_mb=max_memory_mb)
    make = HEURISTICS.get(heuristic)
    if make is None:
        raise PlannerError(f"unknown heuristic '{heuristic}'; choose from {', '.join(HEURISTICS)}")
    return astar(task, make(task, deadline=budget.deadline), budget)
