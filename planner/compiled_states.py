"""The state side of the compiled reconciliation search: M_R's successors and M_H's lazy Dijkstra.

`planner.compiled_search` expands nodes; what it needs once per state lives here, compiled too,
so that the kernel never returns to Python for a new state (Python spent ~25 us per state on
successors, Dijkstra steps and path summaries, five times the kernel's time per node):

- masked states (`FeatureSpace.state_id`'s fluent-masked states) are rows of 64-bit words,
  interned in an open-addressing table (`intern`); ids continue those the `FeatureSpace` gave
  (the root, E(P_H)'s states), which are seeded first, so every id in E(P_H) means the same row;
- `expand_robot` is `SuccessorGenerator.applicable` plus `GroundAction.apply`: every M_R action
  tested on the raw state, ascending index order (the generator's order), the child masked;
- `human_summary` is `planner.incremental.HumanPaths.get`: the same lazy Dijkstra from I, the
  heap ordered by (cost, push counter) as HumanPaths' tuples are, a state's g lowered only by a
  strictly cheaper path, each settled state summarised from its Dijkstra parent. A summary is
  three lists (distinct canonical action ids, distinct link ids, state ids s_1..s_n) instead of
  `PathSummary`'s bitsets and tuple; a step's producers are found by walking the parent chain
  (latest step first) instead of a copied dict: the same producer, so the same links.

Nothing here allocates (scratch rows come from the caller), so the search's kernel can be
compiled without numba's reference counting (see planner.compiled_search).

A raw state is its masked row OR-ed with init's static atoms (`static`): atoms neither model
changes keep their init value in every reachable state of both tasks, so masked and raw states
correspond one to one (the callers check that M_R and M_H share init).

Each function checks its room before writing and, when an array is too small, records the size
needed in `need` (by resource, `R_*`) and returns `GROW`: the caller returns to Python, which
grows the arrays (`planner.compiled_search`) and calls again; the work is redone from where it
stood (an interned state stays interned, a settled state stays settled). Python keeps each hash
table at least twice the size of the id arrays it indexes, so checking the ids' room suffices.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.search.kernels import _now

EMPTY = -1
# Return codes shared with planner.compiled_search's kernel (there: DONE, ..., SOLUTIONS = 0..5).
GROW, TIME = 2, 6
#: A human summary index meaning "M_H cannot reach the state".
UNREACHABLE = -1
#: Dijkstra pops between clock readings (HumanPaths reads it every 256 pops too).
CHECK_POPS = 255

# Resources the kernels may ask Python to grow (indices into `need`).
(R_NODES, R_FLAT, R_LINKS, R_CANDS, R_CACHE, R_STATES, R_SUCC, R_HHEAP, R_HSUM, R_HACT, R_HLINK,
 R_HSTATE) = range(12)
N_RESOURCES = 12

# Slots of the int64 `counters` array that this module uses (planner.compiled_search's are 0..9).
C_LINKS, C_SUCC = 3, 8
C_STATES, C_HHEAP, C_HCOUNTER, C_HSUM, C_HSTAMP, C_HEXHAUSTED, C_HPOPS = range(10, 17)


@njit(cache=True, inline="always")
def _short(need, resource, required, capacity):  # pragma: no cover - compiled
    """Whether `required` entries exceed `capacity`; if so, record it as needed."""
    if required > capacity:
        if required > need[resource]:
            need[resource] = required
        return True
    return False


@njit(cache=True, inline="always")
def popcount(x):  # pragma: no cover - compiled
    """The set bits of a uint64 (numba has no intrinsic for it)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@njit(cache=True, inline="always")
def _slot_of(row, st_words, st_table):  # pragma: no cover - compiled
    """The table slot holding the id of masked state `row`, or the empty slot where it belongs."""
    h = np.uint64(0x9E3779B97F4A7C15)
    for w in range(row.shape[0]):
        h = (h ^ row[w]) * np.uint64(0xBF58476D1CE4E5B9)
        h = h ^ (h >> np.uint64(31))
    mask = st_table.shape[0] - 1
    i = np.int64(h & np.uint64(mask))
    while True:
        sid = st_table[i]
        if sid == EMPTY:
            return i
        same = True
        for w in range(row.shape[0]):
            if st_words[sid, w] != row[w]:
                same = False
                break
        if same:
            return i
        i = (i + 1) & mask


