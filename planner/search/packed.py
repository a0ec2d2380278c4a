"""A task and its successor tree as flat arrays, for the compiled uniform-cost search.

`planner.search.blind_kernel` searches over states stored as rows of 64-bit words; this module
builds what it reads, once per `SuccessorGenerator` (`packed_task` keeps it beside the generator):

- Only fluent atoms are stored: static atoms keep their initial value in every reachable state,
  so the fluent bits alone tell reachable states apart. Fluent atom j (in ascending atom order)
  is bit j & 63 of word j >> 6. An action whose static preconditions fail initially (or that
  needs an atom both true and false) never applies and is left out of the tree; a goal whose
  static part fails initially is never reached (`goal_possible`).
- An action's fluent preconditions are a CSR list of words: (word, care, want), met when
  `row[word] & care == want` (care = positive | negative atoms of that word, want = positive).
  Its effects likewise: (word, keep, add), applied as `(row[word] & keep) | add` (deletes first,
  then adds, as `GroundAction.apply`).
- The successor tree is `SuccessorGenerator.tree`, node for node: node n files the actions
  `moves[move_start[n]:move_start[n+1]]` and has children keyed by fluent atoms, sorted by
  atom and listed by word: key entry k (of `key_start[n]:key_start[n+1]`) says that the
  children whose atoms lie in word `key_word[k]` are the set bits of `key_mask[k]`, the one of
  the i-th lowest bit being child number `key_child[k] + i`. Nodes are numbered breadth first,
  children in atom order, so child number c is node c + 1. A state descends into the children
  whose bit it has, as the Python walk does with `state & key_mask`.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.search.budget import check_deadline
from planner.search.successors import SuccessorGenerator
from planner.task import Task, iter_bits

#: Actions converted to rows per numpy call (bounds the unpacked bit matrix to a few MiB).
CHUNK = 2048


@dataclass(frozen=True, eq=False)
class PackedTask:
    """See the module docstring. Arrays are int32 (indices), int64 (costs) or uint64 (words)."""

    width: int
    init: np.ndarray
    goal_pos: np.ndarray
    goal_neg: np.ndarray
    goal_possible: bool
    actions: tuple[np.ndarray, ...]  # care_start, care_word, care, want, eff_start, eff_word, keep, add, cost
    tree: tuple[np.ndarray, ...]  # move_start, moves, key_start, key_word, key_mask, key_child


_PACKED: weakref.WeakKeyDictionary[SuccessorGenerator, PackedTask] = weakref.WeakKeyDictionary()


def packed_task(task: Task, gen: SuccessorGenerator, deadline: float | None = None) -> PackedTask:
    """The arrays of `task` and its generator `gen`, built on the first call for `gen` (about a
    second on tasks with tens of thousands of actions; raises `OutOfTime` past `deadline`)."""
    found = _PACKED.get(gen)
    if found is None:
        found = _PACKED[gen] = _pack(task, gen, deadline)
    return found


def _rows(values: list[int], position: np.ndarray, n_bytes: int, width: int,
          deadline: float | None) -> np.ndarray:
    """Each bitset of `values` restricted to the fluent atoms, as a row of `width` words
    (`position[atom]`: the atom's fluent index, -1 for a static atom)."""
    out = np.zeros((len(values), width), dtype=np.uint64)
    for start in range(0, len(values), CHUNK):
        check_deadline(deadline)
        part = values[start:start + CHUNK]
        raw = np.frombuffer(b"".join(v.to_bytes(n_bytes, "little") for v in part), dtype=np.uint8)
        _compact(raw.reshape(len(part), n_bytes), position, out[start:start + len(part)])
    return out


@njit(cache=True)
def _compact(raw, position, out):  # pragma: no cover - compiled
    """Bit `atom` of each row of bytes `raw` to bit `position[atom]` of the same row of `out`."""
    for r in range(raw.shape[0]):
        for byte in range(raw.shape[1]):
            bits = raw[r, byte]
            while bits:
                low = bits & -bits
                bits ^= low
                j = position[byte * 8 + _BIT[low]]
                if j >= 0:
                    out[r, j >> 6] |= np.uint64(1) << np.uint64(j & 63)


#: The bit index of each one-bit byte.
_BIT = np.zeros(256, dtype=np.int64)
for _i in range(8):
    _BIT[1 << _i] = _i


def _sparse(*rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """CSR over the words where any of the same-shaped `rows` is non-zero: (start, word, and
    each row's value there)."""
    used = np.zeros(rows[0].shape, dtype=bool)
    for r in rows:
        used |= r != 0
    counts = used.sum(axis=1)
    start = np.zeros(len(counts) + 1, dtype=np.int32)
    start[1:] = np.cumsum(counts)
    action, word = np.nonzero(used)  # row-major: by action, then word
    return (start, word.astype(np.int32), *(r[action, word] for r in rows))


def _pack(task: Task, gen: SuccessorGenerator, deadline: float | None) -> PackedTask:
    atoms = list(iter_bits(task.fluent_mask))
    compact = {atom: j for j, atom in enumerate(atoms)}
    position = np.full(len(task.atoms), -1, dtype=np.int64)
    position[atoms] = np.arange(len(atoms))
    width = max(1, (len(atoms) + 63) // 64)
    n_bytes = max(1, (len(task.atoms) + 7) // 8)
    static = ~task.fluent_mask
    init = task.init

    def never(pos: int, neg: int) -> bool:
        return bool(pos & static & ~init or neg & static & init or pos & neg)

    acts = task.actions
    pos = _rows([a.pre_pos for a in acts], position, n_bytes, width, deadline)
    neg = _rows([a.pre_neg for a in acts], position, n_bytes, width, deadline)
    add = _rows([a.add for a in acts], position, n_bytes, width, deadline)
    delete = _rows([a.delete for a in acts], position, n_bytes, width, deadline)
    care_start, care_word, care, want = _sparse(pos | neg, pos)
    eff_start, eff_word, deleted, added = _sparse(delete, add)
    cost = np.array([a.cost for a in acts], dtype=np.int64)
    applies = [not never(a.pre_pos, a.pre_neg) for a in acts]
    goal = _rows([init, task.goal_pos, task.goal_neg], position, n_bytes, width, deadline)
    return PackedTask(width, goal[0], goal[1], goal[2], not never(task.goal_pos, task.goal_neg),
                      (care_start, care_word, care, want, eff_start, eff_word, ~deleted, added, cost),
                      _flat_tree(gen, compact, applies, deadline))


def _flat_tree(gen: SuccessorGenerator, compact: dict[int, int], applies: list[bool],
               deadline: float | None) -> tuple[np.ndarray, ...]:
    """The generator's tree as the arrays of the module docstring, nodes numbered breadth first."""
    nodes = [gen.tree]
    move_start, moves = [0], []
    key_start, key_word, key_mask, key_child = [0], [], [], []
    n_children = 0
    n = 0
    while n < len(nodes):
        if not n & 1023:
            check_deadline(deadline)
        filed, _mask, children = nodes[n]
        moves += [m[2] for m in filed if applies[m[2]]]
        move_start.append(len(moves))
        word = -1
        for atom in sorted(children):  # fluent indices keep the atoms' order
            j = compact[atom]
            if j >> 6 != word:
                word = j >> 6
                key_word.append(word)
                key_mask.append(0)
                key_child.append(n_children)
            key_mask[-1] |= 1 << (j & 63)
            n_children += 1
            nodes.append(children[atom])
        key_start.append(len(key_word))
        n += 1
    return (np.array(move_start, dtype=np.int32), np.array(moves, dtype=np.int32),
            np.array(key_start, dtype=np.int32), np.array(key_word, dtype=np.int32),
            np.array(key_mask, dtype=np.uint64), np.array(key_child, dtype=np.int32))
