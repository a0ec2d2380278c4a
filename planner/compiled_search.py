"""Reconciliation search's loop compiled (numba): the same search as `planner.reconcile._search`.

`planner.reconcile` keeps the readable loop (Python ints as bitsets, tuples as nodes) and runs it
for models this kernel cannot score bit-for-bit (Ridge, AdaBoost) and when a caller observes every
node. For tree models (a forest, one tree) the loop runs here instead: each node costs Python
work that numba removes (the walk up the prefix, the links and distances of every child, the
score lookups), which is what bounded the Python loop at about 150,000 nodes per second.

What is done once per state is compiled too (`planner.compiled_states`: M_R's successors, M_H's
lazy Dijkstra and its path summaries, the state table), so a search is a few kernel calls. Python
builds the arrays (once per search), grows them when the kernel asks, and turns candidates into
`Candidate` objects. The kernel returns when an array must grow, when a candidate improves the
best score and someone streams improvements (`on_improvement`), when a budget stops it (the
deadline is read by the kernel: in M_H's Dijkstra as HumanPaths reads it, and between slices),
and at least every `SLICE_NODES` expansions.

Departures from the readable definitions, and why each computes the same numbers:
- Sets are not bitsets here but stamped marks: per expansion the prefix's canonical action ids,
  link ids and states are marked in arrays with the expansion's stamp, and an intersection count
  is the number of the other set's ids found marked. The counts are the integers `bit_count`
  gives, and the float expressions are `planner.distances`' (`1 - inter / (a + b - inter)`,
  0 for two empty sets; dS started at `n - n'` and summed in step order; a state pair's distance
  from two popcounts, as `FeatureSpace.pair_distance`), so every feature is the same float.
- Link ids start as `FeatureSpace.link_bit`'s bit positions (E(P_H)'s links, interned before the
  search). A link key is packed into one int64 as `(producer * atoms + atom) * vocabulary +
  consumer` instead of `link_key`'s 32-bit fields; links the kernel meets first get the next ids
  in its own table. Ids only name links inside one search (intersections count equal ids), so
  the kernel's need not be handed back. Likewise masked states the kernel meets get ids after
  the `FeatureSpace`'s; a pair's distance depends on the two rows, not on their ids.
- A step's links are taken over all its positive preconditions, each from its latest producer
  on the prefix, else init: a static atom never has a producer, so its link is the init link
  `FeatureSpace.step_links` gives it.
- The open list is a binary heap of (-h, generation number), the order of `heap_rank(h) | counter`:
  nodes are expanded in exactly the Python loop's order, so candidates, their `nodes` and the
  budgets' cuts are the same.
- Scores are cached per tree cell (`CompiledModel.cell_boundaries`, `np.searchsorted(..., "left")`
  being `bisect_left`) and a miss is evaluated by `planner.compiled_model._forest_mean`, one row at
  a time; a row's prediction does not depend on its batch, so scores are those of `_Scorer`.
- A candidate's `seconds` is read from the clock when the kernel scores it.

The kernel is compiled without numba's reference counting (`_nrt=False`): it allocates nothing
(scratch rows come from `CompiledSearch`), and with counting on, every array handed to a helper,
inlined or not, or taken out of a tuple cost two atomic operations, about a quarter of the
kernel's time (perf). Its helpers are inlined into it for the same reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from itertools import chain
from operator import attrgetter

import numpy as np
from numba import njit

from planner.compiled_model import CompiledModel, _forest_row
from planner.compiled_states import (
    C_HCOUNTER,
    C_HHEAP,
    C_LINKS,
    C_STATES,
    C_SUCC,
    EMPTY,
    GROW,
    N_RESOURCES,
    R_CACHE,
    R_CANDS,
    R_FLAT,
    R_HACT,
    R_HHEAP,
    R_HLINK,
    R_HSTATE,
    R_HSUM,
    R_LINKS,
    R_NODES,
    R_STATES,
    R_SUCC,
    TIME,
    _short,
    expand_robot,
    link_id,
    popcount,
    seed,
)
from planner.distances import COMPOSITE_TIE_TOLERANCE, GOAL, INIT, LINK_ATOM_SHIFT, LINK_PRODUCER_SHIFT
from planner.incremental import ExpectedSet, FeatureSpace, to_words
from planner.search.kernels import _now
from planner.task import GroundAction, Task, iter_bits

#: Expansions per kernel call at most: the Python side checks the deadline between calls.
SLICE_NODES = 1024

# Kernel return codes (GROW = 2 and TIME = 6 come from planner.compiled_states).
DONE, SLICE, IMPROVED, SOLUTIONS = 0, 3, 4, 5

# Slots of the int64 `counters` array (the kernel's scalar state, kept between calls); C_LINKS
# (3), C_SUCC (8) and slots 10-16 are planner.compiled_states'.
C_NODES, C_GENERATED, C_HEAP, C_CANDIDATES, C_STAMP, C_CHILD_STAMP, C_ROWS, C_CACHED = 0, 1, 2, 4, 5, 6, 7, 9
N_COUNTERS = 17


def supports(model: CompiledModel) -> bool:
    """Whether the kernel scores `model` bit-for-bit as `planner.reconcile._Scorer` does."""
    return model.kind in ("forest", "tree")


#: What `CompiledSearch.run` hands over per candidate, in the order found: its plan (action
#: names), cost, nodes expanded when found, score, features (dA, dC, dS), the index of its closest
#: expected plan and the seconds since the search started; True from it stops the search.
OnCandidate = Callable[[tuple[str, ...], int, int, float, tuple[float, float, float], int, float], bool]


def _grown(a: np.ndarray, size: int, fill: int = 0) -> np.ndarray:
    """`a` with room for at least `size` entries along its first axis (doubling; new entries `fill`)."""
    if a.shape[0] >= size:
        return a
    new = np.full((max(size, 2 * a.shape[0]),) + a.shape[1:], fill, dtype=a.dtype)
    new[: a.shape[0]] = a
    return new


def _packed_links(keys: list[int], n_atoms: int, vocabulary: int) -> np.ndarray:
    """`link_key`s as the kernel packs them (see the module docstring)."""
    atoms = max(1, n_atoms)
    field = 0xFFFF_FFFF
    return np.asarray([((k >> LINK_PRODUCER_SHIFT) * atoms + ((k >> LINK_ATOM_SHIFT) & field)) * vocabulary + (k & field)
                       for k in keys], dtype=np.int64)


class CompiledSearch:
    """One search's arrays, which the kernel reads and writes, and the Python side's share.

    `run(...)` drives the kernel to the end or to a budget and reports candidates through
    `on_candidate` (`OnCandidate`; True: stop, the solution budget is reached).
    `stream`: return to Python at each improvement (someone streams them); otherwise only
    budgets, growth and the slice end stop a kernel call."""

    def __init__(self, robot: Task, human: Task, space: FeatureSpace, model: CompiledModel,
                 expected: ExpectedSet, max_cost: int, *, stream: bool) -> None:
        if robot.init != human.init:
            raise ValueError("the compiled search needs M_R and M_H to share init (ground_pair)")
        self.names = [a.name for a in robot.actions]
        self.space = space
        self.stream = stream
        n_atoms = len(robot.atoms)
        self.vocabulary_size = len(space.vocabulary)
        if (self.vocabulary_size ** 2) * max(1, n_atoms) >= 2**62:
            raise OverflowError("too many actions and atoms to pack a causal link into 64 bits")
        self.n_atoms = n_atoms
        width = space.words_per_state
        fluent = space.fluent_mask
        static = robot.init & ~fluent
        self.fluent = to_words(fluent, width)
        self.r_static = to_words(static, width)
        self.goal_pos = to_words(robot.goal_pos, width)
        self.goal_neg = to_words(robot.goal_neg, width)
        # per robot action: its masks as word rows, canonical id, cost, precondition and add atoms
        ra = robot.actions
        self.r_pre, self.r_neg, self.r_del, self.r_add = _action_rows(ra, width)
        self.a_cid = np.asarray(space.robot_ids or (0,), dtype=np.int64)
        self.a_cost = np.asarray([a.cost for a in ra] or [0], dtype=np.int64)
        self.pre_start, self.pre = _row_atoms(self.r_pre)
        self.add_start, self.add = _row_atoms(self.r_add)
        self.max_step_links = int(np.diff(self.pre_start).max(initial=0))
        self.goal_atoms = np.asarray(list(iter_bits(robot.goal_pos)) or [0], dtype=np.int64)
        self.n_goal = robot.goal_pos.bit_count()
        # per human action, the same (M_H's Dijkstra: planner.compiled_states)
        ha = human.actions
        h_pre, h_neg, h_del, h_add = _action_rows(ha, width)
        h_cost = np.asarray([a.cost for a in ha] or [0], dtype=np.int64)
        h_cid = np.asarray(space.human_ids or (0,), dtype=np.int64)
        self._human_actions = (to_words(human.init & ~fluent, width), h_pre, h_neg, h_del, h_add, h_cost, h_cid,
                               *_row_atoms(h_pre))
        # E(P_H): distinct action sets and link sets as id lists, and each plan's states
        e = expected
        self.e_action_start, self.e_action = _row_atoms(e.action_words)
        self.e_link_start, self.e_link = _row_atoms(e.link_words)
        self.e_action_of, self.e_link_of = e.action_of, e.link_of
        self.e_states, self.e_lengths = e.states, e.lengths
        # the model
        self.forest = model.forest_arguments()
        bounds = model.cell_boundary_arrays()
        assert bounds is not None
        self.b0, self.b1, self.b2 = bounds
        self.grids = model.cell_grid_starts()
        # scratch rows, so that the kernel allocates nothing: two robot and two M_H state rows, a
        # feature row and its float32 casts' order keys (planner.compiled_model._forest_row)
        self.scratch = np.zeros((4, width), dtype=np.uint64)
        self.scratch_features = np.zeros(3, dtype=np.float64)
        self.scratch_keys = np.zeros(3, dtype=np.int64)
        self.counters = np.zeros(N_COUNTERS, dtype=np.int64)
        self.need = np.zeros(N_RESOURCES, dtype=np.int64)
        # hash tables (numba's typed dictionaries cost seconds to set up in every process), each
        # at least twice the size of the id arrays it indexes: score per tree cell; link id per
        # packed link key (seeded with the links the FeatureSpace has, E(P_H)'s); masked states
        self.cache_keys = np.full(8192, EMPTY, dtype=np.int64)
        self.cache_values = np.zeros(8192, dtype=np.float64)
        keys = space.link_keys
        links = _power_of_two(max(1024, 2 * len(keys)))
        self.link_table = np.full(2 * links, EMPTY, dtype=np.int64)
        self.link_values = np.zeros(2 * links, dtype=np.int64)
        _insert(self.link_table, self.link_values, _packed_links(keys, n_atoms, self.vocabulary_size),
                np.arange(len(keys), dtype=np.int64))
        self.counters[C_LINKS] = len(keys)
        self.root_mid = space.state_id(robot.init)
        known = len(space.masked)
        states = _power_of_two(max(512, 2 * known))
        self.st_words = np.zeros((states, width), dtype=np.uint64)
        self.st_words[:known] = space.state_words[:known]
        self.st_table = np.full(2 * states, EMPTY, dtype=np.int64)
        seed(self.st_words, self.st_table, known)
        self.counters[C_STATES] = known
        # per masked state (by id): successors known, their range, goal test, loop-check stamp;
        # M_H's g (-1: unreached), Dijkstra parent and action (-1: none), summary index (-1: unsettled)
        self.expanded = np.zeros(states, dtype=np.bool_)
        self.is_goal = np.zeros(states, dtype=np.bool_)
        self.succ_start = np.zeros(states, dtype=np.int64)
        self.succ_count = np.zeros(states, dtype=np.int64)
        self.seen = np.zeros(states, dtype=np.int64)
        self.path = np.zeros(states, dtype=np.int64)
        self.mids = np.zeros(states, dtype=np.int64)
        self.hg = np.full(states, -1, dtype=np.int64)
        self.hp_state = np.zeros(states, dtype=np.int64)
        self.hp_action = np.full(states, -1, dtype=np.int64)
        self.hs_index = np.full(states, -1, dtype=np.int64)
        # successor entries: action, child masked-state id, M_H summary index (-1: unreachable)
        self.s_action = np.zeros(2048, dtype=np.int64)
        self.s_child = np.zeros(2048, dtype=np.int64)
        self.s_human = np.zeros(2048, dtype=np.int64)
        # M_H's open list, (cost, push counter, state), I first; summaries as ragged id lists
        self.heap_cost = np.zeros(2048, dtype=np.int64)
        self.heap_counter = np.zeros(2048, dtype=np.int64)
        self.heap_state = np.zeros(2048, dtype=np.int64)
        self.hg[self.root_mid] = 0
        self.heap_state[0] = self.root_mid
        self.counters[C_HHEAP] = 1
        self.counters[C_HCOUNTER] = 1
        self.sum_action_start = np.zeros(states + 1, dtype=np.int64)
        self.sum_action = np.zeros(8192, dtype=np.int64)
        self.sum_link_start = np.zeros(states + 1, dtype=np.int64)
        self.sum_link = np.zeros(8192, dtype=np.int64)
        self.sum_state_start = np.zeros(states + 1, dtype=np.int64)
        self.sum_state = np.zeros(8192, dtype=np.int64)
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
        # marks by link id (prefix, step, M_H summary) and by canonical action id, producers by atom
        self.link_mark = np.zeros(links, dtype=np.int64)
        self.step_mark = np.zeros(links, dtype=np.int64)
        self.summary_mark = np.zeros(links, dtype=np.int64)
        self.link_list = np.zeros(links, dtype=np.int64)
        self.action_mark = np.zeros(self.vocabulary_size, dtype=np.int64)
        self.action_list = np.zeros(self.vocabulary_size, dtype=np.int64)
        self.producer_mark = np.zeros(max(1, n_atoms), dtype=np.int64)
        self.producer = np.zeros(max(1, n_atoms), dtype=np.int64)
        # candidates: node, nodes expanded when found, expected index; score, dA, dC, dS, seconds
        self.c_node = np.zeros(256, dtype=np.int64)
        self.c_nodes = np.zeros(256, dtype=np.int64)
        self.c_index = np.zeros(256, dtype=np.int64)
        self.c_values = np.zeros((256, 5), dtype=np.float64)
        self.best = np.full(1, -np.inf)
        self.max_cost = max_cost
        # the root: node 0, h = +inf
        self.n_mid[0] = self.root_mid
        self.heap_h[0] = -np.inf
        self.counters[C_HEAP] = 1
        self.counters[C_GENERATED] = 1

    def _grow(self) -> None:
        """Room for what the kernel asked (`need`, by resource: see planner.compiled_states)."""
        need = self.need
        for resource, names in _RESOURCE_ARRAYS.items():
            have = self._capacity(resource)
            if need[resource] <= have:
                continue
            size = max(int(need[resource]), 2 * have)
            for name in names:
                extra = 1 if name.endswith("_start") else 0
                fill = -1 if name in _UNKNOWN_IS_MINUS_ONE else 0
                setattr(self, name, _grown(getattr(self, name), size + extra, fill))
        # the arrays and hash tables that follow others' sizes
        self.n_link_start = _grown(self.n_link_start, self.n_parent.shape[0] + 1)
        if 2 * self.link_mark.shape[0] > self.link_table.shape[0]:
            self.link_table, self.link_values = _rehashed(self.link_table, self.link_values,
                                                          _power_of_two(2 * self.link_mark.shape[0]))
        if 2 * need[R_CACHE] > self.cache_keys.shape[0]:
            self.cache_keys, self.cache_values = _rehashed(self.cache_keys, self.cache_values,
                                                           _power_of_two(4 * int(need[R_CACHE])))
        rows = self.expanded.shape[0]
        if self.st_words.shape[0] < rows:
            self.st_words = _grown(self.st_words, rows)
            self.st_table = np.full(_power_of_two(2 * rows), EMPTY, dtype=np.int64)
            seed(self.st_words, self.st_table, int(self.counters[C_STATES]))
        need[:] = 0

    def _capacity(self, resource: int) -> int:
        """How many entries the arrays of `resource` hold."""
        if resource == R_CACHE:
            return self.cache_keys.shape[0] // 2
        name = _RESOURCE_ARRAYS[resource][0]
        return int(getattr(self, name).shape[0]) - (1 if name.endswith("_start") else 0)

    def _call(self, slice_end: int, max_solutions: int, deadline: float, start: float) -> int:
        human = (*self._human_actions, self.hg, self.hp_state, self.hp_action, self.hs_index,
                 self.heap_cost, self.heap_counter, self.heap_state, self.sum_action_start, self.sum_action,
                 self.sum_link_start, self.sum_link, self.sum_state_start, self.sum_state, self.summary_mark,
                 self.link_table, self.link_values, self.n_atoms, self.vocabulary_size, INIT)
        states = (self.st_words, self.st_table, self.fluent, self.r_static, self.r_pre, self.r_neg,
                  self.r_del, self.r_add, self.goal_pos, self.goal_neg, self.expanded, self.is_goal,
                  self.succ_start, self.succ_count, self.s_action, self.s_child, self.s_human, self.scratch)
        return _kernel(
            slice_end, max_solutions, self.stream, deadline, start, self.max_cost, self.root_mid, self.counters,
            self.need, self.best, states, human,
            self.a_cid, self.a_cost, self.pre_start, self.pre, self.add_start, self.add,
            self.goal_atoms, self.n_goal, self.max_step_links, self.n_atoms, self.vocabulary_size,
            self.seen, self.path, self.mids,
            self.n_parent, self.n_action, self.n_mid, self.n_g, self.n_depth, self.n_link_start,
            self.flat_links, self.heap_h, self.heap_id,
            self.link_mark, self.step_mark, self.link_list, self.action_mark,
            self.action_list, self.producer_mark, self.producer,
            self.e_action_start, self.e_action, self.e_link_start, self.e_link, self.e_action_of,
            self.e_link_of, self.e_states, self.e_lengths, COMPOSITE_TIE_TOLERANCE,
            self.b0, self.b1, self.b2, self.grids, self.cache_keys, self.cache_values, self.forest,
            self.scratch_features, self.scratch_keys,
            self.c_node, self.c_nodes, self.c_index, self.c_values)

    def run(self, *, max_nodes: int | None, max_solutions: int | None, deadline: float | None,
            start: float, on_candidate: OnCandidate) -> str:
        """Search until the open list empties or a budget stops it; the status, as `Status`."""
        c = self.counters
        clock = math.inf if deadline is None else deadline
        while True:
            if max_nodes is not None and c[C_NODES] >= max_nodes and c[C_HEAP] > 0:
                return "node_limit"
            if time.perf_counter() > clock:
                return "time_limit"
            nodes = int(c[C_NODES])
            slice_end = nodes + SLICE_NODES if max_nodes is None else min(nodes + SLICE_NODES, max_nodes)
            before_cands = int(c[C_CANDIDATES])
            code = self._call(slice_end, -1 if max_solutions is None else max_solutions, clock, start)
            if self._report(before_cands, on_candidate):
                return "solution_limit"
            if code == DONE:
                return "complete"
            if code == SOLUTIONS:
                return "solution_limit"
            if code == TIME:
                return "time_limit"
            if code == GROW:
                if not self.need.any():
                    raise RuntimeError("compiled search: the kernel asked for room it did not name (a bug)")
                self._grow()

    def _report(self, first: int, on_candidate: OnCandidate) -> bool:
        """Hand the candidates found since `first` over, in the order found (True: stop)."""
        c = self.counters
        n = int(c[C_CANDIDATES])
        if n == first:
            return False
        node_ids = self.c_node[first:n]
        steps, lengths = _plans(node_ids, self.n_parent, self.n_action, self.n_depth)
        names = self.names
        for cost, found, index, (score, da, dc, ds, seconds), row, length in zip(
                self.n_g[node_ids].tolist(), self.c_nodes[first:n].tolist(), self.c_index[first:n].tolist(),
                self.c_values[first:n].tolist(), steps.tolist(), lengths.tolist()):
            if on_candidate(tuple([names[a] for a in row[:length]]), cost, found, score, (da, dc, ds), index,
                            seconds):
                return True
        return False


#: The arrays of each resource the kernels may ask to grow (`need`); `_start` arrays have one
#: entry more than their resource's count.
_RESOURCE_ARRAYS: dict[int, tuple[str, ...]] = {
    R_NODES: ("n_parent", "n_action", "n_mid", "n_g", "n_depth", "heap_h", "heap_id"),
    R_FLAT: ("flat_links",),
    R_LINKS: ("link_mark", "step_mark", "summary_mark", "link_list"),
    R_CANDS: ("c_node", "c_nodes", "c_index", "c_values"),
    R_CACHE: (),
    R_STATES: ("expanded", "is_goal", "succ_start", "succ_count", "seen", "path", "mids", "hg", "hp_state",
               "hp_action", "hs_index"),
    R_SUCC: ("s_action", "s_child", "s_human"),
    R_HHEAP: ("heap_cost", "heap_counter", "heap_state"),
    R_HSUM: ("sum_action_start", "sum_link_start", "sum_state_start"),
    R_HACT: ("sum_action",),
    R_HLINK: ("sum_link",),
    R_HSTATE: ("sum_state",),
}
#: Per-state arrays whose new entries mean "unknown" as -1.
_UNKNOWN_IS_MINUS_ONE = frozenset({"hg", "hp_action", "hs_index"})


def _action_rows(actions: tuple[GroundAction, ...], width: int) -> tuple[np.ndarray, ...]:
    """The actions' pre_pos, pre_neg, delete and add masks, each as rows of `width` little-endian
    64-bit words. Per-mask Python work is what a small search's set-up cost: with one word (up to
    64 atoms) numpy converts the ints itself, in one call; wider masks go through one join of
    `to_bytes` and one buffer."""
    if not actions:  # no rows: nothing applies
        return tuple(np.zeros((0, width), dtype=np.uint64) for _ in range(4))
    if width == 1:
        rows = np.array([[a.pre_pos for a in actions], [a.pre_neg for a in actions],
                         [a.delete for a in actions], [a.add for a in actions]], dtype=np.uint64)
        return tuple(rows[k].reshape(len(actions), 1) for k in range(4))
    n = 8 * width
    raw = b"".join([m.to_bytes(n, "little") for m in chain.from_iterable(map(_MASKS, actions))])
    rows = np.frombuffer(raw, dtype=np.uint64).reshape(len(actions), 4, width)
    return tuple(np.ascontiguousarray(rows[:, k]) for k in range(4))


#: An action's masks in `_action_rows`' order.
_MASKS = attrgetter("pre_pos", "pre_neg", "delete", "add")


def _row_atoms(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of words, the indices of its set bits, lowest first, as (starts, flat)."""
    starts = np.empty(rows.shape[0] + 1, dtype=np.int64)
    return starts, _set_bits(rows, starts)


