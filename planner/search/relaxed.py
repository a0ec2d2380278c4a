"""The goal-relevant delete relaxation of a task, which h^max and LM-cut work on.

- negative preconditions and negative goals are dropped (relaxing them keeps admissibility);
- static atoms (no action adds or deletes them) are dropped from preconditions, since grounding
  kept only actions whose static preconditions hold initially, hence in every reachable state;
- only goal-relevant actions are kept (backward from the goal: an action is relevant when it adds
  a relevant atom; its preconditions become relevant). Irrelevant actions can neither lower the
  h^max of the goal nor appear in an LM-cut landmark;
- an action's effects that are among its own preconditions are dropped (they never lower an
  atom's h^max: the atom already costs no more than the action's preconditions), and so is an
  action left with no effect. Fast Downward's relaxation has neither: its SAS+ translation turns
  such effects into prevail conditions and drops the operators left without effects (on hiking
  testing-3-4-3 it keeps 3,582 of our 5,310 ground actions, as many as have an effect left).
  The optimal relaxed cost is unchanged, so LM-cut stays admissible; its value moved on 3 of
  301 states of a hiking random walk (up each time), on none of 300-state walks through every
  ../shared/ipc instance;
- actions with the same preconditions and effects are one relaxed action at their cheapest
  cost (the dearer copies are never needed in h^max and never in a cut once the cheapest one is
  free). Hiking's ground actions are mostly such copies: a car driven to where it stands, driver
  and passenger swapped: 5,310 ground actions, 2,143 relaxed ones, and every LM-cut evaluation
  walks the relaxed actions several times: 0.82 ms per evaluation there before, 0.33 ms after.
Two artificial atoms are added: TRUE (in every state, precondition of actions that have no
other) and GOAL (added by a zero-cost goal action whose preconditions are the goal atoms).

Atom i < len(task.atoms) is the task's atom i, so a state's bits index the relaxed atoms
directly. The graph is kept twice: as Python lists (for the readable reference heuristics) and
as CSR int32 arrays (`*_start[k]:*_start[k+1]` slices a flat array) for the compiled kernels.
"""

from __future__ import annotations

import numpy as np

from planner.search.budget import check_deadline
from planner.task import Task, iter_bits


def _csr(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    start = np.zeros(len(rows) + 1, dtype=np.int32)
    if rows:
        start[1:] = np.cumsum([len(r) for r in rows])
    flat = np.fromiter((x for r in rows for x in r), dtype=np.int32, count=int(start[-1]))
    return start, flat


#: Actions between clock readings in the set-up loops (a power of two, minus one, as a mask).
CHECK_EVERY = 1023


class RelaxedTask:
    """See the module docstring. `pre[k]`, `add[k]`, `cost[k]` describe relaxed action k (the last
    one is the goal action); `pre_of[p]` / `achievers[q]` list the actions with p as a
    precondition / q as an effect, in action order."""

    def __init__(self, task: Task, deadline: float | None = None) -> None:
        """Raises `OutOfTime` once `deadline` (a `time.perf_counter()` reading) has passed: on
        tasks with tens of thousands of actions this set-up alone takes about a second."""
        fluent = task.fluent_mask
        static_true = task.init & ~fluent
        n = len(task.atoms)
        self.TRUE = n
        self.GOAL = n + 1
        self.num_atoms = n + 2
        self.unsolvable = bool(task.goal_pos & ~fluent & ~static_true)
        goal_atoms = list(iter_bits(task.goal_pos & fluent))

        # One candidate per distinct (fluent preconditions, new effects), at the cheapest cost;
        # keyed by the atoms' indices, not the bitsets (a wide int's hash costs its width).
        cheapest: dict[tuple[tuple[int, ...], tuple[int, ...]], int] = {}
        for i, a in enumerate(task.actions):
            if not i & CHECK_EVERY:
                check_deadline(deadline)
            if a.pre_pos & ~fluent & ~static_true:
                continue  # a static precondition that never holds: the action never applies
            pre = tuple(iter_bits(a.pre_pos & fluent))
            new = tuple(q for q in iter_bits(a.add) if q not in pre)
            if not new:
                continue  # adds nothing it did not require: useless once deletes are ignored
            known = cheapest.get((pre, new))
            if known is None or a.cost < known:
                cheapest[pre, new] = a.cost
        candidates: list[tuple[list[int], list[int], int]] = [
            (list(pre), list(new), c) for (pre, new), c in cheapest.items()]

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

        check_deadline(deadline)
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
        check_deadline(deadline)
        mask = 0
        for q in relevant_atoms:
            mask |= 1 << q
        self.relevant_mask = mask
        #: Bytes of a state's relevant bits, as the kernels read them (`state_bytes`).
        self.state_width = max(1, (n + 7) // 8)

        self.pre_start, self.pre_flat = _csr(pre)
        self.add_start, self.add_flat = _csr(add)
        self.pre_of_start, self.pre_of_flat = _csr(self.pre_of)
        self.achievers_start, self.achievers_flat = _csr(self.achievers)
        self.cost_array = np.asarray(cost, dtype=np.int64)
        # The largest finite value any h^max or LM-cut sum can take, plus one, is "infinite".
        self.infinity = int(sum(cost)) + 1
        if self.infinity >= 2 ** 62:
            raise OverflowError("action costs too large for the 64-bit heuristic kernels")

    def state_atoms(self, state: int) -> list[int]:
        """The relevant atoms true in `state`, plus TRUE."""
        atoms = list(iter_bits(state & self.relevant_mask))
        atoms.append(self.TRUE)
        return atoms

    def state_bytes(self, state: int) -> bytes:
        """The relevant atoms true in `state` as little-endian bits, for the kernels."""
        return (state & self.relevant_mask).to_bytes(self.state_width, "little")
