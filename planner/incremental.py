"""Plan distances computed incrementally, for reconciliation search's heuristic.

`planner.distances` defines the three distances on whole traces (frozensets, a forward pass per
plan). The search needs them for every node, i.e. for every prefix, so here the same quantities
are kept in forms that grow by one step in O(1) big-int operations:

- an action set is an int bitset over the vocabulary ids of canonical action names;
- a causal-link set is an int bitset over interned `link_key`s (`FeatureSpace.link_bit`);
- a state sequence is a tuple (or parent-linked chain) of ids of fluent-masked states, and the
  Jaccard distance of two state ids is cached per pair.

Jaccard distances are computed with exactly the integers and the float expression of
`planner.distances` (`1 - inter / union`, the sequence sum started at `n - n'` and taken in step
order), so every value here is bit-for-bit the value `planner.distances` gives; the tests check it.

`HumanPaths` is the lazy Dijkstra over M_H from I that gives, per state v, the cost-optimal M_H
path prefix' to v that the heuristic compares a prefix with, summarised once per state.
`ExpectedSet` and `closest_to` score a complete plan against E(P_H) in a numba kernel that runs
the same integer and float operations, in the same order, as `planner.distances.best_expected`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from heapq import heappop, heappush

import numpy as np
from numba import njit

from planner.distances import COMPOSITE_TIE_TOLERANCE, GOAL, INIT, Vocabulary, link_key
from planner.mapping import ActionMapping
from planner.search.successors import SuccessorGenerator
from planner.task import Task, iter_bits

#: Entries of the state-pair distance cache before it is emptied (about 100 bytes each).
PAIR_CACHE_LIMIT = 2_000_000


class OutOfTime(Exception):
    """Raised inside the search's helpers when the deadline passes; the search catches it."""


@dataclass(frozen=True, slots=True)
class PathSummary:
    """A plan or prefix as the distances see it: action bits, link bits, masked-state ids s_1..s_n.

    `producers` maps each atom some step added to the id of the latest step that added it: what
    the next step's causal links need.
    """

    actions: int
    links: int
    states: tuple[int, ...]
    producers: dict[int, int]