@njit(cache=True)
def _set_bits(rows, starts):  # pragma: no cover - compiled
    """`_row_atoms`' kernel (numpy's unpackbits and nonzero cost more than the count itself):
    fills `starts` and returns the flat bit indices (at least one entry, as the search's other
    flat arrays)."""
    starts[0] = 0
    for i in range(rows.shape[0]):
        count = 0
        for w in range(rows.shape[1]):
            count += popcount(rows[i, w])
        starts[i + 1] = starts[i] + count
    flat = np.zeros(max(1, starts[rows.shape[0]]), dtype=np.int64)
    k = 0
    for i in range(rows.shape[0]):
        for w in range(rows.shape[1]):
            x = rows[i, w]
            b = 64 * w
            while x:
                if x & np.uint64(1):
                    flat[k] = b
                    k += 1
                x >>= np.uint64(1)
                b += 1
    return flat


def _power_of_two(n: int) -> int:
    return 1 << max(0, n - 1).bit_length()


# ------------------------------------------------------------------------------------- kernel

@njit(cache=True, inline="always")
def _pair(words, a, b):  # pragma: no cover - compiled
    """`FeatureSpace.pair_distance`: 1 - |a & b| / |a | b| of two masked states, 0 if both empty."""
    inter = 0
    union = 0
    for w in range(words.shape[1]):
        inter += popcount(words[a, w] & words[b, w])
        union += popcount(words[a, w] | words[b, w])
    if union == 0:
        return 0.0
    return 1.0 - inter / union


