"""Compiled (numba) h^max and LM-cut: the same steps as the readable references in
`planner.search.heuristics`, on the CSR arrays of `RelaxedTask`.

They are a line-by-line translation, so they return the same values (tests/planner/
test_search_kernels.py checks that on many states of many tasks): ties are broken identically,
because the priority queue pops the smallest (value, atom) pair as `heapq` does on the
references' tuples, and every loop visits actions in the same (CSR = list) order. What differs:
- integers instead of floats: `infinity` (from `RelaxedTask`, above any finite sum of costs)
  stands for unreached;
- the priority queue is an indexed binary heap of atoms keyed by their current value (lowering
  a queued atom moves it up instead of queueing it again), so it never holds more than one entry
  per atom. It pops the same sequence as the references' lazy-deletion `heapq`: both Dijkstra
  runs pop values in non-decreasing order (every value queued is at least the one popped), so an
  atom is popped at most once per run in either, at its final value;
- the deadline: every `CHECK_WORK` units of work (one unit per action or atom visited) the
  kernel reads the clock (`_now`, tens of nanoseconds) and returns
  `INTERRUPTED` once `deadline` (a `time.perf_counter()` reading) has passed, so that one
  evaluation on a large task cannot overrun a time limit.

Results: the heuristic value, `DEAD_END` when the goal is unreachable in the relaxation, or
`INTERRUPTED`.
"""

from __future__ import annotations

import time

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import cgutils, types
from numba.extending import intrinsic

DEAD_END = -1
INTERRUPTED = -2
CLOCK_MONOTONIC = time.CLOCK_MONOTONIC
#: Work units between clock readings: about 0.1-1 ms of kernel time, against tens of nanoseconds
#: per reading (`_now`).
CHECK_WORK = 1 << 17


@intrinsic
def _monotonic_ns(typingctx):  # pragma: no cover - compiled
    """`clock_gettime(CLOCK_MONOTONIC)` in nanoseconds, called from compiled code: the clock
    `time.perf_counter()` reads on Linux. Numba has no clock of its own, and reading Python's
    from an `objmode` block compiled that block on its first run in every process: about 0.4 s
    (seconds under load), uninterruptible, inside the first time-limited search."""

    def codegen(context, builder, signature, args):
        i64, i32 = ir.IntType(64), ir.IntType(32)
        timespec = ir.LiteralStructType([i64, i64])
        clock_gettime = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i32, [i32, timespec.as_pointer()]), "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(clock_gettime, [ir.Constant(i32, CLOCK_MONOTONIC), ts])
        seconds = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nanoseconds = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.add(builder.mul(seconds, ir.Constant(i64, 1_000_000_000)), nanoseconds)

    return types.int64(), codegen


@njit(cache=True)
def _now() -> float:
    """A `time.perf_counter()` reading, from compiled code (tens of nanoseconds)."""
    return _monotonic_ns() / 1e9


@njit(cache=True, inline="always")
def _less(h: np.ndarray, a: int, b: int) -> bool:
    """The heap's order: (h value, atom) pairs, as `heapq` orders the references' tuples."""
    return h[a] < h[b] or (h[a] == h[b] and a < b)


@njit(cache=True)
def _sift_up(heap: np.ndarray, pos: np.ndarray, h: np.ndarray, i: int) -> None:
    atom = heap[i]
    while i > 0:
        parent = (i - 1) >> 1
        above = heap[parent]
        if not _less(h, atom, above):
            break
        heap[i] = above
        pos[above] = i
        i = parent
    heap[i] = atom
    pos[atom] = i


@njit(cache=True)
def _queue(heap: np.ndarray, pos: np.ndarray, h: np.ndarray, size: int, atom: int) -> int:
    """Queue `atom` at its (just lowered) value h[atom], or move it up if queued; the new size."""
    i = pos[atom]
    if i < 0:
        heap[size] = atom
        _sift_up(heap, pos, h, size)
        return size + 1
    _sift_up(heap, pos, h, i)
    return size


