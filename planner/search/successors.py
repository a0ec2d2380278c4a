"""Which actions apply in a state, without testing every action of the task.

Each action is filed under one *key* atom among its fluent positive preconditions: the one that
the fewest actions require, so buckets stay small. A state then only looks at the buckets of its
true key atoms, plus the few actions without fluent preconditions. Static preconditions hold in
every reachable state (grounding kept only reachable actions), so they never serve as keys.
Buckets are found by the key atom's index (a list), never by the one-bit int itself: hashing an
int costs time linear in its width, which on tasks with thousands of atoms dominated both the
construction and every state's look-ups.
"""

from __future__ import annotations

from collections import Counter

from planner.search.budget import check_deadline
from planner.task import Task, iter_bits

#: Actions between clock readings while the buckets are built (a power of two, minus one).
CHECK_EVERY = 1023


class SuccessorGenerator:
    """`applicable(state)` lists the indices (into `task.actions`) of the applicable actions,
    ascending, i.e. in the task's action-name order; `successors(state)` lists (index, successor
    state, cost) in the same order, which is what the searches need (one call, no attribute
    look-ups per action)."""

    def __init__(self, task: Task, deadline: float | None = None) -> None:
        """Raises `OutOfTime` once `deadline` (a `time.perf_counter()` reading) has passed."""
        fluent = task.fluent_mask
        uses: Counter[int] = Counter()
        for i, a in enumerate(task.actions):
            if not i & CHECK_EVERY:
                check_deadline(deadline)
            uses.update(iter_bits(a.pre_pos & fluent))
        n = len(task.atoms)
        buckets: list[list[tuple[int, int, int]]] = [[] for _ in range(n)]
        always: list[tuple[int, int, int]] = []
        # The same buckets with what applying the action needs: (pre, neg, index, keep, add, cost),
        # keep = ~delete, so the successor is (state & keep) | add.
        moves: list[list[tuple[int, int, int, int, int, int]]] = [[] for _ in range(n)]
        always_moves: list[tuple[int, int, int, int, int, int]] = []
        for i, a in enumerate(task.actions):
            if not i & CHECK_EVERY:
                check_deadline(deadline)
            entry = (a.pre_pos, a.pre_neg, i)
            move = (a.pre_pos, a.pre_neg, i, ~a.delete, a.add, a.cost)
            keys = list(iter_bits(a.pre_pos & fluent))
            if not keys:
                always.append(entry)
                always_moves.append(move)
                continue
            key = min(keys, key=lambda atom: (uses[atom], atom))
            buckets[key].append(entry)
            moves[key].append(move)
        self._buckets = buckets
        self._always = always
        self._moves = moves
        self._always_moves = always_moves
        self._key_mask = sum(1 << k for k in range(n) if buckets[k])

    def applicable(self, state: int) -> list[int]:
        found = [i for pos, neg, i in self._always if state & pos == pos and not state & neg]
        buckets = self._buckets
        keys = state & self._key_mask
        while keys:
            low = keys & -keys
            keys ^= low
            for pos, neg, i in buckets[low.bit_length() - 1]:
                if state & pos == pos and not state & neg:
                    found.append(i)
        found.sort()
        return found

    def successors(self, state: int) -> list[tuple[int, int, int]]:
        # One flat loop (a comprehension per bucket would be a function call per true key atom).
        found = []
        append = found.append
        for pos, neg, i, keep, add, cost in self._always_moves:
            if state & pos == pos and not state & neg:
                append((i, (state & keep) | add, cost))
        moves = self._moves
        keys = state & self._key_mask
        while keys:
            low = keys & -keys
            keys ^= low
            for pos, neg, i, keep, add, cost in moves[low.bit_length() - 1]:
                if state & pos == pos and not state & neg:
                    append((i, (state & keep) | add, cost))
        found.sort()
        return found
