"""Every cost-optimal loopless plan of a task: the expected-plan set E(P_H) of READING.md.

Three phases, so that the enumeration never explores a branch that cannot end in an optimal plan:
1. C* = the optimal cost, by A* (`astar`).
2. The *optimal region*: Dijkstra from the initial state over the states s with
   g*(s) + h(s) <= C*, for the admissible heuristic h, keeping every edge that stays inside. Every
   state on an optimal plan is in it (its g* + h* is C*, and h <= h*), and so is every state on an
   optimal continuation of a region state, so backward Dijkstra over the region's edges from its
   goal states gives the EXACT cost-to-go h*(s) of each region state.
3. Depth-first enumeration from the initial state along the edges s -a-> s' with
   cost(path to s) + cost(a) + h*(s') == C*, never entering a state already on the path
   (loopless: zero-cost actions may form cycles, which this is what rules out). A plan is emitted
   on reaching a goal state with cost C*; the search goes on from there, because zero-cost actions
   can extend an optimal plan into another one that ends in another goal state.

Children are tried in action-name order, so plans come out in lexicographic order of their
action-name sequences, a plan before its extensions. The set is cut after `limit` plans; one
more is looked for, so `complete` is False exactly when more optimal plans exist.

Budgets. Zero-cost cycles can make phase 3 walk long loopless paths that end nowhere (every state
on them can reach a goal at cost C*, but only through states already on the path), and large
tasks make phase 2 store many states. Besides `time_limit`, `max_nodes` bounds the nodes of all
three phases together and `max_memory_mb` the growth of the process's resident memory; the
result's `status` ("timeout" / "limit") and `stopped_by` say which budget ended the work, and
the plans found until then are returned.
"""

from __future__ import annotations

from heapq import heappop, heappush

from planner.errors import PlannerError
from planner.search.astar import astar
from planner.search.budget import OutOfTime, SearchBudget, StoppedBy
from planner.search.heuristics import HEURISTICS, Heuristic
from planner.search.results import OptimalPlanSet
from planner.search.successors import SuccessorGenerator
from planner.task import Task

Edges = dict[int, list[tuple[int, int, int]]]  # state -> [(action index, successor, cost)], by index


def all_optimal_plans(task: Task, *, limit: int = 1000, time_limit: float | None = None,
                      max_nodes: int | None = None, max_memory_mb: float | None = None,
                      heuristic: str = "lmcut") -> OptimalPlanSet:
    """All cost-optimal loopless plans of `task`, at most `limit`; see the module docstring.

    When a budget (`time_limit` seconds, `max_nodes`, `max_memory_mb`) runs out, the plans found
    so far are returned with `complete=False`, status "timeout" (time) or "limit" (the others)
    and `stopped_by` naming the budget; cost is None if even C* was not found.
    """
    if limit < 0:
        raise PlannerError(f"the plan limit must be non-negative, got {limit}")
    budget = SearchBudget(time_limit=time_limit, max_nodes=max_nodes, max_memory_mb=max_memory_mb)
    make = HEURISTICS.get(heuristic)
    if make is None:
        raise PlannerError(f"unknown heuristic '{heuristic}'; choose from {', '.join(HEURISTICS)}")
    try:  # the set-ups read the clock too: on large tasks they take about a second
        h = _memoized(make(task, deadline=budget.deadline))
        gen = SuccessorGenerator(task, budget.deadline)
    except OutOfTime:
        return OptimalPlanSet(None, (), False, "timeout", budget.elapsed(), "time_limit", budget.nodes)
    first = astar(task, h, budget, gen)
    if first.status != "solved":
        complete = first.status == "unsolvable"
        return OptimalPlanSet(None, (), complete, first.status, budget.elapsed(), first.stopped_by, budget.nodes)
    assert first.cost is not None
    c_star = first.cost
    try:
        edges, goals = optimal_region(task, h, gen, c_star, budget)
    except _Stopped as stop:
        return _cut_short(c_star, (), stop.by, budget)
    to_go = cost_to_go(edges, goals)
    plans, complete, by = _enumerate(task, edges, to_go, c_star, limit, budget)
    if by is not None:
        return _cut_short(c_star, plans, by, budget)
    return OptimalPlanSet(c_star, plans, complete, "solved", budget.elapsed(), None, budget.nodes)


class _Stopped(Exception):
    def __init__(self, by: StoppedBy) -> None:
        super().__init__(by)
        self.by = by


def _cut_short(c_star: int, plans: tuple[tuple[str, ...], ...], by: StoppedBy,
               budget: SearchBudget) -> OptimalPlanSet:
    return OptimalPlanSet(c_star, plans, False, "timeout" if by == "time_limit" else "limit",
                          budget.elapsed(), by, budget.nodes)


