"""Reconciliation search's loop compiled (numba): the same search as `planner.reconcile._search`.

`planner.reconcile` keeps the readable loop (Python ints as bitsets, tuples as nodes) and runs it
for models this kernel cannot score bit-for-bit (Ridge, AdaBoost) and when a caller observes every
node. For tree models (a forest, one tree) the loop runs here instead: each node costs Python
work that numba removes (the walk up the prefix, the links and distances of every child, the
score lookups), which is what bounded the Python loop at about 150,000 nodes per second.

What stays in Python, between calls of the kernel (`_run`), is everything done once per robot
state or per candidate rather than per node: the successors of a state, their M_H paths
(`HumanPaths`, with its deadline), interning new masked states, and turning candidates into
`Candidate` objects. The kernel returns when it meets a state whose successors are unknown,
when an array must grow, when a candidate improves the best score (so that `on_improvement`
streams it at once), when a budget stops it, and at least every `SLICE_NODES` expansions (so that
the time limit is checked as often as the Python loop checks it).

Departures from the readable definitions, and why each computes the same numbers:
- Sets are not bitsets here but stamped marks: per expansion the prefix's canonical action ids,
  link ids and states are marked in arrays with the expansion's stamp, and an intersection count
  is the number of the other set's ids found marked. The counts are the integers `bit_count`
  gives, and the float expressions are `planner.distances`' (`1 - inter / (a + b - inter)`,
  0 for two empty sets; dS started at `n - n'` and summed in step order; a state pair's distance
  from two popcounts, as `FeatureSpace.pair_distance`), so every feature is the same float.
- Link ids are `FeatureSpace.link_bit`'s bit positions. A link key is packed into one int64 as
  `(producer * atoms + atom) * vocabulary + consumer` instead of `link_key`'s 32-bit fields
  (numba dictionaries take int64 keys); links the kernel meets first are interned by it with the
  next id and handed back to the `FeatureSpace` in order, so both sides always agree on ids.
- The open list is a binary heap of (-h, generation number), the order of `heap_rank(h) | counter`:
  nodes are expanded in exactly the Python loop's order, so candidates, their `nodes` and the
  budgets' cuts are the same.
- Scores are cached per tree cell (`CompiledModel.cell_boundaries`, `np.searchsorted(..., "left")`
  being `bisect_left`) and a miss is evaluated by `planner.compiled_model._forest_mean`, one row at
  a time; a row's prediction does not depend on its batch, so scores are those of `_Scorer`.
- A candidate's `seconds` is interpolated by node count within the kernel call that found it
  (improvements end their call, so theirs is measured); `nodes` is exact.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from itertools import chain

import numpy as np
from numba import njit

from planner.compiled_model import CompiledModel, _forest_mean
from planner.distances import COMPOSITE_TIE_TOLERANCE, GOAL, INIT, LINK_ATOM_SHIFT, LINK_PRODUCER_SHIFT
from planner.incremental import ExpectedSet, FeatureSpace, HumanPaths, PathSummary
from planner.search.successors import SuccessorGenerator
from planner.task import Task, iter_bits

#: Expansions per kernel call at most: the Python side checks the deadline between calls.
SLICE_NODES = 1024

# Kernel return codes.
DONE, NEED_STATE, GROW, SLICE, IMPROVED, SOLUTIONS = range(6)

# Slots of the int64 `counters` array (the kernel's scalar state, kept between calls).
(C_NODES, C_GENERATED, C_HEAP, C_LINKS, C_NEW_LINKS, C_CANDIDATES, C_STAMP, C_CHILD_STAMP,
 C_NEED, C_ROWS, C_SUCC, C_CACHED) = range(12)
N_COUNTERS = 12
#: An empty slot of the kernel's hash tables (their keys are non-negative).
EMPTY = -1


def supports(model: CompiledModel) -> bool:
    """Whether the kernel scores `model` bit-for-bit as `planner.reconcile._Scorer` does."""
    return model.kind in ("forest", "tree")


@dataclass(frozen=True, slots=True)
class KernelCandidate:
    """A candidate as the kernel records it, before it becomes a `Candidate`."""

    plan: tuple[str, ...]
    cost: int
    nodes: int
    score: float
    features: tuple[float, float, float]
    expected_index: int
    seconds: float


def _grown(a: np.ndarray, size: int) -> np.ndarray:
    """`a` with room for at least `size` entries along its first axis (doubling; new entries 0)."""
    if a.shape[0] >= size:
        return a
    new = np.zeros((max(size, 2 * a.shape[0]),) + a.shape[1:], dtype=a.dtype)
    new[: a.shape[0]] = a
    return new


def _ragged(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ints as (starts, flat): row i is flat[starts[i]:starts[i + 1]]."""
    starts = np.zeros(len(rows) + 1, dtype=np.int64)
    starts[1:] = np.cumsum([len(r) for r in rows])
    flat = np.asarray([x for r in rows for x in r], dtype=np.int64)
    return starts, flat if flat.size else np.zeros(1, dtype=np.int64)


