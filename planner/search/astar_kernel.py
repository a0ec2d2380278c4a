"""A* with h^max or LM-cut compiled: `planner.search.astar.astar_reference` step for step, on the
arrays of `planner.search.packed` and `planner.search.relaxed`.

Why: on a small task one LM-cut evaluation is a few microseconds of kernel work, and the Python
loop around it (successor generation, dicts, the heap of tuples, and the call into numba with
its fifteen arguments) cost more than the evaluation itself: about 13 us per expansion on
gripper prob03 against Fast Downward's 12 us for everything. Here the whole search runs in one
compiled call and each evaluation reuses one workspace (`kernels.workspace`).

The same search, so the same plan and expansion count as the reference:
- the open list pops the smallest (f, h, order), order counting pushes from 0 (the initial
  state's), as the reference's heap of (f, h, order, state, g) tuples does; here it is a binary
  heap of entry numbers, and an entry's number is its order;
- the heuristic is evaluated when a state is first popped; a child is queued with the bound
  max(h(parent) - cost, 0) until then, and a popped state whose real value raises its f is
  queued again; dead ends are dropped; a state reached again is kept only when strictly
  cheaper; successors are taken in ascending action index;
- each pop runs the reference's checks in its order: time, evaluation, goal, `max_expansions`,
  then one node of the budget (`max_nodes`, and resident memory every `MEMORY_EVERY` nodes).
What differs, as in `planner.search.blind_kernel`: states are rows of 64-bit words interned in
`planner.compiled_states`' table; the clock is read on the first pop and then every
`CHECK_WORK` units of work (pops and successors) or `kernels.CHECK_WORK` units of evaluation
work, whichever comes first, and an evaluation reads it itself and stops at the budget's
deadline (or the heuristic's, if earlier), so a time limit holds however long evaluations take
(on transport-sat11 p01 one LM-cut evaluation takes about half a second); arrays grow by
doubling. A state's relevant atoms for the heuristic come from its fluent words through
`relaxed_index` (fluent index -> relaxed atom, -1 when irrelevant), in ascending atom order as
the heuristic's reference lists them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.compiled_states import C_STATES, EMPTY, intern, popcount
from planner.search.blind_kernel import EXPANSIONS, SOLVED, TIME, UNSOLVABLE
from planner.search.blind_kernel import applicable, apply, grown, is_goal, search_result, spend_node, states_for
from planner.search.budget import OutOfTime, SearchBudget
from planner.search.heuristics import RelaxedHeuristic
from planner.search.kernels import CHECK_WORK as EVALUATION_WORK
from planner.search.kernels import DEAD_END, INTERRUPTED, _now, evaluate, workspace
from planner.search.packed import packed_task
from planner.search.results import SearchResult
from planner.search.successors import SuccessorGenerator
from planner.task import Task, iter_bits

#: Work units (pops and successors generated) between clock readings: tens of microseconds.
CHECK_WORK = 1024
#: A state's heuristic value before its first evaluation, and a dead end's.
UNKNOWN = -2
DEAD = -1


def astar_compiled(task: Task, heuristic: RelaxedHeuristic, budget: SearchBudget,
                   gen: SuccessorGenerator) -> SearchResult:
    """A* with `heuristic` on `task`, compiled; the result `astar_reference` returns."""
    try:
        p = packed_task(task, gen, budget.deadline)
    except OutOfTime:
        return SearchResult("timeout", None, None, 0, budget.elapsed(), stopped_by="time_limit")
    rt = heuristic.relaxed
    relaxed_index = np.full(max(1, p.width * 64), -1, dtype=np.int32)
    for j, atom in enumerate(iter_bits(task.fluent_mask)):
        if rt.relevant_mask >> atom & 1:
            relaxed_index[j] = atom
    h_args = (heuristic.want_lmcut, rt.TRUE, rt.GOAL, rt.infinity, rt.pre_start, rt.pre_flat, rt.add_start,
              rt.add_flat, rt.pre_of_start, rt.pre_of_flat, rt.achievers_start, rt.achievers_flat, rt.cost_array,
              min(heuristic.deadline, math.inf if budget.deadline is None else budget.deadline))
    code, expanded, nodes, next_memory, goal, parent, via = search(
        p.init, p.goal_pos, p.goal_neg, p.goal_possible, p.actions, p.tree, budget.kernel_limits(),
        rt.unsolvable, relaxed_index, h_args)
    budget.counted(nodes, next_memory)
    return search_result(task, budget, code, expanded, goal, parent, via)


@njit(cache=True, inline="always")
def _before(e_f, e_h, a, b):  # pragma: no cover - compiled
    """The open list's order: (f, h, order) of entries a and b, order being the entry number."""
    return e_f[a] < e_f[b] or (e_f[a] == e_f[b] and (e_h[a] < e_h[b] or (e_h[a] == e_h[b] and a < b)))


