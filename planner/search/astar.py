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
- With the blind heuristic (h = 0 everywhere) A* is uniform-cost search, and
  `uniform_cost_reference` runs it with a bucket per g value instead of a heap of
  (f, h, order, ...) tuples: the same order of expansions (FIFO among equal g, which is A*'s
  tie-breaking when h is 0), the same plan and expansion count, without the heap's tuple
  comparisons and heuristic look-ups. `astar` runs its compiled translation
  (`planner.search.blind_kernel`, over states as rows of 64-bit words), which returns the same
  result five to ten times faster (bench/planner.py); this one is the readable definition the
  tests compare it with.
- With h^max or LM-cut (the heuristics `HEURISTICS` builds, which say what they were built
  from) `astar` runs `planner.search.astar_kernel`, the compiled translation of
  `astar_reference`: the same pops, plan and expansion count, without Python's per-expansion
  cost, which on small tasks was larger than the evaluation itself. Any other heuristic runs
  `astar_reference`.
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
    try:
        gen = successors or SuccessorGenerator(task, budget.deadline)
    except OutOfTime:
        return _stopped("time_limit", budget, 0)
    if getattr(heuristic, "constant_zero", False):
        # Imported here, not at the top: planner.compiled_states, which the kernel uses, imports
        # planner.search itself.
        from planner.search.blind_kernel import uniform_cost

        return uniform_cost(task, budget, gen)
    relaxed = getattr(heuristic, "relaxed", None)
    if relaxed is not None:
        from planner.search.astar_kernel import astar_compiled

        return astar_compiled(task, relaxed, budget, gen)
    return astar_reference(task, heuristic, budget, gen)


def _stopped(by: StoppedBy, budget: SearchBudget, expanded: int) -> SearchResult:
    status = "timeout" if by == "time_limit" else "limit"
    return SearchResult(status, None, None, expanded, budget.elapsed(), stopped_by=by)


def astar_reference(task: Task, heuristic: Heuristic, budget: SearchBudget, gen: SuccessorGenerator) -> SearchResult:
    """A* as the module docstring defines it, in plain Python: any heuristic, and the readable
    definition `planner.search.astar_kernel` (h^max and LM-cut, compiled) is tested against."""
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


def uniform_cost_reference(task: Task, budget: SearchBudget, gen: SuccessorGenerator) -> SearchResult:
    """A* with h = 0, by buckets of equal g, in plain Python (see the module docstring)."""
    goal_pos, goal_neg = task.goal_pos, task.goal_neg
    init = task.init
    successors = gen.successors
    g: dict[int, int] = {init: 0}
    parent: dict[int, tuple[int, int]] = {}
    buckets: dict[int, list[int]] = {0: [init]}
    pending = [0]  # the g values that have a bucket, as a heap
    expanded = 0
    timed = budget.time_limit is not None
    deadline = budget.deadline or 0.0
    clock = time.perf_counter
    max_expansions = budget.max_expansions
    count_node = budget.count_node
    while pending:
        gs = heappop(pending)
        bucket = buckets[gs]
        # Zero-cost successors join this very bucket, behind the states already in it: the
        # list grows while it is walked, which is the FIFO order A*'s tie-breaking gives.
        for state in bucket:
            if g[state] != gs:
                continue  # reached more cheaply since, and expanded from there
            if timed and clock() >= deadline:
                return _stopped("time_limit", budget, expanded)
            if state & goal_pos == goal_pos and not state & goal_neg:
                return SearchResult("solved", _plan(task, parent, state), gs, expanded, budget.elapsed())
            if max_expansions is not None and expanded >= max_expansions:
                return _stopped("max_expansions", budget, expanded)
            by = count_node()
            if by is not None:
                return _stopped(by, budget, expanded)
            expanded += 1
            last_g, last = gs, bucket
            for i, child, cost in successors(state):
                gc = gs + cost
                old = g.get(child)
                if old is not None and old <= gc:
                    continue
                g[child] = gc
                parent[child] = (state, i)
                if gc != last_g:
                    last_g = gc
                    last = buckets.get(gc)  # type: ignore[assignment]
                    if last is None:
                        last = buckets[gc] = []
                        heappush(pending, gc)
                last.append(child)
        del buckets[gs]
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
    try:
        h = make(task, deadline=budget.deadline)  # its set-up reads the clock too
    except OutOfTime:
        return _stopped("time_limit", budget, 0)
    return astar(task, h, budget)