@njit(cache=True, inline="always")
def _before(h1, i1, h2, i2):  # pragma: no cover - compiled
    """Heap order: smaller -h first, then the node generated first (`heap_rank(h) | counter`)."""
    return h1 < h2 or (h1 == h2 and i1 < i2)


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def _bisect_left(a, x, lo, hi):  # pragma: no cover - compiled
    """`bisect.bisect_left(a, x, lo, hi)` (`np.searchsorted(..., "left")`, which as a call on a
    scalar costs an array's reference counts each time): the first index whose entry is >= x,
    given that it lies in [lo, hi]."""
    while lo < hi:
        m = (lo + hi) >> 1
        if a[m] < x:
            lo = m + 1
        else:
            hi = m
    return lo


@njit(cache=True, inline="always")
def _cell_index(bounds, grid, x):  # pragma: no cover - compiled
    """`bisect_left(bounds, x)`, narrowed by `grid` (`CompiledModel.cell_grid_starts`) for x in
    [0, 1], where the features lie: with g = floor(x * n), every bound below `grid[g - 1]` is
    below (g - 1) / n <= x and every bound from `grid[g + 1]` on is >= (g + 1) / n > x (one
    interval of slack on each side absorbs the rounding of x * n), so the answer lies between."""
    n = grid.shape[0] - 1
    if x >= 0.0 and x <= 1.0:
        g = int(x * n)
        return _bisect_left(bounds, x, grid[max(g - 1, 0)], grid[min(g + 1, n)])
    return _bisect_left(bounds, x, 0, bounds.shape[0])