@njit(cache=True, inline="always")
def intern(row, st_words, st_table, counters):  # pragma: no cover - compiled
    """The id of masked state `row`, the next id if new (room checked by the caller)."""
    i = _slot_of(row, st_words, st_table)
    sid = st_table[i]
    if sid != EMPTY:
        return sid
    sid = counters[C_STATES]
    for w in range(row.shape[0]):
        st_words[sid, w] = row[w]
    st_table[i] = sid
    counters[C_STATES] = sid + 1
    return sid


@njit(cache=True)
def seed(st_words, st_table, count):  # pragma: no cover - compiled
    """File states 0..count-1 of `st_words` in an empty table (set-up, and after a rehash)."""
    for sid in range(count):
        st_table[_slot_of(st_words[sid], st_words, st_table)] = sid


@njit(cache=True, inline="always")
def link_id(key, link_table, link_values, counters):  # pragma: no cover - compiled
    """The id of packed link `key`, interning it with the next id if new (room checked)."""
    mask = link_table.shape[0] - 1
    h = key * np.int64(-7046029254386353131)  # 2^64 / golden ratio, wrapping: spreads near keys
    i = (h ^ (h >> 31)) & mask
    while link_table[i] != EMPTY and link_table[i] != key:
        i = (i + 1) & mask
    if link_table[i] == key:
        return link_values[i]
    lid = counters[C_LINKS]
    link_table[i] = key
    link_values[i] = lid
    counters[C_LINKS] = lid + 1
    return lid


@njit(cache=True, inline="always")
def _applies(raw, pre, neg, a):  # pragma: no cover - compiled
    """`GroundAction.applicable` on word rows: pre within the state, no negative one in it."""
    for w in range(raw.shape[0]):
        if (raw[w] & pre[a, w]) != pre[a, w] or (raw[w] & neg[a, w]) != 0:
            return False
    return True


@njit(cache=True, inline="always")
def _has(rows, r, atom):  # pragma: no cover - compiled
    return (rows[r, atom >> 6] >> np.uint64(atom & 63)) & np.uint64(1) != 0


@njit(cache=True, inline="always")
def expand_robot(mid, counters, need, deadline, states, human):  # pragma: no cover - compiled
    """Successor entries of masked state `mid` (action, child id, M_H summary index), in
    ascending action order, and its goal test; 0 when done, else GROW or TIME (nothing marked
    expanded then: the call is repeated). `states` and `human` are the tuples the search's
    kernel takes (planner.compiled_search.CompiledSearch._call): Python compiles a call of more
    than 30 arguments as one with *args, which numba cannot inline."""
    (st_words, st_table, fluent, r_static, r_pre, r_neg, r_del, r_add, goal_pos, goal_neg, expanded, is_goal,
     succ_start, succ_count, s_action, s_child, s_human, scratch) = states
    hs_index = human[12]
    n_actions = r_pre.shape[0]
    width = st_words.shape[1]
    start = counters[C_SUCC]
    if (_short(need, R_STATES, counters[C_STATES] + n_actions + 1, st_words.shape[0])
            or _short(need, R_SUCC, start + n_actions, s_action.shape[0])):
        return GROW
    raw = scratch[0]
    child = scratch[1]
    for w in range(width):
        raw[w] = st_words[mid, w] | r_static[w]
    k = start
    for a in range(n_actions):
        if not _applies(raw, r_pre, r_neg, a):
            continue
        for w in range(width):
            child[w] = ((raw[w] & ~r_del[a, w]) | r_add[a, w]) & fluent[w]
        s_action[k] = a
        s_child[k] = intern(child, st_words, st_table, counters)
        k += 1
    for e in range(start, k):
        hs = hs_index[s_child[e]]
        if hs < 0:  # not settled yet
            hs = human_summary(s_child[e], counters, need, deadline, st_words, st_table, fluent, scratch, human)
            if hs < UNREACHABLE:
                return hs  # GROW or TIME, as a negative code
        s_human[e] = hs
    goal = True
    for w in range(width):
        if (raw[w] & goal_pos[w]) != goal_pos[w] or (raw[w] & goal_neg[w]) != 0:
            goal = False
    succ_start[mid] = start
    succ_count[mid] = k - start
    is_goal[mid] = goal
    expanded[mid] = True
    counters[C_SUCC] = k
    return 0