@njit(cache=True)
def _push(heap, size, e_f, e_h, e_state, e_g, entry, f, h, state, g):  # pragma: no cover - compiled
    """Fill entry number `entry` and add it to the binary heap of `size` entries; the new size."""
    e_f[entry] = f
    e_h[entry] = h
    e_state[entry] = state
    e_g[entry] = g
    i = size
    while i > 0:
        up = (i - 1) >> 1
        above = heap[up]
        if not _before(e_f, e_h, entry, above):
            break
        heap[i] = above
        i = up
    heap[i] = entry
    return size + 1


@njit(cache=True)
def _pop(heap, size, e_f, e_h):  # pragma: no cover - compiled
    """Remove the first entry of a heap of `size` > 0 entries; it is returned."""
    top = heap[0]
    size -= 1
    if size == 0:
        return top
    entry = heap[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _before(e_f, e_h, heap[child + 1], heap[child]):
            child += 1
        below = heap[child]
        if not _before(e_f, e_h, below, entry):
            break
        heap[i] = below
        i = child
    heap[i] = entry
    return top


@njit(cache=True)
def _entries_for(e_cap, n_entries, size, e_f, e_h, e_state, e_g, heap):  # pragma: no cover - compiled
    """The open list's arrays with room for `e_cap` entries (the first `n_entries`, and the
    heap's first `size`, kept)."""
    return (grown(e_f, e_cap, n_entries), grown(e_h, e_cap, n_entries), grown(e_state, e_cap, n_entries),
            grown(e_g, e_cap, n_entries), grown(heap, e_cap, size))


@njit(cache=True)
def _evaluate_row(row, relaxed_index, unsolvable, h_args, ws):  # pragma: no cover - compiled
    """The heuristic value of the state in `row`: a value, DEAD or INTERRUPTED."""
    if unsolvable:
        return DEAD
    state_atoms = ws[0]
    n_state = 0
    one = np.uint64(1)
    for w in range(row.shape[0]):
        bits = row[w]
        base = w * 64
        while bits:
            low = bits & (~bits + one)
            bits ^= low
            j = base + popcount(low - one)  # the set bit's index
            atom = relaxed_index[j]
            if atom >= 0:
                state_atoms[n_state] = atom
                n_state += 1
    (want_lmcut, true_atom, goal_atom, infinity, pre_start, pre_flat, add_start, add_flat, pre_of_start,
     pre_of_flat, achievers_start, achievers_flat, base_cost, deadline) = h_args
    value = evaluate(n_state, want_lmcut, true_atom, goal_atom, infinity, pre_start, pre_flat, add_start,
                     add_flat, pre_of_start, pre_of_flat, achievers_start, achievers_flat, base_cost, deadline, ws)
    if value == DEAD_END:
        return DEAD
    return value


@njit(cache=True)
def search(init, goal_pos, goal_neg, goal_possible, actions, tree, limits, unsolvable, relaxed_index,
           h_args):  # pragma: no cover - compiled
    """The search (see the module docstring): (code, expanded, nodes, next memory check, goal
    state id, parent ids, action ids); state 0 is init and has parent -1."""
    care_start, care_word, care, want, eff_start, eff_word, keep, add, cost = actions
    move_start, moves, key_start, key_word, key_mask, key_child = tree
    deadline, max_expansions, max_nodes, nodes, memory_limit, memory_baseline, next_memory, memory_every = limits
    width = init.shape[0]
    n_actions = cost.shape[0]
    ws = workspace(h_args[8].shape[0] - 1, h_args[12].shape[0])

    cap = 1024
    st_words = np.empty((cap, width), dtype=np.uint64)
    st_table = np.full(4 * cap, EMPTY, dtype=np.int64)  # at least twice the ids it indexes
    g = np.empty(cap, dtype=np.int64)
    hval = np.empty(cap, dtype=np.int64)
    parent = np.empty(cap, dtype=np.int32)
    via = np.empty(cap, dtype=np.int32)
    counters = np.zeros(C_STATES + 1, dtype=np.int64)
    intern(init, st_words, st_table, counters)
    g[0] = 0
    hval[0] = UNKNOWN
    parent[0] = -1
    via[0] = -1

    # Entries (pushes), numbered in push order: f, h, state, g; the heap holds entry numbers.
    e_cap = 1024
    e_f = np.empty(e_cap, dtype=np.int64)
    e_h = np.empty(e_cap, dtype=np.int64)
    e_state = np.empty(e_cap, dtype=np.int32)
    e_g = np.empty(e_cap, dtype=np.int64)
    heap = np.empty(e_cap, dtype=np.int32)
    e_f[0] = 0
    e_h[0] = 0
    e_state[0] = 0
    e_g[0] = 0
    n_entries = 1
    heap[0] = 0
    size = 1

    found = np.empty(max(1, n_actions), dtype=np.int32)
    stack = np.empty(move_start.shape[0], dtype=np.int32)
    row = np.empty(width, dtype=np.uint64)
    child = np.empty(width, dtype=np.uint64)
    timed = deadline != np.inf
    expanded = 0
    work = 0
    next_check = 0
    meter = ws[11]  # the evaluations' work, in their own units
    next_meter = EVALUATION_WORK
    while size:
        top = _pop(heap, size, e_f, e_h)
        size -= 1
        sid = e_state[top]
        gs = e_g[top]
        if gs != g[sid]:
            continue  # a cheaper path to this state was queued since
        work += 1
        if work >= next_check or meter[0] >= next_meter:
            next_check = work + CHECK_WORK
            next_meter = meter[0] + EVALUATION_WORK
            if timed and _now() >= deadline:
                return TIME, expanded, nodes, next_memory, -1, parent, via
        for w in range(width):
            row[w] = st_words[sid, w]
        known = hval[sid]
        if known == UNKNOWN:
            known = _evaluate_row(row, relaxed_index, unsolvable, h_args, ws)
            if known == INTERRUPTED:
                return TIME, expanded, nodes, next_memory, -1, parent, via
            hval[sid] = known
        if known == DEAD:
            continue
        if gs + known > e_f[top]:
            if n_entries + 1 > e_cap:
                e_cap *= 2
                e_f, e_h, e_state, e_g, heap = _entries_for(e_cap, n_entries, size, e_f, e_h, e_state, e_g, heap)
            size = _push(heap, size, e_f, e_h, e_state, e_g, n_entries, gs + known, known, sid, gs)
            n_entries += 1
            continue
        if goal_possible and is_goal(row, goal_pos, goal_neg):
            return SOLVED, expanded, nodes, next_memory, sid, parent, via
        if max_expansions >= 0 and expanded >= max_expansions:
            return EXPANSIONS, expanded, nodes, next_memory, -1, parent, via
        stop, nodes, next_memory = spend_node(nodes, next_memory, max_nodes, memory_limit, memory_baseline,
                                              memory_every)
        if stop >= 0:
            return stop, expanded, nodes, next_memory, -1, parent, via
        expanded += 1

        n_found = applicable(row, found, stack, care_start, care_word, care, want, move_start, moves,
                              key_start, key_word, key_mask, key_child)
        work += n_found
        count = counters[C_STATES]
        if count + n_found > cap:  # room for every successor
            st_words, st_table, cap = states_for(st_words, st_table, count, count + n_found)
            g = grown(g, cap, count)
            hval = grown(hval, cap, count)
            parent = grown(parent, cap, count)
            via = grown(via, cap, count)
        if n_entries + n_found > e_cap:
            e_cap = 2 * (n_entries + n_found)
            e_f, e_h, e_state, e_g, heap = _entries_for(e_cap, n_entries, size, e_f, e_h, e_state, e_g, heap)
        for i in range(n_found):
            a = found[i]
            apply(row, child, a, eff_start, eff_word, keep, add)
            before = counters[C_STATES]
            c = intern(child, st_words, st_table, counters)
            gc = gs + cost[a]
            if c < before and g[c] <= gc:
                continue
            if c >= before:
                hval[c] = UNKNOWN
            g[c] = gc
            parent[c] = sid
            via[c] = a
            hc = hval[c]
            if hc == DEAD:
                continue
            if hc == UNKNOWN:
                hc = known - cost[a] if known > cost[a] else 0
            size = _push(heap, size, e_f, e_h, e_state, e_g, n_entries, gc + hc, hc, c, gc)
            n_entries += 1
    return UNSOLVABLE, expanded, nodes, next_memory, -1, parent, via
