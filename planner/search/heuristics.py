"""Admissible heuristics for the optimal searches: blind, h^max and LM-cut (Helmert & Domshlak 2009).

All work on the delete relaxation of the task, restricted to what can matter for the goal:
- negative preconditions and negative goals are dropped (relaxing them keeps admissibility);
- static atoms (no action adds or deletes them) are dropped from preconditions, since grounding
  kept only actions whose static preconditions hold initially, hence in every reachable state;
- only goal-relevant actions are kept (backward from the goal: an action is relevant when it adds
  a relevant atom; its preconditions become relevant). Irrelevant actions can neither lower the
  h^max of the goal nor appear in an LM-cut landmark.
Two artificial atoms are added: TRUE (in every state, precondition of actions that have no
other) and GOAL (added by a zero-cost goal action whose preconditions are the goal atoms).

A heuristic is a callable `state -> int | None`; None means a proven dead end (the relaxed goal is
unreachable from the state, so the real one is too).

LM-cut is the default of `optimal_plan`: it is what makes the IPC instances under ../shared/ipc
tractable in Python (see bench/planner.py for the figures against h^max and blind search).
"""

from __future__ import annotations

from collections.abc import Callable
from heapq import heappop, heappush

from planner.task import Task, iter_bits

Heuristic = Callable[[int], "int | None"]

_INF = float("inf")


class RelaxedTask:
    """The goal-relevant delete relaxation of a task, as flat integer lists for fast loops."""

    def __init__(self, task: Task) -> None:
        fluent = task.fluent_mask
        static_true = task.init & ~fluent
        n = len(task.atoms)
        self.TRUE = n
        self.GOAL = n + 1
        self.num_atoms = n + 2
        self.unsolvable = bool(task.goal_pos & ~fluent & ~static_true)
        goal_atoms = list(iter_bits(task.goal_pos & fluent))

        candidates: list[tuple[list[int], list[int], int]] = []
        for a in task.actions:
            if a.pre_pos & ~fluent & ~static_true:
                continue  # a static precondition that never holds: the action never applies
            candidates.append((list(iter_bits(a.pre_pos & fluent)), list(iter_bits(a.add)), a.cost))

        achievers: dict[int, list[int]] = {}
        for k, (_, add, _) in enumerate(candidates):
            for q in add:
                achievers.setdefault(q, []).append(k)
        relevant_atoms = set(goal_atoms)
        relevant_actions: set[int] = set()
        stack = list(goal_atoms)
        while stack:
            q = stack.pop()
            for k in achievers.get(q, ()):
                if k not in relevant_actions:
                    relevant_actions.add(k)
                    for p in candidates[k][0]:
                        if p not in relevant_atoms:
                            relevant_atoms.add(p)
                            stack.append(p)

        pre: list[list[int]] = []
        add: list[list[int]] = []
        cost: list[int] = []
        for k in sorted(relevant_actions):
            p, e, c = candidates[k]
            pre.append(p or [self.TRUE])
            add.append([q for q in e if q in relevant_atoms])
            cost.append(c)
        pre.append(goal_atoms or [self.TRUE])
        add.append([self.GOAL])
        cost.append(0)
        self.goal_action = len(cost) - 1
        self.pre = pre
        self.add = add
        self.cost = cost
        self.num_pre = [len(p) for p in pre]
        self.pre_of: list[list[int]] = [[] for _ in range(self.num_atoms)]
        self.achievers: list[list[int]] = [[] for _ in range(self.num_atoms)]
        for k in range(len(cost)):
            for p in pre[k]:
                self.pre_of[p].append(k)
            for q in add[k]:
                self.achievers[q].append(k)
        mask = 0
        for q in relevant_atoms:
            mask |= 1 << q
        self.relevant_mask = mask

    def state_atoms(self, state: int) -> list[int]:
        """The relevant atoms true in `state`, plus TRUE."""
        atoms = list(iter_bits(state & self.relevant_mask))
        atoms.append(self.TRUE)
        return atoms

    def hmax(self, atoms: list[int], cost: list[int],
             children: list[list[int]] | None = None) -> tuple[list[float], list[int]]:
        """h^max of every atom from `atoms` under action costs `cost`, and each action's
        supporter: the precondition with the largest h^max (-1 if the action is unreached).
        When `children` (one empty list per atom) is given, `children[p]` receives the actions
        that `p` supports.

        Generalised Dijkstra: an action fires when its last precondition is popped, and that
        last one is its supporter."""
        h: list[float] = [_INF] * self.num_atoms
        remaining = self.num_pre[:]
        supporter = [-1] * len(cost)
        pre_of, add = self.pre_of, self.add
        heap: list[tuple[float, int]] = []
        for p in atoms:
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
                    if children is not None:
                        children[p].append(k)
                    v = c + cost[k]
                    for q in add[k]:
                        if v < h[q]:
                            h[q] = v
                            heappush(heap, (v, q))
        return h, supporter


def blind(task: Task) -> Heuristic:
    """0 on every state (the cheapest action cost on non-goal states would also be admissible,
    but plain 0 is what Fast Downward's `blind()` baseline in bench/planner.py is compared with)."""

    def h(state: int) -> int | None:
        return 0

    return h


def hmax(task: Task) -> Heuristic:
    """h^max (Bonet & Geffner 2001): the cost of the dearest goal atom in the relaxation."""
    rt = RelaxedTask(task)

    def h(state: int) -> int | None:
        if rt.unsolvable:
            return None
        values, _ = rt.hmax(rt.state_atoms(state), rt.cost)
        v = values[rt.GOAL]
        return None if v == _INF else int(v)

    return h


def lmcut(task: Task) -> Heuristic:
    """LM-cut: repeatedly find a disjunctive action landmark as a cut in the h^max
    justification graph, add its cheapest cost, and make its actions that much cheaper.
    Admissible, and at least as large as h^max.

    As in Fast Downward, h^max is computed in full once per state and then updated
    incrementally after each cut: costs only drop, so only the effects of the cut actions and
    what they support can get cheaper (a decrease-only Dijkstra from there)."""
    rt = RelaxedTask(task)
    GOAL, n_atoms = rt.GOAL, rt.num_atoms
    pre_of, pre, add, achievers = rt.pre_of, rt.pre, rt.add, rt.achievers

    def h(state: int) -> int | None:
        if rt.unsolvable:
            return None
        atoms = rt.state_atoms(state)
        cost = rt.cost[:]
        children: list[list[int]] = [[] for _ in range(n_atoms)]  # actions each atom supports
        values, supporter = rt.hmax(atoms, cost, children)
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
            # Everything reachable from the state without entering the zone; the actions that
            # cross into it form the cut.
            seen = bytearray(n_atoms)
            for p in atoms:
                seen[p] = 1
            stack = atoms[:]
            cut: list[int] = []
            while stack:
                p = stack.pop()
                for k in children[p]:
                    effects = add[k]
                    for q in effects:
                        if zone[q]:
                            cut.append(k)
                            break
                    else:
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
                supported = children[p]
                for k in supported[:]:
                    best, best_value = p, c
                    for r in pre[k]:
                        if values[r] > best_value:
                            best, best_value = r, values[r]
                    if best != p:
                        supporter[k] = best
                        supported.remove(k)
                        children[best].append(k)
                    v = best_value + cost[k]
                    for q in add[k]:
                        if v < values[q]:
                            values[q] = v
                            heappush(heap, (v, q))
        return total

    return h


HEURISTICS: dict[str, Callable[[Task], Heuristic]] = {"lmcut": lmcut, "hmax": hmax, "blind": blind}
