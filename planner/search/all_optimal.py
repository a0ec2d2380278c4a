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
"""

from __future__ import annotations

import time
from heapq import heappop, heappush

from planner.errors import PlannerError
from planner.search.astar import astar
from planner.search.budget import Budget
from planner.search.heuristics import HEURISTICS, Heuristic
from planner.search.results import OptimalPlanSet
from planner.search.successors import SuccessorGenerator
from planner.task import Task

Edges = dict[int, list[tuple[int, int, int]]]  # state -> [(action index, successor, cost)], by index


def all_optimal_plans(task: Task, *, limit: int = 1000, time_limit: float | None = None,
                      heuristic: str = "lmcut") -> OptimalPlanSet:
    """All cost-optimal loopless plans of `task`, at most `limit`; see the module docstring.

    On a timeout the plans found so far are returned with `complete=False` and status "timeout"
    (cost None if even C* was not found in time).
    """
    if limit < 0:
        raise PlannerError(f"the plan limit must be non-negative, got {limit}")
    make = HEURISTICS.get(heuristic)
    if make is None:
        raise PlannerError(f"unknown heuristic '{heuristic}'; choose from {', '.join(HEURISTICS)}")
    budget = Budget(time_limit, None, time.perf_counter())
    h = _memoized(make(task))
    gen = SuccessorGenerator(task)
    first = astar(task, h, budget, gen)
    if first.status != "solved":
        complete = first.status == "unsolvable"
        return OptimalPlanSet(None, (), complete, first.status, budget.elapsed())
    assert first.cost is not None
    c_star = first.cost
    region = optimal_region(task, h, gen, c_star, budget)
    if region is None:
        return OptimalPlanSet(c_star, (), False, "timeout", budget.elapsed())
    edges, goals = region
    to_go = cost_to_go(edges, goals)
    plans, complete, timed_out = _enumerate(task, edges, to_go, c_star, limit, budget)
    return OptimalPlanSet(c_star, plans, complete, "timeout" if timed_out else "solved", budget.elapsed())


def _memoized(h: Heuristic) -> Heuristic:
    """One heuristic value per state across phases 1 and 2: the region's Dijkstra revisits most
    of the states A* evaluated, and LM-cut is the dominant cost of both."""
    cache: dict[int, int | None] = {}

    def memo(state: int) -> int | None:
        if state in cache:
            return cache[state]
        value = cache[state] = h(state)
        return value

    return memo


def optimal_region(task: Task, h: Heuristic, gen: SuccessorGenerator, c_star: int,
                   budget: Budget) -> tuple[Edges, list[int]] | None:
    """Phase 2: the region's edges and its goal states; None when time ran out."""
    actions = task.actions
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
            return None
        if state & goal_pos == goal_pos and not state & goal_neg:
            goals.append(state)
        out: list[tuple[int, int, int]] = []
        for i in gen.applicable(state):
            a = actions[i]
            child = (state & ~a.delete) | a.add
            gc = gs + a.cost
            if child in hval:
                hc = hval[child]
            else:
                hc = hval[child] = h(child)
            if hc is None or gc + hc > c_star:
                continue
            out.append((i, child, a.cost))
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
               budget: Budget) -> tuple[tuple[tuple[str, ...], ...], bool, bool]:
    """Phase 3, iteratively (plans with many zero-cost steps would overflow Python's stack).

    Returns (plans, complete, timed_out)."""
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
            return tuple(plans[:limit]), False, False
        if budget.out_of_time():
            return tuple(plans[:limit]), False, True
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
        return tuple(plans[:limit]), False, False
    return tuple(plans), True, False
