"""Uniform-cost search compiled: `planner.search.astar.uniform_cost_reference` step for step, on
the arrays of `planner.search.packed`.

The same search, so the same plan and expansion count: states are popped by increasing g, first
in first out among equal g, zero-cost successors joining the bucket being walked, behind the
states already in it; a state reached again is kept only when strictly cheaper, and a popped
state no longer at its bucket's g is skipped; the successors of a state are taken in ascending
action index. Each pop runs the reference's checks in its order: time, goal, `max_expansions`,
then one node of the budget (`max_nodes`, and resident memory every `MEMORY_EVERY` nodes). What
differs, for speed:
- states are rows of 64-bit words (fluent atoms only) interned in `planner.compiled_states`'s
  open-addressing table; a state's id indexes g, its parent and the action that reached it;
- the buckets are linked lists through one array of entries (state, next), and the g values
  that have a bucket are a sorted array (few at a time: the costs of one step past the current g);
- the clock is read on the first pop and then every `CHECK_WORK` units of work (a pop or a
  successor generated), so a time limit is overrun by well under a millisecond; resident
  memory is read every `MEMORY_EVERY` nodes, leaving nopython mode (`resident`);
- arrays grow by doubling inside the kernel.
No task is too wide for it: rows have as many words as the task has fluent atoms / 64, and ids
are int32 (memory runs out long before 2^31 states).
"""

from __future__ import annotations

import numpy as np
from numba import njit, objmode

from planner.compiled_states import C_STATES, EMPTY, intern, popcount, seed
from planner.search.budget import OutOfTime, SearchBudget, StoppedBy, resident_mb
from planner.search.kernels import _now
from planner.search.packed import packed_task
from planner.search.results import SearchResult
from planner.search.successors import SuccessorGenerator
from planner.task import Task

SOLVED, UNSOLVABLE, TIME, EXPANSIONS, NODES, MEMORY = range(6)
_STOPPED_BY: dict[int, StoppedBy] = {TIME: "time_limit", EXPANSIONS: "max_expansions", NODES: "max_nodes",
                                     MEMORY: "max_memory_mb"}
#: Work units (pops and successors generated) between clock readings: tens of microseconds.
CHECK_WORK = 1024


def uniform_cost(task: Task, budget: SearchBudget, gen: SuccessorGenerator) -> SearchResult:
    """A* with h = 0 on `task`, compiled; the result `uniform_cost_reference` returns."""
    try:
        p = packed_task(task, gen, budget.deadline)
    except OutOfTime:
        return SearchResult("timeout", None, None, 0, budget.elapsed(), stopped_by="time_limit")
    code, expanded, nodes, next_memory, goal, parent, via = search(
        p.init, p.goal_pos, p.goal_neg, p.goal_possible, p.actions, p.tree, budget.kernel_limits())
    budget.counted(nodes, next_memory)
    return search_result(task, budget, code, expanded, goal, parent, via)


def search_result(task: Task, budget: SearchBudget, code: int, expanded: int, goal: int, parent: np.ndarray,
                  via: np.ndarray) -> SearchResult:
    """What a compiled search's return code and arrays say, as the Python searches return it."""
    if code == SOLVED:
        steps = []
        while parent[goal] >= 0:
            steps.append(task.actions[via[goal]])
            goal = parent[goal]
        steps.reverse()
        return SearchResult("solved", tuple(a.name for a in steps), sum(a.cost for a in steps), expanded,
                            budget.elapsed())
    if code == UNSOLVABLE:
        return SearchResult("unsolvable", None, None, expanded, budget.elapsed())
    by = _STOPPED_BY[code]
    return SearchResult("timeout" if by == "time_limit" else "limit", None, None, expanded, budget.elapsed(),
                        stopped_by=by)


@njit(cache=True)
def resident() -> float:
    """`resident_mb()`, -1 where unknown."""
    with objmode(mb="float64"):
        now = resident_mb()
        mb = -1.0 if now is None else now
    return mb