class FeatureSpace:
    """The interning tables shared by every summary of one search (one vocabulary, one link table).

    Summaries made by different `FeatureSpace`s must never be compared.
    """

    def __init__(self, robot: Task, human: Task, mapping: ActionMapping) -> None:
        if robot.atoms != human.atoms:
            raise ValueError("the robot and human tasks must share one atom numbering (ground_pair)")
        self.vocabulary = Vocabulary()
        self.fluent_mask = robot.fluent_mask | human.fluent_mask
        self.robot_ids = tuple(self.vocabulary.id(mapping.canonical_robot(a.name)) for a in robot.actions)
        self.human_ids = tuple(self.vocabulary.id(mapping.canonical_human(a.name)) for a in human.actions)
        self.link_bits: dict[int, int] = {}
        #: the interned `link_key`s in id order (bit position = index), for the compiled search
        self.link_keys: list[int] = []
        self.state_ids: dict[int, int] = {}
        self.masked: list[int] = []
        self.pair_cache: dict[int, float] = {}
        #: masked states as rows of 64-bit words, for the compiled kernels (grown by doubling)
        self.words_per_state = max(1, (len(robot.atoms) + 63) // 64)
        self._words = np.zeros((1024, self.words_per_state), dtype=np.uint64)

    def link_bit(self, key: int) -> int:
        """The one-bit mask of causal link `key` (a `link_key`), interning it on first sight."""
        bit = self.link_bits.get(key)
        if bit is None:
            bit = 1 << len(self.link_bits)
            self.link_bits[key] = bit
            self.link_keys.append(key)
        return bit

    def state_id(self, state: int) -> int:
        """The id of the fluent-masked `state` (raw state; masking is done here)."""
        masked = state & self.fluent_mask
        i = self.state_ids.get(masked)
        if i is None:
            i = len(self.masked)
            self.state_ids[masked] = i
            self.masked.append(masked)
            if i >= self._words.shape[0]:
                grown = np.zeros((2 * self._words.shape[0], self.words_per_state), dtype=np.uint64)
                grown[: self._words.shape[0]] = self._words
                self._words = grown
            self._words[i] = to_words(masked, self.words_per_state)
        return i

    @property
    def state_words(self) -> np.ndarray:
        """Row i: masked state i as little-endian 64-bit words (rows past `len(masked)` are zero)."""
        return self._words

    def pair_distance(self, i: int, j: int) -> float:
        """Jaccard distance of masked states i and j, as `planner.distances.state_distance`.

        Cached per pair; the cache is emptied when it reaches `PAIR_CACHE_LIMIT` entries, so
        that memory stays bounded however many distinct state pairs a long search meets.
        """
        key = (i << 32) | j
        d = self.pair_cache.get(key)
        if d is None:
            if len(self.pair_cache) >= PAIR_CACHE_LIMIT:
                self.pair_cache.clear()
            a, b = self.masked[i], self.masked[j]
            union = (a | b).bit_count()
            d = 0.0 if union == 0 else 1.0 - (a & b).bit_count() / union
            self.pair_cache[key] = d
        return d

    def step_links(self, pre_pos: int, consumer: int, producers: dict[int, int]) -> int:
        """Link bits of one step: each positive precondition atom from its latest producer, or init."""
        bits = 0
        for atom in iter_bits(pre_pos):
            bits |= self.link_bit(link_key(producers.get(atom, INIT), atom, consumer))
        return bits

    def goal_links(self, goal_pos: int, producers: dict[int, int]) -> int:
        """Link bits into the pseudo-step `goal`: what a complete plan adds to its prefix's links."""
        return self.step_links(goal_pos, GOAL, producers)

    def summarize(self, task: Task, steps: Sequence[str], ids: Sequence[int], *, goal: bool) -> PathSummary:
        """Summarise an executable step sequence of `task` whose canonical ids are `ids`."""
        state = task.init
        actions = links = 0
        states: list[int] = []
        producers: dict[int, int] = {}
        for name, cid in zip(steps, ids):
            act = task.actions[task.action_index[name]]
            actions |= 1 << cid
            links |= self.step_links(act.pre_pos, cid, producers)
            for atom in iter_bits(act.add):
                producers[atom] = cid
            state = act.apply(state)
            states.append(self.state_id(state))
        if goal:
            links |= self.goal_links(task.goal_pos, producers)
        return PathSummary(actions, links, tuple(states), producers)


def to_words(bits: int, width: int) -> np.ndarray:
    """An int bitset as `width` little-endian uint64 words (bits past the width are dropped)."""
    return np.frombuffer((bits & ((1 << (64 * width)) - 1)).to_bytes(8 * width, "little"), dtype=np.uint64)


class ExpectedSet:
    """E(P_H) laid out once for scoring many candidates (`closest_to`).

    Expected plans often share their action set (the same moves in another order) or their links,
    so dA is computed per distinct action set and dC per distinct link set. States are an (E, L)
    matrix of masked-state ids, padded with 0 past each plan's length.
    """

    def __init__(self, plans: Sequence[PathSummary]) -> None:
        if not plans:
            raise ValueError("no expected plan to compare with")
        self.plans = tuple(plans)
        action_sets = list(dict.fromkeys(p.actions for p in plans))
        link_sets = list(dict.fromkeys(p.links for p in plans))
        a_index = {a: i for i, a in enumerate(action_sets)}
        l_index = {l: i for i, l in enumerate(link_sets)}
        self.action_mask = 0
        for a in action_sets:
            self.action_mask |= a
        self.link_mask = 0
        for l in link_sets:
            self.link_mask |= l
        self.action_width = max(1, (self.action_mask.bit_length() + 63) // 64)
        self.link_width = max(1, (self.link_mask.bit_length() + 63) // 64)
        self.action_words = np.stack([to_words(a, self.action_width) for a in action_sets])
        self.link_words = np.stack([to_words(l, self.link_width) for l in link_sets])
        self.action_counts = np.asarray([a.bit_count() for a in action_sets], dtype=np.int64)
        self.link_counts = np.asarray([l.bit_count() for l in link_sets], dtype=np.int64)
        self.action_of = np.asarray([a_index[p.actions] for p in plans], dtype=np.int64)
        self.link_of = np.asarray([l_index[p.links] for p in plans], dtype=np.int64)
        longest = max(len(p.states) for p in plans)
        self.states = np.zeros((len(plans), max(1, longest)), dtype=np.int64)
        for i, p in enumerate(plans):
            self.states[i, : len(p.states)] = p.states
        self.lengths = np.asarray([len(p.states) for p in plans], dtype=np.int64)

    def __len__(self) -> int:
        return len(self.plans)


def closest_to(space: FeatureSpace, expected: ExpectedSet
               ) -> Callable[[int, int, Sequence[int]], tuple[tuple[float, float, float], int]]:
    """The distances to the distance-minimizing expected plan and its index, as a function of a
    candidate's (action bits, link bits, masked-state ids), with `planner.distances.best_expected`'s
    tie rule (first of the composites within 1e-12).

    Evaluated by `_closest_kernel` (compiled): the same integers and the same float operations
    in the same order as `planner.distances`, so the result is bit-for-bit the same. The expected
    set's arrays are bound once: the search scores thousands of candidates against one set."""
    e = expected
    action_mask, action_width, link_mask, link_width = e.action_mask, e.action_width, e.link_mask, e.link_width
    tail = (e.action_words, e.action_counts, e.action_of, e.link_words, e.link_counts, e.link_of,
            e.states, e.lengths, COMPOSITE_TIE_TOLERANCE)
    kernel = _closest_kernel

    def evaluate(actions: int, links: int, states: Sequence[int]) -> tuple[tuple[float, float, float], int]:
        index, da, dc, ds = kernel(
            to_words(actions & action_mask, action_width), actions.bit_count(),
            to_words(links & link_mask, link_width), links.bit_count(),
            np.asarray(states, dtype=np.int64), space.state_words, *tail)
        return (da, dc, ds), index
    return evaluate


_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)


@njit(cache=True, inline="always")
def _popcount(x: np.uint64) -> int:
    x = x - ((x >> np.uint64(1)) & _M1)
    x = (x & _M2) + ((x >> np.uint64(2)) & _M2)
    x = (x + (x >> np.uint64(4))) & _M4
    return int((x * _H01) >> np.uint64(56))


@njit(cache=True)
def _jaccard_rows(a: np.ndarray, a_count: int, rows: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """`planner.distances.jaccard_distance` of one bitset against each row: 1 - inter / (|a| + |b| - inter), 0 if both empty."""
    out = np.empty(rows.shape[0])
    for r in range(rows.shape[0]):
        inter = 0
        for w in range(rows.shape[1]):
            inter += _popcount(a[w] & rows[r, w])
        if a_count == 0 and counts[r] == 0:
            out[r] = 0.0
        else:
            out[r] = 1.0 - inter / (a_count + counts[r] - inter)
    return out


@njit(cache=True)
def _closest_kernel(cand_actions, n_actions, cand_links, n_links, cand_states, words,
                    action_words, action_counts, action_of, link_words, link_counts, link_of,
                    exp_states, exp_lengths, tol):  # pragma: no cover - compiled
    das = _jaccard_rows(cand_actions, n_actions, action_words, action_counts)
    dcs = _jaccard_rows(cand_links, n_links, link_words, link_counts)
    n = cand_states.shape[0]
    width = words.shape[1]
    best = -1
    limit = np.inf
    best_da = best_dc = best_ds = 0.0
    for i in range(exp_lengths.shape[0]):
        da = das[action_of[i]]
        dc = dcs[link_of[i]]
        if da + dc >= limit:
            continue  # (da + dc) + ds >= da + dc: this plan cannot be chosen
        m = exp_lengths[i]
        if n >= m:
            total = float(n - m)
            short = m
            longest = n
        else:
            total = float(m - n)
            short = n
            longest = m
        for j in range(short):
            a = cand_states[j]
            b = exp_states[i, j]
            inter = 0
            union = 0
            for w in range(width):
                inter += _popcount(words[a, w] & words[b, w])
                union += _popcount(words[a, w] | words[b, w])
            if union != 0:
                total += 1.0 - inter / union
        ds = 0.0 if longest == 0 else total / longest
        composite = da + dc + ds
        if composite < limit:
            best = i
            best_da, best_dc, best_ds = da, dc, ds
            limit = composite - tol
    return best, best_da, best_dc, best_ds


class HumanPaths:
    """Lazy Dijkstra over M_H from I: `get(state)` is the summary of a cost-optimal M_H path to
    `state` (prefix' of the heuristic), or None when M_H cannot reach `state`.

    The Dijkstra runs only as far as the queried states need, and each settled state is
    summarised once from its Dijkstra parent (the path tree), so a query costs O(1) once settled.
    Ties between equally cheap paths go to the path found first (FIFO heap), which makes prefix'
    deterministic. Deciding that a state is unreachable settles every reachable state once.
    """

    def __init__(self, space: FeatureSpace, human: Task, deadline: float | None = None) -> None:
        self._space = space
        self._task = human
        self._gen = SuccessorGenerator(human)
        self.deadline = deadline
        self._g: dict[int, int] = {human.init: 0}
        self._parent: dict[int, tuple[int, int]] = {}
        self._heap: list[tuple[int, int, int]] = [(0, 0, human.init)]
        self._counter = 1
        self.settled: dict[int, PathSummary] = {}
        self.exhausted = False

    def get(self, state: int) -> PathSummary | None:
        summary = self.settled.get(state)
        if summary is not None or self.exhausted:
            return summary
        return self._run_until(state)

    def path(self, state: int) -> tuple[str, ...] | None:
        """The M_H action names of prefix' to `state` (None: unreachable); for reports and tests."""
        if self.get(state) is None:
            return None
        steps: list[str] = []
        while state != self._task.init:
            state, a = self._parent[state]
            steps.append(self._task.actions[a].name)
        return tuple(reversed(steps))

    def _run_until(self, target: int) -> PathSummary | None:
        heap, g, parent, settled = self._heap, self._g, self._parent, self.settled
        actions, gen, space = self._task.actions, self._gen, self._space
        ids = space.human_ids
        pops = 0
        while heap:
            cost, _, state = heappop(heap)
            if state in settled or cost > g[state]:
                continue
            pops += 1
            if self.deadline is not None and pops & 255 == 0 and time.perf_counter() > self.deadline:
                heappush(heap, (cost, -1, state))  # put it back: the search may be resumed later
                raise OutOfTime
            link = parent.get(state)
            if link is None:
                summary = PathSummary(0, 0, (), {})
            else:
                before, a = link
                prev = settled[before]
                act = actions[a]
                cid = ids[a]
                producers = dict(prev.producers)
                links = prev.links | space.step_links(act.pre_pos, cid, producers)
                for atom in iter_bits(act.add):
                    producers[atom] = cid
                summary = PathSummary(prev.actions | (1 << cid), links,
                                      prev.states + (space.state_id(state),), producers)
            settled[state] = summary
            for a in gen.applicable(state):
                act = actions[a]
                succ = act.apply(state)
                new = cost + act.cost
                old = g.get(succ)
                if old is None or new < old:
                    g[succ] = new
                    parent[succ] = (state, a)
                    heappush(heap, (new, self._counter, succ))
                    self._counter += 1
            if state == target:
                return summary
        self.exhausted = True
        return None