@njit(cache=True, inline="always")
def human_summary(target, counters, need, deadline, st_words, st_table, fluent, scratch, human):  # pragma: no cover - compiled
    """The index of `target`'s M_H summary (`HumanPaths.get`), UNREACHABLE, or -GROW / -TIME.

    Per state: hg = g (-1: not reached), (hp_state, hp_action) its Dijkstra parent (-1 at I),
    hs_index its summary (-1: not settled). Summary i is sum_*[sum_*_start[i]:sum_*_start[i+1]]."""
    (h_static, h_pre, h_neg, h_del, h_add, h_cost, h_cid, hpre_start, hpre, hg, hp_state, hp_action, hs_index,
     heap_cost, heap_counter, heap_state, sum_action_start, sum_action, sum_link_start, sum_link, sum_state_start,
     sum_state, mark, link_table, link_values, n_atoms, vocabulary, init_producer) = human
    if hs_index[target] >= 0:
        return hs_index[target]
    if counters[C_HEXHAUSTED]:
        return UNREACHABLE
    n_actions = h_pre.shape[0]
    width = st_words.shape[1]
    na = max(1, n_atoms)
    raw = scratch[2]
    child = scratch[3]
    while counters[C_HHEAP] > 0:
        cost = heap_cost[0]
        state = heap_state[0]
        if hs_index[state] >= 0 or cost > hg[state]:  # a stale entry (lazy deletion, as heapq's)
            _hpop(heap_cost, heap_counter, heap_state, counters[C_HHEAP])
            counters[C_HHEAP] -= 1
            continue
        counters[C_HPOPS] += 1
        if counters[C_HPOPS] & CHECK_POPS == 0 and _now() > deadline:
            return -TIME
        # room for this state's summary, its successors and their heap entries
        a = hp_action[state]
        i = counters[C_HSUM]
        if a >= 0:
            ps = hs_index[hp_state[state]]
            n_act = sum_action_start[ps + 1] - sum_action_start[ps] + 1
            n_link = sum_link_start[ps + 1] - sum_link_start[ps] + hpre_start[a + 1] - hpre_start[a]
            n_state = sum_state_start[ps + 1] - sum_state_start[ps] + 1
        else:
            ps = -1
            n_act = n_link = n_state = 0
        links_after = counters[C_LINKS] + n_link
        if (_short(need, R_HSUM, i + 2, sum_action_start.shape[0])
                or _short(need, R_HACT, sum_action_start[i] + n_act, sum_action.shape[0])
                or _short(need, R_HLINK, sum_link_start[i] + n_link, sum_link.shape[0])
                or _short(need, R_HSTATE, sum_state_start[i] + n_state, sum_state.shape[0])
                or _short(need, R_LINKS, links_after, mark.shape[0])
                or _short(need, R_STATES, counters[C_STATES] + n_actions + 1, st_words.shape[0])
                or _short(need, R_HHEAP, counters[C_HHEAP] + n_actions, heap_cost.shape[0])):
            return -GROW
        _hpop(heap_cost, heap_counter, heap_state, counters[C_HHEAP])
        counters[C_HHEAP] -= 1

        # the summary: the parent's, plus this step's action, links and state
        p_act = sum_action_start[i]
        p_link = sum_link_start[i]
        p_state = sum_state_start[i]
        if a >= 0:
            cid = h_cid[a]
            seen_cid = False
            for j in range(sum_action_start[ps], sum_action_start[ps + 1]):
                x = sum_action[j]
                sum_action[p_act] = x
                p_act += 1
                if x == cid:
                    seen_cid = True
            if not seen_cid:
                sum_action[p_act] = cid
                p_act += 1
            stamp = counters[C_HSTAMP] + 1
            counters[C_HSTAMP] = stamp
            for j in range(sum_link_start[ps], sum_link_start[ps + 1]):
                lid = sum_link[j]
                mark[lid] = stamp
                sum_link[p_link] = lid
                p_link += 1
            before = hp_state[state]
            for j in range(hpre_start[a], hpre_start[a + 1]):
                atom = hpre[j]
                producer = init_producer  # each precondition from the latest step adding it, else I
                v = before
                while hp_action[v] >= 0:
                    b = hp_action[v]
                    if _has(h_add, b, atom):
                        producer = h_cid[b]
                        break
                    v = hp_state[v]
                lid = link_id((producer * na + atom) * vocabulary + cid, link_table, link_values, counters)
                if mark[lid] != stamp:
                    mark[lid] = stamp
                    sum_link[p_link] = lid
                    p_link += 1
            for j in range(sum_state_start[ps], sum_state_start[ps + 1]):
                sum_state[p_state] = sum_state[j]
                p_state += 1
            sum_state[p_state] = state
            p_state += 1
        sum_action_start[i + 1] = p_act
        sum_link_start[i + 1] = p_link
        sum_state_start[i + 1] = p_state
        hs_index[state] = i
        counters[C_HSUM] = i + 1

        # relax its successors (HumanPaths: a strictly cheaper g replaces, FIFO among equals)
        for w in range(width):
            raw[w] = st_words[state, w] | h_static[w]
        for b in range(n_actions):
            if not _applies(raw, h_pre, h_neg, b):
                continue
            for w in range(width):
                child[w] = ((raw[w] & ~h_del[b, w]) | h_add[b, w]) & fluent[w]
            succ = intern(child, st_words, st_table, counters)
            new = cost + h_cost[b]
            if hg[succ] < 0 or new < hg[succ]:
                hg[succ] = new
                hp_state[succ] = state
                hp_action[succ] = b
                _hpush(heap_cost, heap_counter, heap_state, counters[C_HHEAP], new, counters[C_HCOUNTER], succ)
                counters[C_HHEAP] += 1
                counters[C_HCOUNTER] += 1
        if state == target:
            return i
    counters[C_HEXHAUSTED] = 1
    return UNREACHABLE