@njit(cache=True)
def applicable(row, found, stack, care_start, care_word, care, want, move_start, moves, key_start, key_word,
                key_mask, key_child):  # pragma: no cover - compiled
    """`SuccessorGenerator.applicable(row)` into `found`, ascending; how many."""
    n = 0
    stack[0] = 0
    top = 1
    one = np.uint64(1)
    while top:
        top -= 1
        node = stack[top]
        for m in range(move_start[node], move_start[node + 1]):
            a = moves[m]
            ok = True
            for j in range(care_start[a], care_start[a + 1]):
                if row[care_word[j]] & care[j] != want[j]:
                    ok = False
                    break
            if ok:
                found[n] = a
                n += 1
        for k in range(key_start[node], key_start[node + 1]):
            mask = key_mask[k]
            bits = row[key_word[k]] & mask
            while bits:
                low = bits & (~bits + one)
                stack[top] = key_child[k] + popcount(mask & (low - one)) + 1
                top += 1
                bits ^= low
    for i in range(1, n):  # insertion sort: a few to a few hundred actions, mostly in order
        a = found[i]
        j = i - 1
        while j >= 0 and found[j] > a:
            found[j + 1] = found[j]
            j -= 1
        found[j + 1] = a
    return n


@njit(cache=True)
def is_goal(row, goal_pos, goal_neg):  # pragma: no cover - compiled
    """Whether the state in `row` has every positive goal atom and no negative one."""
    for w in range(row.shape[0]):
        if row[w] & goal_pos[w] != goal_pos[w] or row[w] & goal_neg[w] != 0:
            return False
    return True


@njit(cache=True)
def spend_node(nodes, next_memory, max_nodes, memory_limit, memory_baseline, memory_every):  # pragma: no cover
    """`SearchBudget.count_node` in compiled code: (NODES, MEMORY or -1 to go on, nodes, next
    memory reading)."""
    nodes += 1
    if max_nodes >= 0 and nodes > max_nodes:
        return NODES, nodes, next_memory
    if memory_limit >= 0 and nodes >= next_memory:
        next_memory = nodes + memory_every
        now = resident()
        if now >= 0 and now - memory_baseline > memory_limit:
            return MEMORY, nodes, next_memory
    return -1, nodes, next_memory


@njit(cache=True)
def states_for(st_words, st_table, count, needed):  # pragma: no cover - compiled
    """The state rows and their table, doubled until `needed` rows fit (the first `count` kept):
    (rows, table, capacity)."""
    cap = st_words.shape[0]
    if needed <= cap:
        return st_words, st_table, cap
    while needed > cap:
        cap *= 2
    words = np.empty((cap, st_words.shape[1]), dtype=np.uint64)
    words[:count] = st_words[:count]
    table = np.full(4 * cap, EMPTY, dtype=np.int64)  # at least twice the ids it indexes
    seed(words, table, count)
    return words, table, cap


@njit(cache=True)
def apply(row, child, a, eff_start, eff_word, keep, add):  # pragma: no cover - compiled
    """The successor of the state in `row` by action `a`, into `child`."""
    for w in range(row.shape[0]):
        child[w] = row[w]
    for j in range(eff_start[a], eff_start[a + 1]):
        w = eff_word[j]
        child[w] = (child[w] & keep[j]) | add[j]


