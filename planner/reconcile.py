"""Reconciliation search (Algorithm 1 of the paper, as shared/paper/READING.md reads it).

A node is a loopless M_R plan prefix (it never revisits one of its own states), linked to its
parent: prefixes share structure, a node holds its last step, its cost, and two int bitsets (the
prefix's action set and causal-link set), never a copy of the prefix. A successor v of node n is
generated when g(n) + cost(n, v) <= max_cost. The open list
pops the node with the HIGHEST h; ties go to the node generated first.

    h(v) = Exp(dA, dC, dS) of the prefix against prefix', a cost-optimal M_H path from I to the
    prefix's last state (`HumanPaths`: one lazy Dijkstra over M_H from I, cached per state).
    Prefixes are compared as prefixes: no links into the pseudo-step `goal` on either side.
    If M_H cannot reach the state at all, the features are (1.0, 1.0, 1.0): the human has no
    expectation of being there, the largest distance on every axis (h = Exp(1, 1, 1)).
    The root (empty prefix) has h = +inf, as Algorithm 1 inserts I with h = inf.

A popped node that satisfies the goal is a candidate plan, scored as a PLAN: features against
E(P_H) (its distance-minimizing expected plan, `planner.distances.features`), score = Exp of
them. Goal nodes are still expanded, so a candidate may extend another. Algorithm 1's closed list
and re-opening test are about states; with prefixes as nodes every node is distinct, so they
never fire and are left out. With no budget, every loopless plan of cost <= max_cost is emitted.

Anytime: `on_improvement` is called with each candidate whose score strictly beats every earlier
one, as soon as it is found. Budgets (expanded nodes, seconds, solutions) stop the search cleanly
with what it found; they have finite defaults, so nothing runs unbounded unless a caller asks
for it explicitly (`ReconcileBudget.unlimited()`).

Speed: for tree models (a forest, one tree) the loop runs compiled (`planner.compiled_search`,
numba), M_R's successors and M_H's Dijkstra included (`planner.compiled_states`), with Python
only building its arrays and the candidates; it reports exactly what the Python loop here
reports (the tests compare them). The Python loop below is the
readable definition, and runs for Ridge and AdaBoost (whose scores the kernel does not reproduce
bit for bit) and when `observe` is given. In both, scores are cached per feature cell (trees) or
per feature vector (Ridge); features grow incrementally (`planner.incremental`); successors and
their M_H paths are computed once per robot state; candidates are scored against E(P_H) by a
compiled kernel. `bench/search.py` measures both loops.
"""

from __future__ import annotations

import gc
import math
import struct
import threading
import time
from bisect import bisect_left
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from heapq import heappop, heappush
from typing import Literal

import numpy as np

from planner import compiled_search
from planner.compiled_model import CompiledModel
from planner.distances import (
    GOAL,
    INIT,
    LINK_ATOM_SHIFT,
    LINK_PRODUCER_SHIFT,
    Distances,
    NoExpectedPlanError,
    link_key,
)
from planner.errors import PlannerError
from planner.incremental import (
    ExpectedSet,
    FeatureSpace,
    HumanPaths,
    OutOfTime,
    closest_to,
)
from planner.mapping import IDENTITY, ActionMapping
from planner.pddl.model import Domain, Problem
from planner.search.successors import SuccessorGenerator
from planner.task import Task

Status = Literal["complete", "node_limit", "time_limit", "solution_limit"]
Engine = Literal["auto", "python"]