@njit(cache=True, inline="always")
def _score(da, dc, ds, b0, b1, b2, g0, g1, g2, cache_keys, cache_values, counters, row64, row_keys, f_nodes,
           f_compact_value, f_threshold, f_value, f_roots, f_block_depth, f_shift, f_packed):  # pragma: no cover - compiled
    """Exp per tree cell (`_Scorer.key`), evaluated on a miss as `_Scorer.fill` does. The model's
    arrays come one by one (`CompiledModel.forest_arguments`, unpacked once per kernel call):
    taking an array out of a tuple costs an atomic reference count, and this runs per child."""
    i0 = _cell_index(b0, g0, da)
    i1 = _cell_index(b1, g1, dc)
    i2 = _cell_index(b2, g2, ds)
    code = (i0 * (b1.shape[0] + 1) + i1) * (b2.shape[0] + 1) + i2
    slot = _slot(cache_keys, code)
    if cache_keys[slot] == code:
        return cache_values[slot]
    row64[0] = da
    row64[1] = dc
    row64[2] = ds
    v = _forest_row(row64, row_keys, f_nodes, f_compact_value, f_threshold, f_value, f_roots, f_block_depth,
                    f_shift, f_packed)
    cache_keys[slot] = code
    cache_values[slot] = v
    counters[C_CACHED] += 1
    counters[C_ROWS] += 1
    return v