@njit(cache=True, inline="always")
def _hbefore(c1, k1, c2, k2):  # pragma: no cover - compiled
    return c1 < c2 or (c1 == c2 and k1 < k2)


@njit(cache=True, inline="always")
def _hpush(heap_cost, heap_counter, heap_state, size, cost, counter, state):  # pragma: no cover - compiled
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if _hbefore(cost, counter, heap_cost[parent], heap_counter[parent]):
            heap_cost[i] = heap_cost[parent]
            heap_counter[i] = heap_counter[parent]
            heap_state[i] = heap_state[parent]
            i = parent
        else:
            break
    heap_cost[i] = cost
    heap_counter[i] = counter
    heap_state[i] = state


@njit(cache=True, inline="always")
def _hpop(heap_cost, heap_counter, heap_state, size):  # pragma: no cover - compiled
    """Remove the top; `size` is the size before the pop."""
    size -= 1
    cost = heap_cost[size]
    counter = heap_counter[size]
    state = heap_state[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and _hbefore(heap_cost[child + 1], heap_counter[child + 1], heap_cost[child],
                                         heap_counter[child]):
            child += 1
        if _hbefore(heap_cost[child], heap_counter[child], cost, counter):
            heap_cost[i] = heap_cost[child]
            heap_counter[i] = heap_counter[child]
            heap_state[i] = heap_state[child]
            i = child
        else:
            break
    if size > 0:
        heap_cost[i] = cost
        heap_counter[i] = counter
        heap_state[i] = state
