"""Admissible heuristics for the optimal searches: blind, h^max and LM-cut (Helmert & Domshlak 2009).

h^max and LM-cut work on the goal-relevant delete relaxation (`planner.search.relaxed`).

A heuristic is a callable `state -> int | None`; None means a proven dead end (the relaxed goal is
unreachable from the state, so the real one is too). The factories take the search's deadline (a
`time.perf_counter()` reading, or None): one LM-cut evaluation on a large task can take long,
so the evaluation itself raises `OutOfTime` once the deadline has passed.

Each relaxed heuristic exists twice: `hmax_reference` / `lmcut_reference` below are the readable
definitions, in plain Python; `hmax` / `lmcut`, which the searches use, run the same steps compiled
(`planner.search.kernels`), about two orders of magnitude faster. Both return the same value on
every state (tests/planner/test_search_kernels.py).

LM-cut is the default of `optimal_plan`: it is what makes the IPC instances under ../shared/ipc
tractable (see bench/planner.py for the figures against Fast Downward).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from heapq import heappop, heappush

from planner.search.budget import OutOfTime
from planner.search.kernels import DEAD_END, INTERRUPTED, relaxed_heuristic
from planner.search.relaxed import RelaxedTask
from planner.task import Task

Heuristic = Callable[[int], "int | None"]
HeuristicFactory = Callable[..., Heuristic]

_INF = math.inf


@dataclass(frozen=True)
class RelaxedHeuristic:
    """What a compiled h^max / LM-cut closure was built from, so that `astar` can run the whole
    search compiled instead of calling it (`_compiled` attaches it to its closure)."""

    relaxed: RelaxedTask
    want_lmcut: bool
    deadline: float  # of the evaluations (inf: none), as the closure has it


def blind(task: Task, *, deadline: float | None = None) -> Heuristic:
    """0 on every state (the cheapest action cost on non-goal states would also be admissible,
    but plain 0 is what Fast Downward's `blind()` baseline in bench/planner.py is compared with)."""

    def h(state: int) -> int | None:
        return 0

    h.constant_zero = True  # type: ignore[attr-defined]  # the searches then skip the calls
    return h


def _compiled(task: Task, deadline: float | None, want_lmcut: bool) -> Heuristic:
    rt = RelaxedTask(task, deadline)  # raises OutOfTime past the deadline
    args = (want_lmcut, rt.TRUE, rt.GOAL, rt.infinity, rt.pre_start, rt.pre_flat, rt.add_start, rt.add_flat,
            rt.pre_of_start, rt.pre_of_flat, rt.achievers_start, rt.achievers_flat, rt.cost_array,
            math.inf if deadline is None else deadline)
    mask, width = rt.relevant_mask, rt.state_width

    def h(state: int) -> int | None:
        if rt.unsolvable:
            return None
        value = relaxed_heuristic((state & mask).to_bytes(width, "little"), *args)
        if value >= 0:
            return value
        if value == DEAD_END:
            return None
        assert value == INTERRUPTED
        raise OutOfTime

    h.relaxed = RelaxedHeuristic(rt, want_lmcut, args[-1])  # type: ignore[attr-defined]  # astar runs it compiled
    return h


def hmax(task: Task, *, deadline: float | None = None) -> Heuristic:
    """h^max (Bonet & Geffner 2001): the cost of the dearest goal atom in the relaxation."""
    return _compiled(task, deadline, want_lmcut=False)


def lmcut(task: Task, *, deadline: float | None = None) -> Heuristic:
    """LM-cut (see `lmcut_reference` for the steps), compiled."""
    return _compiled(task, deadline, want_lmcut=True)


def _hmax_values(rt: RelaxedTask, atoms: list[int], cost: list[int]) -> tuple[list[float], list[int]]:
    """h^max of every atom from `atoms` under action costs `cost`, and each action's supporter:
    the precondition with the largest h^max (-1 if the action is unreached).

    Generalised Dijkstra: an action fires when its last precondition is popped, and that last
    one is its supporter (among equal values, the one popped last: the largest atom)."""
    h: list[float] = [_INF] * rt.num_atoms
    remaining = rt.num_pre[:]
    supporter = [-1] * len(cost)
    pre_of, add = rt.pre_of, rt.add
    heap: list[tuple[float, int]] = []
    for p in atoms:  # ascending, so the list is already a heap
        h[p] = 0
        heap.append((0, p))
    while heap:
        c, p = heappop(heap)
        if c > h[p]:
            continue
        for k in pre_of[p]:
            remaining[k] -= 1
            if remaining[k] == 0:
                supporter[k] = p
                v = c + cost[k]
                for q in add[k]:
                    if v < h[q]:
                        h[q] = v
                        heappush(heap, (v, q))
    return h, supporter


def hmax_reference(task: Task, *, deadline: float | None = None) -> Heuristic:
    """h^max in plain Python: the definition the compiled `hmax` follows."""
    rt = RelaxedTask(task)

    def h(state: int) -> int | None:
        if rt.unsolvable:
            return None
        values, _ = _hmax_values(rt, rt.state_atoms(state), rt.cost)
        v = values[rt.GOAL]
        return None if v == _INF else int(v)

    return h


def lmcut_reference(task: Task, *, deadline: float | None = None) -> Heuristic:
    """LM-cut in plain Python: the definition the compiled `lmcut` follows, step for step.

    Repeatedly find a disjunctive action landmark as a cut in the h^max justification graph, add
    its cheapest cost, and make its actions that much cheaper. Admissible, and at least as large
    as h^max. As in Fast Downward, h^max is computed in full once per state and then updated
    incrementally after each cut: costs only drop, so only the effects of the cut actions and
    what they support can get cheaper (a decrease-only Dijkstra from there). An action's
    supporter is found by scanning the actions an atom is a precondition of, as Fast Downward
    does, rather than by keeping per-atom lists that would need updates on every change.
    `deadline` is ignored: this version exists to be read and tested against."""
    rt = RelaxedTask(task)
    GOAL, n_atoms = rt.GOAL, rt.num_atoms
    pre_of, pre, add, achievers = rt.pre_of, rt.pre, rt.add, rt.achievers

    def h(state: int) -> int | None:
        if rt.unsolvable:
            return None
        atoms = rt.state_atoms(state)
        cost = rt.cost[:]
        values, supporter = _hmax_values(rt, atoms, cost)
        if values[GOAL] == _INF:
            return None
        total = 0
        while values[GOAL] != 0:
            # The goal zone: atoms from which GOAL is reached through zero-cost actions.
            zone = bytearray(n_atoms)
            zone[GOAL] = 1
            stack = [GOAL]
            while stack:
                q = stack.pop()
                for k in achievers[q]:
                    if cost[k] == 0:
                        s = supporter[k]
                        if s >= 0 and not zone[s]:
                            zone[s] = 1
                            stack.append(s)
            # Everything reachable from the state through supporters without entering the
            # zone; the actions that cross into it form the cut.
            seen = bytearray(n_atoms)
            for p in atoms:
                seen[p] = 1
            stack = atoms[:]
            cut: list[int] = []
            while stack:
                p = stack.pop()
                for k in pre_of[p]:
                    if supporter[k] != p:
                        continue
                    effects = add[k]
                    if any(zone[q] for q in effects):
                        cut.append(k)
                        continue
                    for q in effects:
                        if not seen[q]:
                            seen[q] = 1
                            stack.append(q)
            m = min([cost[k] for k in cut])
            total += m
            heap: list[tuple[float, int]] = []
            for k in cut:
                cost[k] -= m
                v = values[supporter[k]] + cost[k]
                for q in add[k]:
                    if v < values[q]:
                        values[q] = v
                        heappush(heap, (v, q))
            while heap:
                c, p = heappop(heap)
                if c > values[p]:
                    continue
                # Only the actions p supports can get cheaper: for the others p is not the
                # dearest precondition, so their h^max does not move.
                for k in pre_of[p]:
                    if supporter[k] != p:
                        continue
                    best, best_value = p, c
                    for r in pre[k]:
                        if values[r] > best_value:
                            best, best_value = r, values[r]
                    supporter[k] = best
                    v = best_value + cost[k]
                    for q in add[k]:
                        if v < values[q]:
                            values[q] = v
                            heappush(heap, (v, q))
        return int(total)

    return h


HEURISTICS: dict[str, HeuristicFactory] = {"lmcut": lmcut, "hmax": hmax, "blind": blind}
#: The plain-Python definitions of the compiled heuristics, by the same names.
REFERENCE: dict[str, HeuristicFactory] = {"lmcut": lmcut_reference, "hmax": hmax_reference, "blind": blind}