#: Features of a prefix whose last state M_H cannot reach (see the module docstring).
UNREACHABLE_FEATURES = (1.0, 1.0, 1.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class ReconcileBudget:
    """Limits on one reconciliation search (keyword-only: three numbers are easy to swap).

    None means no limit, which only `unlimited()` gives by default."""

    max_nodes: int | None = 1_000_000
    time_limit: float | None = 60.0
    max_solutions: int | None = 10_000

    def __post_init__(self) -> None:
        for name in ("max_nodes", "time_limit", "max_solutions"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise PlannerError(f"budget {name} must be non-negative, got {value}")

    @staticmethod
    def unlimited() -> ReconcileBudget:
        """Exhaustive search: for small problems and exactness tests, never for the web app."""
        return ReconcileBudget(max_nodes=None, time_limit=None, max_solutions=None)


@dataclass(frozen=True, slots=True)
class PlanScore:
    """A given plan's features against E(P_H) and its predicted score (e.g. the optimal M_R plan)."""

    plan: tuple[str, ...]
    cost: int
    score: float
    distances: Distances
    expected_index: int


@dataclass(frozen=True, slots=True)
class Candidate(PlanScore):
    """One plan the search found: a `PlanScore` plus when it was found (nodes expanded, seconds)."""

    nodes: int
    seconds: float


@dataclass(frozen=True, slots=True)
class ReconcileResult:
    """The candidate set, most explicable first (score desc, then cost asc, then found first)."""

    status: Status
    candidates: tuple[Candidate, ...]
    improvements: tuple[Candidate, ...]
    nodes: int
    generated: int
    model_rows: int
    seconds: float
    max_cost: int
    expected_count: int
    expected_complete: bool

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None


@dataclass
class SearchInput:
    """Everything a search needs besides its budget; build once, search many bounds."""

    robot: Task
    human: Task
    model: CompiledModel
    expected_plans: Sequence[Sequence[str]]
    mapping: ActionMapping = IDENTITY
    expected_complete: bool = True
    space: FeatureSpace = field(init=False)

    def __post_init__(self) -> None:
        if not self.expected_plans:
            raise NoExpectedPlanError(
                f"M_H '{self.human.domain.name}' has no plan for problem '{self.human.problem.name}': "
                "candidates cannot be scored against expected plans")
        if self.model.n_features != 3:
            raise PlannerError(f"the model takes {self.model.n_features} features; explicability "
                               "models take (action, causal_link, state_sequence)")
        self.space = FeatureSpace(self.robot, self.human, self.mapping)


def prepare(robot: Domain, human: Domain, problem: Problem, estimator: object,
            mapping: ActionMapping = IDENTITY, *, expected_limit: int = 1000,
            time_limit: float | None = None) -> SearchInput:
    """Ground both models on one atom numbering, enumerate E(P_H) (at most `expected_limit` plans,
    `complete` False when cut) and compile the fitted `estimator`: what `reconcile` takes."""
    from planner.compiled_model import compile_model
    from planner.grounding import ground_pair

    robot_task, human_task = ground_pair(robot, human, problem)
    plans, complete = expected_plans(human_task, limit=expected_limit, time_limit=time_limit)
    return SearchInput(robot_task, human_task, compile_model(estimator), plans, mapping, complete)


def expected_plans(human: Task, *, limit: int = 1000, time_limit: float | None = None
                   ) -> tuple[tuple[tuple[str, ...], ...], bool]:
    """E(P_H): the cost-optimal loopless M_H plans (at most `limit`) and whether the set is complete."""
    from planner.search import all_optimal_plans

    found = all_optimal_plans(human, limit=limit, time_limit=time_limit)
    return tuple(tuple(p) for p in found.plans), found.complete


class _Scorer:
    """Exp with a cache: per tree cell (see `CompiledModel.cell_boundaries`) or per feature vector."""

    def __init__(self, model: CompiledModel) -> None:
        self.model = model
        self.bounds = model.cell_boundaries()
        self.cache: dict[tuple, float] = {}
        #: the same cells' `heap_rank`s, what the open list orders by
        self.ranks: dict[tuple, int] = {}
        self.rows = 0
        self._evaluate = model.forest_evaluator() if model.kind == "forest" else model.predict

    def key(self, x: tuple[float, float, float]) -> tuple:
        b = self.bounds
        if b is None:
            return x
        return (bisect_left(b[0], x[0]), bisect_left(b[1], x[1]), bisect_left(b[2], x[2]))

    def fill(self, keys: list[tuple], rows: list[tuple[float, float, float]]) -> None:
        """Evaluate the rows whose keys miss the cache, in one batch."""
        values = self._evaluate(np.asarray(rows, dtype=np.float64))
        self.rows += len(rows)
        for k, v in zip(keys, values.tolist()):
            self.cache[k] = v
            self.ranks[k] = heap_rank(v)

    def score(self, x: tuple[float, float, float]) -> float:
        k = self.key(x)
        v = self.cache.get(k)
        if v is None:
            self.fill([k], [x])
            v = self.cache[k]
        return v


#: Bits of an open-list entry below the h rank: the generation counter (ties go to the first).
COUNTER_BITS = 40
_DOUBLE = struct.Struct("<d")
_UINT64 = struct.Struct("<Q")


def heap_rank(h: float) -> int:
    """An int that orders as -h does (shifted above `COUNTER_BITS`): an open-list entry is
    `heap_rank(h) | counter`, one int, so heap comparisons are int comparisons instead of
    tuple ones, and (-h, counter) order is kept exactly. The float's bits are mapped to an
    unsigned order-preserving key (negatives flipped, positives offset); -h + 0.0 makes -0.0
    and 0.0 one key, since they compare equal as floats."""
    (bits,) = _UINT64.unpack(_DOUBLE.pack(-h + 0.0))
    key = bits ^ 0xFFFF_FFFF_FFFF_FFFF if bits >> 63 else bits | 1 << 63
    return key << COUNTER_BITS


_GC_LOCK = threading.Lock()
_GC_USERS = 0
_GC_SAVED: tuple[int, int, int] | None = None
#: Allocations between young-generation collections while a search runs (CPython's default: 700).
SEARCH_GC_THRESHOLD = 100_000


@contextmanager
def _fewer_collections() -> Iterator[None]:
    """Run the young-generation collector less often while searches run.

    A search allocates a few tuples per node and creates no reference cycles (nodes point to
    their parents only), yet every 700 allocations CPython's cyclic collector scans the young
    objects: 6-16% of the search's time in `bench/search.py`. The collector stays on (garbage
    made meanwhile by other threads is still collected); the thresholds are restored when the
    last concurrent search ends.
    """
    global _GC_USERS, _GC_SAVED
    with _GC_LOCK:
        if _GC_USERS == 0:
            _GC_SAVED = gc.get_threshold()
            gc.set_threshold(max(SEARCH_GC_THRESHOLD, _GC_SAVED[0]), *_GC_SAVED[1:])
        _GC_USERS += 1
    try:
        yield
    finally:
        with _GC_LOCK:
            _GC_USERS -= 1
            if _GC_USERS == 0 and _GC_SAVED is not None:
                gc.set_threshold(*_GC_SAVED)


# A node is a plain tuple (building and indexing tuples is most of what a node costs in
# Python; a class or NamedTuple would cost more per node). Its fields, in order:
#   PARENT       the parent node; None at the root
#   ACTION       index of its last step in `robot.actions` (-1 at the root)
#   STATE        the robot state it reaches (raw, statics included)
#   G            the prefix's cost
#   DEPTH        the prefix's length
#   ACTION_BITS  the prefix's action set (bits by canonical id, `FeatureSpace.robot_ids`)
#   LINK_BITS    the prefix's causal-link set (bits by `FeatureSpace.link_bit`; no goal links)
#   MID          the id of its fluent-masked state (`FeatureSpace.state_id`)
#   STEP         (canonical id, add mask) of its last step: what later steps' links need
_Node = tuple
PARENT, ACTION, STATE, G, DEPTH, ACTION_BITS, LINK_BITS, MID, STEP = range(9)

# A successor entry, cached per robot state (`_Tables.successors`), is a tuple too:
#   (action index, child state, cost, action bit, canonical id, fluent positive preconditions,
#    static links, child masked-state id, M_H summary of the child state or None, child STEP)

Observer = Callable[[tuple[str, ...], tuple[float, float, float], float], None]


def reconcile(problem: SearchInput, *, max_cost: int, budget: ReconcileBudget = ReconcileBudget(),
              on_improvement: Callable[[Candidate], None] | None = None,
              observe: Observer | None = None, engine: Engine = "auto") -> ReconcileResult:
    """Run reconciliation search; see the module docstring. `observe(prefix, features, h)` sees
    every generated node (slow: for tests and debugging only).

    `engine`: "auto" runs the compiled loop (`planner.compiled_search`) for tree models when
    nothing observes the nodes, else the Python loop; "python" always runs the Python loop (for
    benchmarks and for tests that compare the two). Both give the same result."""
    if max_cost < 0:
        raise PlannerError(f"max_cost must be non-negative, got {max_cost}")
    if engine not in ("auto", "python"):
        raise PlannerError(f"unknown search engine {engine!r} (auto, python)")
    with _fewer_collections():
        return _search(problem, max_cost, budget, on_improvement, observe, engine == "auto")


class _Tables:
    """What one search looks up per node, built once: the scorer and its cell bounds, M_H's
    paths, E(P_H) laid out for scoring, and per robot state its successors and goal test."""

    def __init__(self, problem: SearchInput, deadline: float | None) -> None:
        robot, human, space = problem.robot, problem.human, problem.space
        self.robot, self.space = robot, space
        self.scorer = _Scorer(problem.model)
        self.humans = HumanPaths(space, human, deadline)
        self.expected = expected_set(problem)
        self.closest_plan = closest_to(space, self.expected)
        self.unreachable_key = self.scorer.key(UNREACHABLE_FEATURES)
        self.root_mid = space.state_id(robot.init)
        self.gen = SuccessorGenerator(robot)
        self._static_atoms = ~(robot.fluent_mask | human.fluent_mask)
        cids = space.robot_ids
        self._static_links = [space.step_links(a.pre_pos & self._static_atoms, cids[i], {})
                              for i, a in enumerate(robot.actions)]
        self._step_info = [(cids[i], a.add) for i, a in enumerate(robot.actions)]
        #: per robot state, by masked-state id (statics never change, so the id identifies it)
        self.successors: dict[int, list[tuple]] = {}
        self.goal_of: dict[int, bool] = {}

    def expand_state(self, state: int, mid: int) -> list[tuple]:
        """The successor entries of `state` (see the table above), cached with its goal test."""
        actions, cids, space, fluent = self.robot.actions, self.space.robot_ids, self.space, ~self._static_atoms
        out = []
        for a in self.gen.applicable(state):
            act = actions[a]
            child = act.apply(state)
            out.append((a, child, act.cost, 1 << cids[a], cids[a], act.pre_pos & fluent, self._static_links[a],
                        space.state_id(child), self.humans.get(child), self._step_info[a]))
        self.successors[mid] = out
        self.goal_of[mid] = self.robot.is_goal(state)
        return out


def expected_set(problem: SearchInput) -> ExpectedSet:
    """E(P_H) summarised in the input's `FeatureSpace`, as the candidates are scored against it."""
    space, human = problem.space, problem.human
    return ExpectedSet([
        space.summarize(human, plan, [space.human_ids[human.action_index[s]] for s in plan], goal=True)
        for plan in problem.expected_plans])


def _search(problem: SearchInput, max_cost: int, budget: ReconcileBudget,
            on_improvement: Callable[[Candidate], None] | None, observe: Observer | None,
            compiled: bool) -> ReconcileResult:
    """The search loop: pop the best node, score it if it is a plan, push its children.

    The open list holds ints `heap_rank(h) | counter`; `store[counter]` is the node, emptied when
    popped so that an expanded leaf can be freed."""
    start = time.perf_counter()
    deadline = None if budget.time_limit is None else start + budget.time_limit
    robot = problem.robot
    if (compiled and observe is None and compiled_search.supports(problem.model)
            and robot.init == problem.human.init):
        return _search_compiled(problem, max_cost, budget, on_improvement, start, deadline)
    tables = _Tables(problem, deadline)
    candidates: list[Candidate] = []
    improvements: list[Candidate] = []
    best_score = -math.inf
    nodes = 0
    status: Status = "complete"
    max_nodes, max_solutions = budget.max_nodes, budget.max_solutions
    root: _Node = (None, -1, robot.init, 0, 0, 0, 0, tables.root_mid, None)
    open_list: list[int] = [heap_rank(math.inf)]
    store: list[_Node | None] = [root]
    counter_mask = (1 << COUNTER_BITS) - 1
    push_children = _child_pusher(tables, max_cost, open_list, store, observe)
    successors, goal_of = tables.successors, tables.goal_of
    if max_solutions == 0:
        status, open_list = "solution_limit", []
    try:
        while open_list:
            if max_nodes is not None and nodes >= max_nodes:
                status = "node_limit"
                break
            if deadline is not None and (nodes & 127) == 0 and time.perf_counter() > deadline:
                status = "time_limit"
                break
            c = heappop(open_list) & counter_mask
            node = store[c]
            store[c] = None
            nodes += 1
            mids, steps = _prefix_of(node)
            mid = node[MID]
            succ = successors.get(mid)
            if succ is None:
                succ = tables.expand_state(node[STATE], mid)
            if goal_of[mid]:
                cand = _candidate(problem, tables, node, steps, mids, nodes, time.perf_counter() - start)
                candidates.append(cand)
                if cand.score > best_score:
                    best_score = cand.score
                    improvements.append(cand)
                    if on_improvement is not None:
                        on_improvement(cand)
                if max_solutions is not None and len(candidates) >= max_solutions:
                    status = "solution_limit"
                    break
            push_children(node, succ, mids, steps)
    except OutOfTime:
        status = "time_limit"
    return _result(problem, status, candidates, improvements, nodes, len(store) - 1, max_cost, start,
                   tables.scorer.rows, len(tables.expected))


def _search_compiled(problem: SearchInput, max_cost: int, budget: ReconcileBudget,
                     on_improvement: Callable[[Candidate], None] | None, start: float,
                     deadline: float | None) -> ReconcileResult:
    """The same search, its loop in `planner.compiled_search` (see there for what departs)."""
    expected = expected_set(problem)
    search = compiled_search.CompiledSearch(problem.robot, problem.human, problem.space, problem.model,
                                            expected, max_cost, stream=on_improvement is not None)
    # The first kernel call in a process loads the compiled loop from numba's cache (tens of
    # milliseconds; `make install` fills it, planner/warmup.py): inside the time limit like the rest.
    candidates: list[Candidate] = []
    improvements: list[Candidate] = []
    best_score = -math.inf
    max_solutions = budget.max_solutions

    def found(plan: tuple[str, ...], cost: int, nodes: int, score: float, features: tuple[float, float, float],
              index: int, seconds: float) -> bool:
        nonlocal best_score
        cand = Candidate(plan, cost, score, Distances(*features), index, nodes, seconds)
        candidates.append(cand)
        if cand.score > best_score:
            best_score = cand.score
            improvements.append(cand)
            if on_improvement is not None:
                on_improvement(cand)
        return max_solutions is not None and len(candidates) >= max_solutions

    status: Status
    if max_solutions == 0:
        status = "solution_limit"
    else:
        status = search.run(max_nodes=budget.max_nodes, max_solutions=max_solutions, deadline=deadline,
                            start=start, on_candidate=found)  # type: ignore[assignment]
    return _result(problem, status, candidates, improvements, int(search.counters[compiled_search.C_NODES]),
                   int(search.counters[compiled_search.C_GENERATED]) - 1, max_cost, start,
                   int(search.counters[compiled_search.C_ROWS]), len(expected))


def _prefix_of(node: _Node) -> tuple[list[int], list[tuple[int, int]]]:
    """One walk up the prefix: its masked states s_1..s_k in order (also the loop check, since
    masked-state ids identify states) and its STEPs latest-first (the producers of the next
    step's preconditions)."""
    depth = node[DEPTH]
    mids = [0] * depth
    steps = []
    append = steps.append
    parent, mid, step = PARENT, MID, STEP  # locals: this loop runs once per prefix step
    n = node
    i = depth
    while i:
        i -= 1
        mids[i] = n[mid]
        append(n[step])
        n = n[parent]
    return mids, steps


def _child_pusher(tables: _Tables, max_cost: int, open_list: list[int], store: list[_Node | None],
                  observe: Observer | None) -> Callable[[_Node, list[tuple], list[int], list[tuple[int, int]]], None]:
    """`push(node, successors, mids, steps)`: generate the children of `node` within the bound
    that do not revisit a prefix state, and push each with h = Exp(dA, dC, dS) against its
    state's M_H path (see the module docstring).

    Every table is bound here once, as a closure variable: `push` runs once per expanded node
    and its loop once per generated node, where attribute lookups and calls are most of what
    Python costs. Every float is computed as `planner.distances` computes it (`1 - inter /
    union`, dS summed in step order)."""
    space, scorer, robot = tables.space, tables.scorer, tables.robot
    link_bits, link_bit = space.link_bits, space.link_bit
    pair_cache, pair_distance = space.pair_cache, space.pair_distance
    score_cache, rank_cache, fill = scorer.cache, scorer.ranks, scorer.fill
    cells = scorer.bounds is not None
    b0, b1, b2 = scorer.bounds if cells else ((), (), ())
    unreachable_key = tables.unreachable_key
    producer_shift, atom_shift = LINK_PRODUCER_SHIFT, LINK_ATOM_SHIFT
    push_node = store.append
    root_mid = tables.root_mid

    def push(node: _Node, succ: list[tuple], mids: list[int], steps: list[tuple[int, int]]) -> None:
        _, _, _, g, depth, abits, lbits, _, _ = node
        length = depth + 1
        pending: list[tuple[tuple, int]] = []
        misses_k: list[tuple] = []
        misses_x: list[tuple[float, float, float]] = []
        for a, child, cost, abit, cid, pre, slinks, cmid, hs, info in succ:
            cg = g + cost
            if cg > max_cost or cmid == root_mid or cmid in mids:
                continue
            ab = abits | abit
            # links of the new step: each fluent precondition from its latest producer, else init
            lb = lbits | slinks
            rem = pre
            if rem:
                for pcid, add in steps:
                    hit = rem & add
                    if hit:
                        rem ^= hit
                        while hit:
                            low = hit & -hit
                            hit ^= low
                            key = (pcid << producer_shift) | ((low.bit_length() - 1) << atom_shift) | cid
                            bit = link_bits.get(key)
                            lb |= bit if bit is not None else link_bit(key)
                        if not rem:
                            break
                while rem:
                    low = rem & -rem
                    rem ^= low
                    key = ((low.bit_length() - 1) << atom_shift) | cid  # producer INIT = 0
                    bit = link_bits.get(key)
                    lb |= bit if bit is not None else link_bit(key)
            if hs is None:
                da = dc = ds = 1.0  # UNREACHABLE_FEATURES
                k = unreachable_key
            else:
                ha = hs.actions
                inter = (ab & ha).bit_count()
                da = 1.0 - inter / (ab.bit_count() + ha.bit_count() - inter)
                hl = hs.links
                if lb or hl:
                    inter = (lb & hl).bit_count()
                    dc = 1.0 - inter / (lb.bit_count() + hl.bit_count() - inter)
                else:
                    dc = 0.0
                hstates = hs.states
                m = len(hstates)
                if length >= m:
                    total = float(length - m)
                    short = m
                    n_long = length
                else:
                    total = float(m - length)
                    short = length
                    n_long = m
                for j in range(short if short < depth else depth):  # noqa: FURB136 (no call per child)
                    tj = hstates[j]
                    d = pair_cache.get((mids[j] << 32) | tj)  # FeatureSpace.pair_distance's key
                    if d is None:
                        d = pair_distance(mids[j], tj)
                    total += d
                if short > depth:  # the child's own state s_{k+1} against t_{k+1}
                    total += pair_distance(cmid, hstates[depth])
                ds = total / n_long
                # the cell (see _Scorer.key), inline: this runs once per generated node
                k = (bisect_left(b0, da), bisect_left(b1, dc), bisect_left(b2, ds)) if cells else (da, dc, ds)
            order = len(store)
            child_node = (node, a, child, cg, length, ab, lb, cmid, info)
            push_node(child_node)
            rank = rank_cache.get(k)
            if rank is None:  # scored after the loop, in one batch; its place in the tie order is now
                misses_k.append(k)
                misses_x.append((da, dc, ds))
                pending.append((k, order))
            else:
                if observe is not None:
                    observe(_steps_of(robot, child_node), (da, dc, ds), score_cache[k])
                heappush(open_list, rank | order)
        if misses_k:
            fill(misses_k, misses_x)
            for (k, order), x in zip(pending, misses_x):
                if observe is not None:
                    observe(_steps_of(robot, store[order]), x, score_cache[k])  # type: ignore[arg-type]
                heappush(open_list, rank_cache[k] | order)
    return push


def _result(problem: SearchInput, status: Status, candidates: list[Candidate],
            improvements: list[Candidate], nodes: int, generated: int, max_cost: int,
            start: float, model_rows: int, expected_count: int) -> ReconcileResult:
    """The candidates ranked most explicable first (score desc, cost asc, found first)."""
    ranked = sorted(range(len(candidates)), key=lambda i: (-candidates[i].score, candidates[i].cost, i))
    return ReconcileResult(
        status=status, candidates=tuple(candidates[i] for i in ranked), improvements=tuple(improvements),
        nodes=nodes, generated=generated, model_rows=model_rows,
        seconds=time.perf_counter() - start, max_cost=max_cost,
        expected_count=expected_count, expected_complete=problem.expected_complete)


def score_plan(problem: SearchInput, steps: Sequence[str]) -> PlanScore:
    """Score any executable M_R plan as the search scores its candidates (`planner.distances.features`
    against E(P_H), then the compiled Exp): a `PlanFormatError` if it does not run in M_R."""
    from planner.distances import features

    f = features(problem.robot, problem.human, steps, problem.expected_plans, problem.mapping,
                 source="plan")
    cost = sum(problem.robot.actions[problem.robot.action_index[s]].cost for s in steps)
    score = problem.model.predict_one(f.distances.vector())
    return PlanScore(tuple(steps), cost, score, f.distances, f.expected_index)


def _steps_of(robot: Task, node: _Node) -> tuple[str, ...]:
    """The prefix's action names, first step first."""
    out = []
    while node[PARENT] is not None:
        out.append(robot.actions[node[ACTION]].name)
        node = node[PARENT]
    return tuple(reversed(out))


def _candidate(problem: SearchInput, tables: _Tables, node: _Node, steps: list[tuple[int, int]],
               mids: list[int], nodes: int, seconds: float) -> Candidate:
    """Score a goal prefix as a plan: its links plus those into `goal`, against every E(P_H) plan."""
    space = tables.space
    link_bits, link_bit = space.link_bits, space.link_bit
    links = node[LINK_BITS]
    remaining = problem.robot.goal_pos
    for pcid, add in steps:  # latest first: each goal atom from its latest producer
        hit = remaining & add
        if hit:
            remaining ^= hit
            while hit:
                low = hit & -hit
                hit ^= low
                key = link_key(pcid, low.bit_length() - 1, GOAL)
                bit = link_bits.get(key)
                links |= bit if bit is not None else link_bit(key)
            if not remaining:
                break
    while remaining:  # the rest holds since init
        low = remaining & -remaining
        remaining ^= low
        key = link_key(INIT, low.bit_length() - 1, GOAL)
        bit = link_bits.get(key)
        links |= bit if bit is not None else link_bit(key)
    (da, dc, ds), index = tables.closest_plan(node[ACTION_BITS], links, mids)
    score = tables.scorer.score((da, dc, ds))
    return Candidate(_steps_of(problem.robot, node), node[G], score, Distances(da, dc, ds), index,
                     nodes, seconds)


__all__ = [
    "UNREACHABLE_FEATURES",
    "Candidate",
    "PlanScore",
    "ReconcileBudget",
    "ReconcileResult",
    "SearchInput",
    "expected_plans",
    "prepare",
    "reconcile",
    "score_plan",
]