class CompiledSearch:
    """One search's tables on the Python side and the arrays the kernel reads and writes.

    `run(...)` drives the kernel to the end or to a budget and reports candidates through
    `on_candidate(KernelCandidate) -> bool` (True: stop, the solution budget is reached)."""

    def __init__(self, robot: Task, human: Task, space: FeatureSpace, model: CompiledModel,
                 expected: ExpectedSet, humans: HumanPaths, max_cost: int,
                 generator: SuccessorGenerator | None = None) -> None:
        self.robot, self.space, self.humans = robot, space, humans
        self.names = [a.name for a in robot.actions]
        self.gen = generator or SuccessorGenerator(robot)
        n_atoms = len(robot.atoms)
        self.vocabulary_size = len(space.vocabulary)
        if (self.vocabulary_size ** 2) * max(1, n_atoms) >= 2**62:
            raise OverflowError("too many actions and atoms to pack a causal link into 64 bits")
        self.n_atoms = n_atoms
        fluent = robot.fluent_mask | human.fluent_mask
        cids = space.robot_ids
        # per robot action: canonical id, fluent positive preconditions, add effects, static links
        pre = [list(iter_bits(a.pre_pos & fluent)) for a in robot.actions]
        add = [list(iter_bits(a.add)) for a in robot.actions]
        # (a link bit's position is its id)
        statics = [list(iter_bits(space.step_links(a.pre_pos & ~fluent, cids[i], {})))
                   for i, a in enumerate(robot.actions)]
        self.a_cid = np.asarray(cids, dtype=np.int64) if cids else np.zeros(1, dtype=np.int64)
        self.a_cost = np.asarray([a.cost for a in robot.actions] or [0], dtype=np.int64)
        self.pre_start, self.pre = _ragged(pre)
        self.add_start, self.add = _ragged(add)
        self.static_start, self.static = _ragged(statics)
        self.max_step_links = max([len(p) + len(s) for p, s in zip(pre, statics)] or [0])
        self.goal_atoms = np.asarray(list(iter_bits(robot.goal_pos)) or [0], dtype=np.int64)
        self.n_goal = robot.goal_pos.bit_count()
        # E(P_H): distinct action sets and link sets as id lists, and each plan's states
        e = expected
        self.e_action_start, self.e_action = _ragged([list(iter_bits(a)) for a in _distinct(p.actions for p in e.plans)])
        self.e_link_start, self.e_link = _ragged([list(iter_bits(a)) for a in _distinct(p.links for p in e.plans)])
        self.e_action_of, self.e_link_of = e.action_of, e.link_of
        self.e_states, self.e_lengths = e.states, e.lengths
        # the model
        self.forest = model.forest_arguments()
        bounds = model.cell_boundaries()
        assert bounds is not None
        self.b0, self.b1, self.b2 = (np.asarray(b, dtype=np.float64) for b in bounds)
        # hash tables (numba's typed dictionaries cost seconds to set up in every process):
        # score per tree cell, link id per packed link key
        self.cache_keys = np.full(1024, EMPTY, dtype=np.int64)
        self.cache_values = np.zeros(1024, dtype=np.float64)
        self.link_table = np.full(1024, EMPTY, dtype=np.int64)
        self.link_values = np.zeros(1024, dtype=np.int64)
        self.synced_links = 0
        # per masked state (by id): successors known, their range, goal test, loop-check stamp
        self.raw: dict[int, int] = {space.state_id(robot.init): robot.init}
        self.expanded = np.zeros(256, dtype=np.bool_)
        self.is_goal = np.zeros(256, dtype=np.bool_)
        self.succ_start = np.zeros(256, dtype=np.int64)
        self.succ_count = np.zeros(256, dtype=np.int64)
        self.seen = np.zeros(256, dtype=np.int64)
        self.path = np.zeros(256, dtype=np.int64)
        self.mids = np.zeros(256, dtype=np.int64)
        # successor entries: action, child masked-state id, M_H summary index (-1: unreachable)
        self.s_action = np.zeros(1024, dtype=np.int64)
        self.s_child = np.zeros(1024, dtype=np.int64)
        self.s_human = np.zeros(1024, dtype=np.int64)
        # M_H summaries of child states: distinct action ids, link ids, states
        self.h_index: dict[int, int] = {}
        self.h_action_start = np.zeros(257, dtype=np.int64)
        self.h_action = np.zeros(1024, dtype=np.int64)
        self.h_link_start = np.zeros(257, dtype=np.int64)
        self.h_link = np.zeros(1024, dtype=np.int64)
        self.h_state_start = np.zeros(257, dtype=np.int64)
        self.h_state = np.zeros(1024, dtype=np.int64)
        self.n_human = 0
        self._pending_humans: list[PathSummary] = []
        #: states expanded but not yet marked so: mid -> (first entry, entries, goal test)
        self._queued: dict[int, tuple[int, int, bool]] = {}
        # nodes: parent, action, masked-state id, cost, depth, range of the last step's links
        cap = 4096
        self.n_parent = np.zeros(cap, dtype=np.int64)
        self.n_action = np.zeros(cap, dtype=np.int64)
        self.n_mid = np.zeros(cap, dtype=np.int64)
        self.n_g = np.zeros(cap, dtype=np.int64)
        self.n_depth = np.zeros(cap, dtype=np.int64)
        self.n_link_start = np.zeros(cap + 1, dtype=np.int64)
        self.flat_links = np.zeros(4 * cap, dtype=np.int64)
        self.heap_h = np.zeros(cap, dtype=np.float64)
        self.heap_id = np.zeros(cap, dtype=np.int64)
        # marks by link id and by canonical action id, producers by atom
        self.link_mark = np.zeros(1024, dtype=np.int64)
        self.step_mark = np.zeros(1024, dtype=np.int64)
        self.new_links = np.zeros(1024, dtype=np.int64)
        self.action_mark = np.zeros(self.vocabulary_size, dtype=np.int64)
        self.action_list = np.zeros(self.vocabulary_size, dtype=np.int64)
        self.producer_mark = np.zeros(max(1, n_atoms), dtype=np.int64)
        self.producer = np.zeros(max(1, n_atoms), dtype=np.int64)
        self.link_list = np.zeros(1024, dtype=np.int64)
        # candidates: node, nodes expanded when found, score, dA, dC, dS, expected index
        self.c_node = np.zeros(256, dtype=np.int64)
        self.c_nodes = np.zeros(256, dtype=np.int64)
        self.c_index = np.zeros(256, dtype=np.int64)
        self.c_values = np.zeros((256, 4), dtype=np.float64)
        self.counters = np.zeros(N_COUNTERS, dtype=np.int64)
        self.best = np.full(1, -np.inf)
        self.max_cost = max_cost
        self.root_mid = space.state_id(robot.init)
        # the root: node 0, h = +inf
        self.n_mid[0] = self.root_mid
        self.heap_h[0] = -np.inf
        self.counters[C_HEAP] = 1
        self.counters[C_GENERATED] = 1
        self.counters[C_LINKS] = len(space.link_bits)

    # ---------------------------------------------------------------- the Python side's share

    def _sync_links_in(self) -> None:
        """Links the Python side interned since the last call, into the kernel's table."""
        keys = self.space.link_keys
        if self.synced_links < len(keys):
            self._room_for_links(len(keys))
            _insert(self.link_table, self.link_values,
                    np.asarray([self._pack(k) for k in keys[self.synced_links:]], dtype=np.int64),
                    np.arange(self.synced_links, len(keys), dtype=np.int64))
        self.synced_links = len(keys)
        self.counters[C_LINKS] = len(keys)

    def _room_for_links(self, count: int) -> None:
        """A link table with at most half its slots used by `count` links (linear probing)."""
        if 2 * count > self.link_table.shape[0]:
            size = self.link_table.shape[0]
            while 2 * count > size:
                size *= 2
            self.link_table, self.link_values = _rehashed(self.link_table, self.link_values, size)

    def _sync_links_out(self) -> None:
        """Links the kernel interned, into the `FeatureSpace`, in the kernel's id order."""
        n = int(self.counters[C_NEW_LINKS])
        if not n:
            return
        v, na = self.vocabulary_size, max(1, self.n_atoms)
        for packed in self.new_links[:n].tolist():
            consumer = packed % v
            producer, atom = divmod(packed // v, na)
            key = (producer << LINK_PRODUCER_SHIFT) | (atom << LINK_ATOM_SHIFT) | consumer
            self.space.link_bit(key)
        self.counters[C_NEW_LINKS] = 0
        self.synced_links = len(self.space.link_keys)
        assert self.synced_links == self.counters[C_LINKS], "link ids out of step"

    def _pack(self, key: int) -> int:
        producer = key >> LINK_PRODUCER_SHIFT
        atom = (key >> LINK_ATOM_SHIFT) & 0xFFFF_FFFF
        consumer = key & 0xFFFF_FFFF
        return (producer * max(1, self.n_atoms) + atom) * self.vocabulary_size + consumer

    def _expand_states(self, mid: int) -> None:
        """Successors of masked state `mid`, and of its children's states too: the kernel will
        soon ask for most of them, and a round trip per state costs more than the lookahead
        (which changes nothing found: successors and M_H paths do not depend on query order)."""
        entries = self._successors(mid)
        self._grow_states()  # room for the children's flags
        for child in dict.fromkeys(e[1] for e in entries):
            if not self.expanded[child] and child not in self._queued:
                self._successors(child)
        self._flush_humans()
        self._grow_states()
        self.expanded[list(self._queued)] = True
        for m, (start, count, goal) in self._queued.items():
            self.succ_start[m], self.succ_count[m], self.is_goal[m] = start, count, goal
        self._queued.clear()

    def _successors(self, mid: int) -> list[tuple[int, int, int]]:
        """Append `mid`'s successor entries (action, child masked-state id, M_H summary index)."""
        space, humans, actions = self.space, self.humans, self.robot.actions
        state = self.raw[mid]
        entries = []
        for a in self.gen.applicable(state):
            child = actions[a].apply(state)
            cmid = space.state_id(child)
            self.raw.setdefault(cmid, child)
            entries.append((a, cmid, self._human(child, humans.get(child))))
        start = int(self.counters[C_SUCC])
        end = start + len(entries)
        self.s_action = _grown(self.s_action, end)
        self.s_child = _grown(self.s_child, end)
        self.s_human = _grown(self.s_human, end)
        if entries:
            self.s_action[start:end], self.s_child[start:end], self.s_human[start:end] = zip(*entries)
        self.counters[C_SUCC] = end
        self._queued[mid] = (start, len(entries), self.robot.is_goal(state))
        return entries

    def _human(self, state: int, summary: PathSummary | None) -> int:
        """The index of `state`'s M_H summary in the h_* arrays (-1: M_H cannot reach it), added
        to `_pending_humans` when new (`_flush_humans` writes them)."""
        if summary is None:
            return -1
        i = self.h_index.get(state)
        if i is None:
            i = self.h_index[state] = self.n_human + len(self._pending_humans)
            self._pending_humans.append(summary)
        return i

    def _flush_humans(self) -> None:
        """Append the pending summaries to the ragged h_* arrays: a few numpy calls per array
        for the whole batch (one per summary cost more than the rest of a small search)."""
        pending, self._pending_humans = self._pending_humans, []
        if not pending:
            return
        first, self.n_human = self.n_human, self.n_human + len(pending)
        for kind, (lengths, values) in (("action", _ragged_positions([h.actions for h in pending])),
                                        ("link", _ragged_positions([h.links for h in pending])),
                                        ("state", _ragged_tuples([h.states for h in pending]))):
            starts = _grown(getattr(self, f"h_{kind}_start"), self.n_human + 1)
            starts[first + 1: self.n_human + 1] = starts[first] + np.cumsum(lengths)
            flat = _grown(getattr(self, f"h_{kind}"), int(starts[self.n_human]) + 1)
            flat[starts[first]: starts[self.n_human]] = values
            setattr(self, f"h_{kind}_start", starts)
            setattr(self, f"h_{kind}", flat)

    def _grow_states(self) -> None:
        n = len(self.space.masked) + 1
        for name in ("expanded", "is_goal", "succ_start", "succ_count", "seen", "path", "mids"):
            setattr(self, name, _grown(getattr(self, name), n))

    def _grow(self) -> None:
        """Room for the next expansion (the kernel asked: see `_kernel`'s capacity check)."""
        c = self.counters
        mid = self.n_mid[self.heap_id[0]]
        branching = int(self.succ_count[mid]) + 1
        nodes = int(c[C_GENERATED]) + branching
        for name in ("n_parent", "n_action", "n_mid", "n_g", "n_depth", "heap_h", "heap_id"):
            setattr(self, name, _grown(getattr(self, name), nodes))
        self.n_link_start = _grown(self.n_link_start, self.n_parent.shape[0] + 1)  # node v's end is v + 1
        room = branching * (self.max_step_links + 1) + self.goal_atoms.shape[0] + 1  # >= the kernel's
        self.flat_links = _grown(self.flat_links, int(self.n_link_start[c[C_GENERATED]]) + room)
        links = int(c[C_LINKS]) + room
        for name in ("link_mark", "step_mark", "link_list"):
            setattr(self, name, _grown(getattr(self, name), links))
        self._room_for_links(links)
        cached = int(c[C_CACHED]) + branching + 2
        if 2 * cached > self.cache_keys.shape[0]:
            self.cache_keys, self.cache_values = _rehashed(self.cache_keys, self.cache_values,
                                                           2 * self.cache_keys.shape[0])
        self.new_links = _grown(self.new_links, int(c[C_NEW_LINKS]) + links - int(c[C_LINKS]) + 1)
        cands = int(c[C_CANDIDATES]) + 2
        for name in ("c_node", "c_nodes", "c_index", "c_values"):
            setattr(self, name, _grown(getattr(self, name), cands))
        self._grow_states()

    def _call(self, slice_end: int, max_solutions: int) -> int:
        return _kernel(
            slice_end, max_solutions, self.max_cost, self.root_mid, self.counters, self.best,
            self.a_cid, self.a_cost, self.pre_start, self.pre, self.add_start, self.add,
            self.static_start, self.static, self.goal_atoms, self.n_goal, self.max_step_links, self.n_atoms,
            self.vocabulary_size,
            self.expanded, self.is_goal, self.succ_start, self.succ_count, self.seen, self.path,
            self.mids, self.s_action, self.s_child, self.s_human,
            self.h_action_start, self.h_action, self.h_link_start, self.h_link, self.h_state_start,
            self.h_state,
            self.n_parent, self.n_action, self.n_mid, self.n_g, self.n_depth, self.n_link_start,
            self.flat_links, self.heap_h, self.heap_id,
            self.link_mark, self.step_mark, self.link_list, self.new_links, self.action_mark,
            self.action_list, self.producer_mark, self.producer, self.link_table, self.link_values,
            self.e_action_start, self.e_action, self.e_link_start, self.e_link, self.e_action_of,
            self.e_link_of, self.e_states, self.e_lengths, COMPOSITE_TIE_TOLERANCE,
            self.space.state_words, self.b0, self.b1, self.b2, self.cache_keys, self.cache_values, self.forest,
            self.c_node, self.c_nodes, self.c_index, self.c_values)

    def load(self) -> None:
        """Make the kernel ready (load or compile it) with a call that expands nothing."""
        self._call(int(self.counters[C_NODES]), -1)

    def run(self, *, max_nodes: int | None, max_solutions: int | None, deadline: float | None,
            start: float, on_candidate: Callable[[KernelCandidate], bool]) -> str:
        """Search until the open list empties or a budget stops it; the status, as `Status`."""
        c = self.counters
        grew_at = -1
        while True:
            if max_nodes is not None and c[C_NODES] >= max_nodes and c[C_HEAP] > 0:
                return "node_limit"
            if deadline is not None and time.perf_counter() > deadline:
                return "time_limit"
            nodes = int(c[C_NODES])
            slice_end = nodes + SLICE_NODES if max_nodes is None else min(nodes + SLICE_NODES, max_nodes)
            self._sync_links_in()
            before_time, before_nodes, before_cands = time.perf_counter(), nodes, int(c[C_CANDIDATES])
            code = self._call(slice_end, -1 if max_solutions is None else max_solutions)
            after_time = time.perf_counter()
            self._sync_links_out()
            if self._report(before_cands, before_nodes, before_time, after_time, start, on_candidate):
                return "solution_limit"
            if code == DONE:
                return "complete"
            if code == SOLUTIONS:
                return "solution_limit"
            if code == NEED_STATE:
                self._expand_states(int(c[C_NEED]))
            elif code == GROW:
                if grew_at == int(c[C_NODES]):
                    raise RuntimeError("compiled search: growing the arrays made no room (a bug)")
                grew_at = int(c[C_NODES])
                self._grow()
            else:
                grew_at = -1

    def _report(self, first: int, nodes0: int, t0: float, t1: float, start: float,
                on_candidate: Callable[[KernelCandidate], bool]) -> bool:
        """Hand the candidates found since `first` over, in the order found (True: stop)."""
        c = self.counters
        n = int(c[C_CANDIDATES])
        if n == first:
            return False
        span = max(1, int(c[C_NODES]) - nodes0)
        node_ids = self.c_node[first:n]
        steps, lengths = _plans(node_ids, self.n_parent, self.n_action, self.n_depth)
        names = self.names
        for i, (node, found, index, (score, da, dc, ds), row, length) in enumerate(zip(
                node_ids.tolist(), self.c_nodes[first:n].tolist(), self.c_index[first:n].tolist(),
                self.c_values[first:n].tolist(), steps.tolist(), lengths.tolist())):
            seconds = t0 - start + (t1 - t0) * min(1.0, (found - nodes0) / span)
            cand = KernelCandidate(tuple([names[a] for a in row[:length]]), int(self.n_g[node]), found,
                                   score, (da, dc, ds), index, seconds)
            if on_candidate(cand):
                return True
        return False


def _ragged_positions(sets: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per int bitset of `sets`, how many bits it has, and all their indices, set after set,
    each lowest first: one unpacking of the bitsets laid side by side as rows of bytes."""
    width = (max(sets).bit_length() + 7) // 8  # the sets are non-negative: the widest is the largest
    if width == 0:
        return np.zeros(len(sets), dtype=np.int64), np.zeros(0, dtype=np.int64)
    raw = np.frombuffer(b"".join(x.to_bytes(width, "little") for x in sets), dtype=np.uint8)
    rows, columns = np.nonzero(np.unpackbits(raw.reshape(len(sets), width), axis=1, bitorder="little"))
    return np.bincount(rows, minlength=len(sets)).astype(np.int64), columns.astype(np.int64)


def _ragged_tuples(rows: list[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
    """Per tuple of `rows` its length, and all their items, row after row."""
    lengths = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    values = np.fromiter(chain.from_iterable(rows), dtype=np.int64, count=int(lengths.sum()))
    return lengths, values


def _distinct(values):  # type: ignore[no-untyped-def]
    return list(dict.fromkeys(values))


# ------------------------------------------------------------------------------------- kernel

@njit(cache=True, inline="always")
def _popcount(x):  # pragma: no cover - compiled
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@njit(cache=True, inline="always")
def _pair(words, a, b):  # pragma: no cover - compiled
    """`FeatureSpace.pair_distance`: 1 - |a & b| / |a | b| of two masked states, 0 if both empty."""
    inter = 0
    union = 0
    for w in range(words.shape[1]):
        inter += _popcount(words[a, w] & words[b, w])
        union += _popcount(words[a, w] | words[b, w])
    if union == 0:
        return 0.0
    return 1.0 - inter / union


@njit(cache=True, inline="always")
def _before(h1, i1, h2, i2):  # pragma: no cover - compiled
    """Heap order: smaller -h first, then the node generated first (`heap_rank(h) | counter`)."""
    return h1 < h2 or (h1 == h2 and i1 < i2)


@njit(cache=True)
def _heap_push(heap_h, heap_id, size, h, node):  # pragma: no cover - compiled
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if _before(h, node, heap_h[parent], heap_id[parent]):
            heap_h[i] = heap_h[parent]
            heap_id[i] = heap_id[parent]
            i = parent
        else:
            break
    heap_h[i] = h
    heap_id[i] = node


@njit(cache=True)
def _heap_pop(heap_h, heap_id, size):  # pragma: no cover - compiled
    """Remove the top; `size` is the size before the pop."""
    size -= 1
    h = heap_h[size]
    node = heap_id[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _before(heap_h[child + 1], heap_id[child + 1], heap_h[child], heap_id[child]):
            child += 1
        if _before(heap_h[child], heap_id[child], h, node):
            heap_h[i] = heap_h[child]
            heap_id[i] = heap_id[child]
            i = child
        else:
            break
    if size > 0:
        heap_h[i] = h
        heap_id[i] = node


@njit(cache=True)
def _plans(node_ids, n_parent, n_action, n_depth):  # pragma: no cover - compiled
    """The action indices of each node's prefix, first step first (rows padded), and their lengths."""
    longest = 0
    for v in node_ids:
        longest = max(longest, n_depth[v])
    out = np.zeros((node_ids.shape[0], max(1, longest)), dtype=np.int64)
    lengths = np.empty(node_ids.shape[0], dtype=np.int64)
    for i in range(node_ids.shape[0]):
        v = node_ids[i]
        d = n_depth[v]
        lengths[i] = d
        for j in range(d - 1, -1, -1):
            out[i, j] = n_action[v]
            v = n_parent[v]
    return out, lengths


@njit(cache=True)
def _slot(keys, key):  # pragma: no cover - compiled
    """Linear probing: the slot holding `key`, or the empty slot where it belongs."""
    mask = keys.shape[0] - 1
    h = key * np.int64(-7046029254386353131)  # 2^64 / golden ratio, wrapping: spreads near keys
    i = (h ^ (h >> 31)) & mask
    while keys[i] != EMPTY and keys[i] != key:
        i = (i + 1) & mask
    return i


@njit(cache=True)
def _insert(keys, values, new_keys, new_values):  # pragma: no cover - compiled
    for j in range(new_keys.shape[0]):
        i = _slot(keys, new_keys[j])
        keys[i] = new_keys[j]
        values[i] = new_values[j]


def _rehashed(keys: np.ndarray, values: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The table with `size` slots (a power of two), its entries re-inserted."""
    new_keys = np.full(size, EMPTY, dtype=np.int64)
    new_values = np.zeros(size, dtype=values.dtype)
    used = keys != EMPTY
    _insert(new_keys, new_values, keys[used], values[used])
    return new_keys, new_values


@njit(cache=True)
def _score(da, dc, ds, b0, b1, b2, cache_keys, cache_values, forest, counters):  # pragma: no cover - compiled
    """Exp per tree cell (`_Scorer.key`), evaluated on a miss as `_Scorer.fill` does."""
    i0 = np.searchsorted(b0, da)
    i1 = np.searchsorted(b1, dc)
    i2 = np.searchsorted(b2, ds)
    code = (i0 * (b1.shape[0] + 1) + i1) * (b2.shape[0] + 1) + i2
    slot = _slot(cache_keys, code)
    if cache_keys[slot] == code:
        return cache_values[slot]
    x = np.empty((1, 3))
    x[0, 0] = da
    x[0, 1] = dc
    x[0, 2] = ds
    v = _forest_mean(x, forest[0], forest[1], forest[2], forest[3], forest[4], forest[5], forest[6],
                     forest[7], forest[8])[0]
    cache_keys[slot] = code
    cache_values[slot] = v
    counters[C_CACHED] += 1
    counters[C_ROWS] += 1
    return v


@njit(cache=True)
def _link_id(key, link_table, link_values, counters, new_links):  # pragma: no cover - compiled
    """The id of packed link `key`, interning it (and recording it for the Python side) if new."""
    slot = _slot(link_table, key)
    if link_table[slot] == key:
        return link_values[slot]
    lid = counters[C_LINKS]
    link_table[slot] = key
    link_values[slot] = lid
    counters[C_LINKS] = lid + 1
    new_links[counters[C_NEW_LINKS]] = key
    counters[C_NEW_LINKS] += 1
    return lid


@njit(cache=True)
def _kernel(slice_end, max_solutions, max_cost, root_mid, counters, best,
            a_cid, a_cost, pre_start, pre, add_start, add, static_start, static, goal_atoms, n_goal,
            max_step_links, n_atoms, vocabulary, expanded, is_goal, succ_start, succ_count, seen, path, mids, s_action, s_child, s_human,
            h_action_start, h_action, h_link_start, h_link, h_state_start, h_state,
            n_parent, n_action, n_mid, n_g, n_depth, n_link_start, flat_links, heap_h, heap_id,
            link_mark, step_mark, link_list, new_links, action_mark, action_list, producer_mark, producer,
            link_table, link_values, e_action_start, e_action, e_link_start, e_link, e_action_of, e_link_of, e_states,
            e_lengths, tol, words, b0, b1, b2, cache_keys, cache_values, forest,
            c_node, c_nodes, c_index, c_values):  # pragma: no cover - compiled
    """Expand nodes until the slice ends or the Python side is needed (see the module docstring).

    A node is its row in the n_* arrays (node 0 is the root); its last step's links are
    flat_links[n_link_start[v]:n_link_start[v + 1]]. Per expansion one stamp marks the prefix's
    states (`seen`, the loop check), canonical actions, links and atom producers."""
    na = max(1, n_atoms)
    cap_nodes = n_parent.shape[0]
    cap_links = link_mark.shape[0]
    cap_new = new_links.shape[0]
    cap_flat = flat_links.shape[0]
    while counters[C_HEAP] > 0:
        if counters[C_NODES] >= slice_end:
            return SLICE
        top = heap_id[0]
        mid = n_mid[top]
        if not expanded[mid]:
            counters[C_NEED] = mid
            return NEED_STATE
        branching = succ_count[mid]
        room = branching * (max_step_links + 1) + goal_atoms.shape[0] + 1
        if (counters[C_GENERATED] + branching + 1 > cap_nodes or counters[C_LINKS] + room > cap_links
                or counters[C_NEW_LINKS] + room > cap_new or n_link_start[counters[C_GENERATED]] + room > cap_flat
                or counters[C_CANDIDATES] + 1 >= c_node.shape[0]
                or 2 * (counters[C_LINKS] + room) > link_table.shape[0]
                or 2 * (counters[C_CACHED] + branching + 2) > cache_keys.shape[0]):
            return GROW
        _heap_pop(heap_h, heap_id, counters[C_HEAP])
        counters[C_HEAP] -= 1
        counters[C_NODES] += 1
        stamp = counters[C_STAMP] + 1
        counters[C_STAMP] = stamp

        # the walk up the prefix: its nodes root-first, states s_1..s_k, marks
        depth = n_depth[top]
        v = top
        for i in range(depth - 1, -1, -1):
            path[i] = v
            mids[i] = n_mid[v]
            seen[n_mid[v]] = stamp
            v = n_parent[v]
        seen[root_mid] = stamp
        n_actions = 0
        n_links = 0
        for i in range(depth):
            v = path[i]
            a = n_action[v]
            cid = a_cid[a]
            if action_mark[cid] != stamp:
                action_mark[cid] = stamp
                action_list[n_actions] = cid
                n_actions += 1
            for j in range(n_link_start[v], n_link_start[v + 1]):
                lid = flat_links[j]
                if link_mark[lid] != stamp:
                    link_mark[lid] = stamp
                    link_list[n_links] = lid
                    n_links += 1
            for j in range(add_start[a], add_start[a + 1]):  # root-first: the latest producer wins
                producer_mark[add[j]] = stamp
                producer[add[j]] = cid

        # a goal node: score the prefix as a plan (its links plus those into `goal`) against E(P_H)
        if is_goal[mid]:
            goal_stamp = counters[C_CHILD_STAMP] + 1
            counters[C_CHILD_STAMP] = goal_stamp
            for j in range(n_goal):  # each goal atom from its latest producer, else init
                atom = goal_atoms[j]
                p = producer[atom] if producer_mark[atom] == stamp else INIT
                lid = _link_id((p * na + atom) * vocabulary + GOAL, link_table, link_values, counters, new_links)
                step_mark[lid] = goal_stamp
            n_goal_links = n_goal
            total_links = n_links + n_goal_links
            best_i = -1
            limit = np.inf
            bda = bdc = bds = 0.0
            for i in range(e_lengths.shape[0]):
                r = e_action_of[i]
                inter = 0
                for j in range(e_action_start[r], e_action_start[r + 1]):
                    if action_mark[e_action[j]] == stamp:
                        inter += 1
                count = e_action_start[r + 1] - e_action_start[r]
                da = 0.0 if (n_actions == 0 and count == 0) else 1.0 - inter / (n_actions + count - inter)
                r = e_link_of[i]
                inter = 0
                for j in range(e_link_start[r], e_link_start[r + 1]):
                    lid = e_link[j]
                    if lid < cap_links and (link_mark[lid] == stamp or step_mark[lid] == goal_stamp):
                        inter += 1
                count = e_link_start[r + 1] - e_link_start[r]
                dc = 0.0 if (total_links == 0 and count == 0) else 1.0 - inter / (total_links + count - inter)
                if da + dc >= limit:
                    continue  # (da + dc) + ds >= da + dc: this plan cannot be chosen
                m = e_lengths[i]
                if depth >= m:
                    total = float(depth - m)
                    short = m
                    longest = depth
                else:
                    total = float(m - depth)
                    short = depth
                    longest = m
                for j in range(short):
                    a_s = mids[j]
                    b_s = e_states[i, j]
                    inter = 0
                    union = 0
                    for w in range(words.shape[1]):
                        inter += _popcount(words[a_s, w] & words[b_s, w])
                        union += _popcount(words[a_s, w] | words[b_s, w])
                    if union != 0:
                        total += 1.0 - inter / union
                ds = 0.0 if longest == 0 else total / longest
                composite = da + dc + ds
                if composite < limit:
                    best_i = i
                    bda, bdc, bds = da, dc, ds
                    limit = composite - tol
            score = _score(bda, bdc, bds, b0, b1, b2, cache_keys, cache_values, forest, counters)
            k = counters[C_CANDIDATES]
            c_node[k] = top
            c_nodes[k] = counters[C_NODES]
            c_index[k] = best_i
            c_values[k, 0] = score
            c_values[k, 1] = bda
            c_values[k, 2] = bdc
            c_values[k, 3] = bds
            counters[C_CANDIDATES] = k + 1
            improved = score > best[0]
            if improved:
                best[0] = score
            if max_solutions >= 0 and k + 1 >= max_solutions:
                return SOLUTIONS
        else:
            improved = False

        # the children: within the bound, not revisiting a prefix state; h against their M_H path
        g = n_g[top]
        length = depth + 1
        for e in range(succ_start[mid], succ_start[mid] + succ_count[mid]):
            a = s_action[e]
            cmid = s_child[e]
            cg = g + a_cost[a]
            if cg > max_cost or seen[cmid] == stamp:
                continue
            child_stamp = counters[C_CHILD_STAMP] + 1
            counters[C_CHILD_STAMP] = child_stamp
            cid = a_cid[a]
            node = counters[C_GENERATED]
            # the new step's links: static preconditions from init, fluent ones from their producer
            f = n_link_start[node]
            new_in_step = 0
            for j in range(static_start[a], static_start[a + 1]):
                lid = static[j]
                flat_links[f] = lid
                f += 1
                step_mark[lid] = child_stamp
                if link_mark[lid] != stamp:
                    new_in_step += 1
            for j in range(pre_start[a], pre_start[a + 1]):
                atom = pre[j]
                p = producer[atom] if producer_mark[atom] == stamp else INIT
                lid = _link_id((p * na + atom) * vocabulary + cid, link_table, link_values, counters, new_links)
                flat_links[f] = lid
                f += 1
                step_mark[lid] = child_stamp
                if link_mark[lid] != stamp:
                    new_in_step += 1
            n_link_start[node + 1] = f
            hs = s_human[e]
            if hs < 0:  # M_H cannot reach the state: UNREACHABLE_FEATURES
                h = _score(1.0, 1.0, 1.0, b0, b1, b2, cache_keys, cache_values, forest, counters)
            else:
                child_actions = n_actions + (1 if action_mark[cid] != stamp else 0)
                inter = 0
                for j in range(h_action_start[hs], h_action_start[hs + 1]):
                    x = h_action[j]
                    if action_mark[x] == stamp or x == cid:
                        inter += 1
                da = 1.0 - inter / (child_actions + (h_action_start[hs + 1] - h_action_start[hs]) - inter)
                child_links = n_links + new_in_step
                hl = h_link_start[hs + 1] - h_link_start[hs]
                if child_links or hl:
                    inter = 0
                    for j in range(h_link_start[hs], h_link_start[hs + 1]):
                        lid = h_link[j]
                        if lid < cap_links and (link_mark[lid] == stamp or step_mark[lid] == child_stamp):
                            inter += 1
                    dc = 1.0 - inter / (child_links + hl - inter)
                else:
                    dc = 0.0
                s0 = h_state_start[hs]
                m = h_state_start[hs + 1] - s0
                if length >= m:
                    total = float(length - m)
                    short = m
                    n_long = length
                else:
                    total = float(m - length)
                    short = length
                    n_long = m
                for j in range(short if short < depth else depth):
                    total += _pair(words, mids[j], h_state[s0 + j])
                if short > depth:  # the child's own state s_{k+1} against t_{k+1}
                    total += _pair(words, cmid, h_state[s0 + depth])
                ds = total / n_long
                h = _score(da, dc, ds, b0, b1, b2, cache_keys, cache_values, forest, counters)
            n_parent[node] = top
            n_action[node] = a
            n_mid[node] = cmid
            n_g[node] = cg
            n_depth[node] = length
            counters[C_GENERATED] = node + 1
            _heap_push(heap_h, heap_id, counters[C_HEAP], -h + 0.0, node)
            counters[C_HEAP] += 1
        if improved:
            return IMPROVED
    return DONE