@njit(cache=True)
def _pop(heap: np.ndarray, pos: np.ndarray, h: np.ndarray, size: int) -> int:
    """Remove and return the atom of smallest (h value, atom) from a queue of `size` > 0."""
    top = heap[0]
    pos[top] = -1
    size -= 1
    if size == 0:
        return top
    atom = heap[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _less(h, heap[child + 1], heap[child]):
            child += 1
        below = heap[child]
        if not _less(h, below, atom):
            break
        heap[i] = below
        pos[below] = i
        i = child
    heap[i] = atom
    pos[atom] = i
    return top


@njit(cache=True, inline="always")
def _bit_index(low: int) -> int:
    """log2 of a one-bit byte."""
    i = 0
    while low > 1:
        low >>= 1
        i += 1
    return i


@njit(cache=True)
def relaxed_heuristic(state: bytes, want_lmcut: bool, true_atom: int, goal_atom: int, infinity: int,
                      pre_start: np.ndarray, pre_flat: np.ndarray, add_start: np.ndarray, add_flat: np.ndarray,
                      pre_of_start: np.ndarray, pre_of_flat: np.ndarray, achievers_start: np.ndarray,
                      achievers_flat: np.ndarray, base_cost: np.ndarray, deadline: float) -> int:
    """h^max (`want_lmcut` False) or LM-cut of `state` (its relevant bits, little-endian)."""
    ws = workspace(pre_of_start.shape[0] - 1, base_cost.shape[0])
    state_atoms = ws[0]
    n_state = 0
    for byte in range(len(state)):
        bits = np.int64(state[byte])
        while bits:
            low = bits & -bits
            state_atoms[n_state] = byte * 8 + _bit_index(low)
            n_state += 1
            bits ^= low
    return evaluate(n_state, want_lmcut, true_atom, goal_atom, infinity, pre_start, pre_flat, add_start,
                    add_flat, pre_of_start, pre_of_flat, achievers_start, achievers_flat, base_cost, deadline, ws)


@njit(cache=True)
def workspace(n_atoms: int, n_actions: int) -> tuple:
    """The arrays one evaluation works in, allocated once per search by a compiled caller:
    (state atoms, h, cost, supporter, remaining, heap, heap positions, goal zone, seen, stack, cut,
    and a one-entry meter of the work units every evaluation adds to, for the caller's clock)."""
    return (np.empty(n_atoms, dtype=np.int32), np.empty(n_atoms, dtype=np.int64),
            np.empty(n_actions, dtype=np.int64), np.empty(n_actions, dtype=np.int32),
            np.empty(n_actions, dtype=np.int32), np.empty(n_atoms, dtype=np.int32),
            np.full(n_atoms, -1, dtype=np.int32), np.empty(n_atoms, dtype=np.bool_),
            np.empty(n_atoms, dtype=np.bool_), np.empty(n_atoms, dtype=np.int32),
            np.empty(n_actions, dtype=np.int32), np.zeros(1, dtype=np.int64))


@njit(cache=True)
def evaluate(n_state: int, want_lmcut: bool, true_atom: int, goal_atom: int, infinity: int,
             pre_start: np.ndarray, pre_flat: np.ndarray, add_start: np.ndarray, add_flat: np.ndarray,
             pre_of_start: np.ndarray, pre_of_flat: np.ndarray, achievers_start: np.ndarray,
             achievers_flat: np.ndarray, base_cost: np.ndarray, deadline: float, ws: tuple) -> int:
    """`relaxed_heuristic` of the state whose relevant atoms, ascending, are the first `n_state`
    entries of the workspace's state atoms (`ws`, from `workspace`; its heap positions are all
    -1 between calls, as every return leaves them)."""
    state_atoms, h, cost, supporter, remaining, heap, pos, zone, seen, stack, cut, meter = ws
    n_actions = base_cost.shape[0]
    check = deadline != np.inf
    work = 0
    h[:] = infinity
    cost[:] = base_cost
    supporter[:] = -1
    for k in range(n_actions):
        remaining[k] = pre_start[k + 1] - pre_start[k]
    size = 0
    # State atoms, in increasing order as the reference lists them, then TRUE.
    state_atoms[n_state] = true_atom
    n_state += 1
    for i in range(n_state):
        p = state_atoms[i]
        h[p] = 0
        size = _queue(heap, pos, h, size, p)

    # h^max: generalised Dijkstra; an action fires when its last precondition is popped, and
    # that precondition is its supporter.
    while size:
        p = _pop(heap, pos, h, size)
        size -= 1
        c = h[p]
        for j in range(pre_of_start[p], pre_of_start[p + 1]):
            k = pre_of_flat[j]
            work += 1
            remaining[k] -= 1
            if remaining[k] == 0:
                supporter[k] = p
                v = c + cost[k]
                for e in range(add_start[k], add_start[k + 1]):
                    q = add_flat[e]
                    if v < h[q]:
                        h[q] = v
                        size = _queue(heap, pos, h, size, q)
    if h[goal_atom] >= infinity:
        meter[0] += work
        return DEAD_END
    if not want_lmcut:
        meter[0] += work
        return h[goal_atom]

    total = 0
    next_check = CHECK_WORK
    while h[goal_atom] != 0:
        if check and work >= next_check:
            next_check = work + CHECK_WORK
            if _now() >= deadline:
                meter[0] += work
                return INTERRUPTED
        # The goal zone: atoms from which GOAL is reached through zero-cost actions.
        zone[:] = False
        zone[goal_atom] = True
        top = 0
        stack[top] = goal_atom
        top += 1
        while top:
            top -= 1
            q = stack[top]
            for j in range(achievers_start[q], achievers_start[q + 1]):
                k = achievers_flat[j]
                work += 1
                if cost[k] == 0:
                    s = supporter[k]
                    if s >= 0 and not zone[s]:
                        zone[s] = True
                        stack[top] = s
                        top += 1
        # Reachable from the state without entering the zone; the actions crossing into it cut.
        seen[:] = False
        top = 0
        for i in range(n_state):
            seen[state_atoms[i]] = True
        for i in range(n_state):
            stack[top] = state_atoms[i]
            top += 1
        n_cut = 0
        while top:
            top -= 1
            p = stack[top]
            for j in range(pre_of_start[p], pre_of_start[p + 1]):
                k = pre_of_flat[j]
                work += 1
                if supporter[k] != p:
                    continue
                crosses = False
                for e in range(add_start[k], add_start[k + 1]):
                    if zone[add_flat[e]]:
                        crosses = True
                        break
                if crosses:
                    cut[n_cut] = k
                    n_cut += 1
                else:
                    for e in range(add_start[k], add_start[k + 1]):
                        q = add_flat[e]
                        if not seen[q]:
                            seen[q] = True
                            stack[top] = q
                            top += 1
        m = cost[cut[0]]
        for i in range(1, n_cut):
            if cost[cut[i]] < m:
                m = cost[cut[i]]
        total += m
        size = 0
        for i in range(n_cut):
            k = cut[i]
            cost[k] -= m
            v = h[supporter[k]] + cost[k]
            for e in range(add_start[k], add_start[k + 1]):
                q = add_flat[e]
                if v < h[q]:
                    h[q] = v
                    size = _queue(heap, pos, h, size, q)
        # Costs only dropped: a decrease-only Dijkstra from the cut's effects.
        while size:
            p = _pop(heap, pos, h, size)
            size -= 1
            c = h[p]
            for j in range(pre_of_start[p], pre_of_start[p + 1]):
                k = pre_of_flat[j]
                work += 1
                if supporter[k] != p:
                    continue
                best = p
                best_value = c
                for r in range(pre_start[k], pre_start[k + 1]):
                    a = pre_flat[r]
                    if h[a] > best_value:
                        best = a
                        best_value = h[a]
                supporter[k] = best
                v = best_value + cost[k]
                for e in range(add_start[k], add_start[k + 1]):
                    q = add_flat[e]
                    if v < h[q]:
                        h[q] = v
                        size = _queue(heap, pos, h, size, q)
    meter[0] += work
    return total
