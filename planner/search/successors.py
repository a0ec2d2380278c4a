"""Which actions apply in a state, without testing every action of the task.

The actions are filed in a tree over their fluent positive preconditions (Fast Downward's
successor generator is a decision tree of the same kind, over SAS+ variables). Each action's
fluent preconditions are ordered rarest first (the atom the fewest actions require, then the
index); an action goes down the path of that order, one atom per level, until its node holds at
most `SPLIT` actions or the tree is `MAX_DEPTH` deep, and is filed there. A state only descends
into the children whose atom it makes true, so a node's actions are tested (in full:
`state & pre == pre and not state & neg`) only when the state holds every atom on their path.
One level (the old design: a bucket per rarest atom) tested 28,870 actions to find the single
one applicable in openstacks-sat14's initial state: its 171 true key atoms each file hundreds.

Static preconditions hold in every reachable state (grounding kept only reachable actions), so
they never file an action. A node's children are found by the atom's index in a dict, never by
the one-bit int itself (hashing an int costs time linear in its width, which on tasks with
thousands of atoms dominated both the construction and every state's look-ups); the atoms a
state makes true among a node's children are the set bits of `state & key_mask`.
"""

from __future__ import annotations

from collections import Counter

from planner.search.budget import check_deadline
from planner.task import Task, iter_bits

#: Actions between clock readings while the tree is built (a power of two, minus one).
CHECK_EVERY = 1023
#: A node with more actions than this files them one level down, by their next atom.
SPLIT = 8
#: Levels below the root at most (each one is a look-up per true child atom).
MAX_DEPTH = 4

# What applying an action needs: (pre, neg, index, keep, add, cost), keep = ~delete, so the
# successor is (state & keep) | add.
_Move = tuple[int, int, int, int, int, int]
# A tree node: (the actions filed here, the mask of its children's atoms, atom -> child).
_Node = tuple[list[_Move], int, dict[int, "_Node"]]


def _node(filed: list[tuple[list[int], _Move]], depth: int) -> _Node:
    """The node of `filed` (each: its fluent precondition atoms, rarest first, and its move),
    whose first `depth` atoms are the path to it."""
    if (len(filed) <= SPLIT and depth) or depth >= MAX_DEPTH:
        return [m for _, m in filed], 0, {}
    here: list[_Move] = []
    groups: dict[int, list[tuple[list[int], _Move]]] = {}
    for entry in filed:
        atoms = entry[0]
        if len(atoms) > depth:
            group = groups.get(atoms[depth])
            if group is None:
                groups[atoms[depth]] = [entry]
            else:
                group.append(entry)
        else:
            here.append(entry[1])
    children = {atom: _node(group, depth + 1) for atom, group in groups.items()}
    mask = 0
    for atom in children:
        mask |= 1 << atom
    return here, mask, children


class SuccessorGenerator:
    """`applicable(state)` lists the indices (into `task.actions`) of the applicable actions,
    ascending, i.e. in the task's action-name order; `successors(state)` lists (index, successor
    state, cost) in the same order, which is what the searches need (one call, no attribute
    look-ups per action)."""

    def __init__(self, task: Task, deadline: float | None = None) -> None:
        """Raises `OutOfTime` once `deadline` (a `time.perf_counter()` reading) has passed."""
        fluent = task.fluent_mask
        uses: Counter[int] = Counter()
        pres: list[list[int]] = []
        for i, a in enumerate(task.actions):
            if not i & CHECK_EVERY:
                check_deadline(deadline)
            atoms = list(iter_bits(a.pre_pos & fluent))
            pres.append(atoms)
            uses.update(atoms)
        rank = {atom: r for r, atom in enumerate(sorted(uses, key=lambda atom: (uses[atom], atom)))}
        filed: list[tuple[list[int], _Move]] = []
        for i, a in enumerate(task.actions):
            if not i & CHECK_EVERY:
                check_deadline(deadline)
            atoms = sorted(pres[i], key=rank.__getitem__)
            filed.append((atoms, (a.pre_pos, a.pre_neg, i, ~a.delete, a.add, a.cost)))
        check_deadline(deadline)
        self._root = _node(filed, 0)  # the root always splits: its level is the old design's

    @property
    def tree(self) -> _Node:
        """The root of the tree: (the moves filed there, its children's atom mask, atom -> child),
        each move (pre, neg, action index, ~delete, add, cost); `planner.search.packed` flattens it."""
        return self._root

    def successors(self, state: int) -> list[tuple[int, int, int]]:
        # Flat loops, a node's children tested where they are met and only inner nodes stacked
        # (a function call per node, or a stack entry per leaf, cost more on small tasks).
        found = []
        append = found.append
        moves, key_mask, children = self._root
        stack: list[tuple[int, dict[int, _Node]]] = []
        while True:
            for pos, neg, i, keep, add, cost in moves:
                if state & pos == pos and not state & neg:
                    append((i, (state & keep) | add, cost))
            keys = state & key_mask
            while keys:
                low = keys & -keys
                keys ^= low
                child_moves, child_mask, grandchildren = children[low.bit_length() - 1]
                for pos, neg, i, keep, add, cost in child_moves:
                    if state & pos == pos and not state & neg:
                        append((i, (state & keep) | add, cost))
                if child_mask:
                    stack.append((child_mask, grandchildren))
            if not stack:
                break
            key_mask, children = stack.pop()
            moves = []
        found.sort()
        return found

    def applicable(self, state: int) -> list[int]:
        # `successors`' walk, without building the successor states.
        found = []
        append = found.append
        moves, key_mask, children = self._root
        stack: list[tuple[int, dict[int, _Node]]] = []
        while True:
            for pos, neg, i, _keep, _add, _cost in moves:
                if state & pos == pos and not state & neg:
                    append(i)
            keys = state & key_mask
            while keys:
                low = keys & -keys
                keys ^= low
                child_moves, child_mask, grandchildren = children[low.bit_length() - 1]
                for pos, neg, i, _keep, _add, _cost in child_moves:
                    if state & pos == pos and not state & neg:
                        append(i)
                if child_mask:
                    stack.append((child_mask, grandchildren))
            if not stack:
                break
            key_mask, children = stack.pop()
            moves = []
        found.sort()
        return found
