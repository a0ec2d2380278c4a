"""A* with an admissible heuristic: the built-in cost-optimal planner.

Choices, each for a reason:
- States are the task's int bitsets; `g`, parents and heuristic values live in dicts keyed by them.
- Ties on f are broken by lower h, then first-in-first-out, as Fast Downward's `astar` does, so
  the plan found is deterministic.
- Heuristic values are computed lazily, when a state is first popped rather than generated: a
  child is queued with the bound `h(parent) - cost(action)`, which is admissible because h is
  admissible, and re-queued with its real value if that is larger. A* never pops most of the
  states of its last f-layer, so this saves most LM-cut calls, the dominant cost in Python.
- LM-cut is admissible but not consistent, so a state reached again more cheaply is re-opened;
  the goal test happens when a state is popped, which keeps the first plan optimal.
- Zero-cost actions are fine: they can only re-open states, never loop (g must strictly drop).
"""

from __future__ import annotations

import time
from heapq import heappop, heappush

from planner.errors import PlannerError
from planner.search.budget import Budget
from planner.search.heuristics import HEURISTICS, Heuristic
from planner.search.results import SearchResult
from planner.search.successors import SuccessorGenerator
from planner.task import Task

_UNKNOWN = -1


def astar(task: Task, heuristic: Heuristic, budget: Budget,
          successors: SuccessorGenerator | None = None) -> SearchResult:
    """Run A*; see the module docstring. `budget` bounds time and expansions."""
    gen = successors or SuccessorGenerator(task)
    actions = task.actions
    goal_pos, goal_neg = task.goal_pos, task.goal_neg
    init = task.init
    g: dict[int, int] = {init: 0}
    parent: dict[int, tuple[int, int]] = {}
    hval: dict[int, int | None] = {}
    heap: list[tuple[int, int, int, int, int]] = [(0, 0, 0, init, 0)]  # (f, h, order, state, g)
    order = 0
    expanded = 0
    while heap:
        f, _h, _, state, gs = heappop(heap)
        if gs != g[state]:
            continue  # a cheaper path to this state was queued since
        known = hval.get(state, _UNKNOWN)
        if known == _UNKNOWN:
            known = heuristic(state)
            hval[state] = known
        if known is None:
            continue  # dead end
        if gs + known > f:
            order += 1
            heappush(heap, (gs + known, known, order, state, gs))
            continue
        if state & goal_pos == goal_pos and not state & goal_neg:
            return SearchResult("solved", _plan(task, parent, state), gs, expanded, budget.elapsed())
        if budget.out_of_expansions(expanded):
            return SearchResult("limit", None, None, expanded, budget.elapsed())
        if budget.out_of_time():
            return SearchResult("timeout", None, None, expanded, budget.elapsed())
        expanded += 1
        for i in gen.applicable(state):
            a = actions[i]
            child = (state & ~a.delete) | a.add
            gc = gs + a.cost
            old = g.get(child)
            if old is not None and old <= gc:
                continue
            g[child] = gc
            parent[child] = (state, i)
            hc = hval.get(child, _UNKNOWN)
            if hc is None:
                continue
            if hc == _UNKNOWN:
                hc = max(known - a.cost, 0)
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
                 heuristic: str = "lmcut") -> SearchResult:
    """A cost-optimal plan of `task` by A* with `heuristic` ("lmcut", "hmax" or "blind").

    `time_limit` (seconds) and `max_expansions` end the search with status "timeout" / "limit".
    """
    started = time.perf_counter()
    make = HEURISTICS.get(heuristic)
    if make is None:
        raise PlannerError(f"unknown heuristic '{heuristic}'; choose from {', '.join(HEURISTICS)}")
    budget = Budget(time_limit, max_expansions, started)
    return astar(task, make(task), budget)