def _memoized(h: Heuristic) -> Heuristic:
    """One heuristic value per state across phases 1 and 2: the region's Dijkstra revisits most
    of the states A* evaluated, and LM-cut is the dominant cost of both. The blind heuristic
    is returned as it is: A* recognises it (`constant_zero`) and a cache would only cost."""
    if getattr(h, "constant_zero", False):
        return h
    cache: dict[int, int | None] = {}

    def memo(state: int) -> int | None:
        if state in cache:
            return cache[state]
        value = cache[state] = h(state)
        return value

    return memo


def optimal_region(task: Task, h: Heuristic, gen: SuccessorGenerator, c_star: int,
                   budget: SearchBudget) -> tuple[Edges, list[int]]:
    """Phase 2: the region's edges and its goal states; raises `_Stopped` when a budget runs out
    (the heuristic's `OutOfTime` included)."""
    try:
        return _region(task, h, gen, c_star, budget)
    except OutOfTime:
        raise _Stopped("time_limit") from None


def _region(task: Task, h: Heuristic, gen: SuccessorGenerator, c_star: int,
            budget: SearchBudget) -> tuple[Edges, list[int]]:
    goal_pos, goal_neg = task.goal_pos, task.goal_neg
    init = task.init
    g: dict[int, int] = {init: 0}
    hval: dict[int, int | None] = {init: h(init)}
    edges: Edges = {}
    goals: list[int] = []
    heap: list[tuple[int, int]] = [(0, init)]
    while heap:
        gs, state = heappop(heap)
        if gs != g[state] or state in edges:
            continue
        if budget.out_of_time():
            raise _Stopped("time_limit")
        by = budget.count_node()
        if by is not None:
            raise _Stopped(by)
        if state & goal_pos == goal_pos and not state & goal_neg:
            goals.append(state)
        out: list[tuple[int, int, int]] = []
        for i, child, cost in gen.successors(state):
            gc = gs + cost
            if child in hval:
                hc = hval[child]
            else:
                hc = hval[child] = h(child)
            if hc is None or gc + hc > c_star:
                continue
            out.append((i, child, cost))
            old = g.get(child)
            if old is None or gc < old:
                g[child] = gc
                heappush(heap, (gc, child))
        edges[state] = out
    return edges, goals


def cost_to_go(edges: Edges, goals: list[int]) -> dict[int, int]:
    """Exact cost to the nearest goal state for every state of the region that can reach one."""
    reverse: dict[int, list[tuple[int, int]]] = {}
    for state, out in edges.items():
        for _, child, cost in out:
            reverse.setdefault(child, []).append((state, cost))
    dist: dict[int, int] = {s: 0 for s in goals}
    heap = [(0, s) for s in goals]
    while heap:
        d, state = heappop(heap)
        if d != dist[state]:
            continue
        for pred, cost in reverse.get(state, ()):
            nd = d + cost
            old = dist.get(pred)
            if old is None or nd < old:
                dist[pred] = nd
                heappush(heap, (nd, pred))
    return dist


def _enumerate(task: Task, edges: Edges, to_go: dict[int, int], c_star: int, limit: int,
               budget: SearchBudget) -> tuple[tuple[tuple[str, ...], ...], bool, StoppedBy | None]:
    """Phase 3, iteratively (plans with many zero-cost steps would overflow Python's stack).
    Each step along an edge is a node of the budget.

    Returns (plans, complete, the budget that stopped it or None)."""
    names = [a.name for a in task.actions]
    goal_pos, goal_neg = task.goal_pos, task.goal_neg
    init = task.init
    plans: list[tuple[str, ...]] = []
    path_actions: list[int] = []
    on_path = {init}
    path_states = [init]
    # Each frame: (state, its g, iterator position into edges[state]).
    frames: list[list[int]] = [[init, 0, 0]]
    if init & goal_pos == goal_pos and not init & goal_neg and c_star == 0:
        plans.append(())
    while frames:
        if len(plans) > limit:
            return tuple(plans[:limit]), False, None
        if budget.out_of_time():
            return tuple(plans[:limit]), False, "time_limit"
        frame = frames[-1]
        state, gs, k = frame
        out = edges.get(state, ())
        advanced = False
        while k < len(out):
            i, child, cost = out[k]
            k += 1
            gc = gs + cost
            rest = to_go.get(child)
            if rest is None or gc + rest != c_star or child in on_path:
                continue
            frame[2] = k
            by = budget.count_node()
            if by is not None:
                return tuple(plans[:limit]), False, by
            path_actions.append(i)
            path_states.append(child)
            on_path.add(child)
            frames.append([child, gc, 0])
            if gc == c_star and child & goal_pos == goal_pos and not child & goal_neg:
                plans.append(tuple(names[j] for j in path_actions))
            advanced = True
            break
        if advanced:
            continue
        frames.pop()
        on_path.discard(path_states.pop())
        if path_actions:
            path_actions.pop()
    if len(plans) > limit:
        return tuple(plans[:limit]), False, None
    return tuple(plans), True, None
