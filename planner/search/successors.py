"""Which actions apply in a state, without testing every action of the task.

Each action is filed under one *key* atom among its fluent positive preconditions: the one that
the fewest actions require, so buckets stay small. A state then only looks at the buckets of its
true key atoms, plus the few actions without fluent preconditions. Static preconditions hold in
every reachable state (grounding kept only reachable actions), so they never serve as keys.
"""

from __future__ import annotations

from collections import Counter

from planner.task import Task, iter_bits


class SuccessorGenerator:
    """`applicable(state)` lists the indices (into `task.actions`) of the applicable actions,
    ascending, i.e. in the task's action-name order."""

    def __init__(self, task: Task) -> None:
        fluent = task.fluent_mask
        uses: Counter[int] = Counter()
        for a in task.actions:
            uses.update(iter_bits(a.pre_pos & fluent))
        buckets: dict[int, list[tuple[int, int, int]]] = {}
        always: list[tuple[int, int, int]] = []
        for i, a in enumerate(task.actions):
            entry = (a.pre_pos, a.pre_neg, i)
            keys = list(iter_bits(a.pre_pos & fluent))
            if not keys:
                always.append(entry)
                continue
            key = min(keys, key=lambda atom: (uses[atom], atom))
            buckets.setdefault(1 << key, []).append(entry)
        self._buckets = buckets
        self._always = always
        self._key_mask = sum(buckets)

    def applicable(self, state: int) -> list[int]:
        found = [i for pos, neg, i in self._always if state & pos == pos and not state & neg]
        buckets = self._buckets
        keys = state & self._key_mask
        while keys:
            low = keys & -keys
            keys ^= low
            for pos, neg, i in buckets[low]:
                if state & pos == pos and not state & neg:
                    found.append(i)
        found.sort()
        return found