@njit(cache=True, _nrt=False)
def _kernel(slice_end, max_solutions, stream, deadline, t_start, max_cost, root_mid, counters, need, best,
            states, human, a_cid, a_cost, pre_start, pre, add_start, add, goal_atoms, n_goal,
            max_step_links, n_atoms, vocabulary, seen, path, mids,
            n_parent, n_action, n_mid, n_g, n_depth, n_link_start, flat_links, heap_h, heap_id,
            link_mark, step_mark, link_list, action_mark, action_list, producer_mark, producer,
            e_action_start, e_action, e_link_start, e_link, e_action_of, e_link_of, e_states,
            e_lengths, tol, b0, b1, b2, grids, cache_keys, cache_values, forest, scratch_features, scratch_keys,
            c_node, c_nodes, c_index, c_values):  # pragma: no cover - compiled
    """Expand nodes until the open list empties, a budget stops, an array must grow or the slice
    ends (see the module docstring).

    A node is its row in the n_* arrays (node 0 is the root); its last step's links are
    flat_links[n_link_start[v]:n_link_start[v + 1]]. Per expansion one stamp marks the prefix's
    states (`seen`, the loop check), canonical actions, links and atom producers. A state met for
    the first time is expanded here (`planner.compiled_states.expand_robot`, which runs M_H's
    Dijkstra as far as its children need)."""
    # Calls that pass arrays cost an atomic reference count per array (in and out): the
    # per-state functions are inlined, so their arguments are unpacked once per kernel call.
    (words, st_table, fluent, r_static, r_pre, r_neg, r_del, r_add, goal_pos, goal_neg, expanded, is_goal,
     succ_start, succ_count, s_action, s_child, s_human, scratch) = states
    (h_static, h_pre, h_neg, h_del, h_add, h_cost, h_cid, hpre_start, hpre, hg, hp_state, hp_action, hs_index,
     heap_cost, heap_counter, heap_state, h_action_start, h_action, h_link_start, h_link, h_state_start,
     h_state, summary_mark, link_table, link_values, _n_atoms, _vocabulary, init_producer) = human
    f_nodes, f_compact_value, f_threshold, f_value, f_roots, f_block_depth, f_shift, f_packed = forest
    g0, g1, g2 = grids
    row64 = scratch_features
    row_keys = scratch_keys
    na = max(1, n_atoms)
    while counters[C_HEAP] > 0:
        if counters[C_NODES] >= slice_end:
            return SLICE
        top = heap_id[0]
        mid = n_mid[top]
        if not expanded[mid]:
            code = expand_robot(mid, counters, need, deadline, states, human)
            if code != 0:
                return -code if code < 0 else code
        branching = succ_count[mid]
        room = branching * (max_step_links + 1) + goal_atoms.shape[0] + 1
        short = _short(need, R_NODES, counters[C_GENERATED] + branching + 1, n_parent.shape[0])
        short |= _short(need, R_LINKS, counters[C_LINKS] + room, link_mark.shape[0])
        short |= _short(need, R_FLAT, n_link_start[counters[C_GENERATED]] + room, flat_links.shape[0])
        short |= _short(need, R_CANDS, counters[C_CANDIDATES] + 2, c_node.shape[0])
        short |= _short(need, R_CACHE, counters[C_CACHED] + branching + 2, cache_keys.shape[0] // 2)
        if short:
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
                lid = link_id((p * na + atom) * vocabulary + GOAL, link_table, link_values, counters)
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
                    if link_mark[lid] == stamp or step_mark[lid] == goal_stamp:
                        inter += 1
                count = e_link_start[r + 1] - e_link_start[r]
                dc = 0.0 if (total_links == 0 and count == 0) else 1.0 - inter / (total_links + count - inter)
                if da + dc >= limit:
                    continue  # (da + dc) + ds >= da + dc: this plan cannot be chosen
                m = e_lengths[i]
                if depth >= m:
                    total = float(depth - m)
                    short_n = m
                    longest = depth
                else:
                    total = float(m - depth)
                    short_n = depth
                    longest = m
                for j in range(short_n):
                    a_s = mids[j]
                    b_s = e_states[i, j]
                    inter = 0
                    union = 0
                    for w in range(words.shape[1]):
                        inter += popcount(words[a_s, w] & words[b_s, w])
                        union += popcount(words[a_s, w] | words[b_s, w])
                    if union != 0:
                        total += 1.0 - inter / union
                ds = 0.0 if longest == 0 else total / longest
                composite = da + dc + ds
                if composite < limit:
                    best_i = i
                    bda, bdc, bds = da, dc, ds
                    limit = composite - tol
            score = _score(bda, bdc, bds, b0, b1, b2, g0, g1, g2, cache_keys, cache_values, counters,
                           row64, row_keys, f_nodes, f_compact_value, f_threshold, f_value, f_roots,
                           f_block_depth, f_shift, f_packed)
            k = counters[C_CANDIDATES]
            c_node[k] = top
            c_nodes[k] = counters[C_NODES]
            c_index[k] = best_i
            c_values[k, 0] = score
            c_values[k, 1] = bda
            c_values[k, 2] = bdc
            c_values[k, 3] = bds
            c_values[k, 4] = _now() - t_start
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
            # the new step's links: each precondition from its latest producer on the prefix, else
            # init (static atoms have no producer: `FeatureSpace.step_links` of their init links)
            f = n_link_start[node]
            new_in_step = 0
            for j in range(pre_start[a], pre_start[a + 1]):
                atom = pre[j]
                p = producer[atom] if producer_mark[atom] == stamp else INIT
                lid = link_id((p * na + atom) * vocabulary + cid, link_table, link_values, counters)
                flat_links[f] = lid
                f += 1
                step_mark[lid] = child_stamp
                if link_mark[lid] != stamp:
                    new_in_step += 1
            n_link_start[node + 1] = f
            hs = s_human[e]
            if hs < 0:  # M_H cannot reach the state: UNREACHABLE_FEATURES
                h = _score(1.0, 1.0, 1.0, b0, b1, b2, g0, g1, g2, cache_keys, cache_values, counters,
                           row64, row_keys, f_nodes, f_compact_value, f_threshold, f_value, f_roots,
                           f_block_depth, f_shift, f_packed)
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
                        if link_mark[lid] == stamp or step_mark[lid] == child_stamp:
                            inter += 1
                    dc = 1.0 - inter / (child_links + hl - inter)
                else:
                    dc = 0.0
                s0 = h_state_start[hs]
                m = h_state_start[hs + 1] - s0
                if length >= m:
                    total = float(length - m)
                    short_n = m
                    n_long = length
                else:
                    total = float(m - length)
                    short_n = length
                    n_long = m
                for j in range(short_n if short_n < depth else depth):
                    total += _pair(words, mids[j], h_state[s0 + j])
                if short_n > depth:  # the child's own state s_{k+1} against t_{k+1}
                    total += _pair(words, cmid, h_state[s0 + depth])
                ds = total / n_long
                h = _score(da, dc, ds, b0, b1, b2, g0, g1, g2, cache_keys, cache_values, counters,
                           row64, row_keys, f_nodes, f_compact_value, f_threshold, f_value, f_roots,
                           f_block_depth, f_shift, f_packed)
            n_parent[node] = top
            n_action[node] = a
            n_mid[node] = cmid
            n_g[node] = cg
            n_depth[node] = length
            counters[C_GENERATED] = node + 1
            _heap_push(heap_h, heap_id, counters[C_HEAP], -h + 0.0, node)
            counters[C_HEAP] += 1
        if improved and stream:
            return IMPROVED
    return DONE