@njit(cache=True)
def search(init, goal_pos, goal_neg, goal_possible, actions, tree, limits):  # pragma: no cover - compiled
    """The search (see the module docstring): (code, expanded, nodes, next memory check, goal
    state id, parent ids, action ids); state 0 is init and has parent -1."""
    care_start, care_word, care, want, eff_start, eff_word, keep, add, cost = actions
    move_start, moves, key_start, key_word, key_mask, key_child = tree
    deadline, max_expansions, max_nodes, nodes, memory_limit, memory_baseline, next_memory, memory_every = limits
    width = init.shape[0]
    n_actions = cost.shape[0]

    cap = 1024
    st_words = np.empty((cap, width), dtype=np.uint64)
    st_table = np.full(4 * cap, EMPTY, dtype=np.int64)  # at least twice the ids it indexes
    g = np.empty(cap, dtype=np.int64)
    parent = np.empty(cap, dtype=np.int32)
    via = np.empty(cap, dtype=np.int32)
    counters = np.zeros(C_STATES + 1, dtype=np.int64)
    intern(init, st_words, st_table, counters)
    g[0] = 0
    parent[0] = -1
    via[0] = -1

    # The open list: entry e holds a state and the next entry of its bucket (-1: the last).
    e_cap = 1024
    e_state = np.empty(e_cap, dtype=np.int32)
    e_next = np.empty(e_cap, dtype=np.int32)
    e_state[0] = 0
    e_next[0] = -1
    n_entries = 1
    # Pending buckets, ascending g, in positions lo..hi-1: their g, first and last entry.
    b_cap = 64
    b_g = np.empty(b_cap, dtype=np.int64)
    b_head = np.empty(b_cap, dtype=np.int32)
    b_tail = np.empty(b_cap, dtype=np.int32)
    b_g[0] = 0
    b_head[0] = 0
    b_tail[0] = 0
    lo, hi = 0, 1

    found = np.empty(max(1, n_actions), dtype=np.int32)
    stack = np.empty(move_start.shape[0], dtype=np.int32)
    row = np.empty(width, dtype=np.uint64)
    child = np.empty(width, dtype=np.uint64)
    timed = deadline != np.inf
    expanded = 0
    work = 0
    next_check = 0
    while lo < hi:
        gs = b_g[lo]
        e = b_head[lo]
        tail = b_tail[lo]
        lo += 1
        while e >= 0:
            sid = e_state[e]
            if g[sid] != gs:
                e = e_next[e]
                continue  # reached more cheaply since, and expanded from there
            work += 1
            if work >= next_check:
                next_check = work + CHECK_WORK
                if timed and _now() >= deadline:
                    return TIME, expanded, nodes, next_memory, -1, parent, via
            for w in range(width):
                row[w] = st_words[sid, w]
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
                parent = grown(parent, cap, count)
                via = grown(via, cap, count)
            if n_entries + n_found > e_cap:
                e_cap = 2 * (n_entries + n_found)
                e_state = grown(e_state, e_cap, n_entries)
                e_next = grown(e_next, e_cap, n_entries)
            last_g = gs
            last = -1
            for i in range(n_found):
                a = found[i]
                apply(row, child, a, eff_start, eff_word, keep, add)
                before = counters[C_STATES]
                c = intern(child, st_words, st_table, counters)
                gc = gs + cost[a]
                if c < before and g[c] <= gc:
                    continue
                g[c] = gc
                parent[c] = sid
                via[c] = a
                n = n_entries
                n_entries += 1
                e_state[n] = c
                e_next[n] = -1
                if gc == gs:  # joins the bucket being walked, at its end
                    e_next[tail] = n
                    tail = n
                    continue
                if gc != last_g:
                    last_g = gc
                    last = lo + np.searchsorted(b_g[lo:hi], gc)
                    if last == hi or b_g[last] != gc:  # a new bucket, inserted in g order
                        if hi == b_cap:
                            if lo > 0:
                                b_g[:hi - lo] = b_g[lo:hi].copy()
                                b_head[:hi - lo] = b_head[lo:hi].copy()
                                b_tail[:hi - lo] = b_tail[lo:hi].copy()
                                last -= lo
                                hi -= lo
                                lo = 0
                            else:
                                b_cap *= 2
                                b_g = grown(b_g, b_cap, hi)
                                b_head = grown(b_head, b_cap, hi)
                                b_tail = grown(b_tail, b_cap, hi)
                        b_g[last + 1:hi + 1] = b_g[last:hi].copy()
                        b_head[last + 1:hi + 1] = b_head[last:hi].copy()
                        b_tail[last + 1:hi + 1] = b_tail[last:hi].copy()
                        hi += 1
                        b_g[last] = gc
                        b_head[last] = n
                        b_tail[last] = n
                        continue
                e_next[b_tail[last]] = n
                b_tail[last] = n
            e = e_next[e]
    return UNSOLVABLE, expanded, nodes, next_memory, -1, parent, via


@njit(cache=True)
def grown(values, size, used):  # pragma: no cover - compiled
    """A copy of `values` with room for `size` entries, the first `used` kept."""
    out = np.empty(size, dtype=values.dtype)
    out[:used] = values[:used]
    return out

